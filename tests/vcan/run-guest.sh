#!/usr/bin/env bash
# Boot the vcan guest under QEMU (TCG) and run a checkout script inside it.
#
#   tests/vcan/run-guest.sh VCANDIR SCRIPT [TIMEOUT_S]
#
# VCANDIR holds vmlinuz and initramfs.cpio.gz (mkinitramfs.sh). SCRIPT is a
# path relative to the checkout; it runs chrooted into the host's files
# (read-only over 9p, tmpfs on /tmp /run /var/tmp /root) with vcan0 up and
# the checkout's .venv/bin first on PATH. Its output is shown here as it
# runs; VCANDIR/out/ (writable 9p export) holds guest.log, rc and whatever
# the script writes to $VCAN_OUT. Exit status = the script's, or 2 if the
# guest could not be started or did not report back in time.
set -euo pipefail

dir=$(cd "${1:?usage: run-guest.sh VCANDIR SCRIPT [TIMEOUT_S]}" && pwd)
script=${2:?usage: run-guest.sh VCANDIR SCRIPT [TIMEOUT_S]}
tmo=${3:-150}
root=$(cd "$(dirname "$0")/../.." && pwd)
out=$dir/out
QEMU=${VCAN_QEMU:-qemu-system-x86_64}
MEM=${VCAN_MEM:-1024}
SMP=${VCAN_SMP:-2}

die() { echo "vcan guest: error: $*" >&2; exit 2; }
command -v "$QEMU" >/dev/null || die "$QEMU not found: apt-get install qemu-system-x86 (or make setup)"
[ -f "$dir/vmlinuz" ] && [ -f "$dir/initramfs.cpio.gz" ] || die "no kernel/initramfs in $dir (run mkinitramfs.sh)"
[ -f "$root/$script" ] || die "no such script: $root/$script"
free_kb=$(df -Pk "$dir" | awk 'NR==2 {print $4}')
[ "${free_kb:-0}" -ge 65536 ] || die "less than 64 MiB free under $dir"

rm -rf "$out"
mkdir -p "$out"
# QEMU gets the guest's own budget plus boot and shut-down; the guest kills
# the script at $tmo, timeout(1) kills QEMU if the guest itself hangs.
qemu_tmo=$((tmo + 60))
t0=$(date +%s.%N)
set +e
timeout --kill-after=5 "$qemu_tmo" "$QEMU" \
  -accel tcg -cpu max -smp "$SMP" -m "$MEM" \
  -nodefaults -no-user-config -display none -monitor none -serial stdio -no-reboot \
  -kernel "$dir/vmlinuz" -initrd "$dir/initramfs.cpio.gz" \
  -append "console=ttyS0 quiet loglevel=3 panic=-1 mitigations=off vcan.root=$root vcan.out=$out vcan.script=$script vcan.timeout=$tmo" \
  -virtfs local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap \
  -virtfs "local,path=$out,mount_tag=results,security_model=none,multidevs=remap" \
  < /dev/null
qrc=$?
set -e
t1=$(date +%s.%N)
wall=$(awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.1f", b - a}')

if [ "$qrc" = 124 ] || [ "$qrc" = 137 ]; then
  die "QEMU killed after ${qemu_tmo}s (guest hung); see $out/guest.log"
fi
[ -f "$out/rc" ] || die "guest did not report an exit status (QEMU exit $qrc, ${wall}s); see the console output above"
rc=$(cat "$out/rc")
echo "vcan guest: $script exited $rc, guest wall time ${wall}s (boot included)"
echo "$wall" > "$out/wall_s"
exit "$rc"
