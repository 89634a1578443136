#!/usr/bin/env python3
"""tests/vcan/lib/two_buses_config.py: config/default.toml on two buses, for the vcan scripts.

  two_buses_config.py IN OUT CONSUMER_TIMEOUT_MS

Writes IN with two [[canopen.bus]] (`a` on vcan0: drives 1, 2; `b` on vcan1: drives 3, 4 and
the vision node) and `heartbeat_consumer_timeout_ms = CONSUMER_TIMEOUT_MS` to OUT. Heartbeats
supervise wall-clock time, and a TCG guest stalls for longer than the default 300 ms.
Standard library only.
"""

import sys


def main():
    src, dst, consumer_ms = sys.argv[1], sys.argv[2], int(sys.argv[3])
    t = open(src).read()
    buses = ('[[canopen.bus]]\nname = "a"\ninterface = "vcan0"\nbitrate_bps = 1000000\n\n'
             '[[canopen.bus]]\nname = "b"\ninterface = "vcan1"\nbitrate_bps = 1000000\n\n')
    first = '\n[[canopen.drive]]\nchain = 1\n'
    assert first in t
    t = t.replace(first, '\n' + buses + first[1:], 1)
    for n, bus in ((1, 'a'), (2, 'a'), (3, 'b'), (4, 'b')):
        line = f'chain = {n}\nnode_id = {n}\n'
        assert line in t
        t = t.replace(line, f'{line}bus = "{bus}"\n', 1)
    vision = '[canopen.vision]\nnode_id = 10\n'
    assert vision in t
    t = t.replace(vision, vision + 'bus = "b"\n', 1)
    key = 'heartbeat_consumer_timeout_ms ='
    lines = [f'{key} {consumer_ms}' if l.startswith(key) else l for l in t.split('\n')]
    open(dst, 'w').write('\n'.join(lines))


if __name__ == '__main__':
    main()
