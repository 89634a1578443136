#!/usr/bin/env bash
# tests/vcan/lockstep_two_process.sh — the gateway and hil-sim as two processes on vcan0, in
# lockstep: `hilgate run --bus vcan0 --lockstep` against `hil-sim --bus vcan0` completes a
# short circle from a cold start, and its figures (from the encoders: identical by design
# whatever the transport) equal those of the same run over the in-memory bus.
# Run by scripts/test-all's vcan phase (exit 0 passes, 77 skips).
set -uo pipefail

BIN=${HILGATE_BIN_DIR:-target/debug}
SIM=$BIN/hil-sim
GW=$BIN/hilgate
IFACE=vcan0
for b in "$SIM" "$GW"; do
    [ -x "$b" ] || { echo "FAIL: $b not found: build it on the host first"; exit 1; }
done
[ -e /sys/class/net/$IFACE ] || { echo "SKIP: no $IFACE here"; exit 77; }

tmp=$(mktemp -d)
sim_pid=
cleanup() { [ -n "$sim_pid" ] && kill "$sim_pid" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT

"$SIM" --bus "$IFACE" >"$tmp/sim.log" 2>&1 &
sim_pid=$!
sleep 1
args=(run --lockstep --duration-s 1 --json --no-mcap --out "$tmp")
if ! "$GW" "${args[@]}" --bus "$IFACE" --name vcan >"$tmp/vcan.json" 2>"$tmp/vcan.err"; then
    echo "FAIL: the run over $IFACE failed:"; cat "$tmp/vcan.err" "$tmp/sim.log"; exit 1
fi
kill "$sim_pid" 2>/dev/null; wait "$sim_pid" 2>/dev/null; sim_pid=
if ! "$GW" "${args[@]}" --name memory >"$tmp/memory.json" 2>"$tmp/memory.err"; then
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
same("outcome", v["outcome"], m["outcome"])
same("motion seconds", v["motion_s"], m["motion_s"])
for axis in ("y", "z", "beta"):
    for k in ("max_abs", "rms"):
        same(f"encoder {axis} {k}", v["encoder"][axis][k], m["encoder"][axis][k])
for cv, cm in zip(v["chains"], m["chains"]):
    same(f"chain {cv['chain']} chattering index", cv["chattering_index"], cm["chattering_index"])
    same(f"chain {cv['chain']} peak command", cv["peak_drive_command"], cm["peak_drive_command"])
same("missed TPDOs", v["missed_tpdos"], 0)
sys.exit(1 if fails else 0)
PY
