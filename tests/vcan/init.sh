#!/bin/busybox sh
# /init of the vcan guest (runs as PID 1 from the busybox initramfs).
#
# Loads the modules listed in /modules.list (CAN, vcan, virtio, 9p), mounts
# the host's root read-only over 9p (tag hostroot) at /host, mounts the
# writable results export (tag results) at the same path the host has it,
# adds proc/sys/dev and tmpfs for the writable places, brings up vcan0, and
# runs the checkout's guest script chrooted into the host's files. The
# script's output goes to the serial console and to <results>/guest.log, its
# exit status to <results>/rc; then the guest powers off.
#
# Kernel command line parameters (set by run-guest.sh):
#   vcan.root=DIR      the checkout (absolute host path)
#   vcan.out=DIR       the results folder (absolute host path, exported as "results")
#   vcan.script=FILE   script to run, relative to vcan.root
#   vcan.timeout=S     seconds the script may take before it is killed
/bin/busybox --install -s /bin
export PATH=/bin

mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev 2>/dev/null

say() { echo "vcan-init: $*"; }
finish() {  # finish RC: report and power off
  if [ -n "$OUT" ] && [ -d "/host$OUT" ] && grep -q " /host$OUT " /proc/mounts; then
    echo "$1" > "/host$OUT/rc"
    sync
  fi
  say "exit status $1"
  umount -a -r 2>/dev/null
  poweroff -f
}

ROOT= OUT= SCRIPT= TMO=120
for arg in $(cat /proc/cmdline); do
  case "$arg" in
    vcan.root=*) ROOT=${arg#vcan.root=} ;;
    vcan.out=*) OUT=${arg#vcan.out=} ;;
    vcan.script=*) SCRIPT=${arg#vcan.script=} ;;
    vcan.timeout=*) TMO=${arg#vcan.timeout=} ;;
  esac
done
[ -n "$ROOT" ] && [ -n "$OUT" ] && [ -n "$SCRIPT" ] || { say "missing vcan.root/vcan.out/vcan.script"; finish 90; }

for m in $(cat /modules.list); do
  insmod "/lib/modules/$m" || { say "insmod $m failed"; finish 91; }
done
say "modules loaded: $(sed 's,.*/,,; s,\.ko$,,' /modules.list | tr '\n' ' ')"

mkdir -p /host
# msize: fewer round trips per read; cache=loose is safe on a read-only export
mount -t 9p -o trans=virtio,version=9p2000.L,ro,msize=512000,cache=loose hostroot /host \
  || { say "mount hostroot over 9p failed"; finish 92; }
# a second view of the read-only tree: the tmpfs mounts below may cover the
# checkout (a clone under /tmp, as CI may make), which is then bound back
mkdir -p /hostro
mount -o bind /host /hostro || { say "bind mount of the host root failed"; finish 92; }
mount -t proc proc /host/proc
mount -t sysfs sys /host/sys
mount -t devtmpfs dev /host/dev
mkdir -p /host/dev/pts /host/dev/shm 2>/dev/null
# devtmpfs has no fd links (udev makes them); bash's <(...) needs /dev/fd
ln -sf /proc/self/fd /host/dev/fd
ln -sf /proc/self/fd/0 /host/dev/stdin
ln -sf /proc/self/fd/1 /host/dev/stdout
ln -sf /proc/self/fd/2 /host/dev/stderr
mount -t devpts devpts /host/dev/pts 2>/dev/null
mount -t tmpfs -o size=64m shm /host/dev/shm
# not /root: the venv's interpreter may live there (pyenv); HOME is /tmp
for d in /tmp /run /var/tmp; do
  [ -d "/host$d" ] && mount -t tmpfs -o size=256m,mode=1777 tmp "/host$d"
  case "$ROOT/" in
    "$d"/*) mkdir -p "/host$ROOT" && mount -o bind "/hostro$ROOT" "/host$ROOT" \
              || { say "bind mount of the checkout $ROOT failed"; finish 92; } ;;
  esac
done
mount -t 9p -o trans=virtio,version=9p2000.L,msize=512000 results "/host$OUT" \
  || { say "mount results over 9p at $OUT failed"; finish 93; }

# vcan0 with the host's iproute2 (busybox ip has no "type vcan")
chroot /host ip link add dev vcan0 type vcan || { say "ip link add vcan0 failed"; finish 94; }
chroot /host ip link set up vcan0 || { say "ip link set up vcan0 failed"; finish 95; }
say "vcan0 up; running $SCRIPT (timeout ${TMO}s)"

# The script runs in the background with its output in guest.log, which
# tail -f copies to the console; a watchdog kills it (and everything it
# started: candump, the emulator) after $TMO s, so nothing can keep the
# guest up. A pipe into tee would hang as long as any child held it open.
LOG="/host$OUT/guest.log"
: > "$LOG"
chroot /host /usr/bin/env -i \
    HOME=/tmp TMPDIR=/tmp LANG=C.UTF-8 TERM=dumb PYTHONDONTWRITEBYTECODE=1 \
    PATH="$ROOT/.venv/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin" \
    VCAN_ROOT="$ROOT" VCAN_OUT="$OUT" \
    /bin/sh -c 'cd "$VCAN_ROOT" && exec /bin/bash "$0"' "$ROOT/$SCRIPT" > "$LOG" 2>&1 < /dev/null &
spid=$!
tail -f "$LOG" &
tpid=$!
( sleep "$TMO"; echo "vcan-init: script still running after ${TMO}s: killing it" > /dev/console
  kill -KILL "$spid" ) &
wpid=$!
wait "$spid"
rc=$?
kill "$wpid" 2>/dev/null
sleep 0.3                      # let tail print the last lines
kill "$tpid" 2>/dev/null
[ "$rc" = 137 ] && say "script killed after ${TMO}s"
# whatever the script left running (PID 1 survives kill -1)
kill -TERM -1 2>/dev/null; sleep 0.2; kill -KILL -1 2>/dev/null
sync
finish "$rc"
