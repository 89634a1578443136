#!/bin/sh
# One run: hilgate bench latency then cyclictest, same period and priority, back to back.
set -e
BIN=${1:-target/release/hilgate}
uptime
$BIN bench latency --cycles 10000 --period-us 1000 --priority 80 --json > ${OUT:-/tmp}/hilgate.json
cyclictest -m -p 80 -i 1000 -l 10000 -q -h 5000 > ${OUT:-/tmp}/cyclictest.txt
$BIN bench latency --cycles 10000 --period-us 1000 --priority 80 --primitive ppoll --json > ${OUT:-/tmp}/hilgate-ppoll.json
uptime
