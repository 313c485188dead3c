#!/usr/bin/env bash
# Regenerates every file downstream of the shipped models from two trained state_dicts:
#
#   reference/ship.sh TINY_WEIGHTS EDGE_WEIGHTS
#
# 1. tests/data/{tiny,edge}.onnx (reference/export.py; MAX_STRIDE, default 1, is written as
#    dsn.max_stride: the largest frame stride the weights were last trained on);
# 2. tests/data/{tiny,edge}.dsn (f32) and -f16.dsn (dsn-quantize convert);
# 3. tests/data/{tiny,edge}-int8.dsn with the mse estimator and bias correction, the per-layer
#    reports in docs/training/: tiny calibrated over the first four validation sequences (seeds 1001
#    to 1004, the ones tests/tests/committed_blobs.rs renders to rebuild the tiny blob), edge over
#    the first twelve (1001 to 1012: over four, the bias correction left edge's int8 abs-rel 3.9 %
#    off float's on the test split, docs/results.md);
# 4. the digests: tests/data/network_golden.txt (the engine's, DSN_BLESS) and
#    tests/data/numpy_digests.txt (numpy's, never the engine's; needs numpy in $PY).
#
# Needs reference/requirements.txt in $PY (default python3) and the validation split under $DATA
# (default ../dsn-data, reference/make_data.sh). What it does not do: docs/model.md and README.md
# figures (the quantize CLI test prints the new parameter and MAC counts), the scores
# (reference/evaluate.py, dsn-quantize verify; docs/results.md has the commands).
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -eq 2 ] || { echo "usage: reference/ship.sh TINY_WEIGHTS EDGE_WEIGHTS" >&2; exit 2; }
tiny=$1
edge=$2
PY=${PY:-python3}
DATA=${DATA:-../dsn-data}
MAX_STRIDE=${MAX_STRIDE:-1}
for s in $(seq 1001 1012); do
  [ -d "$DATA/val/seq$s" ] || { echo "$DATA/val/seq$s missing: run reference/make_data.sh $DATA" >&2; exit 1; }
done

"$PY" reference/export.py --preset tiny --checkpoint "$tiny" --max-stride "$MAX_STRIDE" -o tests/data/tiny.onnx
"$PY" reference/export.py --preset edge --checkpoint "$edge" --max-stride "$MAX_STRIDE" -o tests/data/edge.onnx

cargo build --release -q -p dsn-quantize
q="${CARGO_TARGET_DIR:-target}/release/dsn-quantize"
calib="$(mktemp -d)"
trap 'rm -rf "$calib"' EXIT
mkdir "$calib/tiny" "$calib/edge"
for s in $(seq 1001 1012); do
  [ "$s" -gt 1004 ] || ln -s "$(cd "$DATA/val/seq$s" && pwd)" "$calib/tiny/seq$s"
  ln -s "$(cd "$DATA/val/seq$s" && pwd)" "$calib/edge/seq$s"
done
for p in tiny edge; do
  "$q" convert "tests/data/$p.onnx" -o "tests/data/$p.dsn" --precision f32
  "$q" convert "tests/data/$p.onnx" -o "tests/data/$p-f16.dsn" --precision f16
  "$q" convert "tests/data/$p.onnx" -o "tests/data/$p-int8.dsn" --precision int8 --calib "$calib/$p" \
    --report "docs/training/$p-int8-report.json" >/dev/null
done

DSN_BLESS=1 cargo test --release -q -p dsn-core --test network_golden
DSN_BLESS=1 DSN_PYTHON="$(command -v "$PY")" cargo test --release -q -p dsn-tests --test bit_exact -- --ignored numpy_regenerates
git status --short tests/data docs/training
