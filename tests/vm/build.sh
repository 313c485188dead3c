#!/bin/sh
# Builds what the V4L2 VM test boots: a static (musl) dsn-board, and an initramfs with it,
# busybox, the vivid module and the bochs DRM module (for /dev/fb0), plus their dependencies,
# all from the installed Debian kernel.
#
# Usage: tests/vm/build.sh OUT_DIR
# Needs: rustup target x86_64-unknown-linux-musl, musl-tools, busybox-static,
#        cpio, kmod, linux-image-amd64 (see .ci/run).
# Env:   DSN_VM_KERNEL      kernel version under /lib/modules (default: the newest)
#        DSN_VM_TARGET_DIR  cargo target folder for the musl build (default: OUT_DIR/target)
set -eu
out=$(realpath -m "$1")
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
mkdir -p "$out"

kver=${DSN_VM_KERNEL:-$(ls /lib/modules | sort -V | tail -n 1)}
[ -n "$kver" ] || { echo "no kernel under /lib/modules (install linux-image-amd64)" >&2; exit 1; }
kernel=/boot/vmlinuz-$kver
[ -r "$kernel" ] || { echo "missing $kernel" >&2; exit 1; }
busybox=$(command -v busybox || true)
[ -n "$busybox" ] || { echo "busybox not found (install busybox-static)" >&2; exit 1; }
if ! ldd "$busybox" 2>&1 | grep -q "not a dynamic"; then
	echo "$busybox is not static (install busybox-static)" >&2
	exit 1
fi

# A static board binary. Thin LTO-free release build: the VM test needs speed, not the last %.
target_dir=${DSN_VM_TARGET_DIR:-$out/target}
(
	cd "$repo"
	CARGO_PROFILE_RELEASE_LTO=false CARGO_PROFILE_RELEASE_CODEGEN_UNITS=16 \
		cargo build --release --target x86_64-unknown-linux-musl -p dsn-board \
		--target-dir "$target_dir"
)
bin=$target_dir/x86_64-unknown-linux-musl/release/dsn-board

root=$out/root
rm -rf "$root"
mkdir -p "$root/bin" "$root/lib/modules" "$root/dev" "$root/proc" "$root/sys" "$root/tmp"
cp "$busybox" "$root/bin/busybox"
cp "$bin" "$root/bin/dsn-board"
cp "$here/init.sh" "$root/init"
# The committed tiny int8 model: the depth network for the colour, size and speed phases.
cp "$repo/tests/data/tiny-int8.dsn" "$root/tiny-int8.dsn"
chmod 755 "$root/init" "$root/bin/busybox" "$root/bin/dsn-board"

# Modules in load order; vivid itself is loaded (and reloaded) by init.
: > "$root/modules.order"
for m in bochs vivid; do
	modprobe -S "$kver" --show-depends "$m"
done | awk '$1 == "insmod" && !seen[$2]++ { print $2 }' | while read -r path; do
	name=$(basename "$path")
	case "$name" in
	*.ko) cp "$path" "$root/lib/modules/$name" ;;
	*.ko.xz) xz -dc "$path" > "$root/lib/modules/${name%.xz}"; name=${name%.xz} ;;
	*.ko.zst) zstd -qdc "$path" > "$root/lib/modules/${name%.zst}"; name=${name%.zst} ;;
	*.ko.gz) gzip -dc "$path" > "$root/lib/modules/${name%.gz}"; name=${name%.gz} ;;
	*) echo "unexpected module file $path" >&2; exit 1 ;;
	esac
	[ "$name" = vivid.ko ] || echo "${name%.ko}" >> "$root/modules.order"
done
[ -s "$root/lib/modules/vivid.ko" ] || { echo "vivid.ko not found for $kver" >&2; exit 1; }
[ -s "$root/lib/modules/bochs.ko" ] || { echo "bochs.ko not found for $kver" >&2; exit 1; }

(cd "$root" && find . | cpio --quiet -o -H newc | gzip -1) > "$out/initramfs.cpio.gz"
cp "$kernel" "$out/vmlinuz"
echo "built $out/vmlinuz and $out/initramfs.cpio.gz (kernel $kver)"
