#!/usr/bin/env bash
# tests/vcan/doctor.sh — `hilgate doctor` in the guest, on vcan0:
#   1. without --allow-vcan: vcan0 fails as "a virtual CAN bus" naming --allow-vcan; exit 1;
#   2. with --allow-vcan: exists, is CAN, up and txqueuelen pass; bitrate, restart-ms and
#      controller state are skipped as what vcan cannot have; the JSON has exactly
#      {"checks": [{"name","status","detail","fix"}]};
#   3. a downed vcan1 fails "up" with `ip link set vcan1 up` as the fix;
#   4. --probe against `hil-sim --bus vcan0`: the five nodes found with the configured
#      identity; with a configuration expecting another product code for node 1, that node
#      fails naming both identities; no node was started (node 1's heartbeat: pre-operational).
# Run by scripts/test-all's vcan phase from the repo root (exit 0 passes, 77 skips).
# By hand: hil-sim/vm/run -- bash tests/vcan/doctor.sh
set -uo pipefail

. tests/vcan/lib/common.bash
need_bins "$SIM" "$GW"
need_iface "$IFACE" vcan1

# status NAME FILE: the status of check NAME in a doctor --json answer.
status() {
    python3 - "$1" "$2" <<'PY'
import json, sys
checks = json.load(open(sys.argv[2]))["checks"]
print(next((c["status"] for c in checks if c["name"] == sys.argv[1]), "absent"))
PY
}
field() {
    python3 - "$1" "$2" "$3" <<'PY'
import json, sys
checks = json.load(open(sys.argv[2]))["checks"]
print(next((c[sys.argv[3]] for c in checks if c["name"] == sys.argv[1]), ""))
PY
}

# --- 1. vcan refused without --allow-vcan ------------------------------------------------
"$GW" doctor --bus "$IFACE" --json >"$tmp/refused.json" 2>"$tmp/refused.err"
rc=$?
check "exit 1 without --allow-vcan (got $rc)" "[ $rc -eq 1 ]"
check "vcan0 is CAN fails without --allow-vcan" "[ \"\$(status 'vcan0 is CAN' $tmp/refused.json)\" = fail ]"
check "the fix names --allow-vcan" "field 'vcan0 is CAN' $tmp/refused.json fix | grep -q -- --allow-vcan"

# --- 2. vcan allowed ---------------------------------------------------------------------
"$GW" doctor --bus "$IFACE" --allow-vcan --json >"$tmp/allowed.json" 2>"$tmp/allowed.err"
rc=$?
echo "-- hilgate doctor --bus $IFACE --allow-vcan:"
"$GW" doctor --bus "$IFACE" --allow-vcan 2>&1 | sed 's/^/   /'
python3 - "$tmp/allowed.json" <<'PY' || fail "the JSON's shape"
import json, sys
v = json.load(open(sys.argv[1]))
assert list(v) == ["checks"], list(v)
for c in v["checks"]:
    assert sorted(c) == ["detail", "fix", "name", "status"], c
    assert c["status"] in ("pass", "warn", "fail", "skip"), c
print("PASS: the JSON is {\"checks\": [{name, status, detail, fix}]}")
PY
for what in exists "is CAN" up txqueuelen; do
    check "vcan0 $what passes" "[ \"\$(status 'vcan0 $what' $tmp/allowed.json)\" = pass ]"
done
for what in bitrate restart-ms "controller state"; do
    check "vcan0 $what is skipped" "[ \"\$(status 'vcan0 $what' $tmp/allowed.json)\" = skip ]"
    check "vcan0 $what says vcan has no controller" \
        "field 'vcan0 $what' $tmp/allowed.json detail | grep -q 'vcan has no controller'"
done
fails_json=$(python3 -c "import json,sys; print(sum(c['status']=='fail' for c in json.load(open(sys.argv[1]))['checks']))" "$tmp/allowed.json")
if [ "$fails_json" -eq 0 ]; then
    check "exit 0 with nothing failing (got $rc)" "[ $rc -eq 0 ]"
else
    check "exit 1 with $fails_json failing machine check(s) (got $rc)" "[ $rc -eq 1 ]"
fi

# --- 3. an interface that is down ----------------------------------------------------------
ip link set vcan1 down
"$GW" doctor --bus vcan1 --allow-vcan --json >"$tmp/down.json" 2>/dev/null
check "vcan1 up fails when it is down" "[ \"\$(status 'vcan1 up' $tmp/down.json)\" = fail ]"
check "the fix is ip link set vcan1 up" "[ \"\$(field 'vcan1 up' $tmp/down.json fix)\" = 'ip link set vcan1 up' ]"
ip link set vcan1 up

# --- 4. --probe against hil-sim ----------------------------------------------------------
"$SIM" --bus "$IFACE" --verbose 2>"$tmp/sim.log" &
sim_pid=$!
sleep 1
"$GW" doctor --bus "$IFACE" --allow-vcan --probe --json >"$tmp/probe.json" 2>"$tmp/probe.err"
for n in "1 (drive chain 1)" "2 (drive chain 2)" "3 (drive chain 3)" "4 (drive chain 4)" "10 (vision node)"; do
    check "probe: node $n found with its identity" "[ \"\$(status 'node $n' $tmp/probe.json)\" = pass ]"
done
sed 's/product_code = 0x00040201/product_code = 0x00040299/' config/default.toml >"$tmp/other.toml"
# Only node 1 expects the other product: put the original back for nodes 2-4.
python3 - "$tmp/other.toml" <<'PY'
import sys
p = sys.argv[1]
t = open(p).read()
first = t.index("product_code = 0x00040299")
t = t[:first + 1] + t[first + 1:].replace("product_code = 0x00040299", "product_code = 0x00040201")
open(p, "w").write(t)
PY
"$GW" doctor --bus "$IFACE" --allow-vcan --probe --json --config "$tmp/other.toml" \
    >"$tmp/other.json" 2>/dev/null
rc=$?
check "a product mismatch exits 1 (got $rc)" "[ $rc -eq 1 ]"
check "node 1 fails on its identity" "[ \"\$(status 'node 1 (drive chain 1)' $tmp/other.json)\" = fail ]"
check "the detail names both product codes" \
    "field 'node 1 (drive chain 1)' $tmp/other.json detail | grep -q '0x00040201.*0x00040299'"
check "node 2 still passes" "[ \"\$(status 'node 2 (drive chain 2)' $tmp/other.json)\" = pass ]"
# Nothing was enabled: node 1, made to send heartbeats, is still pre-operational.
"$GW" can sdo write --bus "$IFACE" 1 1017:00 100 --type u16 >/dev/null 2>&1
"$GW" can scan --bus "$IFACE" --no-probe --listen-ms 800 >"$tmp/scan.txt" 2>&1
sed 's/^/   /' "$tmp/scan.txt"
check "node 1 is still pre-operational after the probes" \
    "grep -Eq '^ +1 +PreOperational' $tmp/scan.txt"
kill -TERM "$sim_pid"; wait "$sim_pid"; sim_pid=
finish
