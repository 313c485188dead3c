#!/usr/bin/env bash
# Writes the paper-size model (about 53 M parameters, 210 MB) on demand; it is never committed:
# paper.onnx, the f32 blob paper.dsn, and the int8 blob paper-int8.dsn (random weights, calibrated
# over two short rendered sequences: for timing, not for accuracy).
#   reference/make_paper.sh [OUT_DIR]   (default tests/data; needs reference/requirements.txt)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/../tests/data}"
python3 "$here/export.py" --preset paper --seed 3 -o "$out/paper.onnx"
cargo run --release -q -p dsn-quantize -- convert "$out/paper.onnx" -o "$out/paper.dsn"
calib="$(mktemp -d)"
trap 'rm -rf "$calib"' EXIT
for s in 1001 1002; do
  cargo run --release -q -p dsn-sim -- render --size 192x256 --hfov 90 --preset --force --seed "$s" --frames 12 --out "$calib/seq$s" >/dev/null
done
cargo run --release -q -p dsn-quantize -- convert "$out/paper.onnx" --precision int8 --calib "$calib" -o "$out/paper-int8.dsn"
