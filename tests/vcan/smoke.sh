#!/usr/bin/env bash
# tests/vcan/smoke.sh — the guest's kernel CAN path works end to end.
#
# Sends frames with cansend and reads them back with candump through the
# kernel's vcan0 (and checks vcan1 is a separate bus): a classic frame, an
# extended-id frame, a remote frame and a CAN FD frame. Run by
# scripts/test-all's vcan phase (exit 0 passes, 77 skips: no can-utils or no
# vcan0); by hand: hil-sim/vm/run -- bash tests/vcan/smoke.sh
set -euo pipefail

. tests/vcan/lib/common.bash
need_tool candump cansend
need_iface vcan0 vcan1
pids=()

# candump exits by itself: after N frames (-n) or 10 s of silence (-T).
candump -L -n 4 -T 10000 vcan0 >"$tmp/vcan0.log" &
pids+=($!)
candump -L vcan1 >"$tmp/vcan1.log" &
pids+=($!)
# Wait until both sockets are bound (they show in the kernel's receive list).
for _ in $(seq 50); do
    [ "$(grep -Ec '^ +vcan[01] ' /proc/net/can/rcvlist_all 2>/dev/null || true)" -ge 2 ] && break
    sleep 0.1
done

frames=(123#DEADBEEF 1ABCDEF0#0011223344556677 7FF#R 456##1000102030405060708090A0B0C0D0E0F)
for f in "${frames[@]}"; do cansend vcan0 "$f"; done
wait "${pids[0]}" || true

echo "vcan0 received:"
sed 's/^/  /' "$tmp/vcan0.log"
for f in "${frames[@]}"; do
    # CAN FD: candump may print more flag bits (FDF) than were given: ignore the flags digit
    # shellcheck disable=SC2034 # read by the check below (eval)
    re=$(printf '%s' "$f" | sed -E 's/##[0-9A-F]/##[0-9A-F]/')
    check "$f received on vcan0" 'grep -qE " vcan0 $re\$" "$tmp/vcan0.log"'
done
sleep 0.3 # vcan delivers synchronously; give a stray frame time anyway
kill "${pids[1]}" 2>/dev/null || true
wait "${pids[1]}" 2>/dev/null || true
check "vcan1 is a separate bus (it saw none of vcan0's frames)" '[ ! -s "$tmp/vcan1.log" ]'
if [ -s "$tmp/vcan1.log" ]; then cat "$tmp/vcan1.log"; fi
finish
