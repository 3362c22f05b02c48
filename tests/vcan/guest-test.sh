#!/bin/bash
# The vcan guest's test (runs inside the guest, chrooted into the host's
# files, vcan0 up; started by init.sh through run-guest.sh). Everything it
# records goes to $VCAN_OUT, which the host checks afterwards (check_guest.py).
#
# Stage 1: python-can socketcan send/receive on vcan0, recorded by candump -l;
#          the project's socketcan pytests.
# Stage 2: the HIL check: stilldeck-emu serve (six drives + MRU) on vcan0,
#          candump -l recording, and the stilldeck host tool against it:
#          scan, sdo read (identity), nmt start, CiA 402 to Operation Enabled,
#          a short CSP move.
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

# ---- stage 2: HIL over vcan0 --------------------------------------------
# Every host-tool command gets a generous SDO timeout: the emulator runs
# slower than real time in the guest (it reports its lag in serve.json).
ST="stilldeck -i socketcan -c $CH --timeout 5 --json"
run() {  # run NAME CMD...: stdout (JSON) to $OUT/NAME.json, stderr shown; status kept
  local t0=$SECONDS rc
  "${@:2}" > "$OUT/$1.json"; rc=$?
  echo "guest: $1: exit $rc ($((SECONDS - t0)) s): $(head -c 300 "$OUT/$1.json")"
  echo "$rc" > "$OUT/$1.rc"
  return $rc
}
SERVE_PID=
serve_stop() {
  [ -n "$SERVE_PID" ] || return 0
  kill -INT "$SERVE_PID" 2>/dev/null
  for ((i = 0; i < 100; i++)); do kill -0 "$SERVE_PID" 2>/dev/null || break; sleep 0.2; done
  kill -KILL "$SERVE_PID" 2>/dev/null
  wait "$SERVE_PID"; echo "guest: serve exited $?"
  SERVE_PID=
}

if command -v stilldeck-emu >/dev/null && command -v stilldeck >/dev/null; then
  step "stage 2: stilldeck-emu serve on $CH"
  candump_start stage2 || fail=1
  # --duration is only a backstop: the script stops it with SIGINT. The ideal plant:
  # this stage checks the socketcan path, and its legs need no homing (the default,
  # non-ideal plant's homing is tested on the host: test_can_via, test_commission)
  stilldeck-emu serve --interface socketcan --channel "$CH" --nodes 1-6 --duration 120 --ideal-plant \
      > "$OUT/serve.json" 2> "$OUT/serve.err" &
  SERVE_PID=$!
  ready=0
  for ((i = 0; i < 600; i++)); do   # up to 60 s for the emulator's imports and set-up
    [[ $(<"$OUT/serve.err") == *"Ctrl-C stops"* ]] 2>/dev/null && { ready=1; break; }
    kill -0 "$SERVE_PID" 2>/dev/null || break
    sleep 0.1
  done
  if [ $ready = 1 ]; then
    step "serve ready"
    run scan $ST scan --time 3 || fail=1
    # The rest in one interpreter through stilldeck's own CLI entry point
    # (stilldeck.cli.main, what the console script calls): each Python start
    # costs 5-15 s in here. Legs 2-6 are enabled too because the holding
    # brakes release only when all six power stages are on, and only then
    # does a leg move; 100 MRU frames (0.5 s simulated) let the brakes
    # release and the platform settle before the move.
    # The emulator runs at ~0.05-0.2x real time in here and stalls now and
    # then, so the move's RPDO+SYNC pairs (paced by the wall clock) reach it
    # in bursts; the emulated bus sends a burst by identifier, every SYNC
    # (0x080) before every RPDO (0x301), so the last target is only latched
    # by a later SYNC. A real master keeps SYNC running; here one more SYNC
    # goes out once the emulator has caught up (20 MRU frames), then 200 MRU
    # frames (1 s simulated) later the position is read back. Then the
    # heartbeat producers go on (0x1017 defaults to 0 = off) and node 1's
    # heartbeats must follow.
    batch=(@sdo sdo read 1 0x1018:4 :: @nmt nmt start :: @state state 1 enabled ::)
    for n in 2 3 4 5 6; do batch+=("@enable$n" state "$n" enabled ::); done
    batch+=(@brakes '!wait-frames' 0x1B0 100 60 ::
            @move move 1 2 --speed 20 --cycle-ms 20 --settle 30 :: @caughtup '!wait-frames' 0x1B0 20 60 ::
            @sync '!send' 0x080 :: @settle '!wait-frames' 0x1B0 200 90 ::
            @position sdo read 1 0x6064:0 ::)
    for n in 1 2 3 4 5 6; do batch+=("@hb$n" sdo write "$n" 0x1017:0 100 ::); done
    batch+=(@heartbeats '!wait-frames' 0x701 3 60)
    step "stilldeck sdo read / nmt / state / move"
    python tests/vcan/guest_batch.py "$OUT/batch.json" -i socketcan -c "$CH" --timeout 5 --json \
        -- "${batch[@]}" || fail=1
  else
    echo "guest: FAIL: stilldeck-emu serve did not come up:"; sed 's/^/  /' "$OUT/serve.err" | tail -20
    fail=1
  fi
  serve_stop
  tail -n 3 "$OUT/serve.err" | sed 's/^/  serve: /'
  candump_stop stage2 || fail=1
else
  echo "guest: FAIL: stage 2 not run: stilldeck-emu / stilldeck not installed in .venv"; fail=1
fi

step "done (fail=$fail)"
exit $fail
