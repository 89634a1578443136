#!/usr/bin/env bash
# tests/vcan/faults_gateway.sh — the gateway process killed or stopped mid-motion over vcan:
# `hilgate run --bus vcan0 --lockstep` against `hil-sim --bus vcan0`, the bus recorded by
# candump -L, the times on the wire (tests/vcan/lib/wire_time.py; the MEASURED lines are the
# figures of docs/faults.md):
#
#   gateway_sigkill  SIGKILL in motion: every drive's heartbeat consumer (0x1016, 2 s) times
#                    out; each sends EMCY 0x8130 within the consumer time (plus one producer
#                    period and the guest's latency) of the gateway's last heartbeat (0x77F),
#                    quick-stops (0x6007 = 3, read by SDO: statusword 0x6041 not operation
#                    enabled) and enters pre-operational (CiA 301 error behaviour: heartbeat
#                    0x7F). The killed run's run.mcap recovers (`hilgate mcap recover`).
#   gateway_sigterm  SIGTERM in motion: a controlled stop, on the wire the RPDOs go on with
#                    "enable operation" while the reference ramps to rest (safety.stop_ramp_s),
#                    then a disable controlword, no quick stop; then NMT pre-operational; the
#                    run exits 0 with the outcome "stopped".
#
# Lockstep pacing, 2 s heartbeat consumers (tests/vcan/lib/faults.bash). Run by
# scripts/test-all's vcan phase (exit 0 passes, 77 skips).
set -uo pipefail

. tests/vcan/lib/common.bash
. tests/vcan/lib/faults.bash
fault_setup

# --- SIGKILL ---------------------------------------------------------------------------------
name=gateway_sigkill
fault_start "$name"
fault_gateway "$name" --duration-s 30
wait_motion "$name" 150 || exit 1
kill -9 "$gw_pid"
wait "$gw_pid" 2>/dev/null
gw_pid=''
echo "$name: the gateway SIGKILLed after $(grep -c ' 201#0F00' "$tmp/$name.log") enabled RPDOs"
# The consumers time out 2 s after the last heartbeat; the status line of hil-sim and the
# pre-operational heartbeats follow.
sleep $((FAULT_HB_MS / 1000 + 3))
for n in 1 2 3 4; do
    if sw=$("$GW" can sdo read --bus "$IFACE" "$n" 6041:00 --type u16 2>"$tmp/sdo.err"); then
        sw=$(printf '%s' "$sw" | grep -oE '(0x)?[0-9A-Fa-f]+' | tail -1)
        check "$name: drive $n is not in operation enabled (statusword $sw)" \
            "[ \$(( $sw & 0x6F )) -ne \$(( 0x27 ))  ]"
    else
        fail "$name: statusword of drive $n by SDO: $(cat "$tmp/sdo.err")"
    fi
done
fault_stop
# CiA 301: a consumer times out when no heartbeat came for its consumer time; the producer
# period (100 ms) and the TCG guest's scheduling come on top: 1 s more allowed.
for n in 1 2 3 4; do
    WIRE_FAULT=${name}_drive$n wire "$name" --after '^201#0F00' --from '^77F#' --from-last \
        --to "^08$n#3081" --max-ms $((FAULT_HB_MS + 1000))
done
check "$name: every drive enters pre-operational (heartbeat 0x7F) after it" \
    "[ \"\$(grep -oE ' 70[1-4]#7F' '$tmp/$name.log' | sort -u | wc -l)\" -eq 4 ]"
if "$GW" mcap recover "$tmp/$name/run.mcap" "$tmp/recovered.mcap" --json >"$tmp/recover.json" \
    2>"$tmp/recover.err"; then
    python3 - "$tmp/recover.json" <<'PY'
import json, sys
k = json.load(open(sys.argv[1]))["kept"]
ok = k["messages"] > 100 and k["channels"] > 0
print(("PASS: " if ok else "FAIL: ") + f"gateway_sigkill: run.mcap recovered: {k['chunks']} "
      f"chunks, {k['messages']} messages, {k['channels']} channels")
sys.exit(0 if ok else 1)
PY
    check "gateway_sigkill: the recovered log keeps the run (above)" "[ $? -eq 0 ]"
    check "gateway_sigkill: hilgate mcap info reads the recovered log" \
        "'$GW' mcap info '$tmp/recovered.mcap' >/dev/null"
else
    fail "gateway_sigkill: hilgate mcap recover: $(cat "$tmp/recover.err")"
fi

# --- SIGTERM ---------------------------------------------------------------------------------
name=gateway_sigterm
fault_start "$name"
fault_gateway "$name" --duration-s 30
wait_motion "$name" 150 || exit 1
t_sig=$(date +%s.%N)
kill -TERM "$gw_pid"
fault_wait_gateway 400
fault_stop
check "$name: the run exited 0: $gw_status" "[ '$gw_status' = 0 ]"
summary_check "$name" "s['outcome'] == 'stopped'" "a controlled stop"
# From the first SYNC after the signal to the first RPDO that is not "enable operation".
wire "$name" --after-time "$t_sig" --from '^080#' --to '^20[1-4]#(?!0F00)'
check "$name: no quick stop on the wire" "! grep -qE ' 20[1-4]#0200' '$tmp/$name.log'"
check "$name: NMT pre-operational after the disable" "grep -q ' 000#8000' '$tmp/$name.log'"
fault_keep
finish
