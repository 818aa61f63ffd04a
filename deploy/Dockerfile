# The acoustobots binary and the shipped scenarios, for the Kubernetes Jobs in deploy/kubernetes.
#   docker build -f deploy/Dockerfile -t registry.example.org/acoustobots:latest .
# (BuildKit, Docker's default builder, leaves out what Dockerfile.dockerignore beside it lists.)
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
# The default features (Rerun's SDK for --rrd); neither libtorch nor DDS.
RUN cargo build --release -p sim --bin acoustobots

FROM debian:bookworm-slim
COPY --from=build /src/target/release/acoustobots /usr/local/bin/acoustobots
COPY scenarios /opt/acoustobots/scenarios
COPY training /opt/acoustobots/training
# Trap plans are cached per container; a cache on the shared volume would serve every pod.
ENV ACOUSTOBOTS_CACHE=/tmp/acoustobots-cache
ENTRYPOINT ["acoustobots"]
