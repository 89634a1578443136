#!/usr/bin/env python3
"""The EDS files in config/ are real EDS files that other CANopen tools read: python-canopen
imports both, and finds the objects and default PDO mappings the gateway and hil-sim rely on.
Exit 0 when every check passes, 1 otherwise (one line per failure)."""
import sys

import canopen

failures = []


def check(what, ok):
    print(("PASS: " if ok else "FAIL: ") + what)
    if not ok:
        failures.append(what)


drive = canopen.import_od("config/drive.eds", node_id=1)
for index in (0x1000, 0x1017, 0x1018, 0x1400, 0x1600, 0x1800, 0x1A00, 0x6040, 0x6041,
              0x6060, 0x6061, 0x6064, 0x606C, 0x6071, 0x6076, 0x6077, 0x60C2, 0x60FF, 0x6502):
    check(f"drive.eds has 0x{index:04X}", index in drive)
check("drive 0x1018:1 vendor 0x00000A1C", drive[0x1018][1].default == 0x00000A1C)
check("drive 0x6064 position actual is INTEGER32 and mappable",
      drive[0x6064].data_type == canopen.objectdictionary.INTEGER32 and drive[0x6064].pdo_mappable)
check("drive 0x60FF target velocity is INTEGER32", drive[0x60FF].data_type == canopen.objectdictionary.INTEGER32)
check("drive 0x1800:1 COB-ID resolves $NODEID", drive[0x1800][1].default & 0x7FF == 0x181)

vision = canopen.import_od("config/vision.eds", node_id=10)
for index in (0x1000, 0x1018, 0x1800, 0x1A00, 0x2000, 0x2001, 0x2002):
    check(f"vision.eds has 0x{index:04X}", index in vision)
check("vision pose y/z/beta are INTEGER32",
      all(vision[0x2000][s].data_type == canopen.objectdictionary.INTEGER32 for s in (1, 2, 3)))

print(f"{len(failures)} failed" if failures else "all checks passed")
sys.exit(1 if failures else 0)
