#!/bin/bash
# The vcan guest's test (runs inside the guest, chrooted into the host's
# files, vcan0 up; started by init.sh through run-guest.sh). Everything it
# records goes to $VCAN_OUT, which the host checks afterwards (check_guest.py).
#
# Stage 1: python-can socketcan send/receive on vcan0, recorded by candump -l.
set -uo pipefail
cd "$VCAN_ROOT"
OUT=$VCAN_OUT
CH=vcan0
fail=0
t_start=$(date +%s.%N)
step() { echo "== guest: $* ($(awk -v a="$t_start" -v b="$(date +%s.%N)" 'BEGIN {printf "%.1f", b - a}') s)"; }

# candump -l writes candump-<date>.log into its working directory.
CANDUMP_PID=
candump_start() {  # candump_start NAME: record vcan0 into $OUT/NAME.log
  mkdir -p "$OUT/cd-$1"
  (cd "$OUT/cd-$1" && exec candump -l "$CH") &
  CANDUMP_PID=$!
  # ready once its receiver shows up in the kernel's list ("  vcan0  000  00000000 ...");
  # bash builtins only: every fork costs ~0.1 s in the guest
  local rl i
  for ((i = 0; i < 50; i++)); do
    rl=$(</proc/net/can/rcvlist_all)
    [[ $rl =~ $CH\ +[0-9a-fA-F]+\ +[0-9a-fA-F]{8} ]] && return 0
    sleep 0.1
  done
  echo "guest: candump did not open its socket"; return 1
}
candump_stop() {  # candump_stop NAME
  kill -INT "$CANDUMP_PID" 2>/dev/null; wait "$CANDUMP_PID" 2>/dev/null
  local f; f=$(ls "$OUT/cd-$1"/candump-*.log 2>/dev/null | head -n1)
  [ -n "$f" ] || { echo "guest: candump wrote no log"; return 1; }
  mv "$f" "$OUT/$1.log" && rmdir "$OUT/cd-$1"
  echo "guest: candump recorded $(wc -l < "$OUT/$1.log") frames into $1.log"
}

step "stage 1: socketcan round trip on $CH"
ip -details -statistics link show "$CH" | sed 's/^/  /'
candump_start stage1 || fail=1
python tests/vcan/guest_socketcan.py "$CH" "$OUT/stage1_sent.json" || fail=1
candump_stop stage1 || fail=1

# The project's own socketcan tests (skipped on hosts without AF_CAN) run
# here for real: only the test files that mention socketcan, only those tests.
step "pytest -k socketcan (the tests skipped on the host)"
files=()
for f in tests/py/test_*.py; do
  [ -f "$f" ] && [[ $(<"$f") == *socketcan* ]] && files+=("$f")
done
if [ ${#files[@]} -gt 0 ]; then
  STILLDECK_VCAN=$CH python -m pytest -q -p no:cacheprovider -k socketcan -rs \
      --junitxml="$OUT/pytest-socketcan.xml" "${files[@]}" || fail=1
else
  echo "guest: no socketcan tests in tests/py"
fi

step "done (fail=$fail)"
exit $fail
