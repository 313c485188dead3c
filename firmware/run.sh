#!/usr/bin/env bash
# Builds the firmware image, runs it under qemu-system-arm (mps2-an386) with a time limit, and
# checks that
#   1. every `frame` line of tensor digests equals the host's (core/examples/firmware_digests.rs,
#      same blob, same frames, scalar and best tier), over at least 5 frames;
#   2. an image whose blob in flash is corrupted prints why it was rejected and exits cleanly (no
#      fault);
#   3. an image that faults on purpose (feature fault-check) prints where, from the hard-fault
#      handler.
# Then it prints the image's flash and RAM use. A mismatch, a fault or a timeout fails the script.
#   firmware/run.sh            (FIRMWARE_TIMEOUT: seconds per QEMU run, default 600)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(dirname "$here")"
limit="${FIRMWARE_TIMEOUT:-600}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
elf_of() { echo "$1/thumbv7em-none-eabihf/release/dsn-firmware"; }

qemu() {
    # The runner of .cargo/config.toml, with a time limit; its exit status is the firmware's.
    timeout "$limit" qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic -monitor none -serial none \
        -semihosting-config enable=on,target=native -icount shift=0 -kernel "$1"
}

cd "$here"
echo "== build"
cargo build --release --locked
elf="$(elf_of target)"

echo "== run (time limit ${limit} s)"
start=$(date +%s)
status=0
qemu "$elf" | tee "$work/fw.txt" || status=$?
echo "(QEMU ran $(( $(date +%s) - start )) s, exit status $status)"
if [ "$status" != 0 ]; then
    echo "FAIL: the firmware run ended with status $status" >&2
    exit 1
fi
# The image runs the frames once per tier of its target ("run TIER: ..." starts each run).
awk -v dir="$work" '/^run /{t=$2; sub(":", "", t)} /^frame /{print > (dir "/fw-" t ".txt")}' "$work/fw.txt"

echo "== host digests (same blob, same frames)"
cd "$repo"
cargo run -q -p dsn-core --example firmware_digests -- --tier scalar > "$work/host-scalar.txt"
cargo run -q -p dsn-core --example firmware_digests -- --tier best > "$work/host-best.txt"
cmp -s "$work/host-scalar.txt" "$work/host-best.txt" || { echo "FAIL: the host's tiers disagree" >&2; exit 1; }
for tier in portable scalar; do
    f="$work/fw-$tier.txt"
    frames=$(cat "$f" 2>/dev/null | wc -l)
    if [ "$frames" -lt 5 ]; then
        echo "FAIL: the firmware's $tier run printed $frames frames of digests, want at least 5" >&2
        exit 1
    fi
    if ! diff -u "$work/host-scalar.txt" "$f"; then
        echo "FAIL: the firmware's digests ($tier tier) differ from the host's" >&2
        exit 1
    fi
    echo "firmware ($tier tier) and host (scalar and best tier) agree on $frames frames"
done
cd "$here"

echo "== a corrupted blob in flash"
cp data/micro-int8.dsn "$work/corrupt.dsn"
size=$(stat -c %s "$work/corrupt.dsn")
# One byte in the middle of the weights, flipped: the CRC check must catch it.
python3 - "$work/corrupt.dsn" "$((size / 2))" <<'PY'
import sys
p, at = sys.argv[1], int(sys.argv[2])
b = bytearray(open(p, "rb").read())
b[at] ^= 0x5A
open(p, "wb").write(b)
PY
DSN_FIRMWARE_BLOB="$work/corrupt.dsn" cargo build --release --locked --target-dir target/corrupt
status=0
qemu "$(elf_of target/corrupt)" | tee "$work/corrupt.txt" || status=$?
if [ "$status" != 1 ] || ! grep -q '^blob rejected: ' "$work/corrupt.txt" || grep -q 'HardFault' "$work/corrupt.txt"; then
    echo "FAIL: a corrupted blob must print 'blob rejected' and exit with status 1 (got $status)" >&2
    exit 1
fi

echo "== a fault on purpose"
cargo build --release --locked --features fault-check --target-dir target/fault
status=0
qemu "$(elf_of target/fault)" | tee "$work/fault.txt" || status=$?
if [ "$status" != 1 ] || ! grep -q '^HardFault at pc 0x' "$work/fault.txt"; then
    echo "FAIL: the hard-fault handler must print where the fault happened (status $status)" >&2
    exit 1
fi

echo "== memory"
python3 "$here/size.py" "$elf"
echo "firmware: all checks passed"
