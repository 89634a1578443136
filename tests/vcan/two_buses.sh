#!/usr/bin/env bash
# tests/vcan/two_buses.sh — the gateway and hil-sim as two processes over two buses, vcan0 and
# vcan1, in lockstep: a configuration with two [[canopen.bus]] (drives 1, 2 on vcan0; drives
# 3, 4 and the vision node on vcan1), `hil-sim --config` (the configured interfaces) and
# `hilgate run --lockstep --bus` (`--bus` alone: the configured interfaces). The run completes
# a short circle from a cold start and its summary equals, figure for figure, that of the same
# two-bus run over the in-memory bus (the figures of the simulator's true pose excepted: a
# separate process has no truth to give, so those are the encoders' there, as in
# lockstep_two_process.sh). candump shows each node's frames on its own interface only, and
# the SYNC and the gateway's heartbeat on both; the run's log says which bus each frame was
# on, and replays bit for bit.
# Run in the vcan guest: hil-sim/vm/run -- bash tests/vcan/two_buses.sh (exit 0 passes, 77
# skips).
set -uo pipefail

. tests/vcan/lib/common.bash
need_bins "$SIM" "$GW"
need_iface vcan0 vcan1
need_tool candump

sim_pid='' dump_pid=''

# The default configuration on two buses; heartbeats supervise wall-clock time, and a TCG
# guest stalls for longer than the default 300 ms consumer timeout: 5 s here (the lockstep
# figures do not depend on it).
python3 tests/vcan/lib/two_buses_config.py config/default.toml "$tmp/config.toml" 5000
check "the two-bus configuration is valid" "'$GW' config check '$tmp/config.toml' >'$tmp/check.txt' 2>&1"
grep '^# cyclic bus load' "$tmp/check.txt"

candump -L -r "$CANDUMP_RCVBUF" vcan0 vcan1 >"$tmp/bus.log" 2>"$tmp/candump.err" &
dump_pid=$!
wait_listening "$dump_pid"
"$SIM" --config "$tmp/config.toml" --verbose >"$tmp/sim.log" 2>&1 &
sim_pid=$!
sleep 1
# 1 s of motion; --steady-after-s 0.5 puts a steady window inside it.
args=(run --lockstep --duration-s 1 --steady-after-s 0.5 --json --no-plots
    --config "$tmp/config.toml" --out "$tmp")
if ! "$GW" "${args[@]}" --bus --name vcan >"$tmp/vcan.json" 2>"$tmp/vcan.err"; then
    echo "FAIL: the run over vcan0 + vcan1 failed:"; cat "$tmp/vcan.err" "$tmp/sim.log"; exit 1
fi
kill "$sim_pid" 2>/dev/null; wait "$sim_pid" 2>/dev/null; sim_pid=
sleep 0.2
kill "$dump_pid" 2>/dev/null; wait "$dump_pid" 2>/dev/null; dump_pid=
echo "candump logged $(wc -l <"$tmp/bus.log") frames on vcan0 and vcan1"
head -n 3 "$tmp/sim.log"

if ! "$GW" "${args[@]}" --name memory >"$tmp/memory.json" 2>"$tmp/memory.err"; then
    echo "FAIL: the in-memory two-bus run failed:"; cat "$tmp/memory.err"; exit 1
fi

python3 - "$tmp/vcan.json" "$tmp/memory.json" <<'PY'
import json, sys
v, m = (json.load(open(p)) for p in sys.argv[1:3])
# Where the two runs differ by construction: the folder and the transport; the figures of the
# true pose (in-process only: over vcan they are the encoders'), the log's record count (the
# in-process log has /pose/actual), what the real-time threads were granted and their
# measured timing and SYNC skew over the buses (the vcan run's gateway is on its real-time
# thread even in lockstep and sends on real sockets; the in-process lockstep run has none,
# in virtual time: null).
apart = {"run_folder", "target", "pose_source", "y", "z", "beta", "log_records",
         "log_dropped", "realtime", "simulator_realtime", "timing", "sync_skew"}
fails = []
for k in sorted(set(v) | set(m)):
    if k in apart:
        continue
    ok = v.get(k) == m.get(k)
    print(("PASS: " if ok else "FAIL: ") + f"{k}: vcan {json.dumps(v.get(k))[:200]}"
          + ("" if ok else f" / in-memory {json.dumps(m.get(k))[:200]}"))
    if not ok:
        fails.append(k)
ok = v["outcome"] == "completed" and v["missed_tpdos"] == 0
print(("PASS: " if ok else "FAIL: ") + f"outcome {v['outcome']}, missed TPDOs {v['missed_tpdos']}")
ok = ok and all(v["encoder"][a]["steady_rms"] > 0 for a in ("y", "z", "beta"))
print(("PASS: " if ok else "FAIL: ") + "a steady window with non-zero encoder errors")
sys.exit(1 if fails or not ok else 0)
PY
check "the vcan0 + vcan1 run's summary equals the in-memory two-bus run's (above)" "[ $? -eq 0 ]"

# candump -L: "(time) IFACE ID#DATA". Each node's frames on its bus only; SYNC and the
# gateway's heartbeat on both.
python3 - "$tmp/bus.log" <<'PY'
import collections, sys
seen = collections.defaultdict(set)
for line in open(sys.argv[1]):
    parts = line.split()
    if len(parts) < 3 or '#' not in parts[2]:
        continue
    iface, cid = parts[1], int(parts[2].split('#')[0], 16)
    seen[cid].add(iface)
fails = []
def on(what, cid, want):
    got = seen.get(cid, set())
    ok = got == want
    print(("PASS: " if ok else "FAIL: ") + f"{what} (0x{cid:03X}) on {sorted(got)}")
    if not ok:
        fails.append(what)
on("SYNC", 0x080, {"vcan0", "vcan1"})
on("the gateway's heartbeat", 0x77F, {"vcan0", "vcan1"})
for n in (1, 2):
    on(f"drive {n} TPDO1", 0x180 + n, {"vcan0"})
    on(f"drive {n} RPDO1", 0x200 + n, {"vcan0"})
for n in (3, 4):
    on(f"drive {n} TPDO1", 0x180 + n, {"vcan1"})
    on(f"drive {n} RPDO1", 0x200 + n, {"vcan1"})
on("vision TPDO1", 0x18A, {"vcan1"})
sys.exit(1 if fails else 0)
PY
check "frames were on both interfaces, each node's on its own bus (above)" "[ $? -eq 0 ]"

# The log says which bus each frame was on, and replays bit for bit.
check_lockstep_replay "$tmp/vcan/run.mcap" "the two-bus vcan run"
finish
