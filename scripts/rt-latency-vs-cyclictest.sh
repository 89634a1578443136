#!/bin/sh
# hilgate bench latency against Debian's cyclictest (apt-get install rt-tests), same period,
# priority and count, back to back in one run (docs/realtime.md). Needs root or the grants in
# docs/realtime.md. Usage: scripts/rt-latency-vs-cyclictest.sh [HILGATE_BINARY]
# (default target/release/hilgate); OUT=DIR keeps the raw outputs (default /tmp).
set -e
BIN=${1:-target/release/hilgate}
OUT=${OUT:-/tmp}
uptime
"$BIN" bench latency --cycles 10000 --period-us 1000 --priority 80 --json > "$OUT/hilgate.json"
cyclictest -m -p 80 -i 1000 -l 10000 -q -h 5000 > "$OUT/cyclictest.txt"
"$BIN" bench latency --cycles 10000 --period-us 1000 --priority 80 --primitive ppoll --json \
    > "$OUT/hilgate-ppoll.json"
uptime
for f in hilgate hilgate-ppoll; do
    printf '%s: ' "$f"
    tr ',' '\n' < "$OUT/$f.json" | grep -E '"(p50_us|p99_us|p999_us|max_us)"' | tr '\n' ' '
    echo
done
# cyclictest's 1 us histogram, nearest-rank percentiles.
awk '/^[0-9]/ { us[NR] = $1 + 0; c[NR] = $2 + 0; n += $2 }
     END { split("0.5 0.99 0.999", q, " ");
           for (i = 1; i <= 3; i++) { rank = q[i] * n; if (rank > int(rank)) rank = int(rank) + 1
             acc = 0; for (j = 1; j <= NR; j++) if (j in c) { acc += c[j]; if (acc >= rank) { printf "cyclictest p%s: %d us\n", q[i] * 100, us[j]; break } } } }' \
    "$OUT/cyclictest.txt"
grep "Max Latencies" "$OUT/cyclictest.txt"
