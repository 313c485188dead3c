#!/bin/sh
# Cross-builds dsn-board for aarch64-unknown-linux-gnu and checks the binary runs (under
# qemu-aarch64): `--version`, its V4L2 ABI facts against the aarch64 kernel headers (the C probe
# board/v4l2-sys/abi_probe.c, cross-compiled), then a short pattern run drawing into PNG snapshots.
#
# Needs: rustup target aarch64-unknown-linux-gnu; Debian packages gcc-aarch64-linux-gnu,
# libc6-dev-arm64-cross (with linux-libc-dev-arm64-cross, the V4L2 headers the probe reads),
# qemu-user. No libclang: the V4L2 bindings are committed (board/v4l2-sys).
#
# Usage: board/scripts/cross-aarch64.sh [--fast]
#   --fast: no LTO and 16 codegen units (a quicker check, as CI runs it); without it the
#           release profile as shipped.
set -eu
repo=$(cd "$(dirname "$0")/../.." && pwd)
cd "$repo"
if [ "${1:-}" = "--fast" ]; then
	export CARGO_PROFILE_RELEASE_LTO=false CARGO_PROFILE_RELEASE_CODEGEN_UNITS=16
fi
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
export CC_aarch64_unknown_linux_gnu=aarch64-linux-gnu-gcc
target_dir=${CARGO_TARGET_DIR:-$repo/target}
cargo build --release --target aarch64-unknown-linux-gnu -p dsn-board
bin=$target_dir/aarch64-unknown-linux-gnu/release/dsn-board
file_type=$(od -An -tx1 -j18 -N2 "$bin" | tr -d ' ')
[ "$file_type" = "b700" ] || { echo "$bin is not an aarch64 ELF (e_machine $file_type)" >&2; exit 1; }
run="qemu-aarch64 -L /usr/aarch64-linux-gnu $bin"
$run --version
out=$(mktemp -d)
aarch64-linux-gnu-gcc board/v4l2-sys/abi_probe.c -o "$out/abi_probe"
qemu-aarch64 -L /usr/aarch64-linux-gnu "$out/abi_probe" > "$out/abi-headers.txt"
$run abi > "$out/abi-bindings.txt"
if ! diff "$out/abi-headers.txt" "$out/abi-bindings.txt"; then
	echo "the aarch64 V4L2 bindings differ from the kernel headers (< headers, > bindings): run board/v4l2-sys/regenerate.sh" >&2
	exit 1
fi
echo "aarch64 V4L2 ABI: $(wc -l < "$out/abi-bindings.txt") facts equal the headers'"
$run pattern --processor passthrough --size 160x120 --fps 0 --frames 20 --png-dir "$out" --display 320x240
[ -s "$out/last.png" ] || { echo "no snapshot written" >&2; exit 1; }
grep -q '"event":"stop"' "$out/telemetry.jsonl"
rm -rf "$out"
echo "aarch64 build OK: $bin"
