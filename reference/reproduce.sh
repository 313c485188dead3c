#!/usr/bin/env bash
# Every step behind docs/results.md: data, the tiny ablation, the edge training, evaluation, curves,
# the ONNX exports and their blobs. Run from anywhere; needs reference/requirements.txt in $PY's env.
#   reference/reproduce.sh [data|ablation|edge|eval|export|all]   (default all)
# DATA and RUNS default to ../dsn-data and ../dsn-runs beside the repository (nothing is written inside it
# except docs/ and tests/data/ by the eval and export steps).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
PY="${PY:-python3}"
DATA="${DATA:-../dsn-data}"
RUNS="${RUNS:-../dsn-runs}"
THREADS="${THREADS:-1}"
step="${1:-all}"
train() { "$PY" reference/train.py --data "$DATA" --threads "$THREADS" --batch 2 --lr 1e-3 --val-every 50 "$@"; }

if [ "$step" = data ] || [ "$step" = all ]; then
  reference/make_data.sh "$DATA"
fi
if [ "$step" = ablation ] || [ "$step" = all ]; then
  # The paper's Table 5 at equal budget: same data, steps, batch, seed and resolution (96x128).
  for v in dsn single stack; do
    train --preset tiny --variant "$v" --out "$RUNS/tiny-$v" --steps 500
  done
fi
if [ "$step" = edge ] || [ "$step" = all ]; then
  train --preset edge --variant dsn --out "$RUNS/edge-dsn" --steps 100000 --minutes 48
fi
if [ "$step" = eval ] || [ "$step" = all ]; then
  "$PY" reference/evaluate.py --data "$DATA" --threads "$THREADS" --baseline \
    --run "tiny:dsn:$RUNS/tiny-dsn:DenseSLAMNet" --run "tiny:single:$RUNS/tiny-single:CNN-SINGLE" \
    --run "tiny:stack:$RUNS/tiny-stack:CNN-STACK" \
    --json docs/training/ablation_tiny.json --plot docs/training/sc_inv_by_depth_tiny.png
  "$PY" reference/evaluate.py --data "$DATA" --threads "$THREADS" --res half \
    --run "tiny:dsn:$RUNS/tiny-dsn:DenseSLAMNet" --run "tiny:single:$RUNS/tiny-single:CNN-SINGLE" \
    --run "tiny:stack:$RUNS/tiny-stack:CNN-STACK" --json docs/training/ablation_tiny_96x128.json
  "$PY" reference/evaluate.py --data "$DATA" --threads "$THREADS" \
    --run "edge:dsn:$RUNS/edge-dsn:edge" --json docs/training/edge.json --plot docs/training/sc_inv_by_depth_edge.png
  "$PY" reference/plot_curves.py -o docs/training/curves_tiny_ablation.png --title "tiny preset, 96x128" \
    --run "DenseSLAMNet=$RUNS/tiny-dsn" --run "CNN-SINGLE=$RUNS/tiny-single" --run "CNN-STACK=$RUNS/tiny-stack"
  "$PY" reference/plot_curves.py -o docs/training/curves_edge.png --title "edge preset, 96x128" \
    --run "edge=$RUNS/edge-dsn"
fi
if [ "$step" = export ] || [ "$step" = all ]; then
  for p in tiny edge; do
    "$PY" reference/export.py --preset "$p" --checkpoint "$RUNS/$p-dsn/weights.pt" -o "tests/data/$p.onnx"
    cargo run --release -q -p dsn-quantize -- convert "tests/data/$p.onnx" -o "tests/data/$p.dsn"
  done
  "$PY" reference/evaluate.py --data "$DATA" --threads "$THREADS" \
    --run "onnx:tests/data/tiny.onnx:tiny.onnx" --run "onnx:tests/data/edge.onnx:edge.onnx" --json docs/training/onnx.json
fi
