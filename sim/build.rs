// The same rpath as the trainer's binaries get: see train/build.rs.
include!("../train/build.rs");
