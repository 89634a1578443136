#!/usr/bin/env bash
# tests/vcan/link_down.sh — the link lost under a run: `hilgate run --bus vcan0` against
# `hil-sim --bus vcan0 -v`; once the cycle runs, `ip link set vcan0 down` and, a second later,
# up again. The run must end with the fault naming vcan0 and the link (not a transport error),
# with a finished run.mcap that `hilgate replay` finds identical, and hil-sim's drives must be
# out of operation enabled: the gateway reached none, their heartbeat consumers stopped them.
# Timed on the wire (tests/vcan/lib/wire_time.py, MEASURED lines for docs/faults.md): from the
# gateway's last heartbeat before the loss to each drive's pre-operational heartbeat.
#
# The gateway runs the real-time loop in lockstep pacing (`--lockstep`: the next SYNC waits for
# the commands). Paced (`--realtime`, a SYNC every 2 ms) does not hold in the TCG guest: tried,
# the plant diverged and a drive's speed monitoring (EMCY 0x8400) ended the run before the link
# went down. What is tested here, the loop's and the gateway's reaction to ENETDOWN, is the
# same code in either pacing (the in-process paced runs of tests/realtime_bus_faults.rs cover
# it paced). Run by scripts/test-all's vcan phase (exit 0 passes, 77 skips).
set -uo pipefail

. tests/vcan/lib/common.bash
. tests/vcan/lib/link_loss.bash
need_bins "$SIM" "$GW"
need_iface "$IFACE"
need_tool candump

# Heartbeats supervise wall-clock time and a TCG guest stalls: 2 s consumers (the drives'
# quick stop after the link loss then comes 2 s later).
sed 's/^heartbeat_consumer_timeout_ms = .*/heartbeat_consumer_timeout_ms = 2000/' \
    config/default.toml >"$tmp/config.toml"

candump -L -r "$CANDUMP_RCVBUF" "$IFACE" >"$tmp/bus.log" 2>"$tmp/candump.err" &
dump_pid=$!
wait_listening "$dump_pid"
"$SIM" --bus "$IFACE" --config "$tmp/config.toml" -v >"$tmp/sim.log" 2>&1 &
sim_pid=$!
sleep 1
"$GW" run --lockstep --duration-s 60 --json --config "$tmp/config.toml" --out "$tmp" \
    --name linkdown --bus "$IFACE" >"$tmp/run.json" 2>"$tmp/run.err" &
gw_pid=$!

# The cycle runs: RPDOs of chain 1 (0x201) with the controlword "enable operation" (0x000F)
# have gone out for a while, and hil-sim shows its drives enabled.
wait_motion "$tmp/bus.log" ' 201#0F00' "$gw_pid" "$tmp/sim.log"
echo "taking $IFACE down"
ip link set "$IFACE" down
sleep 1
ip link set "$IFACE" up
echo "$IFACE up again"
# candump ends on the link loss (its read fails): a second one records what follows.
candump -L -r "$CANDUMP_RCVBUF" "$IFACE" >"$tmp/bus2.log" 2>"$tmp/candump2.err" &
dump2_pid=$!

wait_fault_exit "$gw_pid"

# The drives: once their heartbeat consumers (2 s) have seen the gateway gone, and a status
# line (every second of bus time) later.
sleep 5
kill "$sim_pid" 2>/dev/null; wait "$sim_pid" 2>/dev/null
kill "$dump_pid" "$dump2_pid" 2>/dev/null; wait "$dump_pid" "$dump2_pid" 2>/dev/null
check_drives_left "$tmp/sim.log"

python3 - "$tmp/linkdown/summary.json" "$IFACE" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
iface = sys.argv[2]
fault = s.get("fault") or ""
ok = (s["outcome"] == "faulted" and fault.startswith(f"CAN {iface} link down: quick stop sent to no drive")
      and "left to their heartbeat consumers" in fault)
print(("PASS: " if ok else "FAIL: ") + f"the run ended with the link fault naming {iface}: "
      f"{s['outcome']}: {fault}")
bus = s.get("bus") or {}
ok2 = bus.get("bus_events", 0) >= 1
print(("PASS: " if ok2 else "FAIL: ") + f"the summary counts the bus events: {bus}")
sys.exit(0 if ok and ok2 else 1)
PY
check "the summary (above)" "[ $? -eq 0 ]"

# On the wire: the gateway can send nothing on a link that is down, and ends; the drives'
# reaction is theirs. From the gateway's last heartbeat before the loss to each drive's
# pre-operational heartbeat (0x7F: its consumer timed out, 0x6007 = 3 quick-stopped it, the
# CiA 301 error behaviour took it out of operational), once the link is back (both logs, in
# time order). Their EMCY 0x8130 may have gone while the link was still down (lost).
sort -u "$tmp/bus.log" "$tmp/bus2.log" >"$tmp/all.log"
for n in 1 2 3 4; do
    if python3 tests/vcan/lib/wire_time.py "$tmp/all.log" --fault "link_down_drive$n" \
        --after '^201#0F00' --from '^77F#' --from-last --to "^70$n#7F"; then
        pass "link_down: drive $n left operational on its own (MEASURED above)"
    else
        fail "link_down: drive $n's pre-operational heartbeat after the link loss (above)"
    fi
done

if "$GW" replay "$tmp/linkdown/run.mcap" --json >"$tmp/replay.json" 2>"$tmp/replay.err"; then
    pass "the run's MCAP is finished and replays identical"
else
    fail "the replay of the run: $(cat "$tmp/replay.err")"
    head -c 2000 "$tmp/replay.json"
fi
finish
