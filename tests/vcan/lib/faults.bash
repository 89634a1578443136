# tests/vcan/lib/faults.bash — sourced by tests/vcan/faults_*.sh after common.bash (not a test
# itself): one fault run over vcan, two processes, the bus recorded by candump -L.
#
# fault_config            $tmp/config.toml: config/default.toml with 2 s heartbeat consumers
#                         (a TCG guest on a loaded host stalls for longer than the default
#                         300 ms; link_down.sh does the same) and no vision calibration hold
#                         (vision_calibration_s = 0: the motion starts at once, so a fault
#                         1 s into the run is a fault in motion); "$@" are more sed scripts.
# fault_start NAME SPEC.. candump -L of $IFACE into $tmp/NAME.log, then hil-sim with one
#                         --fault per SPEC (none: a clean sim), stderr in $tmp/NAME.sim; under
#                         the command in the array SIM_PREFIX when a script sets one (chrt).
# fault_gateway NAME ARG.. `hilgate run --lockstep` in the background ($gw_pid), summary in
#                         $tmp/NAME/summary.json, stdout/stderr in $tmp/NAME.json/.err.
# fault_wait_gateway S    waits up to S s for the gateway to end; its status in $gw_status
#                         (a timeout fails and kills it: status 124).
# fault_stop              stops hil-sim and candump (the log is complete after it).
# wait_motion NAME N      waits (up to 400 s) until N RPDOs of chain 1 with "enable operation"
#                         (201#0F00) are in the log: the drives are enabled and moving.
# wire NAME ARG..         tests/vcan/lib/wire_time.py on $tmp/NAME.log with --fault NAME (or
#                         $WIRE_FAULT): prints the MEASURED line, a check passes on its status.

# shellcheck disable=SC2034,SC2154 # set for the scripts that source this file; tmp: common.bash
FAULT_HB_MS=2000
SIM_PREFIX=()
WIRE_TIME=$(dirname "${BASH_SOURCE[0]}")/wire_time.py
# The gateway's reaction on the wire: an RPDO of a drive (0x201..0x204) whose controlword is
# quick stop (0x0002, little endian first).
QUICK_STOP_RPDO='^20[1-4]#0200'

# The start of every fault script: the binaries, vcan0 and candump (each missing one skips the
# script, exit 77), then fault_config with the script's extra sed scripts, if any.
fault_setup() {
    need_bins "$SIM" "$GW"
    need_iface "$IFACE"
    need_tool candump
    fault_config "$@"
}

# shellcheck disable=SC2120 # the extra sed scripts are optional
fault_config() {
    local s=(-e "s/^heartbeat_consumer_timeout_ms = .*/heartbeat_consumer_timeout_ms = $FAULT_HB_MS/"
        -e 's/^vision_calibration_s = .*/vision_calibration_s = 0.0/')
    local x
    for x in "$@"; do s+=(-e "$x"); done
    sed "${s[@]}" config/default.toml >"$tmp/config.toml"
}

sim_pid='' dump_pid='' gw_pid='' gw_status=''
fault_start() {
    local name=$1 spec
    shift
    local args=(--bus "$IFACE" --config "$tmp/config.toml" -v)
    for spec in "$@"; do args+=(--fault "$spec"); done
    candump -L -r "$CANDUMP_RCVBUF" "$IFACE" >"$tmp/$name.log" 2>"$tmp/$name.candump.err" &
    dump_pid=$!
    wait_listening "$dump_pid"
    "${SIM_PREFIX[@]}" "$SIM" "${args[@]}" >"$tmp/$name.sim" 2>&1 &
    sim_pid=$!
    wait_listening "$sim_pid"
}

fault_gateway() {
    local name=$1
    shift
    "$GW" run --lockstep --no-plots --json --config "$tmp/config.toml" --out "$tmp" \
        --name "$name" --bus "$IFACE" "$@" >"$tmp/$name.json" 2>"$tmp/$name.err" &
    gw_pid=$!
}

fault_wait_gateway() {
    local limit=$1 waited=0
    while kill -0 "$gw_pid" 2>/dev/null; do
        sleep 1
        waited=$((waited + 1))
        if [ "$waited" -ge "$limit" ]; then
            echo "FAIL: the gateway did not end within $limit s"
            kill -9 "$gw_pid" 2>/dev/null
            wait "$gw_pid" 2>/dev/null
            gw_status=124 gw_pid=''
            fails=$((fails + 1))
            return 1
        fi
    done
    wait "$gw_pid"
    # shellcheck disable=SC2034 # read by the scripts
    gw_status=$?
    gw_pid=''
}

fault_stop() {
    sleep 0.3
    [ -n "$sim_pid" ] && { kill "$sim_pid" 2>/dev/null; wait "$sim_pid" 2>/dev/null; }
    [ -n "$dump_pid" ] && { kill "$dump_pid" 2>/dev/null; wait "$dump_pid" 2>/dev/null; }
    sim_pid='' dump_pid=''
}

wait_motion() {
    local name=$1 n=$2 waited=0
    until [ "$(grep -c ' 201#0F00' "$tmp/$name.log" 2>/dev/null)" -ge "$n" ]; do
        sleep 1
        waited=$((waited + 1))
        if [ "$waited" -ge 400 ] || { [ -n "$gw_pid" ] && ! kill -0 "$gw_pid" 2>/dev/null; }; then
            echo "FAIL: $name: the cycle never ran (waited $waited s):"
            cat "$tmp/$name.err"; tail -3 "$tmp/$name.sim"
            return 1
        fi
    done
}

wire() {
    local name=$1
    shift
    local label=${WIRE_FAULT:-$name}
    if python3 "$WIRE_TIME" "$tmp/$name.log" --fault "$label" "$@"; then
        pass "$label: the reaction is on the wire (MEASURED above)"
    else
        fail "$label: the reaction on the wire (above)"
    fi
}

# summary_check NAME PYTHON-EXPR TEXT: evaluates PYTHON-EXPR with `s` the run's summary.json
# (and `fault` its fault text, '' without), passes or fails with TEXT and the outcome and fault.
summary_check() {
    local name=$1 expr=$2 text=$3 rc=0
    python3 - "$tmp/$name/summary.json" "$expr" "$name: $text" <<'PY' || rc=$?
import json, sys
s = json.load(open(sys.argv[1]))
fault = s.get("fault") or ""
ok = bool(eval(sys.argv[2]))
print(("PASS: " if ok else "FAIL: ") + f"{sys.argv[3]}: {s['outcome']}: {fault}")
sys.exit(0 if ok else 1)
PY
    [ "$rc" -eq 0 ] || fails=$((fails + 1))
}

# fault_keep: when a check failed (or with FAULTS_KEEP=1), copies the bus logs, hil-sim's and
# the gateway's output and the summaries to $HILGATE_VM_OUT/$VCAN_TEST (the guest's writable
# share, the results folder of hil-sim/vm/run); nothing without it.
fault_keep() {
    [ -n "${HILGATE_VM_OUT:-}" ] || return 0
    [ "$fails" -gt 0 ] || [ "${FAULTS_KEEP:-0}" = 1 ] || return 0
    local d=$HILGATE_VM_OUT/$VCAN_TEST f
    mkdir -p "$d"
    for f in "$tmp"/*.log "$tmp"/*.sim "$tmp"/*.err "$tmp"/*.json; do
        [ -e "$f" ] && cp "$f" "$d/"
    done
    for f in "$tmp"/*/summary.json; do
        [ -e "$f" ] && cp "$f" "$d/$(basename "$(dirname "$f")").summary.json"
    done
    return 0
}

# selected NAME: true unless $FAULTS_ONLY (a space-separated list of run names) leaves NAME
# out; for running one fault of a script by hand (`hil-sim/vm/run --env FAULTS_ONLY=...`).
selected() {
    [ -z "${FAULTS_ONLY:-}" ] && return 0
    case " $FAULTS_ONLY " in *" $1 "*) return 0 ;; esac
    return 1
}
