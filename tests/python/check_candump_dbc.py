#!/usr/bin/env python3
"""The DBC against a real bus log and the same run's MCAP.

Usage: python3 tests/python/check_candump_dbc.py BUS.log RUN.mcap [--dbc dbc/hilgate.dbc]
                                                 [--hilgate target/debug/hilgate]

BUS.log is `candump -L` of the bus during one run of `hilgate run --bus IFACE --lockstep`
against `hil-sim --bus IFACE` (tests/vcan/lockstep_two_process.sh makes it in the vcan
guest); RUN.mcap is that run's log (docs/mcap.md). python `cantools` decodes the bus log with
the DBC, and the decoded physical values are compared with what the MCAP says:

  1. every frame of the log is a message of the DBC, with the DBC's length, and decodes
     (unknown IDs fail, but for those in ALLOWED_UNKNOWN, each with its reason); SYNC, NMT
     and heartbeats are there, NMT commands and heartbeat states are values the DBC names,
     and so are the drives' statusword states, controlword commands and EMCY error codes
     (the DBC's value tables: cantools decodes a heartbeat 0x05 as "operational", a
     statusword 0x0237 as "operation enabled", checked on fixed frames first);
  2. /can/frames equals the log: the frames the DBC says the Gateway sends, in order, are
     exactly the MCAP's `tx` frames; the MCAP's `rx` frames are one unbroken stretch of the
     other frames of the log (the gateway hears everything from opening its socket to
     closing it); the log queue dropped nothing;
  3. per cycle (the frames after the n-th SYNC belong to the cycle whose /cycle `cycle` is
     n; /chain/N and /pose/measured join /cycle on t_us), for every motion cycle and chain:
     - the RPDO's target (velocity rad/s, torque N m by the DBC's scaling) equals /chain/N
       `target` in drive units converted with the run's configuration (increments per
       revolution, rated torque); its controlword is 0x000F, named "enable operation";
     - the TPDO's position actual (rad by the DBC) plus the motor angle at the home pose
       (`hilgate kinematics ik` of the configured home pose) equals /chain/N `theta_rad`;
       its statusword's state is named "operation enabled";
     - the vision node's y, z (mm) and beta (deg) in effect when the cycle was computed
       equal /pose/measured, which has a record exactly in the cycle a measurement first
       took effect in (one per usable vision frame: status 0x2001 valid and not occluded).

Needs `cantools` and `mcap` (target/venv from .ci/run). Exit 0 if every check passes, 1
otherwise (each failure printed), 2 for unreadable input.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import tomllib

import cantools
from mcap.reader import make_reader

# IDs the log may hold that the DBC does not describe, each with its reason. None so far:
# every frame of a run is described.
ALLOWED_UNKNOWN = {}

SYNC_ID = 0x080
MAX_REPORTED = 10


# Signals with a value table, by message kind (the name after the node's prefix).
NAMED = {
    "NMT": ("command",),
    "Heartbeat": ("state",),
    "TPDO1": ("state",),
    "RPDO1": ("command",),
    "EMCY": ("error_code",),
}

# Fixed frames and the names cantools must decode them to: (id, data, signal, name).
FIXED_NAMES = [
    (0x701, b"\x05", "state", "operational"),
    (0x77F, b"\x7f", "state", "pre-operational"),
    (0x000, b"\x01\x00", "command", "start"),
    (0x181, bytes([0x37, 0x02, 0, 0, 0, 0]), "state", "operation enabled"),
    (0x181, bytes([0x50, 0x02, 0, 0, 0, 0]), "state", "switch on disabled"),
    (0x181, bytes([0x18, 0x02, 0, 0, 0, 0]), "state", "fault"),
    (0x201, bytes([0x0F, 0, 0, 0, 0, 0]), "command", "enable operation"),
    (0x201, bytes([0x06, 0, 0, 0, 0, 0]), "command", "shutdown"),
    (0x081, bytes([0x10, 0x32, 0x04, 0, 0, 0, 0, 0]), "error_code", "DC link over-voltage"),
    (0x081, bytes([0x11, 0x86, 0x80, 0, 0, 0, 0, 0]), "error_code", "following error"),
]


def check_names(db):
    """Every fixed frame decodes, with choices, to its name."""
    bad = []
    for fid, data, sig, want in FIXED_NAMES:
        got = db.decode_message(fid, data, decode_choices=True).get(sig)
        if str(got) != want:
            bad.append(f"0x{fid:03X} {data.hex()}: {sig} = {got!r}, not {want!r}")
    return bad


class Check:
    def __init__(self):
        self.failures = 0
        self.passes = 0

    def expect(self, name, bad, detail=""):
        """`bad`: a list of failing examples (empty: pass)."""
        if bad:
            self.failures += 1
            print(f"FAIL: {name}: {len(bad)} bad{': ' + detail if detail else ''}")
            for b in bad[:MAX_REPORTED]:
                print(f"    {b}")
        else:
            self.passes += 1
            print(f"PASS: {name}{' (' + detail + ')' if detail else ''}")


def parse_candump(path):
    frames = []
    with open(path) as f:
        for no, line in enumerate(f, 1):
            line = line.strip()
            if not line or line.startswith("DROPCOUNT"):
                continue
            parts = line.split()
            if len(parts) < 3 or "#" not in parts[2]:
                raise ValueError(f"{path}:{no}: not a candump -L line: {line!r}")
            ident, _, data = parts[2].partition("#")
            if data.startswith("R") or data.startswith("#"):
                raise ValueError(f"{path}:{no}: remote or CAN FD frame: {line!r}")
            frames.append(
                {
                    "line": no,
                    "id": int(ident, 16),
                    "extended": len(ident) == 8,
                    "data": bytes.fromhex(data.replace(".", "")),
                }
            )
    return frames


def read_mcap(path):
    topics = {}
    meta = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for m in reader.iter_metadata():
            meta[m.name] = dict(m.metadata)
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            topics.setdefault(channel.topic, []).append(json.loads(message.data))
    return topics, meta


def home_motor_rad(hilgate, config_toml):
    cfg = tomllib.loads(config_toml)
    g = cfg["geometry"]
    pose = f"{g['home_y_mm']},{g['home_z_mm']},{g['home_beta_deg']}"
    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as t:
        t.write(config_toml)
    try:
        out = subprocess.run(
            [hilgate, "kinematics", "ik", "--config", t.name, "--pose", pose, "--json"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    finally:
        os.unlink(t.name)
    return json.loads(out)["motor_rad"], cfg


def close(a, b, rel=1e-9, abs_=1e-9):
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bus_log")
    ap.add_argument("mcap")
    here = os.path.dirname(os.path.abspath(__file__))
    repo = os.path.dirname(os.path.dirname(here))
    ap.add_argument("--dbc", default=os.path.join(repo, "dbc", "hilgate.dbc"))
    default_bin = os.path.join(os.environ.get("HILGATE_BIN_DIR", "target/debug"), "hilgate")
    ap.add_argument("--hilgate", default=default_bin)
    a = ap.parse_args()
    try:
        db = cantools.database.load_file(a.dbc)
        log = parse_candump(a.bus_log)
        topics, meta = read_mcap(a.mcap)
        home, cfg = home_motor_rad(a.hilgate, meta["config"]["toml"])
    except (OSError, ValueError, KeyError, subprocess.CalledProcessError) as e:
        print(f"check_candump_dbc: cannot read the input: {e}")
        return 2
    c = Check()
    print(f"bus log {a.bus_log}: {len(log)} frames; MCAP {a.mcap}; DBC {a.dbc}")

    # 0. The value tables decode to names (fixed frames of drive 1 and the gateway).
    c.expect("the DBC's value tables name fixed frames", check_names(db))

    # 1. Every frame is described and decodes.
    unknown, bad_len, bad_decode, allowed = [], [], [], 0
    counts = {}
    for fr in log:
        fr["msg"] = None
        try:
            msg = db.get_message_by_frame_id(fr["id"])
        except KeyError:
            if fr["id"] in ALLOWED_UNKNOWN:
                allowed += 1
            else:
                unknown.append(f"line {fr['line']}: id 0x{fr['id']:03X}")
            continue
        if msg.is_extended_frame != fr["extended"]:
            unknown.append(f"line {fr['line']}: id 0x{fr['id']:X}: 11/29-bit mismatch")
            continue
        if len(fr["data"]) != msg.length:
            bad_len.append(
                f"line {fr['line']}: {msg.name} has {len(fr['data'])} bytes, DBC {msg.length}"
            )
            continue
        try:
            fr["sig"] = db.decode_message(fr["id"], fr["data"], decode_choices=False)
            fr["sig"]["named"] = db.decode_message(fr["id"], fr["data"], decode_choices=True)
            fr["sig"]["word"] = int.from_bytes(fr["data"][0:2], "little") if fr["data"] else 0
        except Exception as e:  # cantools raises several types for undecodable data
            bad_decode.append(f"line {fr['line']}: {msg.name}: {e}")
            continue
        fr["msg"] = msg
        counts[msg.name] = counts.get(msg.name, 0) + 1
    c.expect("every frame's ID is a message of the DBC", unknown, f"{allowed} allowed unknown")
    c.expect("every frame has its message's DBC length", bad_len)
    c.expect("every frame decodes with cantools", bad_decode, f"{len(counts)} message kinds")
    for name in ("SYNC", "NMT", "Gateway_Heartbeat"):
        c.expect(f"{name} frames are in the log", [] if counts.get(name) else ["none"])
    hb = [m.name for m in db.messages if m.name.endswith("_Heartbeat")]
    c.expect("every node's heartbeat is in the log", [n for n in hb if not counts.get(n)])
    named = []
    for fr in log:
        m = fr["msg"]
        if m is None:
            continue
        kind = "NMT" if m.name == "NMT" else m.name.split("_", 1)[-1]
        for sig in NAMED.get(kind, ()):
            if sig not in fr["sig"]:  # the vision node's TPDO1 has no statusword
                continue
            choices = m.get_signal_by_name(sig).choices or {}
            if int(fr["sig"][sig]) not in choices:
                named.append(f"line {fr['line']}: {m.name}.{sig} = {fr['sig'][sig]}")
    c.expect(
        "NMT commands, heartbeat and CiA 402 states, controlword commands and EMCY codes "
        "are values the DBC names",
        named,
    )

    # 2. /can/frames against the log.
    stats = meta.get("run_stats", {})
    c.expect(
        "the run log is finished and dropped nothing",
        [] if stats.get("queue_dropped") == "0" else [f"run_stats {stats}"],
    )
    mframes = topics.get("/can/frames", [])
    key = lambda f: (f["id"], bytes(f["data"]))  # noqa: E731
    gw_sent = [fr for fr in log if fr["msg"] is not None and fr["msg"].senders == ["Gateway"]]
    others = [fr for fr in log if not (fr["msg"] is not None and fr["msg"].senders == ["Gateway"])]
    mtx = [key(f) for f in mframes if f["dir"] == "tx"]
    mrx = [key(f) for f in mframes if f["dir"] == "rx"]
    ltx = [key(f) for f in gw_sent]
    diff = [
        f"#{i}: MCAP {x[0]:03X}#{x[1].hex()} log {y[0]:03X}#{y[1].hex()}"
        for i, (x, y) in enumerate(zip(mtx, ltx))
        if x != y
    ]
    if len(mtx) != len(ltx):
        diff.append(f"MCAP has {len(mtx)} tx frames, the log {len(ltx)} Gateway frames")
    c.expect("/can/frames tx is exactly the log's Gateway frames, in order", diff, f"{len(mtx)}")
    lrx = [key(f) for f in others]
    start = next(
        (i for i in range(len(lrx) - len(mrx) + 1) if lrx[i : i + len(mrx)] == mrx), None
    )
    c.expect(
        "/can/frames rx is one unbroken stretch of the log's other frames",
        [] if mrx and start is not None else [f"{len(mrx)} rx frames not found in order"],
        f"{len(mrx)} of {len(lrx)}, from #{start}",
    )

    # 3. Per cycle.
    drives = {d["node_id"]: d for d in cfg["canopen"]["drive"]}
    chain_of = {n: d["chain"] for n, d in drives.items()}
    vision_node = cfg["canopen"]["vision"]["node_id"]
    cycles = {}  # sync number -> {"rpdo": {chain: sig}, "tpdo1": {...}, "vision": (sample, first)}
    sync_no = 0
    vision = {"y": None, "z": None}
    latest = None  # (y_mm, z_mm, beta_deg), sync number where it first took effect
    for fr in log:
        m = fr["msg"]
        if m is None:
            continue
        if fr["id"] == SYNC_ID:
            sync_no += 1
            cycles[sync_no] = {"rpdo": {}, "tpdo1": {}, "vision": None}
            continue
        if sync_no == 0:
            continue
        cyc = cycles[sync_no]
        node = fr["id"] & 0x7F
        base = fr["id"] & ~0x7F
        if node == vision_node and base == 0x180:
            vision["y"], vision["z"] = fr["sig"]["y"], fr["sig"]["z"]
        elif node == vision_node and base == 0x280 and vision["y"] is not None:
            # status 0x2001: the gateway uses a sample only when it is valid (bit 0) and not
            # occluded (bit 3); otherwise the last usable one stays in effect
            status = int(fr["sig"]["status"])
            if status & 0x01 and not status & 0x08:
                latest = ((vision["y"], vision["z"], fr["sig"]["beta"]), None)
        elif node in chain_of and base == 0x200:
            cyc["rpdo"][chain_of[node]] = fr["sig"]
        elif node in chain_of and base in (0x180, 0x280):
            if base == 0x180:
                cyc["tpdo1"][chain_of[node]] = fr["sig"]
            # a drive TPDO may be the frame that completes the cycle's inputs: the vision
            # sample in effect at the computation is the latest one before it
            if latest is not None and latest[1] is None:
                latest = (latest[0], sync_no)
            cyc["vision"] = latest
    by_t = {r["t_us"]: r["cycle"] for r in topics.get("/cycle", [])}
    chains = {k: topics.get(f"/chain/{k}", []) for k in range(1, 5)}
    motion = sorted(by_t[r["t_us"]] for r in chains[1])
    c.expect("/chain/N records join /cycle on t_us", [
        f"/chain/{k} t_us {r['t_us']}" for k in chains for r in chains[k] if r["t_us"] not in by_t
    ], f"{len(motion)} motion cycles")
    if not motion:
        c.expect("the run has motion cycles", ["none"])
        print(f"{c.passes} passed, {c.failures} failed")
        return 1
    inc = {k: None for k in range(1, 5)}
    rated = {}
    for k in range(1, 5):
        motor = cfg["motor4"] if k == 4 and "motor4" in cfg else cfg["motor"]
        inc[k] = motor["encoder_increments_per_rev"]
        rated[k] = motor["rated_torque_mnm"] * 1e-3
    tgt, cw, pos, sw, missing = [], [], [], [], []
    for k, recs in chains.items():
        mode = drives[[n for n, ch in chain_of.items() if ch == k][0]]["mode"]
        for r in recs:
            n = by_t.get(r["t_us"])
            cyc = cycles.get(n)
            if cyc is None or k not in cyc["rpdo"] or k not in cyc["tpdo1"]:
                missing.append(f"/chain/{k} cycle {n}: no RPDO or TPDO1 after SYNC {n}")
                continue
            rp, tp = cyc["rpdo"][k], cyc["tpdo1"][k]
            if mode == "csv":
                want, got = r["target"] * 2 * math.pi / inc[k], rp["target_velocity"]
            else:
                want, got = r["target"] * 1e-3 * rated[k], rp["target_torque"]
            if not close(want, got, abs_=1e-12):
                tgt.append(f"chain {k} cycle {n}: MCAP target {r['target']} = {want}, DBC {got}")
            if rp["word"] != 0x000F or str(rp["named"]["command"]) != "enable operation":
                cw.append(f"chain {k} cycle {n}: controlword 0x{rp['word']:04X} "
                          f"({rp['named']['command']})")
            theta = tp["position_actual"] + home[k - 1]
            if r["theta_rad"] is None or not close(theta, r["theta_rad"]):
                pos.append(f"chain {k} cycle {n}: MCAP theta {r['theta_rad']}, DBC+home {theta}")
            if tp["word"] & 0x6F != 0x27 or str(tp["named"]["state"]) != "operation enabled":
                sw.append(f"chain {k} cycle {n}: statusword 0x{tp['word']:04X} "
                          f"({tp['named']['state']})")
    c.expect("every motion cycle has its RPDO and TPDO1 of every chain in the log", missing)
    c.expect("RPDO targets (DBC, physical) equal /chain/N target (config scaling)", tgt)
    c.expect("RPDO controlwords of the motion are 0x000F, named enable operation", cw)
    c.expect("TPDO1 position actual (DBC, rad) + home angle equals /chain/N theta_rad", pos)
    c.expect("TPDO1 statuswords of the motion are named operation enabled", sw)

    measured = {}
    for r in topics.get("/pose/measured", []):
        measured.setdefault(by_t.get(r["t_us"]), []).append(r)
    index = {n: i for i, n in enumerate(motion)}
    vis, extra, absent = [], [], []
    for n in motion:
        v = cycles[n]["vision"]
        recs = measured.pop(n, [])
        if v is None:
            expected = False
        else:
            first = v[1]
            s_cycle = index.get(first, 0)
            expected = index[n] == s_cycle
        if expected and not recs:
            absent.append(f"cycle {n}: no /pose/measured for the sample {v[0]}")
        if not expected and recs:
            extra.append(f"cycle {n}: /pose/measured without a fresh sample")
        for r in recs:
            y, z, b = v[0] if v else (None, None, None)
            if v is None or not (
                close(r["y_mm"], y) and close(r["z_mm"], z) and close(r["beta_deg"], b)
            ):
                vis.append(f"cycle {n}: MCAP {r['y_mm']}, {r['z_mm']}, {r['beta_deg']}; DBC {v}")
    extra += [f"cycle {n}: /pose/measured outside the motion" for n in measured]
    n_meas = len(topics.get("/pose/measured", []))
    c.expect("vision y, z (mm), beta (deg) by the DBC equal /pose/measured", vis, f"{n_meas}")
    c.expect("/pose/measured has a record in the cycle each fresh sample takes effect", absent)
    c.expect("/pose/measured has no record without a fresh sample", extra)

    print(f"{c.passes} passed, {c.failures} failed")
    return 1 if c.failures else 0


if __name__ == "__main__":
    sys.exit(main())
