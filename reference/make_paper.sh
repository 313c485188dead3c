#!/usr/bin/env bash
# Writes the paper-size model (about 53 M parameters, 210 MB) on demand; it is never committed.
#   reference/make_paper.sh [OUT_DIR]   (default tests/data; needs reference/requirements.txt)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/../tests/data}"
python3 "$here/export.py" --preset paper --seed 3 -o "$out/paper.onnx"
cargo run --release -q -p dsn-quantize -- convert "$out/paper.onnx" -o "$out/paper.dsn"
