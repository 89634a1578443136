#!/usr/bin/env bash
# tests/vcan/two_buses_link_down.sh — one of two buses lost under a run: the two-bus
# configuration of two_buses.sh (drives 1, 2 on vcan0; drives 3, 4 and the vision node on
# vcan1), `hilgate run --lockstep --bus` against `hil-sim --config`; once the cycle runs,
# `ip link set vcan1 down` and, a second later, up again. The gateway must quick-stop drives 1
# and 2 over vcan0, which still works, send drives 3 and 4 nothing more, and end with the fault
# naming vcan1; the run's MCAP must replay identical, and no hil-sim drive may be left in
# operation enabled (3 and 4 by their heartbeat consumers). Timed on the wire
# (tests/vcan/lib/wire_time.py, MEASURED lines for docs/faults.md): from the last frame on
# vcan1 before the loss (when the link went down, as the wire shows it) to each quick stop on
# vcan0.
#
# Lockstep pacing over the buses, as link_down.sh, for the same reason (a paced 2 ms cycle does
# not hold in the TCG guest); the loop's reaction is the same code in either pacing
# (tests/two_buses_bus_loss.rs covers it in-process). Run by scripts/test-all's vcan phase
# (exit 0 passes, 77 skips).
set -uo pipefail

. tests/vcan/lib/common.bash
. tests/vcan/lib/link_loss.bash
need_bins "$SIM" "$GW"
need_iface vcan0 vcan1
need_tool candump

# 2 s heartbeat consumers, as link_down.sh: the guest stalls.
python3 tests/vcan/lib/two_buses_config.py config/default.toml "$tmp/config.toml" 2000

# One candump per interface: a candump ends when the link of one it reads goes down.
candump -L -r "$CANDUMP_RCVBUF" vcan0 >"$tmp/bus0.log" 2>"$tmp/candump0.err" &
dump0_pid=$!
wait_listening "$dump0_pid"
candump -L -r "$CANDUMP_RCVBUF" vcan1 >"$tmp/bus1.log" 2>"$tmp/candump1.err" &
dump1_pid=$!
wait_listening "$dump1_pid"
"$SIM" --config "$tmp/config.toml" -v >"$tmp/sim.log" 2>&1 &
sim_pid=$!
sleep 1
"$GW" run --lockstep --duration-s 60 --json --no-plots --config "$tmp/config.toml" \
    --out "$tmp" --name twolinks --bus >"$tmp/run.json" 2>"$tmp/run.err" &
gw_pid=$!

# The cycle runs: RPDOs of chain 3 (0x203, on vcan1) with "enable operation" (0x000F) have
# gone out for a while, and hil-sim shows its four drives enabled.
wait_motion "$tmp/bus1.log" ' 203#0F00' "$gw_pid" "$tmp/sim.log"
echo "taking vcan1 down"
down_at=$(date +%s.%N)
ip link set vcan1 down
echo "ip link set vcan1 down: from $down_at to $(date +%s.%N)"
sleep 1
ip link set vcan1 up
echo "vcan1 up again"
candump -L -r "$CANDUMP_RCVBUF" vcan1 >"$tmp/bus1b.log" 2>"$tmp/candump1b.err" &
dump1b_pid=$!

wait_fault_exit "$gw_pid"

# Drives 3 and 4: once their heartbeat consumers (2 s) have seen the gateway gone, and a
# status line (every second of bus time) later.
sleep 5
kill "$sim_pid" 2>/dev/null; wait "$sim_pid" 2>/dev/null
kill "$dump0_pid" "$dump1_pid" "$dump1b_pid" 2>/dev/null
wait "$dump0_pid" "$dump1_pid" "$dump1b_pid" 2>/dev/null
check_drives_left "$tmp/sim.log"

python3 - "$tmp/twolinks/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
fault = s.get("fault") or ""
want = ("CAN vcan1 link down: quick stop sent to chains 1, 2; chains 3, 4 left to their "
        "heartbeat consumers")
ok = s["outcome"] == "faulted" and fault == want
print(("PASS: " if ok else "FAIL: ") + f"the run ended with the fault naming vcan1, drives 1, 2 "
      f"reached: {s['outcome']}: {fault}")
sys.exit(0 if ok else 1)
PY
check "the summary (above)" "[ $? -eq 0 ]"

# On the wire. vcan0: the quick stop (controlword 0x0002) to drives 1 and 2, from the last
# frame on vcan1 before the loss; both logs in time order, the SYNCs of vcan0 only (the
# SYNC periods count those). vcan1: no frame of the gateway's routed to drives 3 and 4 (RPDOs
# 0x203/0x204, SDO 0x603/0x604) once it is up again.
echo "the last frame on vcan1 before the loss: $(tail -n 1 "$tmp/bus1.log")"
# The last frame there of vcan1's own (not the SYNC or the gateway's heartbeat, on both).
last1=$(grep -vE ' vcan1 (080|77F)#' "$tmp/bus1.log" | tail -n 1 | awk '{print $3}')
grep -v ' vcan1 080#' "$tmp/bus1.log" | sort -u - "$tmp/bus0.log" >"$tmp/all.log"
for n in 1 2; do
    if python3 tests/vcan/lib/wire_time.py "$tmp/all.log" --fault "two_buses_link_down_drive$n" \
        --after '^201#0F00' --from "^$last1\$" --from-last --to "^20$n#0200"; then
        pass "two_buses_link_down: drive $n quick-stopped over vcan0 (MEASURED above)"
    else
        fail "two_buses_link_down: drive $n's quick stop on vcan0 after vcan1 went down (above)"
    fi
done
after=$(grep -cE ' (20[34]|60[34])#' "$tmp/bus1b.log")
check "nothing to drives 3 and 4 on vcan1 after it came back: $after frames" "[ $after -eq 0 ]"

# The run's MCAP is finished, and its log (the bus call with its bus among the inputs)
# replays bit for bit.
check_lockstep_replay "$tmp/twolinks/run.mcap" "the two-bus link-loss run"
finish
