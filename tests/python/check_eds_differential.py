#!/usr/bin/env python3
"""Differential test of hilgate's EDS parser against python-canopen's import_od.

For each shipped EDS file (config/*.eds), every object and sub-object as the Rust parser reads
it (the example `eds_dump FILE NODE` of hilgate-canopen, JSON) is compared with what
`canopen.import_od(FILE, node_id=NODE)` (python-canopen 2.4.1) reads: index, sub-index, object
and sub-object names, object type, data type, access type, default value ($NODEID resolved),
PDO mappable, low and high limits. Each difference is printed as `index:sub field rust python`.

The known deviations of the two readers are listed in DEVIATIONS below and in docs/canopen.md
("EDS files"); each is applied explicitly and reported, none silently. Exit 0 when nothing
else differs, 1 otherwise.

Run from the repository root: python3 tests/python/check_eds_differential.py [FILE ...]
"""
import glob
import json
import math
import os
import struct
import subprocess
import sys

import canopen
from canopen.objectdictionary import ODArray, ODRecord, ODVariable, datatypes

# The node ID each file is loaded for ($NODEID in defaults); files not listed use 1.
NODE_IDS = {"config/drive.eds": 1, "config/vision.eds": 10}

REAL_TYPES = (datatypes.REAL32, datatypes.REAL64)
BYTES_TYPES = (datatypes.OCTET_STRING, datatypes.DOMAIN)

# Known deviations of the two readers (name: what it is and how it is compared), also in
# docs/canopen.md. Each one that applies to a file is printed as "deviation NAME"; any other
# difference fails the check.
DEVIATIONS = {
    "dummy-objects": (
        "python-canopen turns each [DummyUsage] DummyNNNN=1 into an object at index N; "
        "hilgate records it as a flag (ObjectDictionary::dummy_supported), not an object: "
        "compared as flags instead"
    ),
    "octal": (
        "CiA 306 4.5.2 reads an integer with a leading 0 as octal (DefaultValue=012 is 10); "
        "python-canopen's int(text, 0) refuses it and leaves the default unset: accepted when "
        "python has no default and the Rust value is the raw text read as octal"
    ),
}


def octal_default(raw, rust_value):
    """The "octal" deviation: `raw` is an octal literal and Rust read it as such."""
    text = (raw or "").strip()
    return (len(text) > 1 and text[0] == "0" and text[1:].isdigit() and "8" not in text
            and "9" not in text and rust_value == int(text, 8))


_EDS_DUMP = []


def eds_dump_exe():
    """The eds_dump example, built once with the workspace's features (`--workspace`, as
    `cargo test --workspace` builds it, so after that nothing is rebuilt; `-p
    hilgate-canopen` resolves features for that package alone and rebuilt it and its
    dependencies)."""
    if not _EDS_DUMP:
        cmd = ["cargo", "build", "--quiet", "--workspace", "--example", "eds_dump",
               "--message-format=json"]
        out = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True).stdout
        for line in out.splitlines():
            msg = json.loads(line)
            if msg.get("reason") == "compiler-artifact" and msg.get("executable") \
                    and msg["target"]["name"] == "eds_dump":
                _EDS_DUMP.append(msg["executable"])
        if not _EDS_DUMP:
            raise SystemExit("cargo built no eds_dump example: " + " ".join(cmd))
    return _EDS_DUMP[0]


def rust_dump(path, node):
    cmd = [eds_dump_exe(), path, str(node)]
    out = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True).stdout
    return json.loads(out)


def python_entries(od):
    """(index, sub) -> fields, plus the dummy codes, from a python-canopen dictionary."""
    entries, dummies = {}, []
    for obj in od.values():
        if isinstance(obj, ODVariable):
            if 1 <= obj.index <= 7 and obj.name == f"Dummy{obj.index:04d}":
                dummies.append(obj.index)
                continue
            entries[(obj.index, 0)] = fields(obj, obj.name, 7)
        else:
            kind = 8 if isinstance(obj, ODArray) else 9
            for sub in obj.subindices:
                entries[(obj.index, sub)] = fields(obj.subindices[sub], obj.name, kind)
    return entries, sorted(dummies)


def fields(var, object_name, object_type):
    default = getattr(var, "default", None)
    return {
        "object_name": object_name,
        "name": var.name,
        "object_type": object_type,
        "data_type": var.data_type,
        "access": var.access_type,
        "default": default,
        "default_raw": getattr(var, "default_raw", None),
        "pdo_mappable": bool(var.pdo_mappable),
        "low": var.min,
        "high": var.max,
    }


def same(field, data_type, rust, py):
    if field in ("default", "low", "high") and rust is not None and py is not None:
        if data_type in REAL_TYPES:
            if data_type == datatypes.REAL32:
                py = struct.unpack("<f", struct.pack("<f", py))[0]
            return rust == py or (math.isnan(rust) and math.isnan(py))
        if data_type in BYTES_TYPES:
            return isinstance(rust, dict) and bytes.fromhex(rust["hex"]) == py
    return rust == py


def compare(path, node):
    rust = rust_dump(path, node)
    py_od = canopen.import_od(path, node_id=node)
    py, py_dummies = python_entries(py_od)
    diffs, notes = [], []
    if rust["dummies"] != py_dummies:
        diffs.append(("-", "dummies", rust["dummies"], py_dummies))
    elif py_dummies:
        notes.append(f"deviation dummy-objects: {DEVIATIONS['dummy-objects']} "
                     f"(codes {py_dummies})")
    rs = {(e["index"], e["sub"]): e for e in rust["objects"]}
    for key in sorted(set(rs) | set(py)):
        where = f"0x{key[0]:04X}:{key[1]}"
        r, p = rs.get(key), py.get(key)
        if r is None or p is None:
            diffs.append((where, "present", r is not None, p is not None))
            continue
        for field in ("object_name", "name", "object_type", "data_type", "access", "default",
                      "pdo_mappable", "low", "high"):
            if same(field, p["data_type"], r[field], p[field]):
                continue
            if field == "default" and p[field] is None and octal_default(p["default_raw"], r[field]):
                notes.append(f"deviation octal at {where}: {p['default_raw']} read as {r[field]}")
                continue
            diffs.append((where, field, r[field], p[field]))
    return len(rs), diffs, notes


def main(argv):
    paths = argv or sorted(glob.glob("config/*.eds"))
    if not paths:
        print("no EDS files (run from the repository root)")
        return 1
    print(f"python-canopen {canopen.__version__}")
    failed = 0
    for path in paths:
        node = NODE_IDS.get(path, 1)
        count, diffs, notes = compare(path, node)
        for n in notes:
            print(f"{path}: {n}")
        for where, field, r, p in diffs:
            print(f"{path}: DIFF {where} {field}: rust {r!r}, python {p!r}")
        status = "FAIL" if diffs else "PASS"
        print(f"{status}: {path} (node {node}): {count} sub-objects, {len(diffs)} differences")
        failed += bool(diffs)
    return 1 if failed else 0


if __name__ == "__main__":
    os.chdir(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
    sys.exit(main(sys.argv[1:]))
