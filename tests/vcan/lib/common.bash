# tests/vcan/lib/common.bash — sourced by the tests/vcan scripts from the repo root (not a
# test itself): the common preamble and the check helper.
#
# Preamble (sourcing does it): BIN (target/debug or $HILGATE_BIN_DIR), SIM and GW (the
# hil-sim and hilgate binaries built on the host), IFACE (vcan0), CANDUMP_RCVBUF (candump -r),
# VCAN_TEST (the script's name); a fresh $tmp, removed on exit together with every background
# job the script started and every pid given to `track` (the cleanup trap); wait_listening
# (lib/listening.bash).
#
# Requirements, each ending the script when unmet:
#   need_bins FILE...   the prebuilt binaries: missing is a failure (exit 1);
#   need_iface IFACE... the kernel interfaces: missing skips (exit 77);
#   need_tool CMD...    host tools (can-utils, python3 modules via need_python_module):
#                       missing skips (exit 77).
# scripts/test-all counts 77 as a skip, and under CI=true as a failure.
#
# Checks: `pass TEXT` and `fail TEXT` print one PASS:/FAIL: line (fail counts); `check TEXT
# COMMAND` evaluates COMMAND and passes or fails on its status; `finish` prints the verdict
# and exits 0 when nothing failed, 1 otherwise.

BIN=${HILGATE_BIN_DIR:-target/debug}
# shellcheck disable=SC2034 # used by the scripts that source this file
SIM=$BIN/hil-sim
# shellcheck disable=SC2034
GW=$BIN/hilgate
IFACE=${IFACE:-vcan0}
# candump's socket receive buffer (-r): the default holds some hundred frames, and a candump
# the guest descheduled while a lockstep run bursts loses frames silently (the bus log then
# misses a stretch the MCAP has).
# shellcheck disable=SC2034
CANDUMP_RCVBUF=4000000
VCAN_TEST=$(basename "$0" .sh)
fails=0

# shellcheck source=tests/vcan/lib/listening.bash
. "$(dirname "${BASH_SOURCE[0]}")/listening.bash"

need_bins() {
    local b
    for b in "$@"; do
        [ -x "$b" ] || {
            echo "FAIL: $b not found: build it on the host first (cargo build --workspace --bins)"
            exit 1
        }
    done
}

need_iface() {
    local i
    for i in "$@"; do
        [ -e "/sys/class/net/$i" ] || { echo "SKIP: $VCAN_TEST: no $i here"; exit 77; }
    done
}

need_tool() {
    local t
    for t in "$@"; do
        command -v "$t" >/dev/null || {
            echo "SKIP: $VCAN_TEST: $t not found (Debian package can-utils)"
            exit 77
        }
    done
}

need_python_module() {
    python3 -c "import $1" 2>/dev/null || {
        echo "SKIP: $VCAN_TEST: python3 has no $1 package (target/venv)"
        exit 77
    }
}

tmp=$(mktemp -d)
_tracked=()
# track PID: kill PID on exit if it is still running (a process not started as a job of this
# shell, or one the script waits for by pid and may have cleared).
track() { _tracked+=("$1"); }
_cleanup() {
    local p
    for p in "${_tracked[@]}" $(jobs -p); do
        kill "$p" 2>/dev/null || true
    done
    rm -rf "$tmp"
}
trap _cleanup EXIT

pass() { echo "PASS: $*"; }
fail() {
    echo "FAIL: $*"
    fails=$((fails + 1))
}
check() {
    local what=$1
    shift
    if eval "$*"; then pass "$what"; else fail "$what"; fi
}
# check_lockstep_replay LOG WHAT: the lockstep run log LOG replays bit for bit (`hilgate
# replay`: the same gateway fed the recorded frames and calls; more than 1000 frames compared,
# all identical). WHAT names the run in the messages ("the vcan run"). A replay that fails to
# run ends the script.
check_lockstep_replay() {
    local log=$1 what=$2 rc=0
    if ! "$GW" replay "$log" --json >"$tmp/replay.json" 2>"$tmp/replay.err"; then
        echo "FAIL: the replay of $what differs or failed:"; cat "$tmp/replay.err"
        head -c 2000 "$tmp/replay.json"; exit 1
    fi
    python3 - "$tmp/replay.json" "$what" <<'PY' || rc=$?
import json, sys
r = json.load(open(sys.argv[1]))
c = r["comparison"]
ok = c["identical"] and r["pacing"] == "lockstep" and c["frames_compared"] > 1000
print(("PASS: " if ok else "FAIL: ")
      + f"replay of {sys.argv[2]}: {c['frames_compared']} frames, identical {c['identical']}")
sys.exit(0 if ok else 1)
PY
    check "$what's log replays bit for bit (above)" "[ $rc -eq 0 ]"
}
finish() {
    if [ "$fails" -eq 0 ]; then
        echo "$VCAN_TEST: PASS (all checks passed)"
        exit 0
    fi
    echo "$VCAN_TEST: FAIL ($fails check(s) failed)"
    exit 1
}
