#!/usr/bin/env bash
# Renders the training, validation and test sequences with dsn-sim (TUM RGB-D layout), split by seed:
#   train  seeds 1..92 (preset variety, 100 frames), 93..94 deforming, 95..96 with jumps
#   val    seeds 1001..1012 (preset variety, 60 frames; 1001..1004 before campaign 2's fourth run)
#   test   seeds 2001..2008 (preset variety, 60 frames), 2009 deforming, 2010 deforming with jumps
# The preset's motion mix (dsn-sim's SimConfig::preset): of 8 seeds, 4 an endoscopist's path
# (scope), 1 smooth advance, 2 with jumps, 1 random. Each sequence's jumps.txt lists its cuts.
# More sequences (for a larger training or validation split) with TRAIN=N and VAL=N in the
# environment (defaults 96 and 12): seeds 97..N of the training split (preset variety, every 24th
# deforming) and 1013..1000+VAL of the validation split (preset variety, see below); the first 96 and 12 are
# the ones above, unchanged. Test seeds are never trained on. All at 192x256 with a 90 degree horizontal field of view, which
# gives fx = fy = 128, cx = 127.5, cy = 95.5: model.INTRINSICS.
#   reference/make_data.sh [OUT_DIR] [DSN_SIM]   (defaults ../dsn-data and the release dsn-sim)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/../../dsn-data}"
sim="${2:-}"
if [ -z "$sim" ]; then
  (cd "$here/.." && cargo build --release -q -p dsn-sim)
  sim="${CARGO_TARGET_DIR:-$here/../target}/release/dsn-sim"
fi
r() { "$sim" render --size 192x256 --hfov 90 --preset --force "$@"; }
for s in $(seq 1 92); do r --seed "$s" --frames 100 --out "$out/train/seq$s"; done
for s in 93 94; do r --seed "$s" --frames 100 --deforming --out "$out/train/seq$s"; done
for s in 95 96; do r --seed "$s" --frames 100 --motion jumps --out "$out/train/seq$s"; done
train="${TRAIN:-96}"
val="${VAL:-12}"
for s in $(seq 97 "$train"); do
  if [ $((s % 24)) -eq 0 ]; then r --seed "$s" --frames 100 --deforming --out "$out/train/seq$s"
  else r --seed "$s" --frames 100 --out "$out/train/seq$s"; fi
done
for s in $(seq 1001 1012); do r --seed "$s" --frames 60 --out "$out/val/seq$s"; done
for s in $(seq 2001 2008); do r --seed "$s" --frames 60 --out "$out/test/seq$s"; done
# The extra validation seeds keep the test split's mix, which has no random-motion sequence (their
# steps of up to 70 degrees would hold nearly all of the validation rotation error and choose the
# checkpoint alone): a seed whose preset draws random motion is rendered with the scope motion.
for s in $(seq 1013 $((1000 + val))); do
  if r --seed "$s" --frames 60 --out "$out/val/seq$s" | grep -q ', random'; then
    r --seed "$s" --frames 60 --motion scope --out "$out/val/seq$s"
  fi
done
r --seed 2009 --frames 60 --deforming --out "$out/test/seq2009"
r --seed 2010 --frames 60 --deforming --motion jumps --out "$out/test/seq2010"
