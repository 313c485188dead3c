#!/usr/bin/env bash
# Regenerates the firmware's data from a trained micro checkpoint:
#   data/micro.onnx        the float model (reference/export.py)
#   data/micro-int8.dsn    int8, without packed weights (dsn-quantize --no-pack), calibrated on
#                          the validation sequences
#   data/micro-int8.rs     its arena sizes as Rust consts (--rust-consts), which src/main.rs includes
#   data/frames.rgb        the first FRAMES frames of a test sequence at the model's input size
#                          (data.halve's 2 x 2 means of the 192 x 256 renders), RGB8 back to back
# Needs the reference's Python environment (torch) and the rendered sequences.
#   firmware/make-data.sh WEIGHTS.pt DATA_DIR [PYTHON]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(dirname "$here")"
weights="$1"; data="$2"; py="${3:-python3}"
frames="${FRAMES:-6}"
seq="${SEQ:-seq2001}"
cd "$repo"
cargo build -q --release -p dsn-quantize
"$py" reference/export.py --preset micro --checkpoint "$weights" --max-stride 3 -o firmware/data/micro.onnx
target/release/dsn-quantize convert firmware/data/micro.onnx -o firmware/data/micro-int8.dsn \
    --precision int8 --calib "$data/val" --no-pack --quiet --rust-consts firmware/data/micro-int8.rs
"$py" - "$data/test/$seq" "$frames" firmware/data/frames.rgb <<'PY'
import sys
from pathlib import Path
sys.path.insert(0, "reference")
import data as D
seq = D.load_sequence(Path(sys.argv[1]), half=True)
n = int(sys.argv[2])
assert seq.rgb.shape[1:] == (96, 128, 3), seq.rgb.shape
Path(sys.argv[3]).write_bytes(seq.rgb[:n].tobytes())
print(f"{sys.argv[3]}: {n} frames of {sys.argv[1]}, {seq.rgb.shape[2]}x{seq.rgb.shape[1]} RGB8")
PY
