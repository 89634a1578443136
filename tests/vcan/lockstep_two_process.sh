#!/usr/bin/env bash
# tests/vcan/lockstep_two_process.sh — the gateway and hil-sim as two processes on vcan0, in
# lockstep: `hilgate run --bus vcan0 --lockstep` against `hil-sim --bus vcan0` completes a
# short circle from a cold start, and its figures (from the encoders: identical by design
# whatever the transport) equal those of the same run over the in-memory bus; its run.mcap
# replays bit for bit (`hilgate replay`).
#
# candump -L records vcan0 during the vcan run, which writes its run.mcap: the log, the MCAP
# and the summary are copied to $HILGATE_CANDUMP_OUT (default $HILGATE_VM_OUT/candump-dbc,
# the guest's writable share) for tests/python/check_candump_dbc.py, which scripts/test-all
# runs on the host after the guest (the DBC against a real log and the run's MCAP).
# Run by scripts/test-all's vcan phase (exit 0 passes, 77 skips).
set -uo pipefail

. tests/vcan/lib/common.bash
need_bins "$SIM" "$GW"
need_iface "$IFACE"

CANDUMP_OUT=${HILGATE_CANDUMP_OUT:-${HILGATE_VM_OUT:+$HILGATE_VM_OUT/candump-dbc}}
command -v candump >/dev/null || echo "NOTE: candump not found (Debian package can-utils): no bus log for the DBC check"

sim_pid='' dump_pid=''

if command -v candump >/dev/null; then
    candump -L -r "$CANDUMP_RCVBUF" "$IFACE" >"$tmp/bus.log" 2>"$tmp/candump.err" &
    dump_pid=$!
    wait_listening "$dump_pid"
fi
# Heartbeats supervise wall-clock time: a TCG guest on a loaded host stalls for longer than the
# default 300 ms consumer timeout. The lockstep figures do not depend on it; 5 s here.
sed 's/^heartbeat_consumer_timeout_ms = .*/heartbeat_consumer_timeout_ms = 5000/' \
    config/default.toml >"$tmp/config.toml"
"$SIM" --bus "$IFACE" --config "$tmp/config.toml" >"$tmp/sim.log" 2>&1 &
sim_pid=$!
sleep 1
# 1 s of motion (the TCG guest runs it in about 190 s); --steady-after-s 0.5 puts a steady
# window inside it, so the chattering indices compared below are figures, not 0 against 0.
args=(run --lockstep --duration-s 1 --steady-after-s 0.5 --json --config "$tmp/config.toml"
    --out "$tmp")
if ! "$GW" "${args[@]}" --bus "$IFACE" --name vcan >"$tmp/vcan.json" 2>"$tmp/vcan.err"; then
    echo "FAIL: the run over $IFACE failed:"; cat "$tmp/vcan.err" "$tmp/sim.log"; exit 1
fi
kill "$sim_pid" 2>/dev/null; wait "$sim_pid" 2>/dev/null; sim_pid=
if [ -n "$dump_pid" ]; then
    sleep 0.2
    kill "$dump_pid" 2>/dev/null; wait "$dump_pid" 2>/dev/null; dump_pid=
    echo "candump logged $(wc -l <"$tmp/bus.log") frames"
    if [ -n "$CANDUMP_OUT" ]; then
        mkdir -p "$CANDUMP_OUT"
        cp "$tmp/bus.log" "$tmp/vcan/run.mcap" "$tmp/vcan/summary.json" "$CANDUMP_OUT/"
        echo "bus log, run.mcap and summary.json copied to $CANDUMP_OUT"
    fi
fi
if ! "$GW" "${args[@]}" --no-mcap --name memory >"$tmp/memory.json" 2>"$tmp/memory.err"; then
    echo "FAIL: the in-memory run failed:"; cat "$tmp/memory.err"; exit 1
fi
python3 - "$tmp/vcan.json" "$tmp/memory.json" <<'PY'
import json, sys
v, m = (json.load(open(p)) for p in sys.argv[1:3])
fails = []
def same(what, a, b):
    ok = a == b
    print(("PASS: " if ok else "FAIL: ") + f"{what}: vcan {a} / in-memory {b}")
    if not ok:
        fails.append(what)
def nonzero(what, a):
    ok = a is not None and a > 0
    print(("PASS: " if ok else "FAIL: ") + f"{what} is non-zero (a steady window exists): {a}")
    if not ok:
        fails.append(what)
same("outcome", v["outcome"], m["outcome"])
same("steady window start", v["steady_after_s"], 0.5)
same("motion seconds", v["motion_s"], m["motion_s"])
for axis in ("y", "z", "beta"):
    for k in ("max_abs", "rms", "steady_max_abs", "steady_rms"):
        same(f"encoder {axis} {k}", v["encoder"][axis][k], m["encoder"][axis][k])
    nonzero(f"encoder {axis} steady_rms", v["encoder"][axis]["steady_rms"])
same("chains", len(v["chains"]), 4)
for cv, cm in zip(v["chains"], m["chains"]):
    same(f"chain {cv['chain']} chattering index", cv["chattering_index"], cm["chattering_index"])
    nonzero(f"chain {cv['chain']} chattering index", cv["chattering_index"])
    same(f"chain {cv['chain']} peak command", cv["peak_drive_command"], cm["peak_drive_command"])
same("missed TPDOs", v["missed_tpdos"], 0)
sys.exit(1 if fails else 0)
PY
check "the vcan run's figures equal the in-memory run's, and are non-zero (above)" "[ $? -eq 0 ]"
# The vcan run's log replays bit for bit: the same gateway, fed the recorded frames and calls.
check_lockstep_replay "$tmp/vcan/run.mcap" "the vcan run"
finish
