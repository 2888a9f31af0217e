"""A vision system the project did not write, on Eclipse Zenoh's own Python binding: it puts
detections on a cell's `delta/<cell>/vision/detections`, each line of DETECTIONS as one put,
byte for byte (malformed ones included), and reads back what the cell publishes on
`delta/<cell>/vision/items` (the bridge forwards that service too). It prints one JSON object
that the Rust test asserts on.

    python3 vision_client.py ENDPOINT CELL DETECTIONS READY_FILE GO_FILE WANT MAX_S

It subscribes, writes READY_FILE, waits for GO_FILE (the test's word that the bridge sees the
subscriber), waits until its publisher has a matching subscriber (the bridge's vision input),
puts every line, then collects items until WANT have come or MAX_S have passed.
"""

import json
import os
import sys
import threading
import time

import zenoh


def main():
    endpoint, cell, detections, ready_file, go_file, want, max_s = sys.argv[1:8]
    want, max_s = int(want), float(max_s)
    with open(detections, "rb") as f:
        lines = [line.rstrip(b"\n") for line in f if line.strip()]

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)

    lock = threading.Lock()
    items = []

    def on_item(sample):
        with lock:
            items.append({"key": str(sample.key_expr), "encoding": str(sample.encoding),
                          "message": json.loads(sample.payload.to_bytes())})

    subscriber = session.declare_subscriber(f"delta/{cell}/vision/items", on_item)
    tmp = ready_file + ".tmp"
    with open(tmp, "w") as f:
        f.write("ready\n")
    os.rename(tmp, ready_file)

    start = time.monotonic()
    while not os.path.exists(go_file):
        if time.monotonic() - start > max_s:
            print(json.dumps({"error": "no go file"}))
            return 1
        time.sleep(0.05)
    publisher = session.declare_publisher(f"delta/{cell}/vision/detections")
    while not publisher.matching_status:
        if time.monotonic() - start > max_s:
            print(json.dumps({"error": "the bridge's vision input never matched"}))
            return 1
        time.sleep(0.05)
    for line in lines:
        publisher.put(line)

    while time.monotonic() - start < max_s:
        with lock:
            if len(items) >= want:
                break
        time.sleep(0.05)
    subscriber.undeclare()
    publisher.undeclare()
    session.close()
    with lock:
        print(json.dumps({"put": len(lines), "items": items}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
