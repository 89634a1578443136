#!/usr/bin/env bash
# tests/vcan/replay_to.sh — `hilgate replay FILE --to vcan0` plays a run log's sent frames
# onto a real kernel bus like canplayer: candump -L, recording vcan0 meanwhile, sees exactly
# the MCAP's tx frames of /can/frames, in order, byte for byte (read with the python mcap
# package), spread over at least 90 % of their recorded span divided by --speed. The timing
# figures (span, worst deviation of a frame from its scaled recorded offset) are printed,
# not asserted beyond that: TCG timers jitter by milliseconds.
# Run by scripts/test-all's vcan phase (exit 0 passes, 77 skips).
set -uo pipefail

. tests/vcan/lib/common.bash
SPEED=2
need_bins "$GW"
need_iface "$IFACE"
need_tool candump
need_python_module mcap

# A short lockstep run in-process: its log is what gets played.
if ! "$GW" run --duration-s 0.2 --json --out "$tmp" --name rec >"$tmp/run.json" 2>"$tmp/run.err"; then
    echo "FAIL: the recording run failed:"; cat "$tmp/run.err"; exit 1
fi
mcap=$tmp/rec/run.mcap

# A large receive buffer (CANDUMP_RCVBUF, lib/common.bash): bursts must not overflow it.
candump -L -r "$CANDUMP_RCVBUF" "$IFACE" >"$tmp/bus.log" &
dump=$!
wait_listening $dump
if ! "$GW" replay "$mcap" --to "$IFACE" --speed $SPEED --json >"$tmp/play.json" 2>"$tmp/play.err"; then
    echo "FAIL: playback failed:"; cat "$tmp/play.err"; exit 1
fi
sleep 0.3
kill $dump 2>/dev/null
wait $dump 2>/dev/null
cat "$tmp/play.json"

python3 - "$mcap" "$tmp/bus.log" "$SPEED" <<'PY'
import json, sys
from mcap.reader import make_reader

mcap_path, log_path, speed = sys.argv[1], sys.argv[2], float(sys.argv[3])
want = []
with open(mcap_path, "rb") as f:
    for _, channel, msg in make_reader(f).iter_messages(topics=["/can/frames"], log_time_order=False):
        v = json.loads(msg.data)
        if v["dir"] != "tx":
            continue
        ident = ("%08X" if v["extended"] else "%03X") % v["id"]
        data = "R" if v["rtr"] else "".join("%02X" % b for b in v["data"])
        want.append((v["t_us"], ident + "#" + data))
got = []
for line in open(log_path):
    parts = line.split()
    if len(parts) >= 3:
        got.append((float(parts[0].strip("()")), parts[2]))
fails = 0
def check(what, ok):
    global fails
    print(("PASS: " if ok else "FAIL: ") + what)
    fails += not ok
check("candump saw %d frames, the log has %d sent frames" % (len(got), len(want)), len(got) == len(want))
same = [g[1] == w[1] for g, w in zip(got, want)]
first_bad = same.index(False) if False in same else None
check("same frames, same order, same bytes" + ("" if first_bad is None else
      " (first difference at %d: candump %s, log %s)" % (first_bad, got[first_bad][1], want[first_bad][1])),
      first_bad is None and len(got) == len(want))
if got and want:
    rec_span = (want[-1][0] - want[0][0]) * 1e-6 / speed
    span = got[-1][0] - got[0][0]
    worst = max(abs((g[0] - got[0][0]) - (w[0] - want[0][0]) * 1e-6 / speed) for g, w in zip(got, want))
    print("timing: recorded span / %g = %.6f s, candump span %.6f s, worst deviation %.6f s" % (speed, rec_span, span, worst))
    check("played over at least 90 % of the scaled recorded span", span >= 0.9 * rec_span)
    check("candump stamps in order", all(b[0] >= a[0] for a, b in zip(got, got[1:])))
sys.exit(1 if fails else 0)
PY
check "candump's view of the playback (the python checks above)" "[ $? -eq 0 ]"
finish
