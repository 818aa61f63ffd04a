#!/usr/bin/env bash
# Sets up a CPU libtorch for the `tch` crate (the MADDPG trainer) from the Python package
# index, since libtorch's own download site is not reachable everywhere: the PyTorch wheel
# is a zip whose torch/include and torch/lib are a libtorch. Only the CPU libraries are kept,
# so torch-sys links no CUDA code; libtorch_cpu.so still loads two small CUDA runtime
# libraries, taken from their own wheels. No GPU is needed.
#
# Installs into $LIBTORCH_HOME (default .cache/libtorch at the repository root), idempotent;
# prints the folder, ready for `LIBTORCH=… LD_LIBRARY_PATH=…/lib`.
set -euo pipefail
TORCH="torch==2.13.0"            # what tch 0.26 (torch-sys) is built against
CUDART="nvidia-cuda-runtime==13.0.96.*"
CUPTI="nvidia-cuda-cupti==13.0.85.*"
KEEP=(libtorch_cpu.so libc10.so libgomp.so.1 libtorch.so libshm.so libtorch_global_deps.so)
root="$(cd "$(dirname "$0")/.." && pwd)"
home="${LIBTORCH_HOME:-$root/.cache/libtorch}"
stamp="$home/.installed"
want="$TORCH $CUDART $CUPTI"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    echo "$home"
    exit 0
fi
mkdir -p "$(dirname "$home")"
exec 9>"$home.lock"
flock 9
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    echo "$home"
    exit 0
fi
echo "setting up libtorch in $home from PyPI ($TORCH, about 530 MB)…" >&2
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
pip_get() {
    python3 -m pip download --quiet --disable-pip-version-check --no-deps \
        --only-binary=:all: --dest "$work" "$@" >&2
}
pip_get "$TORCH" "$CUDART" "$CUPTI"
rm -rf "$home.new"
mkdir -p "$home.new/lib"
python3 - "$work" "$home.new" "${KEEP[@]}" <<'PY'
import glob, os, shutil, sys, zipfile
work, dest, keep = sys.argv[1], sys.argv[2], set(sys.argv[3:])
for wheel in glob.glob(os.path.join(work, "*.whl")):
    with zipfile.ZipFile(wheel) as z:
        for name in z.namelist():
            base = os.path.basename(name)
            if name.startswith("torch/include/"):
                out = os.path.join(dest, "include", name[len("torch/include/"):])
            elif name.startswith("torch/lib/") and base in keep:
                out = os.path.join(dest, "lib", base)
            elif "/lib/" in name and (base.startswith("libcudart.so") or base.startswith("libcupti.so")):
                out = os.path.join(dest, "lib", base)
            else:
                continue
            if name.endswith("/"):
                continue
            os.makedirs(os.path.dirname(out), exist_ok=True)
            with z.open(name) as src, open(out, "wb") as dst:
                shutil.copyfileobj(src, dst)
PY
rm -rf "$home"
mv "$home.new" "$home"
echo "$want" > "$stamp"
echo "$home"
