#!/usr/bin/env bash
# Fetch the Unity C test framework (MIT) from Debian's cjson source package,
# which vendors it under tests/unity/. A throw-away apt configuration turns the
# machine's own Debian "deb" sources into "deb-src", so no system file changes
# and no mirror name is written anywhere.
# Usage: tools/fetch-unity.sh DEST   (DEST gets unity.c, unity.h, unity_internals.h,
# unity_config.h). cjson's copy includes "../examples/unity_config.h"; that
# include is pointed at the unity_config.h beside it, so -IDEST is all a test needs.
set -euo pipefail
dest=${1:?usage: fetch-unity.sh DEST}
if [ -f "$dest/unity.c" ] && [ -f "$dest/unity_config.h" ]; then exit 0; fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp/sources.list.d" "$tmp/lists/partial" "$tmp/src"
found=0
for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
  [ -f "$f" ] || continue
  sed -n 's/^[[:space:]]*deb[[:space:]]/deb-src /p' "$f" >> "$tmp/sources.list.d/src.list" && found=1
done
for f in /etc/apt/sources.list.d/*.sources; do
  [ -f "$f" ] || continue
  sed 's/^Types:.*/Types: deb-src/' "$f" > "$tmp/sources.list.d/$(basename "$f")"; found=1
done
[ "$found" = 1 ] || { echo "fetch-unity: no Debian apt sources found; see docs/testing.md for the manual fallback" >&2; exit 1; }
: > "$tmp/empty.list"
opts=(-o Dir::Etc::SourceList="$tmp/empty.list" -o Dir::Etc::SourceParts="$tmp/sources.list.d"
      -o Dir::State::Lists="$tmp/lists" -o Debug::NoLocking=1 -o APT::Sandbox::User=root)
apt-get "${opts[@]}" update -qq >/dev/null
(cd "$tmp/src" && apt-get "${opts[@]}" source -qq --download-only cjson >/dev/null)
dsc=$(ls "$tmp"/src/cjson_*.dsc | head -n1)
command -v dpkg-source >/dev/null || { echo "fetch-unity: dpkg-source missing (apt-get install dpkg-dev)" >&2; exit 1; }
(cd "$tmp/src" && dpkg-source --no-check -x "$dsc" cjson >/dev/null)
u="$tmp/src/cjson/tests/unity/src"
[ -f "$u/unity.c" ] || { echo "fetch-unity: tests/unity/src not found in cjson source" >&2; exit 1; }
mkdir -p "$dest"
cp "$u/unity.c" "$u/unity.h" "$u/unity_internals.h" "$dest/"
sed -i 's|#include "../examples/unity_config.h"|#include "unity_config.h"|' "$dest/unity_internals.h"
printf '/* StillDeck: no Unity configuration beyond the defaults. */\n' > "$dest/unity_config.h"
for f in "$tmp/src/cjson/tests/unity/LICENSE.txt" "$tmp/src/cjson/tests/unity/docs/license.txt"; do
  [ -f "$f" ] && cp "$f" "$dest/LICENSE.txt" && break
done
echo "fetch-unity: Unity from $(basename "$dsc") -> $dest"
