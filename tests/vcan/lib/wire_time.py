#!/usr/bin/env python3
"""tests/vcan/lib/wire_time.py: the time from frame A to frame B in a candump -L log.

Sourced by no one: the tests/vcan/faults_*.sh scripts run it (python3, standard library
only). Frames are matched as `ID#DATA` (upper-case hex, as candump -L writes them) against
Python regular expressions, e.g. '^702#' (node 2's heartbeat), '^08[1-4]#3081' (an EMCY
0x8130 of a drive), '^20[1-4]#0200' (an RPDO whose controlword is quick stop 0x0002).

  wire_time.py LOG --fault NAME (--from RE [--from-last] | --from-sync-without RE)
               --to RE [--after RE [--after-count N]] [--after-time T] [--max-ms MS]

--after RE / --after-count N  search only after the N-th frame matching RE (default 1): the
                              point the run is in motion.
--after-time T                and only from the stamp T on (s since the epoch, as candump's;
                              e.g. `date +%s.%N` when a signal was sent).
--from RE                     A: the first frame matching RE (after that point);
--from-last                   A: the last frame matching RE in the whole log (the last
                              heartbeat before a silence that never ends);
--from-sync-without RE        A: the first SYNC (080#) after which no frame matching RE
                              comes before the next SYNC (the first cycle that lost it).
--to RE                       B: the first frame matching RE after A.
--max-ms MS                   fail (exit 1) when B is more than MS after A.

Prints one line `MEASURED fault=NAME sync_periods=N ms=X from=ID#DATA to=ID#DATA`, where N
counts the SYNCs on the wire after A up to B (SYNC A itself not counted, a SYNC B counted),
and ms is B's stamp minus A's. Exit 1 (with a FAIL: line) when A or B is not in the log.
"""

import argparse
import re
import sys


def frames(path):
    out = []
    with open(path, encoding="ascii", errors="replace") as f:
        for line in f:
            parts = line.split()
            if len(parts) < 3 or not parts[0].startswith("("):
                continue
            try:
                t = float(parts[0].strip("()"))
            except ValueError:
                continue
            out.append((t, parts[2].upper()))
    return out


def is_sync(frame):
    return frame.startswith("080#")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("log")
    p.add_argument("--fault", required=True)
    p.add_argument("--after")
    p.add_argument("--after-count", type=int, default=1)
    p.add_argument("--after-time", type=float)
    p.add_argument("--from", dest="from_re")
    p.add_argument("--from-last", action="store_true")
    p.add_argument("--from-sync-without")
    p.add_argument("--to", required=True)
    p.add_argument("--max-ms", type=float)
    a = p.parse_args()

    fs = frames(a.log)
    start = 0
    if a.after:
        rx, seen = re.compile(a.after), 0
        for i, (_, fr) in enumerate(fs):
            if rx.search(fr):
                seen += 1
                if seen == a.after_count:
                    start = i + 1
                    break
        else:
            print(f"FAIL: {a.fault}: {a.after} seen {seen} times, not {a.after_count}")
            return 1

    if a.after_time is not None:
        start = next((i for i in range(start, len(fs)) if fs[i][0] >= a.after_time), len(fs))

    ia = None
    if a.from_sync_without:
        rx = re.compile(a.from_sync_without)
        syncs = [i for i in range(start, len(fs)) if is_sync(fs[i][1])]
        for i, j in zip(syncs, syncs[1:] + [len(fs)]):
            if not any(rx.search(fs[k][1]) for k in range(i + 1, j)):
                ia = i
                break
        what = f"a SYNC without {a.from_sync_without}"
    elif a.from_re:
        rx = re.compile(a.from_re)
        hits = [i for i in range(start, len(fs)) if rx.search(fs[i][1])]
        if hits:
            ia = hits[-1] if a.from_last else hits[0]
        what = a.from_re
    else:
        p.error("--from or --from-sync-without is required")
    if ia is None:
        print(f"FAIL: {a.fault}: no frame A ({what}) in {a.log}")
        return 1

    rx = re.compile(a.to)
    ib = next((i for i in range(ia + 1, len(fs)) if rx.search(fs[i][1])), None)
    if ib is None:
        print(f"FAIL: {a.fault}: no frame B ({a.to}) after A ({fs[ia][1]}) in {a.log}")
        return 1

    syncs = sum(1 for i in range(ia + 1, ib + 1) if is_sync(fs[i][1]))
    ms = (fs[ib][0] - fs[ia][0]) * 1000.0
    print(f"MEASURED fault={a.fault} sync_periods={syncs} ms={ms:.1f} "
          f"from={fs[ia][1]} to={fs[ib][1]}")
    if a.max_ms is not None and ms > a.max_ms:
        print(f"FAIL: {a.fault}: {ms:.1f} ms from A to B, more than {a.max_ms} ms")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
