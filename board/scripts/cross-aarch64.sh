#!/bin/sh
# Cross-builds dsn-board for aarch64-unknown-linux-gnu and checks the binary runs (under
# qemu-aarch64): `--version`, then a short pattern run drawing into PNG snapshots.
#
# Needs: rustup target aarch64-unknown-linux-gnu; Debian packages gcc-aarch64-linux-gnu,
# libc6-dev-arm64-cross (with linux-libc-dev-arm64-cross, for the V4L2 headers bindgen reads),
# libclang-dev, qemu-user.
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
# bindgen (for the v4l bindings) parses the target's kernel headers.
export BINDGEN_EXTRA_CLANG_ARGS_aarch64_unknown_linux_gnu="--target=aarch64-linux-gnu --sysroot=/usr/aarch64-linux-gnu -I/usr/aarch64-linux-gnu/include"
target_dir=${CARGO_TARGET_DIR:-$repo/target}
cargo build --release --target aarch64-unknown-linux-gnu -p dsn-board
bin=$target_dir/aarch64-unknown-linux-gnu/release/dsn-board
file_type=$(od -An -tx1 -j18 -N2 "$bin" | tr -d ' ')
[ "$file_type" = "b700" ] || { echo "$bin is not an aarch64 ELF (e_machine $file_type)" >&2; exit 1; }
run="qemu-aarch64 -L /usr/aarch64-linux-gnu $bin"
$run --version
out=$(mktemp -d)
$run pattern --processor passthrough --size 160x120 --fps 0 --frames 20 --png-dir "$out" --display 320x240
[ -s "$out/last.png" ] || { echo "no snapshot written" >&2; exit 1; }
grep -q '"event":"stop"' "$out/telemetry.jsonl"
rm -rf "$out"
echo "aarch64 build OK: $bin"
