#!/usr/bin/env bash
# Every step behind docs/results.md: data, the tiny ablation, the edge training, evaluation, curves,
# the ONNX exports and their blobs.
# These are the previous campaign's steps (the shipped models' architecture, training and data).
# Since commit 61f8454 reference/ builds the paper's architecture and trains as docs/results.md
# "Campaign 2" says, and dsn-sim has the scope motion since ed3e82d; to rerun these exactly, use
# the tree as of commit 28d7590 (`git worktree add ../dsn-prev 28d7590`). Campaign 2's commands
# are in docs/results.md.
# Run from anywhere; needs reference/requirements.txt in $PY's env.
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
  # 96x128, then a fine-tune at the export size 192x256 (lr 5e-4, a fresh optimiser). The step counts
  # are what 22 (edge) and 24 / 22 (fine-tunes) minutes of step time gave on the machine of the results.
  train --preset edge --variant dsn --out "$RUNS/edge-dsn" --steps 433
  train --preset edge --variant dsn --out "$RUNS/edge-dsn-full" --init "$RUNS/edge-dsn/weights.pt" --res full --lr 5e-4 --val-every 40 --steps 232
  # The last fine-tune checkpoint had a global scale error (validation abs-rel 0.20); 30 steps at 2e-4
  # settle it (validation 0.087). The shipped edge model is the settled one, chosen on validation only.
  train --preset edge --variant dsn --out "$RUNS/edge-dsn-settle" --init "$RUNS/edge-dsn-full/weights.pt" --res full --lr 2e-4 --val-every 30 --steps 30
  train --preset tiny --variant dsn --out "$RUNS/tiny-dsn-full" --init "$RUNS/tiny-dsn/weights.pt" --res full --lr 5e-4 --val-every 40 --steps 336
fi
if [ "$step" = eval ] || [ "$step" = all ]; then
  ab=(--run "tiny:dsn:$RUNS/tiny-dsn:DenseSLAMNet" --run "tiny:single:$RUNS/tiny-single:CNN-SINGLE" --run "tiny:stack:$RUNS/tiny-stack:CNN-STACK")
  "$PY" reference/evaluate.py --data "$DATA" --threads "$THREADS" --res half --baseline "${ab[@]}" \
    --json docs/training/ablation_tiny_96x128.json --plot docs/training/sc_inv_by_depth_ablation_96x128.png
  "$PY" reference/evaluate.py --data "$DATA" --threads "$THREADS" "${ab[@]}" --json docs/training/ablation_tiny_192x256.json
  "$PY" reference/plot_curves.py -o docs/training/curves_tiny_ablation.png --title "tiny preset, 96x128, 500 steps each" \
    --run "DenseSLAMNet=$RUNS/tiny-dsn" --run "CNN-SINGLE=$RUNS/tiny-single" --run "CNN-STACK=$RUNS/tiny-stack"
  "$PY" reference/plot_curves.py -o docs/training/curves_edge.png \
    --title "edge preset: 433 steps at 96x128, 232 fine-tuned at 192x256, 30 to settle (validation at each stage's resolution)" \
    --run "edge 96x128=$RUNS/edge-dsn" --run "edge 192x256 fine-tune=$RUNS/edge-dsn-full" --run "edge settle=$RUNS/edge-dsn-settle"
  "$PY" reference/plot_curves.py -o docs/training/curves_tiny.png \
    --title "tiny preset: 500 steps at 96x128, then 336 steps fine-tuned at 192x256 (validation at each stage's resolution)" \
    --run "tiny 96x128=$RUNS/tiny-dsn" --run "tiny 192x256 fine-tune=$RUNS/tiny-dsn-full"
fi
if [ "$step" = export ] || [ "$step" = all ]; then
  # The shipped models: the 192x256 fine-tunes, scored through their ONNX files (onnxruntime).
  "$PY" reference/export.py --preset tiny --checkpoint "$RUNS/tiny-dsn-full/weights.pt" -o tests/data/tiny.onnx
  "$PY" reference/export.py --preset edge --checkpoint "$RUNS/edge-dsn-settle/weights.pt" -o tests/data/edge.onnx
  for p in tiny edge; do
    cargo run --release -q -p dsn-quantize -- convert "tests/data/$p.onnx" -o "tests/data/$p.dsn"
  done
  "$PY" reference/evaluate.py --data "$DATA" --threads "$THREADS" --baseline --run "onnx:tests/data/tiny.onnx:tiny.onnx" \
    --json docs/training/tiny.json --plot docs/training/sc_inv_by_depth_tiny.png
  "$PY" reference/evaluate.py --data "$DATA" --threads "$THREADS" --run "onnx:tests/data/edge.onnx:edge.onnx" \
    --json docs/training/edge.json --plot docs/training/sc_inv_by_depth_edge.png
  cargo test -p dsn-tests -p dsn-quantize
fi
