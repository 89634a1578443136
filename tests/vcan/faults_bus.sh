#!/usr/bin/env bash
# tests/vcan/faults_bus.sh — process data and bus faults over vcan, two processes: `hilgate run
# --bus vcan0 --lockstep` against `hil-sim --bus vcan0 --fault SPEC`, the bus recorded by
# candump -L, each reaction timed on the wire (tests/vcan/lib/wire_time.py; the MEASURED lines
# are the figures of docs/faults.md):
#
#   tpdo_lost       drive 2's TPDOs dropped from 0.5 s on: from the first SYNC without a TPDO
#                   0x182 to the quick-stop RPDO (safety.max_missed_tpdo_cycles = 3);
#   vision_silent   every frame of the vision node (node 10) dropped from 0.5 s on: from its
#                   last heartbeat (0x70A) to the quick stop (its 2 s heartbeat consumer);
#   sim_bus_off     hil-sim's bus-off (nothing in or out for 8 s) 0.5 s into the run: from the
#                   first SYNC without a drive's TPDO to the quick stop; afterwards every node
#                   reports EMCY 0x8140 (recovered from bus-off) on the wire;
#   tpdo_late_vision_invalid  every TPDO of the drives 1 ms late for 0.5 s, and the vision
#                   node's poses flagged invalid (occluded) for 0.2 s: no reaction on the
#                   wire (no quick stop), the run completes, the late TPDOs are no missed ones
#                   in lockstep (the law waits for them) and the vision frames are rejected.
#
# Lockstep pacing, 2 s heartbeat consumers (tests/vcan/lib/faults.bash). Run by
# scripts/test-all's vcan phase (exit 0 passes, 77 skips).
set -uo pipefail

. tests/vcan/lib/common.bash
. tests/vcan/lib/faults.bash
fault_setup

# One faulted run: NAME, the summary's expected fault (a Python expression), the fault specs.
bus_run() {
    local name=$1 expr=$2
    shift 2
    fault_start "$name" "$@"
    fault_gateway "$name" --duration-s 3
    fault_wait_gateway 400
    check "$name: the run exited with the fault status (1): $gw_status" "[ '$gw_status' = 1 ]"
    summary_check "$name" "s['outcome'] == 'faulted' and ($expr)" "the run faulted on its cause"
}

bus_run tpdo_lost "'node 2: no TPDO for' in fault" \
    late_tpdo,at_s=0.5,node=2
fault_stop
wire tpdo_lost --after '^201#0F00' --from-sync-without '^182#' --to "$QUICK_STOP_RPDO"

bus_run vision_silent "'heartbeat of node 10 lost' in fault" \
    frame_loss,at_s=0.5,node=10,fraction=1
fault_stop
wire vision_silent --after '^201#0F00' --from '^70A#' --from-last --to "$QUICK_STOP_RPDO"

bus_run sim_bus_off "'heartbeat' in fault or 'no TPDO' in fault" \
    bus_off,at_s=0.5,duration_s=8
# hil-sim comes back 8 s after the bus-off began: every node's EMCY 0x8140.
waited=0
until [ "$(grep -cE ' 08[1-4A]#4081' "$tmp/sim_bus_off.log")" -ge 5 ] || [ "$waited" -ge 60 ]; do
    sleep 1
    waited=$((waited + 1))
done
fault_stop
wire sim_bus_off --after '^201#0F00' --from-sync-without '^18[1-4]#' --to "$QUICK_STOP_RPDO"
check "sim_bus_off: every node of hil-sim sent EMCY 0x8140 after the bus-off" \
    "[ \"\$(grep -oE ' 08[1-4A]#4081' '$tmp/sim_bus_off.log' | sort -u | wc -l)\" -eq 5 ]"

name=tpdo_late_vision_invalid
fault_start "$name" late_tpdo,at_s=0.3,every=1,delay_us=1000,duration_s=0.5 \
    vision_occluded,at_s=0.3,duration_s=0.2
fault_gateway "$name" --duration-s 0.8
fault_wait_gateway 400
fault_stop
check "$name: the run exited 0: $gw_status" "[ '$gw_status' = 0 ]"
summary_check "$name" "s['outcome'] == 'completed' and not fault and s['missed_tpdos'] == 0 \
    and s['vision_rejected'] > 0" "completed, no missed TPDO, vision frames rejected"
check "$name: no quick stop on the wire" "! grep -qE ' 20[1-4]#0200' '$tmp/$name.log'"
# The late TPDOs on the wire: the time from each SYNC to drive 1's TPDO; the cycles 1 ms late
# or more (the fault's; a TCG guest adds its own stalls to any of them), their median, the worst.
python3 - "$tmp/$name.log" <<'PY'
import statistics, sys
sync, d = None, []
for line in open(sys.argv[1]):
    p = line.split()
    if len(p) < 3:
        continue
    t, fr = float(p[0].strip("()")), p[2]
    if fr.startswith("080#"):
        sync = t
    elif fr.startswith("181#") and sync is not None:
        d.append((t - sync) * 1000.0)
        sync = None
late = [x for x in d if x >= 1.0]
med = statistics.median(late) if late else 0.0
print(f"MEASURED fault=tpdo_late reaction=none sync_periods=0 late_cycles={len(late)}/{len(d)} "
      f"median_late_ms={med:.1f} max_sync_to_tpdo_ms={max(d, default=0.0):.1f}")
PY
fault_keep
finish
