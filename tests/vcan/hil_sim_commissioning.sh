#!/usr/bin/env bash
# tests/vcan/hil_sim_commissioning.sh — hil-sim on vcan0 looks like the real network to the
# gateway's commissioning tools.
#
# Starts `hil-sim --bus vcan0` in the background, then with `hilgate can`:
#   1. dump: the boot-up messages of nodes 1, 2, 3, 4 and 10;
#   2. scan: lists nodes 1, 2, 3, 4 and 10;
#   3. sdo read 1018:01 / 1018:02 of every node: vendor 0x00000A1C, product codes
#      0x00040201 (drives) and 0x00050001 (vision);
#   4. a TPDO2 reconfiguration of drive 1 by SDO in the CiA 301 order, after a write in the
#      wrong order that the drive refuses with 0x08000022 (the abort text is printed);
#   5. heartbeat time by SDO, NMT start, SYNCs (cansend): dump shows decoded heartbeats
#      (operational) and the TPDOs;
#   6. SIGTERM: hil-sim stops cleanly (exit 0).
# Run by scripts/test-all's vcan phase from the repo root (exit 0 passes, 77 skips: no
# vcan0 or no can-utils); binaries come prebuilt from the host (target/debug, or
# $HILGATE_BIN_DIR). By hand: hil-sim/vm/run -- bash tests/vcan/hil_sim_commissioning.sh
set -uo pipefail

. tests/vcan/lib/common.bash
need_bins "$SIM" "$GW"
need_iface "$IFACE"
need_tool cansend
sim_pid=

# Wait until N more sockets are bound on the interface (the kernel's receive list).
sockets() {
    local c
    c=$(grep -Ec "^ +$IFACE " /proc/net/can/rcvlist_all 2>/dev/null) || true
    echo "${c:-0}"
}
wait_sockets() {
    local want=$1 i
    for i in $(seq 100); do
        [ "$(sockets)" -ge "$want" ] && return 0
        sleep 0.1
    done
    return 1
}

# --- 1. boot-up -------------------------------------------------------------------------
base=$(sockets)
"$GW" can dump --bus $IFACE --duration-ms 6000 >"$tmp/boot.log" 2>&1 &
dump_pid=$!
wait_sockets $((base + 1)) || fail "can dump did not open $IFACE"
"$SIM" --bus $IFACE --verbose 2>"$tmp/sim.log" &
sim_pid=$!
wait "$dump_pid"
echo "-- boot (can dump):"
sed 's/^/   /' "$tmp/boot.log"
if ! kill -0 "$sim_pid" 2>/dev/null; then
    echo "FAIL: hil-sim exited at start:"
    cat "$tmp/sim.log"
    exit 1
fi
for n in 1 2 3 4 10; do
    if grep -q "heartbeat node $n BootUp" "$tmp/boot.log"; then
        pass "boot-up of node $n"
    else
        fail "no boot-up of node $n in the dump"
    fi
done

# --- 2. scan ----------------------------------------------------------------------------
echo "-- hilgate can scan --bus $IFACE"
"$GW" can scan --bus $IFACE >"$tmp/scan.log" 2>&1
rc=$?
sed 's/^/   /' "$tmp/scan.log"
[ $rc = 0 ] || fail "can scan exited $rc"
for n in 1 2 3 4 10; do
    if grep -Eq "^ *$n  " "$tmp/scan.log"; then
        pass "scan lists node $n"
    else
        fail "scan does not list node $n"
    fi
done

# --- 3. identity ------------------------------------------------------------------------
sdo_read() { "$GW" can sdo read --bus $IFACE --timeout-ms 2000 "$@" 2>&1; }
sdo_write() { "$GW" can sdo write --bus $IFACE --timeout-ms 2000 "$@" 2>&1; }
for n in 1 2 3 4 10; do
    product=0x00040201
    [ $n = 10 ] && product=0x00050001
    out=$(sdo_read $n 1018:01 --type u32)
    echo "   node $n: $out"
    case $out in *"(0x00000A1C)"*) pass "node $n vendor 0x00000A1C" ;; *) fail "node $n vendor: $out" ;; esac
    out=$(sdo_read $n 1018:02 --type u32)
    echo "   node $n: $out"
    case $out in *"(${product})"*) pass "node $n product $product" ;; *) fail "node $n product: $out (want $product)" ;; esac
done

# --- 4. PDO reconfiguration -------------------------------------------------------------
echo "-- TPDO2 of drive 1: the wrong order first"
out=$(sdo_write 1 1A01:00 0 --type u8)
rc=$?
echo "   1A01:00 <- 0 while TPDO2 is valid: exit $rc: $out"
if [ $rc != 0 ] && [[ $out == *0x08000022* ]]; then
    pass "mapping write while the PDO is valid refused: $out"
else
    fail "mapping write while the PDO is valid was not refused with 0x08000022"
fi
echo "-- TPDO2 of drive 1: the CiA 301 order"
ok=1
for step in "1801:01 0x80000281 u32" "1A01:00 0 u8" "1A01:01 0x606C0020 u32" \
    "1A01:02 0x60770010 u32" "1A01:03 0x60410010 u32" "1A01:00 3 u8" "1801:01 0x00000281 u32"; do
    set -- $step
    out=$(sdo_write 1 "$1" "$2" --type "$3")
    rc=$?
    echo "   $1 <- $2: $out"
    [ $rc = 0 ] || ok=0
done
out=$(sdo_read 1 1A01:00 --type u8)
echo "   $out"
if [ $ok = 1 ] && [[ $out == *"3 (0x03)"* ]]; then
    pass "TPDO2 of drive 1 reconfigured (3 objects)"
else
    fail "TPDO2 reconfiguration: $out"
fi

# --- 5. NMT start, heartbeats, PDOs -----------------------------------------------------
for n in 1 2 3 4 10; do
    sdo_write $n 1017:00 200 --type u16 >/dev/null || fail "1017 of node $n"
done
out=$("$GW" can nmt --bus $IFACE start all 2>&1)
rc=$?
echo "-- $out"
[ $rc = 0 ] || fail "can nmt start all exited $rc"
base=$(sockets)
"$GW" can dump --bus $IFACE --count 60 --duration-ms 8000 >"$tmp/run.log" 2>&1 &
dump_pid=$!
wait_sockets $((base + 1)) || fail "can dump did not open $IFACE"
for _ in $(seq 30); do
    cansend $IFACE 080#
    sleep 0.05
done
wait "$dump_pid"
echo "-- hilgate can dump --count 60 (SYNCs from cansend):"
sed 's/^/   /' "$tmp/run.log"
if grep -Eq "heartbeat node (1|2|3|4|10) Operational" "$tmp/run.log"; then
    pass "decoded operational heartbeats"
else
    fail "no operational heartbeat in the dump"
fi
if grep -q "TPDO1 node 2 statusword=" "$tmp/run.log"; then
    pass "decoded TPDO1 of drive 2"
else
    fail "no decoded TPDO1 in the dump"
fi
if grep -q "SYNC" "$tmp/run.log"; then pass "SYNC decoded"; else fail "no SYNC in the dump"; fi

# --- 6. stop ----------------------------------------------------------------------------
kill -TERM "$sim_pid"
wait "$sim_pid"
rc=$?
sim_pid=
echo "-- hil-sim (stderr):"
sed 's/^/   /' "$tmp/sim.log"
if [ $rc = 0 ]; then pass "hil-sim stopped cleanly on SIGTERM"; else fail "hil-sim exited $rc on SIGTERM"; fi

finish
