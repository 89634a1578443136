#!/usr/bin/env bash
# tests/vcan/candump_view.sh — candump's view of the bus matches what the gateway's SocketCAN
# shell sent, byte for byte, and `hilgate can dump` decodes what another tool (cansend) sent.
#
# 1. candump -L records vcan0 while `hilgate can nmt` sends NMT start / pre-operational /
#    reset-comm and `hilgate can sdo read` sends an SDO upload request to an absent node
#    (it times out, exit 1, after its retries): the log must hold exactly those frames, in
#    order (NMT 000#0100, 000#8005, 000#8200; then the SDO upload request 605#40181001...,
#    the client's abort on its timeout 605#80181001 00000405 (0x05040000, SDO protocol timed
#    out), the one retry, and its abort).
# 2. `hilgate can dump --count 3` decodes a SYNC, a heartbeat and an EMCY sent by cansend.
# Run by scripts/test-all's vcan phase (exit 0 passes, 77 skips).
set -uo pipefail

. tests/vcan/lib/common.bash
need_bins "$GW"
need_iface "$IFACE"
need_tool candump cansend

candump -L "$IFACE" >"$tmp/bus.log" &
wait_listening $!
"$GW" can nmt --bus "$IFACE" start all >/dev/null
"$GW" can nmt --bus "$IFACE" preop 5 >/dev/null
"$GW" can nmt --bus "$IFACE" reset-comm all >/dev/null
"$GW" can sdo read --bus "$IFACE" 5 1018:01 --timeout-ms 100 >"$tmp/sdo.out" 2>"$tmp/sdo.err"
# shellcheck disable=SC2034 # read by the check below (eval)
sdo_rc=$?
sleep 0.3
kill %1 2>/dev/null
wait 2>/dev/null
frames=$(awk '{print $3}' "$tmp/bus.log" | tr '\n' ' ')
echo "candump saw: $frames"
check "candump shows exactly the frames sent, in order" \
    '[ "$frames" = "000#0100 000#8005 000#8200 605#4018100100000000 605#8018100100000405 605#4018100100000000 605#8018100100000405 " ]'
check "the SDO read of an absent node fails with exit 1 and says it timed out" \
    '[ $sdo_rc -eq 1 ] && grep -q "timed out" "$tmp/sdo.err"'
check "stamps are in order" 'awk "{gsub(/[()]/,\"\",\$1); if (\$1 < last) bad=1; last=\$1} END {exit bad}" "$tmp/bus.log"'

"$GW" can dump --bus "$IFACE" --count 3 --duration-ms 5000 >"$tmp/dump.out" &
dump=$!
# Send only once `can dump` listens (a loaded TCG guest can take seconds to start it).
wait_listening $dump
cansend "$IFACE" 080#
cansend "$IFACE" 701#05
cansend "$IFACE" 081#1023010000000000
wait $dump
cat "$tmp/dump.out"
check "dump decodes SYNC" 'grep -q "080#  *SYNC" "$tmp/dump.out"'
check "dump decodes the heartbeat" 'grep -q "heartbeat node 1 Operational" "$tmp/dump.out"'
check "dump decodes the EMCY with its text" 'grep -qi "EMCY node 1 0x2310" "$tmp/dump.out"'
finish
