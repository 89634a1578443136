# tests/vcan/lib/link_loss.bash — sourced (after common.bash) by the scripts that take a link
# down under a run, link_down.sh and two_buses_link_down.sh: waiting for the motion before the
# loss, for the gateway's end after it, and hil-sim's drives before and after. The gateway's
# stderr is "$tmp/run.err".

# wait_motion LOG RE GW_PID SIM_LOG: until LOG (candump -L) has 200 frames matching RE (an
# RPDO with "enable operation") and hil-sim's last status line in SIM_LOG shows its four
# drives enabled. Ends the script (exit 1) after 400 s or when the gateway ended first. Sets
# `before` to that status line.
wait_motion() {
    local log=$1 re=$2 gw=$3 sim_log=$4 waited=0
    until [ "$(grep -c "$re" "$log" 2>/dev/null)" -ge 200 ]; do
        sleep 1
        waited=$((waited + 1))
        if [ "$waited" -ge 400 ] || ! kill -0 "$gw" 2>/dev/null; then
            echo "FAIL: the cycle never ran (waited ${waited} s):"
            cat "$tmp/run.err"; tail -5 "$sim_log"; exit 1
        fi
    done
    # hil-sim's status line (every second of bus time) shows the drives enabled.
    until grep 'drives=' "$sim_log" | tail -1 | grep -q '4:op/operation enabled'; do
        sleep 1
        waited=$((waited + 1))
        [ "$waited" -ge 400 ] && { echo "FAIL: hil-sim never reported its drives enabled"; exit 1; }
    done
    before=$(grep 'drives=' "$sim_log" | tail -1)
    echo "hil-sim before: $before"
    if ! kill -0 "$gw" 2>/dev/null; then
        echo "FAIL: the run ended before the link loss:"; cat "$tmp/run.err"; exit 1
    fi
    echo "the cycle runs after ${waited} s"
}

# wait_fault_exit GW_PID: until the gateway ends (exit 1 after 120 s), then checks that it
# exited with the fault status (1), not a set-up error, and prints its stderr.
wait_fault_exit() {
    local gw=$1 waited=0 status
    while kill -0 "$gw" 2>/dev/null; do
        sleep 1
        waited=$((waited + 1))
        if [ "$waited" -ge 120 ]; then
            echo "FAIL: the gateway did not end within 120 s of the link loss"; cat "$tmp/run.err"
            exit 1
        fi
    done
    wait "$gw"
    status=$?
    check "the run exited with the fault status (1), not a set-up error: $status" "[ $status -eq 1 ]"
    cat "$tmp/run.err"
}

# check_drives_left SIM_LOG: after hil-sim has stopped, its last status line against
# `before`: all four drives were enabled before the loss, and none is left in operation
# enabled (the drives the gateway could not reach: by their heartbeat consumers).
check_drives_left() {
    local sim_log=$1
    last=$(grep 'drives=' "$sim_log" | tail -1)
    echo "hil-sim's last status: $last"
    check "hil-sim's drives were all enabled before the link loss" \
        "[ \"\$(printf '%s' \"\$before\" | grep -o 'op/operation enabled' | wc -l)\" -eq 4 ]"
    check "hil-sim reports its drives after it" "[ -n \"\$last\" ] && [ \"\$last\" != \"\$before\" ]"
    check "no hil-sim drive is left in operation enabled" \
        "! printf '%s' \"\$last\" | grep -q 'operation enabled'"
}
