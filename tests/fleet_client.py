"""A client of a cell that the project did not write: Eclipse Zenoh's own Python binding
(`eclipse-zenoh` from PyPI, the version of the `zenoh` crate the bridge is built with).

It learns the encoding the way any remote client would, from the bridge's schema queryable
(`delta/<cell>/schema/<service>`), subscribes to `delta/<cell>/<service>`, and checks every sample
against that schema on its own (a plain walk of `type`, `properties`, `required` and `items`, no
project code). It prints one JSON object that the Rust test asserts on.

    python3 fleet_client.py ENDPOINT CELL SERVICE READY_FILE IDLE_S MAX_S
"""

import importlib.metadata
import json
import os
import sys
import threading
import time

import zenoh


def conforms(value, schema, path, errors):
    """Appends to `errors` where `value` breaks `schema` (types, required keys, array sizes)."""
    kind = schema.get("type")
    if kind == "object":
        if not isinstance(value, dict):
            errors.append(f"{path}: not an object")
            return
        props = schema.get("properties", {})
        for key in schema.get("required", []):
            if key not in value:
                errors.append(f"{path}.{key}: required, missing")
        for key, v in value.items():
            if key not in props:
                errors.append(f"{path}.{key}: not in the schema")
            else:
                conforms(v, props[key], f"{path}.{key}", errors)
    elif kind == "array":
        if not isinstance(value, list):
            errors.append(f"{path}: not an array")
            return
        if "minItems" in schema and len(value) < schema["minItems"]:
            errors.append(f"{path}: {len(value)} items < minItems {schema['minItems']}")
        if "maxItems" in schema and len(value) > schema["maxItems"]:
            errors.append(f"{path}: {len(value)} items > maxItems {schema['maxItems']}")
        for i, v in enumerate(value):
            conforms(v, schema.get("items", {}), f"{path}[{i}]", errors)
    elif kind == "integer":
        if not isinstance(value, int) or isinstance(value, bool):
            errors.append(f"{path}: {value!r} is not an integer")
    elif kind == "number":
        # null stands for a value that was not finite (the encoding's rule).
        if value is not None and (not isinstance(value, (int, float)) or isinstance(value, bool)):
            errors.append(f"{path}: {value!r} is not a number")
    elif kind == "boolean":
        if not isinstance(value, bool):
            errors.append(f"{path}: {value!r} is not a boolean")
    elif kind == "string":
        if not isinstance(value, str):
            errors.append(f"{path}: {value!r} is not a string")
    else:
        errors.append(f"{path}: schema type {kind!r} unknown")


def main():
    endpoint, cell, service, ready_file, idle_s, max_s = sys.argv[1:7]
    idle_s, max_s = float(idle_s), float(max_s)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)

    schema_key = f"delta/{cell}/schema/{service}"
    schemas = [r.ok for r in session.get(schema_key) if r.ok is not None]
    if len(schemas) != 1:
        print(json.dumps({"error": f"{schema_key}: {len(schemas)} replies"}))
        return 1
    schema = json.loads(schemas[0].payload.to_string())

    lock = threading.Lock()
    received = []

    def on_sample(sample):
        attachment = sample.attachment
        seq = int.from_bytes(attachment.to_bytes(), "little") if attachment is not None else None
        with lock:
            received.append((str(sample.key_expr), str(sample.encoding), seq,
                             sample.payload.to_bytes(), time.monotonic()))

    key = f"delta/{cell}/{service}"
    subscriber = session.declare_subscriber(key, on_sample)
    tmp = ready_file + ".tmp"
    with open(tmp, "w") as f:
        f.write("ready\n")
    os.rename(tmp, ready_file)

    start = time.monotonic()
    while time.monotonic() - start < max_s:
        time.sleep(0.1)
        with lock:
            last = received[-1][4] if received else None
        if last is not None and time.monotonic() - last > idle_s:
            break
    subscriber.undeclare()
    session.close()

    errors, cycles, seqs, encodings, keys = [], [], [], set(), set()
    for i, (k, encoding, seq, payload, _) in enumerate(received):
        keys.add(k)
        encodings.add(encoding)
        seqs.append(seq)
        message = json.loads(payload)
        conforms(message, schema, f"sample {i}", errors)
        cycles.append(message["header"]["cycle"])
    steps = [b - a for a, b in zip(cycles, cycles[1:])]
    seq_steps = [b - a for a, b in zip(seqs, seqs[1:])] if None not in seqs else None
    print(json.dumps({
        "zenoh": importlib.metadata.version("eclipse-zenoh"),
        "schema_title": schema.get("title"),
        "received": len(received),
        "keys": sorted(keys),
        "encodings": sorted(encodings),
        "first_cycle": cycles[0] if cycles else None,
        "last_cycle": cycles[-1] if cycles else None,
        "cycle_steps": sorted(set(steps)),
        "sequence_steps": sorted(set(seq_steps)) if seq_steps is not None else None,
        "schema_errors": errors[:20],
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
