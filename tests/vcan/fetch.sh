#!/usr/bin/env bash
# Fetch Debian's kernel (linux-image-amd64 -> the versioned linux-image-*
# package it depends on) and busybox-static with `apt-get download`, and
# unpack them with `dpkg-deb -x` -- nothing gets installed on the host.
#
#   tests/vcan/fetch.sh OUTDIR
#
# Leaves in OUTDIR:
#   debs/*.deb                      the downloaded packages (the cache)
#   kernel/                         the unpacked kernel package
#   busybox/                        the unpacked busybox-static package
#   inputs.txt                      package file names + kernel release (cache key input)
# Re-runs reuse the cached .debs; VCAN_REFRESH=1 downloads again.
set -euo pipefail

out=${1:?usage: fetch.sh OUTDIR}
mkdir -p "$out/debs"
out=$(cd "$out" && pwd)
debs=$out/debs

die() { echo "vcan fetch: error: $*" >&2; exit 1; }
command -v apt-get >/dev/null || die "apt-get not found (needs a Debian host)"
command -v dpkg-deb >/dev/null || die "dpkg-deb not found (apt-get install dpkg)"

# The versioned kernel package behind the linux-image-amd64 meta package.
kernel_pkg() {
  apt-cache depends --important linux-image-amd64 2>/dev/null \
    | sed -n 's/^ *Depends: \(linux-image-[0-9][^ ]*-amd64\)$/\1/p' | head -n1
}

download() {  # download PKG into $debs (apt's _apt user cannot write there: run as is)
  (cd "$debs" && apt-get download -q "$1" 2>&1 | grep -v '^W: Download is performed unsandboxed' || true)
  ls "$debs"/"$1"_*.deb >/dev/null 2>&1
}

kdeb=$(ls "$debs"/linux-image-[0-9]*-amd64_*.deb 2>/dev/null | sort -V | tail -n1 || true)
bdeb=$(ls "$debs"/busybox-static_*.deb 2>/dev/null | sort -V | tail -n1 || true)
if [ -n "${VCAN_REFRESH:-}" ] || [ -z "$kdeb" ] || [ -z "$bdeb" ]; then
  rm -f "$debs"/*.deb
  pkg=$(kernel_pkg)
  if [ -z "$pkg" ]; then
    echo "vcan fetch: apt lists have no linux-image-amd64; running apt-get update" >&2
    apt-get update -qq || die "apt-get update failed"
    pkg=$(kernel_pkg)
  fi
  [ -n "$pkg" ] || die "cannot resolve linux-image-amd64 to a kernel package"
  echo "vcan fetch: apt-get download $pkg busybox-static" >&2
  if ! download "$pkg" || ! download busybox-static; then
    # a stale list points at a version the mirror no longer has
    apt-get update -qq || die "apt-get update failed"
    pkg=$(kernel_pkg)
    download "$pkg" || die "apt-get download $pkg failed"
    download busybox-static || die "apt-get download busybox-static failed"
  fi
  kdeb=$(ls "$debs"/linux-image-[0-9]*-amd64_*.deb | sort -V | tail -n1)
  bdeb=$(ls "$debs"/busybox-static_*.deb | sort -V | tail -n1)
fi

inputs="$(basename "$kdeb") $(basename "$bdeb")"
if [ ! -f "$out/inputs.txt" ] || [ "$(head -n1 "$out/inputs.txt")" != "$inputs" ] \
   || [ ! -d "$out/kernel/lib/modules" ] || [ ! -x "$out/busybox/bin/busybox" ]; then
  echo "vcan fetch: unpacking $inputs" >&2
  rm -rf "$out/kernel" "$out/busybox"
  dpkg-deb -x "$kdeb" "$out/kernel" || die "dpkg-deb -x $kdeb failed (disk full?)"
  dpkg-deb -x "$bdeb" "$out/busybox" || die "dpkg-deb -x $bdeb failed (disk full?)"
  kver=$(ls "$out/kernel/lib/modules")
  [ -f "$out/kernel/boot/vmlinuz-$kver" ] || die "no vmlinuz-$kver in $kdeb"
  [ -x "$out/busybox/bin/busybox" ] || die "no bin/busybox in $bdeb"
  printf '%s\n%s\n' "$inputs" "$kver" > "$out/inputs.txt"
fi
