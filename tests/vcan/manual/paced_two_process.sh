#!/usr/bin/env bash
# tests/vcan/manual/paced_two_process.sh — a paced two-process run over vcan: `hilgate run --bus vcan0
# --realtime` (SYNC strictly every cycle, on the monotonic clock) against `hil-sim --bus vcan0`,
# at a cycle the TCG guest holds: $PACED_CYCLE_US, default 20 ms (2 ms is about 57 % of a
# 1 Mbit/s bus and, in the guest, more CPU than it has: the plant diverged, link_down.sh).
#
# The configuration scales the safety timeouts of the 2 ms default with the cycle (factor
# cycle / 2 ms): the heartbeats (producer 100 ms, consumer 300 ms), the enable and safe-state
# timeouts; limits counted in cycles (safety.max_missed_tpdo_cycles = 3) stay. No vision
# calibration hold (vision_calibration_s = 0), 1 s of motion.
#
# Asserted (no functional error): the run completes (outcome "completed", no fault, exit 0),
# no TPDO was missed, no SYNC period was skipped and overruns stay under 2 % of the cycles
# (no overrun storm); every drive ended out of operation enabled (hil-sim's status line). The
# timing figures of summary.json (`timing`) are printed (TIMING line), not asserted: the guest
# has no real-time guarantees (../shared/notes/vcan-vm.md).
#
# Not in the CI suite (scripts/test-all runs tests/vcan/*.sh, not this folder): in the TCG guest
# on the shared development machine (load about 9 on 2 cores, 2026-12-20) neither 10 ms nor
# 20 ms held, warm-up or not: hil-sim answered the first SYNCs 100 ms and more late, the
# gateway's compute took 2 to 12 ms (p50), and the run faulted on missed TPDOs within 4 cycles
# (docs/faults.md, "Not measured on vcan"). Run it by hand where the guest is faster, or with
# a kernel vcan0 on the host: `hil-sim/vm/run --env PACED_CYCLE_US=20000 -- bash
# tests/vcan/manual/paced_two_process.sh` (exit 0 passes, 77 skips).
set -uo pipefail

. tests/vcan/lib/common.bash
. tests/vcan/lib/faults.bash

cycle=${PACED_CYCLE_US:-20000}
k=$((cycle / 2000))
[ "$k" -ge 1 ] || k=1
FAULT_HB_MS=$((300 * k))
fault_setup "s/^cycle_us = .*/cycle_us = $cycle/" \
    "s/^heartbeat_producer_ms = .*/heartbeat_producer_ms = $((100 * k))/" \
    "s/^enable_timeout_ms = .*/enable_timeout_ms = $((2000 * k))/" \
    "s/^safe_state_timeout_ms = .*/safe_state_timeout_ms = $((1000 * k))/"
echo "cycle $cycle us; heartbeats $((100 * k)) ms / consumer $FAULT_HB_MS ms"

# Warm-up: a short lockstep run first, against a hil-sim of its own. In the guest the binaries
# are read from the host over 9p: the first cycles of a fresh process page its code in and
# took longer than several 20 ms cycles (the first TPDO came 115 ms after the first SYNC).
fault_start warmup
"$GW" run --lockstep --no-plots --no-mcap --json --config "$tmp/config.toml" --out "$tmp" \
    --name warmup --bus "$IFACE" --duration-s 0.2 >"$tmp/warmup.json" 2>"$tmp/warmup.err"
echo "warm-up run (lockstep): exit $?"
fault_stop

name=paced
fault_start "$name"
"$GW" run --realtime --no-plots --json --config "$tmp/config.toml" --out "$tmp" --name "$name" \
    --bus "$IFACE" --duration-s 1 --steady-after-s 0.5 >"$tmp/$name.json" 2>"$tmp/$name.err" &
gw_pid=$!
fault_wait_gateway 300
sleep 1.5
fault_stop
check "$name: the run exited 0: $gw_status" "[ '$gw_status' = 0 ]" || true
[ "$gw_status" = 0 ] || cat "$tmp/$name.err"
summary_check "$name" "s['outcome'] == 'completed' and not fault and s['missed_tpdos'] == 0" \
    "completed, no fault, no missed TPDO"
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
      f"send_errors={t.get('send_errors')} dropped_events={t.get('dropped_events')}")
ok = cycles > 0 and t.get("skipped_syncs") == 0 and t.get("overruns", 0) * 50 <= cycles
print(("PASS: " if ok else "FAIL: ") + f"paced: {cycles} cycles timed, no SYNC skipped, "
      f"{t.get('overruns')} overrun(s) (at most 2 %)")
sys.exit(0 if ok else 1)
PY
check "paced: the loop's timing holds (above)" "[ $? -eq 0 ]"
last=$(grep 'drives=' "$tmp/$name.sim" | tail -1)
echo "hil-sim's last status: $last"
check "paced: no hil-sim drive left in operation enabled" \
    "[ -n \"\$last\" ] && ! printf '%s' \"\$last\" | grep -q 'operation enabled'"
fault_keep
finish
