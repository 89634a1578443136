#!/usr/bin/env bash
# tests/vcan/paced_two_process.sh — a paced two-process run over vcan: `hilgate run --bus vcan0
# --realtime` (SYNC strictly every cycle, on the monotonic clock) against `hil-sim --bus vcan0`,
# at 50 ms ($PACED_CYCLE_US), with the tests' binaries (the dev profile, opt-level 1:
# Cargo.toml). 2 ms is about 57 % of a 1 Mbit/s bus and, in the TCG guest, more CPU than it has
# (the plant diverged, link_down.sh); at 20 ms a stall of the guest of 60 ms faulted one CI run
# in three. docs/faults.md, "Paced", has the figures.
#
# The configuration scales the safety figures of the 2 ms default with the cycle (factor
# cycle / 2 ms): the heartbeats (producer 100 ms, consumer 300 ms), the enable and safe-state
# timeouts; the following-error limit is its 2 mm plus the reference's travel in one cycle
# (157 mm/s on the circle times the speed scale); limits counted in cycles
# (safety.max_missed_tpdo_cycles = 3) stay. The law's switching gain h (600 /s, tuned at 2 ms)
# is retuned to h x cycle = 10 (200 /s at 50 ms): the loop loses stability past h x cycle of
# about 20, so the 2 ms gain does not hold a cycle longer than 30 ms (docs/control.md section
# 6b; tests/control_long_cycle.rs checks both in lockstep). No vision calibration hold
# (vision_calibration_s = 0), 5 s of motion on the circle at half speed (--speed-scale 0.5,
# $PACED_SPEED_SCALE, $PACED_DURATION_S). hil-sim runs at SCHED_FIFO 70 (chrt), as drives of
# their own would: beside the gateway's MCAP writer at SCHED_OTHER its TPDOs came late.
#
# Before it, a paced warm-up run of 0.5 s against a hil-sim of its own, and every process of the
# script without address-space randomisation (setarch -R, inherited by the children): in the
# TCG guest the first run of code in a fresh process is translated first, and translations are
# found again only at the same virtual address (docs/faults.md).
#
# Asserted (no functional error): the run completes (outcome "completed", no fault, exit 0;
# missed TPDOs within safety.max_missed_tpdo_cycles are a figure, not an error), every drive
# ended out of operation enabled (hil-sim's status line), the loop paced at the cycle (on the
# wire, the median SYNC period within 2 % of it, and as many SYNCs as the gateway counted) and
# the summary has its timing. The timing figures of summary.json (`timing`: overruns, wake-up,
# compute) and the missed TPDOs (TIMING line), the tracking errors (TRACKING) and the cycles as
# candump stamped them (WIRE: SYNC period, SYNC to the last TPDO and to the last RPDO) are
# printed, not asserted: the guest has no real-time guarantees (../shared/notes/vcan-vm.md),
# and a timing bound is a benchmark's, not a test's. So is the guest's load before the run
# (LOAD, and the busiest processes).
#
# Run by scripts/test-all's vcan phase; by hand: hil-sim/vm/run -- bash
# tests/vcan/paced_two_process.sh (exit 0 passes, 77 skips); HILGATE_BIN_DIR=target/release for
# the release binaries, PACED_CYCLE_US=20000 for the 20 ms run.
set -uo pipefail

if [ -z "${PACED_NO_ASLR:-}" ] && command -v setarch >/dev/null; then
    PACED_NO_ASLR=1 exec setarch -R bash "$0" "$@"
fi

. tests/vcan/lib/common.bash
. tests/vcan/lib/faults.bash

cycle=${PACED_CYCLE_US:-50000}
speed_scale=${PACED_SPEED_SCALE:-0.5}
k=$((cycle / 2000))
[ "$k" -ge 1 ] || k=1
FAULT_HB_MS=$((300 * k))
h=$((10000000 / cycle))
[ "$h" -le 600 ] || h=600
following=$(awk -v c="$cycle" -v s="$speed_scale" 'BEGIN { printf "%.1f", 2 + 157 * s * c / 1e6 }')
fault_setup "s/^cycle_us = .*/cycle_us = $cycle/" \
    "s/^heartbeat_producer_ms = .*/heartbeat_producer_ms = $((100 * k))/" \
    "s/^enable_timeout_ms = .*/enable_timeout_ms = $((2000 * k))/" \
    "s/^safe_state_timeout_ms = .*/safe_state_timeout_ms = $((1000 * k))/" \
    "s/^max_following_error_mm = .*/max_following_error_mm = $following/" \
    "s/^h = .*/h = $h.0/"
# hil-sim plays the drives, hardware of their own on a rig: SCHED_FIFO 70, below the gateway's
# cycle thread (realtime.priority 80), above its MCAP writer and tokio threads.
sim_sched="SCHED_FIFO 70"
if chrt -f 70 true 2>/dev/null; then SIM_PREFIX=(chrt -f 70); else sim_sched="SCHED_OTHER (chrt -f 70 refused)"; fi
echo "cycle $cycle us; controller.h $h /s; following error $following mm; heartbeats" \
    "$((100 * k)) ms / consumer $FAULT_HB_MS ms; speed scale $speed_scale; hil-sim $sim_sched; address-space randomisation" \
    "$([ -n "${PACED_NO_ASLR:-}" ] && echo off || echo 'on (no setarch)')"
echo "LOAD $(cat /proc/loadavg); $(grep -E '^(MemFree|Cached):' /proc/meminfo | tr -s ' \n' ' ')"
ps -e -o pid,stat,pcpu,rss,etime,args --sort=-pcpu | head -6

# Warm-up (above): the same paced run for 0.5 s, its outcome only printed.
fault_start warmup
"$GW" run --realtime --no-plots --json --config "$tmp/config.toml" --out "$tmp" \
    --name warmup --bus "$IFACE" --duration-s 0.5 --speed-scale "$speed_scale" \
    >"$tmp/warmup.json" 2>"$tmp/warmup.err"
echo "warm-up run (paced, 0.5 s): exit $?"
fault_stop

name=paced
fault_start "$name"
"$GW" run --realtime --no-plots --json --config "$tmp/config.toml" --out "$tmp" --name "$name" \
    --bus "$IFACE" --duration-s "${PACED_DURATION_S:-5}" --steady-after-s 1 --speed-scale "$speed_scale" \
    >"$tmp/$name.json" 2>"$tmp/$name.err" &
gw_pid=$!
fault_wait_gateway 300
sleep 1.5
fault_stop
check "$name: the run exited 0: $gw_status" "[ '$gw_status' = 0 ]" || true
[ "$gw_status" = 0 ] || cat "$tmp/$name.err"
summary_check "$name" "s['outcome'] == 'completed' and not fault" "completed, no fault"
python3 - "$tmp/$name/summary.json" "$cycle" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
t = s.get("timing") or {}
def spread(k):
    v = t.get(k) or {}
    return "/".join(f"{v.get(q)}" for q in ("p50", "p99", "max")) if v else "none"
cycles = t.get("cycles", 0)
print(f"TIMING cycle_us={sys.argv[2]} cycles={cycles} overruns={t.get('overruns')} "
      f"skipped_syncs={t.get('skipped_syncs')} worst_wake_us={t.get('worst_wake_us')} "
      f"wake_latency_us(p50/p99/max)={spread('wake_latency_us')} "
      f"compute_us={spread('compute_us')} sync_to_last_rpdo_us={spread('sync_to_last_rpdo_us')} "
      f"send_errors={t.get('send_errors')} dropped_events={t.get('dropped_events')} "
      f"missed_tpdos={s.get('missed_tpdos')}")
def err(k):
    v = s.get(k) or {}
    return f"{v.get('max_abs', float('nan')):.3f}/{v.get('rms', float('nan')):.3f}"
print(f"TRACKING cycle_us={sys.argv[2]} motion_s={s.get('motion_s')} "
      f"error max/rms y_mm={err('y')} z_mm={err('z')} beta_deg={err('beta')}")
ok = cycles > 0 and all(t.get(k) for k in ("wake_latency_us", "compute_us", "sync_to_last_rpdo_us"))
print(("PASS: " if ok else "FAIL: ") + f"paced: the loop timed {cycles} cycles (wake-up, compute, "
      "SYNC to the last RPDO: above; overruns and missed TPDOs are figures, not errors)")
sys.exit(0 if ok else 1)
PY
check "paced: the summary has the loop's timing (above)" "[ $? -eq 0 ]"
# The same cycles on the wire (candump's receive stamps in the guest): the SYNC period, and
# SYNC to the last drive TPDO and to the last RPDO of each cycle while SYNC ran.
# Asserted: the loop paced at the cycle (the median SYNC period within 2 %) and every SYNC the
# gateway counted is on the wire.
python3 - "$tmp/$name.log" "$cycle" "$WIRE_TIME" "$tmp/$name/summary.json" <<'PY'
import json, os, sys
sys.path.insert(0, os.path.dirname(sys.argv[3]))
from wire_time import frames
cycles, sync = [], None
for t, frame in frames(sys.argv[1]):
    cid = int(frame.split("#")[0], 16)
    if cid == 0x080:
        if sync is not None:
            cycles.append((sync, t, tpdo, rpdo))
        sync, tpdo, rpdo = t, None, None
    elif sync is not None and cid in (0x181, 0x182, 0x183, 0x184, 0x281, 0x282, 0x283, 0x284):
        tpdo = t
    elif sync is not None and 0x201 <= cid <= 0x204:
        rpdo = t
def spread(v):
    v = sorted(v)
    if not v:
        return "none"
    q = lambda f: v[min(len(v) - 1, int(f * len(v)))]
    return f"{q(0.5):.2f}/{q(0.99):.2f}/{v[-1]:.2f}"
print(f"WIRE cycle_us={sys.argv[2]} syncs={len(cycles) + (sync is not None)} "
      f"sync_period_ms(p50/p99/max)={spread([(b - a) * 1e3 for a, b, _, _ in cycles])} "
      f"sync_to_last_tpdo_ms={spread([(x - a) * 1e3 for a, _, x, _ in cycles if x])} "
      f"sync_to_last_rpdo_ms={spread([(x - a) * 1e3 for a, _, _, x in cycles if x])}")
periods = sorted((b - a) * 1e6 for a, b, _, _ in cycles)
p50 = periods[len(periods) // 2] if periods else float("nan")
on_wire = len(cycles) + (sync is not None)
counted = json.load(open(sys.argv[4])).get("syncs")
ok = abs(p50 - int(sys.argv[2])) <= 0.02 * int(sys.argv[2]) and on_wire == counted
print(("PASS: " if ok else "FAIL: ") + f"paced on the wire: median SYNC period {p50:.0f} us "
      f"(cycle {sys.argv[2]} us, within 2 %), {on_wire} SYNCs on the wire, {counted} counted")
sys.exit(0 if ok else 1)
PY
check "paced: the SYNCs on the wire keep the cycle (above)" "[ $? -eq 0 ]"
last=$(grep 'drives=' "$tmp/$name.sim" | tail -1)
echo "hil-sim's last status: $last"
check "paced: no hil-sim drive left in operation enabled" \
    "[ -n \"\$last\" ] && ! printf '%s' \"\$last\" | grep -q 'operation enabled'"
fault_keep
finish
