#!/usr/bin/env bash
# tests/vcan/faults_drive.sh — a drive's faults over vcan, two processes: `hilgate run --bus
# vcan0 --lockstep` against `hil-sim --bus vcan0 --fault SPEC`, the bus recorded by candump -L,
# each reaction timed on the wire (tests/vcan/lib/wire_time.py; the MEASURED lines are the
# figures of docs/faults.md):
#
#   heartbeat_stop  drive 2's heartbeat stops 0.5 s into the run: from its last heartbeat
#                   (0x702) to the first quick-stop RPDO (about the 2 s consumer time);
#   drive_emcy      drive 2 faults with EMCY 0x2310: from the EMCY (0x082) to the quick stop;
#   drive_reboot    drive 3 power-cycles: from its boot-up (0x703#00) to the quick stop.
#
# Each run must end faulted with the cause named, and send every node to pre-operational
# (NMT 000#80 00) after the stop. Lockstep pacing: a paced 2 ms cycle does not hold in the TCG
# guest (tests/vcan/paced_two_process.sh runs paced at 50 ms). The heartbeats are
# supervised on the wall clock, 2 s consumers (tests/vcan/lib/faults.bash).
# Run by scripts/test-all's vcan phase (exit 0 passes, 77 skips).
set -uo pipefail

. tests/vcan/lib/common.bash
. tests/vcan/lib/faults.bash
fault_setup

# One run: NAME, the fault spec, the summary's expected fault (a Python expression on it),
# then the arguments of `wire` (tests/vcan/lib/faults.bash) that time the reaction.
drive_run() {
    local name=$1 spec=$2 expr=$3
    shift 3
    selected "$name" || return 0
    fault_start "$name" "$spec"
    fault_gateway "$name" --duration-s 3
    fault_wait_gateway 400
    fault_stop
    check "$name: the run exited with the fault status (1): $gw_status" "[ '$gw_status' = 1 ]"
    summary_check "$name" "s['outcome'] == 'faulted' and ($expr)" "the run faulted on its cause"
    check "$name: every node sent to pre-operational after the stop" \
        "grep -q ' 000#8000' '$tmp/$name.log'"
    wire "$name" "$@"
}

drive_run heartbeat_stop heartbeat_stop,at_s=0.5,node=2 "'heartbeat of node 2 lost' in fault" \
    --from '^702#' --from-last --to "$QUICK_STOP_RPDO"
drive_run drive_emcy drive_fault,at_s=0.5,node=2,code=0x2310 \
    "'emergency from node 2: 0x2310' in fault" --from '^082#1023' --to "$QUICK_STOP_RPDO"
drive_run drive_reboot drive_reboot,at_s=0.5,node=3 "'node 3 rebooted' in fault" \
    --after '^201#0F00' --from '^703#00$' --to "$QUICK_STOP_RPDO"
fault_keep
finish
