# tests/vcan/lib/listening.bash — sourced by the tests/vcan scripts (not a test itself).
#
# wait_listening PID: waits until process PID has a socket open, i.e. listens on the bus (a
# loaded TCG guest can take seconds to start candump or hilgate), at most 10 s, then 0.3 s
# more for its bind and filters. Fixed sleeps before sending lost the first frames under load.
wait_listening() {
    local _
    for _ in $(seq 100); do
        # shellcheck disable=SC2010 # /proc/PID/fd links, not file names
        ls -l /proc/"$1"/fd 2>/dev/null | grep -q 'socket:' && break
        sleep 0.1
    done
    sleep 0.3
}
