#!/usr/bin/env bash
# Times ONNX Runtime, OpenVINO, tract and dsn on the same DenseSLAMNet ONNX models and prints a
# markdown table. Not part of CI.
#   bench/peers/run.sh [peers.py options: --presets tiny,edge,paper --threads 1,2 --steps 21 ...]
# Environment: PYTHON (default /work/pyenv/bin/python), CARGO_TARGET_DIR (default /work/target-peers),
# DSN_VAL (default /work/dsn-data/val), the work folder for QDQ models is --work (default /tmp/dsn-peers).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
PYTHON="${PYTHON:-/work/pyenv/bin/python}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/work/target-peers}"

echo "checking python deps ($PYTHON)" >&2
"$PYTHON" - <<'PY' >&2
import importlib.util, sys
need = ["numpy", "onnx", "onnxruntime", "onnxruntime.quantization", "PIL"]
missing = [m for m in need if importlib.util.find_spec(m.split(".")[0]) is None]
if missing:
    sys.exit(f"missing python packages: {missing} (pip install numpy onnx onnxruntime pillow)")
import numpy, onnx, onnxruntime, PIL
v = {"numpy": numpy.__version__, "onnx": onnx.__version__, "onnxruntime": onnxruntime.__version__, "pillow": PIL.__version__}
try:
    import openvino
    v["openvino"] = openvino.__version__
except ImportError:
    v["openvino"] = "NOT INSTALLED (pip install openvino); its rows will read n/a"
try:
    import torch
    v["torch"] = torch.__version__ + " (for the paper export)"
except ImportError:
    v["torch"] = "not installed (paper preset skipped unless tests/data/paper.onnx exists)"
for k, x in v.items():
    print(f"  {k} {x}")
PY

echo "building tract_bench and the core's network benchmark into $CARGO_TARGET_DIR" >&2
(cd "$here/tract_bench" && cargo build --release -q)
(cd "$root" && cargo bench -q -p dsn-core --bench network --no-run)
rustc --version >&2

exec "$PYTHON" "$here/peers.py" "$@"
