#!/bin/sh
# hilgate bench latency against Debian's cyclictest (apt-get install rt-tests): same period,
# priority and count, interleaved in ROUNDS rounds (alternating which goes first) so that a
# change of the machine's load hits both alike; prints each round's p99 of both, their ratio,
# and the median ratio (docs/realtime.md). Needs root or the grants in docs/realtime.md.
# Usage: scripts/rt-latency-vs-cyclictest.sh [HILGATE_BINARY]
# (default target/release/hilgate). Knobs: ROUNDS (default 5), CYCLES per round (default
# 2000), PERIOD_US (default 1000), PRIO (default 80), OUT=DIR keeps the raw outputs
# (default a fresh temp dir).
set -eu
BIN=${1:-target/release/hilgate}
ROUNDS=${ROUNDS:-5} CYCLES=${CYCLES:-2000} PERIOD_US=${PERIOD_US:-1000} PRIO=${PRIO:-80}
OUT=${OUT:-$(mktemp -d /tmp/hilgate-latency-XXXXXX)}
mkdir -p "$OUT"
command -v cyclictest >/dev/null || { echo "cyclictest not installed (apt-get install rt-tests)" >&2; exit 2; }
[ -x "$BIN" ] || { echo "no hilgate binary at $BIN (cargo build --release)" >&2; exit 2; }
echo "rounds $ROUNDS x $CYCLES wake-ups every $PERIOD_US us at SCHED_FIFO $PRIO; $(uptime)"
hilgate() {
    "$BIN" bench latency --cycles "$CYCLES" --period-us "$PERIOD_US" --priority "$PRIO" --json \
        >"$OUT/hilgate-$1.json"
}
cyclic() {
    cyclictest -q -m -p "$PRIO" -i "$PERIOD_US" -l "$CYCLES" -h 10000 >"$OUT/cyclictest-$1.txt"
}
# p99 (us) of a cyclictest histogram, nearest rank.
c99() {
    awk '/^[0-9]/ { us[NR] = $1 + 0; c[NR] = $2 + 0; n += $2 }
        END { rank = 0.99 * n; if (rank > int(rank)) rank = int(rank) + 1
              acc = 0; for (j = 1; j <= NR; j++) if (j in c) { acc += c[j]; if (acc >= rank) { print us[j]; exit } } }' "$1"
}
h99() { python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["p99_us"])' "$1"; }
r=1
while [ "$r" -le "$ROUNDS" ]; do
    if [ $((r % 2)) = 1 ]; then hilgate "$r"; cyclic "$r"; else cyclic "$r"; hilgate "$r"; fi
    h=$(h99 "$OUT/hilgate-$r.json")
    c=$(c99 "$OUT/cyclictest-$r.txt")
    awk -v r="$r" -v h="$h" -v c="$c" 'BEGIN { printf "round %d: hilgate p99 %.1f us, cyclictest p99 %d us, ratio %.2f\n", r, h, c, (c > 0 ? h / c : 0) }' \
        | tee -a "$OUT/rounds.txt"
    r=$((r + 1))
done
awk '{ for (i = 1; i <= NF; i++) if ($i == "ratio") v[++n] = $(i + 1) }
     END { for (i = 1; i <= n; i++) for (j = i + 1; j <= n; j++) if (v[j] < v[i]) { t = v[i]; v[i] = v[j]; v[j] = t }
           printf "median ratio (hilgate p99 / cyclictest p99) over %d rounds: %.2f\n", n, v[int((n + 1) / 2)] }' "$OUT/rounds.txt"
echo "$(uptime); raw outputs in $OUT"
