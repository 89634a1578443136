#!/usr/bin/env python3
"""Check a hilgate run log with the python `mcap` reader (the pip package `mcap`).

Usage: python3 tests/mcap_read.py FILE.mcap [FILE.mcap ...]

scripts/test-all's python phase passes three logs: a short run's run.mcap, the edge-case
sample of crates/runlog/tests/sample.rs (a non-finite number written as null, a cut UTF-8
text, an error event, an extended RTR frame) and a log rebuilt by `hilgate mcap recover` from
a truncated copy of the run's. Each file is checked on its own.

Checks the documented contract (docs/mcap.md):
  - the file has a summary, and every topic of the contract is there with its schema
    name, `jsonschema` schema encoding and `json` message encoding (and no other topic);
  - every schema is a JSON Schema object whose `required` keys are all properties;
  - every message is a JSON object that validates against its channel's schema (the
    subset of JSON Schema the contract uses: type, enum, minimum, maximum, required,
    properties, items, maxItems, maxLength), and its basic fields agree with the MCAP
    record: log_time = publish_time = t_us * 1000, the chain number and pose source match
    the topic, a foxglove.Log timestamp equals the log time;
  - the statistics' per-channel counts equal the messages read;
  - the metadata records `config` (key `toml`) and `run` (controller, hilgate_version,
    time_base) are present, and `run_stats` (records, queue_dropped) if the file has it
    (a finished run log has; a file rebuilt by `hilgate mcap recover` has not).

Needs only `mcap` (no compression extra: hilgate writes uncompressed chunks).
Exit status: 0 if every check of every file passes, 1 otherwise (each failure is printed).
"""

import json
import sys

from mcap.reader import make_reader

CONTRACT = {
    "/can/frames": "hilgate.CanFrame",
    "/pose/desired": "hilgate.Pose",
    "/pose/actual": "hilgate.Pose",
    "/pose/measured": "hilgate.Pose",
    "/chain/1": "hilgate.ChainState",
    "/chain/2": "hilgate.ChainState",
    "/chain/3": "hilgate.ChainState",
    "/chain/4": "hilgate.ChainState",
    "/cycle": "hilgate.Cycle",
    "/events": "hilgate.Event",
    "/log": "foxglove.Log",
    "/gateway/calls": "hilgate.GatewayCall",
    "/tf": "foxglove.FrameTransforms",
    "/scene": "foxglove.SceneUpdate",
}
METADATA = {
    "config": ["toml"],
    "run": ["controller", "hilgate_version", "time_base"],
}
OPTIONAL_METADATA = {"run_stats": ["records", "queue_dropped"]}
MAX_REPORTED = 20


class Check:
    def __init__(self):
        self.failures = []

    def fail(self, msg):
        self.failures.append(msg)

    def expect(self, cond, msg):
        if not cond:
            self.fail(msg)
        return cond


def type_ok(t, v):
    if t == "null":
        return v is None
    if t == "boolean":
        return isinstance(v, bool)
    if t == "integer":
        return isinstance(v, int) and not isinstance(v, bool)
    if t == "number":
        return isinstance(v, (int, float)) and not isinstance(v, bool)
    if t == "string":
        return isinstance(v, str)
    if t == "array":
        return isinstance(v, list)
    if t == "object":
        return isinstance(v, dict)
    raise ValueError("unknown JSON Schema type %r" % t)


def validate(schema, v, at, errors):
    """Appends to `errors` what in `v` does not match `schema` (the subset we use)."""
    t = schema.get("type")
    if t is not None:
        types = t if isinstance(t, list) else [t]
        if not any(type_ok(x, v) for x in types):
            errors.append("%s: %r is not %s" % (at, v, "/".join(types)))
            return
    if "enum" in schema and v not in schema["enum"]:
        errors.append("%s: %r not in %r" % (at, v, schema["enum"]))
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        if "minimum" in schema and v < schema["minimum"]:
            errors.append("%s: %r < minimum %r" % (at, v, schema["minimum"]))
        if "maximum" in schema and v > schema["maximum"]:
            errors.append("%s: %r > maximum %r" % (at, v, schema["maximum"]))
    if isinstance(v, str) and "maxLength" in schema and len(v) > schema["maxLength"]:
        errors.append("%s: string longer than %d" % (at, schema["maxLength"]))
    if isinstance(v, dict):
        for key in schema.get("required", []):
            if key not in v:
                errors.append("%s: missing required %r" % (at, key))
        for key, sub in schema.get("properties", {}).items():
            if key in v:
                validate(sub, v[key], "%s.%s" % (at, key), errors)
    if isinstance(v, list) and "items" in schema:
        if "maxItems" in schema and len(v) > schema["maxItems"]:
            errors.append("%s: more than %d items" % (at, schema["maxItems"]))
        for i, x in enumerate(v):
            validate(schema["items"], x, "%s[%d]" % (at, i), errors)


def check_schema(c, name, encoding, data):
    if not c.expect(encoding == "jsonschema", "schema %s: encoding %r, want jsonschema" % (name, encoding)):
        return None
    try:
        s = json.loads(data)
    except ValueError as e:
        c.fail("schema %s: not JSON: %s" % (name, e))
        return None
    ok = c.expect(isinstance(s, dict) and s.get("type") == "object", "schema %s: not an object schema" % name)
    ok = ok and c.expect(isinstance(s.get("properties"), dict), "schema %s: no properties" % name)
    if not ok:
        return None
    c.expect(s.get("title") == name, "schema %s: title %r" % (name, s.get("title")))
    for key in s.get("required", []):
        c.expect(key in s["properties"], "schema %s: required %r is no property" % (name, key))
    return s


def check_basic_fields(c, topic, schema_name, msg, v):
    where = "%s seq %d" % (topic, msg.sequence)
    c.expect(msg.publish_time == msg.log_time, "%s: publish_time != log_time" % where)
    if schema_name.startswith("hilgate.") and isinstance(v.get("t_us"), int):
        c.expect(msg.log_time == v["t_us"] * 1000, "%s: log_time %d != t_us * 1000" % (where, msg.log_time))
    if schema_name == "hilgate.ChainState":
        c.expect(topic == "/chain/%s" % v.get("chain"), "%s: chain %r on this topic" % (where, v.get("chain")))
    if schema_name == "hilgate.Pose":
        c.expect(topic == "/pose/%s" % v.get("which"), "%s: pose source %r on this topic" % (where, v.get("which")))
    if schema_name == "hilgate.CanFrame" and isinstance(v.get("data"), list):
        want = 0 if v.get("rtr") else v.get("len")
        c.expect(len(v["data"]) == want, "%s: %d data bytes, len %r" % (where, len(v["data"]), v.get("len")))
    if schema_name == "foxglove.Log" and isinstance(v.get("timestamp"), dict):
        ts = v["timestamp"]
        ns = ts.get("sec", 0) * 1_000_000_000 + ts.get("nsec", 0)
        c.expect(ns == msg.log_time, "%s: timestamp %d ns != log_time %d" % (where, ns, msg.log_time))


def check(path):
    c = Check()
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            c.fail("no summary section (a truncated file? run `hilgate mcap recover` first)")
            return c, 0
        topics = {ch.topic: ch for ch in summary.channels.values()}
        for topic, schema_name in CONTRACT.items():
            ch = topics.get(topic)
            if not c.expect(ch is not None, "topic %s missing" % topic):
                continue
            c.expect(ch.message_encoding == "json", "%s: message encoding %r" % (topic, ch.message_encoding))
            sch = summary.schemas.get(ch.schema_id)
            if c.expect(sch is not None, "%s: no schema" % topic):
                c.expect(sch.name == schema_name, "%s: schema %r, want %r" % (topic, sch.name, schema_name))
        for topic in topics:
            c.expect(topic in CONTRACT, "topic %s is not in the contract" % topic)

        schemas = {}
        for sid, sch in summary.schemas.items():
            schemas[sid] = check_schema(c, sch.name, sch.encoding, sch.data)

        counts = {}
        n = 0
        for schema, channel, msg in reader.iter_messages():
            n += 1
            counts[channel.id] = counts.get(channel.id, 0) + 1
            where = "%s seq %d" % (channel.topic, msg.sequence)
            try:
                v = json.loads(msg.data)
            except ValueError as e:
                c.fail("%s: not JSON: %s" % (where, e))
                continue
            if not c.expect(isinstance(v, dict), "%s: not a JSON object" % where):
                continue
            s = schemas.get(schema.id) if schema is not None else None
            if s is not None:
                errors = []
                validate(s, v, where, errors)
                for e in errors:
                    c.fail(e)
            check_basic_fields(c, channel.topic, schema.name if schema else "", msg, v)

        stats = summary.statistics
        if c.expect(stats is not None, "no statistics record"):
            c.expect(stats.message_count == n, "statistics: %d messages, read %d" % (stats.message_count, n))
            for cid, want in stats.channel_message_counts.items():
                got = counts.get(cid, 0)
                c.expect(got == want, "channel %d: statistics %d, read %d" % (cid, want, got))

        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        for name, keys in METADATA.items():
            if c.expect(name in meta, "metadata %r missing" % name):
                for k in keys:
                    c.expect(k in meta[name], "metadata %r: no key %r" % (name, k))
        for name, keys in OPTIONAL_METADATA.items():
            for k in keys if name in meta else []:
                c.expect(k in meta[name], "metadata %r: no key %r" % (name, k))
        if "run" in meta:
            c.expect(
                meta["run"].get("time_base") in ("sync", "monotonic"),
                "run.time_base %r" % meta["run"].get("time_base"),
            )
    return c, n


def check_file(path):
    """Checks one file and prints its verdict: True if it passed."""
    try:
        c, n = check(path)
    except Exception as e:  # a reader error is a failed check, not a traceback
        print("mcap_read: %s: cannot read: %s: %s" % (path, type(e).__name__, e), file=sys.stderr)
        return False
    if c.failures:
        for msg in c.failures[:MAX_REPORTED]:
            print("mcap_read: FAIL: %s: %s" % (path, msg), file=sys.stderr)
        more = len(c.failures) - MAX_REPORTED
        if more > 0:
            print("mcap_read: ... and %d more" % more, file=sys.stderr)
        print("mcap_read: %s: %d failures" % (path, len(c.failures)), file=sys.stderr)
        return False
    if n == 0:
        print("mcap_read: %s: FAIL: no message at all" % path, file=sys.stderr)
        return False
    print("mcap_read: %s: ok: %d messages on %d topics, schemas and metadata as documented" % (path, n, len(CONTRACT)))
    return True


def main(argv):
    if len(argv) < 2 or any(a.startswith("-") for a in argv[1:]):
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 1
    ok = [check_file(path) for path in argv[1:]]
    return 0 if all(ok) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
