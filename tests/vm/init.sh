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
log "done"
poweroff -f
