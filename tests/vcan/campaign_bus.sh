#!/usr/bin/env bash
# tests/vcan/campaign_bus.sh — `hilgate campaign --bus vcan0 --lockstep` against `hil-sim
# --bus vcan0` (two processes, as lockstep_two_process.sh) gives the in-process campaign's
# Table 1 to within the vision noise.
#
# One controller (bio), one repetition, and a faster path to keep the guest's time down:
# moves at 150 mm/s and 300 m/s^3 instead of 100 mm/s and 100 m/s^3, 0.5 s dwells with a
# 0.2 s settling margin, no vision calibration hold: about 9 s of motion. In the TCG guest
# (2026-12-20): 39 s for the in-process campaign, 109 s over vcan, 175 s with the boot.
# The same configuration and seed for both campaigns.
#
# Tolerance: each point's measured mean (y, z in mm, beta in deg) within one standard
# deviation of the vision noise (`[simulation.vision] noise_std_*`) of the in-process one. In
# lockstep the gateway receives the same vision frames at the same SYNCs over vcan as over
# the in-memory bus, so the tables are expected to agree to rounding; one sigma of a single
# vision sample is the bound a table "within the vision noise" must meet, and what the
# comparison would allow for a vision frame that reached another cycle. Also asserted: the
# bus campaign has no true pose (`actual_max` null), the in-process one has it.
# Run by scripts/test-all's vcan phase from the repo root (exit 0 passes, 77 skips).
# By hand: hil-sim/vm/run -- bash tests/vcan/campaign_bus.sh
set -uo pipefail

. tests/vcan/lib/common.bash
need_bins "$SIM" "$GW"
need_iface "$IFACE"

# Heartbeats supervise wall-clock time, which the guest stretches: 5 s (as
# lockstep_two_process.sh).
sed -e 's/^max_speed_mm_s = 100.0/max_speed_mm_s = 150.0/' \
    -e 's/^max_jerk_m_s3 = 100.0/max_jerk_m_s3 = 300.0/' \
    -e 's/^dwell_s = 1.0/dwell_s = 0.5/' \
    -e 's/^vision_calibration_s = 2.0/vision_calibration_s = 0.0/' \
    -e 's/^heartbeat_consumer_timeout_ms = .*/heartbeat_consumer_timeout_ms = 5000/' \
    config/default.toml >"$tmp/config.toml"
for key in "max_speed_mm_s = 150.0" "max_jerk_m_s3 = 300.0" "dwell_s = 0.5" \
    "vision_calibration_s = 0.0" "heartbeat_consumer_timeout_ms = 5000"; do
    grep -q "^$key" "$tmp/config.toml" || { echo "FAIL: config/default.toml changed: no $key"; exit 1; }
done
args=(campaign --reps 1 --controllers bio --settle-s 0.2 --no-mcap --json --config "$tmp/config.toml")

start=$(date +%s)
if ! "$GW" "${args[@]}" --out "$tmp/memory" >"$tmp/memory.json" 2>"$tmp/memory.err"; then
    echo "FAIL: the in-process campaign failed:"; cat "$tmp/memory.err"; exit 1
fi
echo "in-process campaign: $(( $(date +%s) - start )) s"

"$SIM" --bus "$IFACE" --config "$tmp/config.toml" >"$tmp/sim.log" 2>&1 &
sim_pid=$!
sleep 1
start=$(date +%s)
if ! "$GW" "${args[@]}" --bus "$IFACE" --lockstep --out "$tmp/vcan" >"$tmp/vcan.json" 2>"$tmp/vcan.err"; then
    echo "FAIL: the campaign over $IFACE failed:"; cat "$tmp/vcan.err" "$tmp/sim.log"; exit 1
fi
echo "campaign over $IFACE: $(( $(date +%s) - start )) s"
kill "$sim_pid" 2>/dev/null; wait "$sim_pid" 2>/dev/null; sim_pid=

python3 - "$tmp/vcan.json" "$tmp/memory.json" <<'PY' || fail "the tables differ beyond the vision noise (above)"
import json, sys
v, m = (json.load(open(p)) for p in sys.argv[1:3])
s = m["settings"]["vision_noise_std"]
tol = {"y_mm": s["y_mm"], "z_mm": s["z_mm"], "beta_deg": s["beta_deg"]}
cv, cm = v["controllers"][0], m["controllers"][0]
bad = 0
assert cv["outcome"] == cm["outcome"] == "completed", (cv["outcome"], cm["outcome"])
assert len(cv["points"]) == len(cm["points"]) == 13
worst = {k: 0.0 for k in tol}
for pv, pm in zip(cv["points"], cm["points"]):
    for k, t in tol.items():
        d = abs(pv["measured"][k] - pm["measured"][k])
        worst[k] = max(worst[k], d)
        if d > t:
            bad += 1
            print(f"FAIL: {pv['point']} {k}: vcan {pv['measured'][k]} / in-process {pm['measured'][k]} (tolerance {t})")
print("largest differences: " + ", ".join(f"{k} {worst[k]:.3g} (tolerance {tol[k]})" for k in tol))
print(f"max e_YZ: vcan {cv['max']['yz_mm']:.4f} mm / in-process {cm['max']['yz_mm']:.4f} mm")
if cv["actual_max"] is not None:
    bad += 1
    print("FAIL: the bus campaign reports a true pose")
if cm["actual_max"] is None:
    bad += 1
    print("FAIL: the in-process campaign has no true pose")
print(("PASS" if bad == 0 else "FAIL") + ": the table over vcan equals the in-process one within the vision noise")
sys.exit(1 if bad else 0)
PY
finish
