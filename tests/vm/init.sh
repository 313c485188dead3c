#!/bin/busybox sh
# PID 1 of the V4L2 test VM. It starts dsn-board before the camera exists, loads vivid (the
# kernel's virtual video driver), drives vivid's error-injection controls one by one, waits
# after each until the board's telemetry shows it was seen, asks the host for a screen dump,
# stops the board with SIGTERM and prints the telemetry between markers on the console.
/bin/busybox --install -s /bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
mount -t tmpfs tmp /tmp

T=/tmp/telemetry.jsonl
BOARD_PID=
log() { echo "DSN-VM: $*"; }

dump() {
	log "telemetry begin"
	cat "$T" 2>/dev/null
	log "telemetry end"
}

fail() {
	log "FAIL: $*"
	[ -n "$BOARD_PID" ] && kill -TERM "$BOARD_PID" 2>/dev/null && wait "$BOARD_PID"
	dump
	log "done"
	poweroff -f
}

count() {
	n=$(grep -c "\"event\":\"$1\"" "$T" 2>/dev/null)
	echo "${n:-0}"
}

# wait_count EVENT N [SECONDS]: until the telemetry holds at least N EVENT lines.
wait_count() {
	limit=$(( ${3:-60} * 10 ))
	i=0
	while [ "$(count "$1")" -lt "$2" ]; do
		i=$((i + 1))
		[ "$i" -gt "$limit" ] && fail "timed out waiting for $2 x $1"
		sleep 0.1
	done
	log "seen $2 x $1"
}

# wait_more EVENT K [SECONDS]: until K more EVENT lines than now.
wait_more() {
	n=$(count "$1")
	wait_count "$1" $((n + $2)) "${3:-60}"
}

ctl() {
	log "set $*"
	/bin/dsn-board ctl --device /dev/video0 set "$@" || fail "ctl set $*"
}

load_vivid() {
	insmod /lib/modules/vivid.ko n_devs=1 node_types=0x1 num_inputs=1 input_types=0x0 \
		multiplanar=1 || fail "insmod vivid"
}

while read -r m; do
	insmod "/lib/modules/$m.ko" || log "insmod $m failed"
done < /modules.order

i=0
while [ ! -e /dev/fb0 ]; do
	i=$((i + 1))
	[ "$i" -gt 100 ] && fail "no /dev/fb0"
	sleep 0.1
done
log "framebuffer ready"

# 1. The camera is missing when the board starts.
/bin/dsn-board run --device /dev/video0 --processor passthrough --sink fbdev \
	--telemetry "$T" --width 320 --height 240 --fps 30 --retry-ms 200 --stats-ms 500 &
BOARD_PID=$!
wait_count camera_unavailable 1 60
load_vivid
wait_count streaming 1 60
wait_more stats 4

# 2. A buffer flagged V4L2_BUF_FLAG_ERROR.
ctl "Inject V4L2_BUF_FLAG_ERROR"
wait_count buffer_error 1
wait_more stats 2

# 3. Dropped buffers.
ctl "Percentage of Dropped Buffers=50"
wait_more frames_dropped 5
ctl "Percentage of Dropped Buffers=0"
wait_more stats 2

# 4. A fatal streaming error (EIO); the restarted stream begins 128 frames before the
#    sequence number wraps.
ctl "Wrap Sequence Number=1"
ctl "Inject Fatal Streaming Error"
wait_count stream_restarted 1
wait_count sequence_wrap 1 90
ctl "Wrap Sequence Number=0"
wait_more stats 2

# 5. The host takes a screen dump of the framebuffer while the board is streaming.
log "screendump"
read -t 120 ack || fail "no screendump acknowledgement"
log "screendump acknowledged: $ack"

# 6. Disconnect: every call on the device fails with ENODEV, and opening it too, until the
#    last file handle is closed; then vivid registers the device again. Holding a handle for
#    3 s keeps the camera away for that long while the board keeps trying.
ctl --hold-ms 3000 "Disconnect"
wait_count camera_lost 1
wait_count camera_opened 2 60
wait_more stats 4

# 7. SIGTERM: a clean stop with a summary.
kill -TERM "$BOARD_PID"
wait "$BOARD_PID"
log "board exit $?"
BOARD_PID=
dump

# 8. Cameras that are merely different, each a freshly loaded vivid, with the depth network
#    (much slower than the camera under emulation, so the board decimates): the network view is
#    recorded and sampled at a few pixels, the screen dumped, then SIGTERM.
reload_vivid() {
	rmmod vivid || fail "rmmod vivid"
	insmod /lib/modules/vivid.ko n_devs=1 node_types=0x1 num_inputs=1 input_types="$1" \
		multiplanar=1 || fail "insmod vivid $1"
	i=0
	while [ ! -e /dev/video0 ]; do
		i=$((i + 1))
		[ "$i" -gt 100 ] && fail "no /dev/video0 after reloading vivid"
		sleep 0.1
	done
}

# px NAME FILE U V: the RGB of pixel (U, V) of a recorded 256 x 192 network view. The recorder
# writes stored (uncompressed) PNGs: 43 bytes of signature (8), IHDR chunk (25), IDAT length and
# type (8) and zlib header (2), then blocks of at most 65535 bytes, each after a 5-byte header,
# of rows of 1 + 3 * 256 bytes.
px() {
	r=$(( $4 * 769 + 1 + 3 * $3 ))
	off=$(( 43 + 5 * (r / 65535 + 1) + r ))
	v=$(dd if="$2" bs=1 skip="$off" count=3 2>/dev/null | od -An -tu1)
	log "pixel $1 $v"
}

# phase NAME FRAMES BOARD-ARGS...: records until FRAMES network frames exist, dumps the screen,
# stops; F is then the last recorded network view.
phase() {
	name=$1
	frames=$2
	shift 2
	T=/tmp/t_$name.jsonl
	/bin/dsn-board --model /tiny-int8.dsn --threads 1 --record "/tmp/rec_$name" \
		--telemetry "$T" --sink fbdev --stats-ms 500 "$@" &
	BOARD_PID=$!
	wait_count camera_opened 1 60
	i=0
	while [ "$(ls "/tmp/rec_$name/rgb" 2>/dev/null | wc -l)" -lt "$frames" ]; do
		i=$((i + 1))
		[ "$i" -gt 3000 ] && fail "$name: no $frames recorded frames in 300 s"
		sleep 0.1
	done
	log "screendump $name"
	read -t 120 ack || fail "no screendump acknowledgement"
	kill -TERM "$BOARD_PID"
	wait "$BOARD_PID"
	log "board exit $name $?"
	BOARD_PID=
	log "telemetry $name begin"
	cat "$T"
	log "telemetry $name end"
	F=/tmp/rec_$name/rgb/$(ls "/tmp/rec_$name/rgb" | tail -n 1)
}

# 8a. HDMI input: 1280 x 720, Rec. 709 colorspace. The 75 % colour bars span the 1280 columns;
#     the network view is the centred 4:3 part (u = (x - 161.9) / 3.746). The field of view is
#     detected (the later phases set it to the whole view): bars to every edge, no black border.
reload_vivid 0x3
phase rec709 3 run --device /dev/video0 --formats YUYV --width 1280 --height 720 --fps 30
f=$F
px rec709-yellow "$f" 21 96
px rec709-cyan "$f" 64 96
px rec709-green "$f" 106 96
px rec709-magenta "$f" 149 96
px rec709-blue "$f" 234 96

# 8b. Webcam input with vivid's quantization control at full range (menu index 1): 640 x 480,
#     the network view is the whole frame (u = x / 2.5).
reload_vivid 0x0
ctl "Quantization=1"
phase full 3 run --device /dev/video0 --formats YUYV --width 640 --height 480 --fps 30 --fov full
f=$F
px full-white "$f" 16 96
px full-green "$f" 112 96
px full-blue "$f" 208 96

# 8c. TV input with the scaler, an odd size asked for: the board must stream anyway.
reload_vivid 0x1
phase odd 2 run --device /dev/video0 --formats YUYV,UYVY,RGB3 --width 333 --height 251 --fps 30 --fov full

# 8d. A network much slower than the camera (seconds a frame under emulation) against a webcam at
#     1 fps: the board decimates and the state is kept.
reload_vivid 0x0
phase slow 7 run --device /dev/video0 --formats YUYV --width 320 --height 240 --fps 1 --fov full

log "done"
poweroff -f
