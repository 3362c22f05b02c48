#!/usr/bin/env bash
# Build the vcan guest's initramfs: busybox-static, tests/vcan/init.sh as
# /init, and the kernel modules the guest needs plus their dependencies
# (resolved from the unpacked modules tree by resolve_modules.py).
#
#   tests/vcan/mkinitramfs.sh VCANDIR      (VCANDIR as filled by fetch.sh)
#
# Output, cached by a hash of every input (packages, module list, these scripts):
#   VCANDIR/initramfs-<key>.cpio.gz, and VCANDIR/initramfs.cpio.gz -> it
#   VCANDIR/vmlinuz                       the kernel to boot
#   VCANDIR/modules.list                  the modules, in load order
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
dir=$(cd "${1:?usage: mkinitramfs.sh VCANDIR}" && pwd)
die() { echo "vcan initramfs: error: $*" >&2; exit 1; }
command -v cpio >/dev/null || die "cpio not found (apt-get install cpio)"
[ -f "$dir/inputs.txt" ] || die "$dir/inputs.txt missing: run fetch.sh first"

# The modules the issue names; their dependencies are added by the resolver.
MODULES="can can-raw can-dev vcan virtio_ring virtio virtio_pci_legacy_dev virtio_pci_modern_dev virtio_pci netfs fscache 9pnet 9pnet_virtio 9p"

kver=$(sed -n 2p "$dir/inputs.txt")
moddir=$dir/kernel/lib/modules/$kver
key=$( { cat "$dir/inputs.txt"; echo "$MODULES"; cat "$here/init.sh" "$here/mkinitramfs.sh" "$here/resolve_modules.py"; } \
       | sha256sum | cut -c1-16)
img=$dir/initramfs-$key.cpio.gz

if [ ! -s "$img" ]; then
  list=$(python3 "$here/resolve_modules.py" "$moddir" $MODULES) || die "module resolution failed"
  stage=$(mktemp -d "$dir/stage.XXXXXX")
  trap 'rm -rf "$stage"' EXIT
  mkdir -p "$stage"/{bin,dev,proc,sys,host,lib/modules}
  cp "$dir/busybox/bin/busybox" "$stage/bin/busybox"
  install -m 0755 "$here/init.sh" "$stage/init"
  while read -r m; do
    mkdir -p "$stage/lib/modules/$(dirname "$m")"
    cp "$moddir/$m" "$stage/lib/modules/$m"
  done <<< "$list"
  printf '%s\n' "$list" > "$stage/modules.list"
  (cd "$stage" && find . -print0 | LC_ALL=C sort -z \
     | cpio --null -o -H newc --reproducible --quiet) | gzip -6 -n > "$img.tmp" \
     || die "writing $img failed (disk full?)"
  mv "$img.tmp" "$img"
  rm -f "$dir"/initramfs-*.cpio.gz.old
  for old in "$dir"/initramfs-*.cpio.gz; do [ "$old" = "$img" ] || rm -f "$old"; done
  echo "vcan initramfs: built $(basename "$img") ($(du -k "$img" | cut -f1) KiB, $(wc -l <<< "$list") modules)" >&2
fi
# the load order, readable on the host (same list as /modules.list inside)
gzip -dc "$img" | (cd "$dir" && cpio -i --quiet --to-stdout modules.list) > "$dir/modules.list"
ln -sf "$(basename "$img")" "$dir/initramfs.cpio.gz"
cp -f "$dir/kernel/boot/vmlinuz-$kver" "$dir/vmlinuz"
