#!/usr/bin/env python3
"""A minimal client of sailtow's live view (`--live ADDR`).

It speaks the Foxglove WebSocket protocol as Foxglove does (subprotocol
`foxglove.sdk.v1`, the current name of `foxglove.websocket.v1`, the same
messages; the server, the crate foxglove 0.30, takes only the new name): it reads the server's
`serverInfo` and `advertise` messages, subscribes to every channel as it is
advertised, and counts the message-data frames (opcode 0x01: subscription id
u32, log time u64 ns, then the JSON message) per topic until the server
closes the connection or --timeout-s passes. It prints one JSON object:
the server's name, the channels (topic, schema name, encodings), the count
per topic, and the first and last message of each topic with its log time.

    python3 examples/python/live_client.py ws://127.0.0.1:8765

Needs the package `websockets` (pip install websockets).
"""

import argparse
import json
import struct
import sys
import time

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("url", help="ws://HOST:PORT, as sailtow prints it")
    ap.add_argument("--timeout-s", type=float, default=120.0, help="stop after this long (default 120)")
    a = ap.parse_args()

    server = {}
    channels = {}
    subscriptions = {}
    counts = {}
    first = {}
    last = {}
    deadline = time.monotonic() + a.timeout_s
    closed = "timeout"
    with connect(a.url, subprotocols=[SUBPROTOCOL], open_timeout=10, max_size=None) as ws:
        if ws.subprotocol != SUBPROTOCOL:
            print(f"the server chose subprotocol {ws.subprotocol!r}, not {SUBPROTOCOL}", file=sys.stderr)
            return 1
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                m = ws.recv(timeout=left)
            except TimeoutError:
                break
            except ConnectionClosed:
                closed = "server"
                break
            if isinstance(m, str):
                op = json.loads(m)
                if op.get("op") == "serverInfo":
                    server = op
                elif op.get("op") == "advertise":
                    new = []
                    for ch in op["channels"]:
                        channels[ch["id"]] = ch
                        sub = len(subscriptions) + 1
                        subscriptions[sub] = ch["topic"]
                        new.append({"id": sub, "channelId": ch["id"]})
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                elif op.get("op") == "unadvertise":
                    for cid in op.get("channelIds", []):
                        channels.pop(cid, None)
                continue
            if not m or m[0] != MESSAGE_DATA:
                continue
            sub, log_time_ns = struct.unpack_from("<IQ", m, 1)
            topic = subscriptions.get(sub, f"?{sub}")
            msg = {"log_time_ns": log_time_ns, "message": json.loads(m[13:])}
            counts[topic] = counts.get(topic, 0) + 1
            first.setdefault(topic, msg)
            last[topic] = msg
    out = {
        "server": server.get("name"),
        "closed_by": closed,
        "channels": sorted(
            (
                {
                    "topic": c["topic"],
                    "schema_name": c.get("schemaName"),
                    "schema_encoding": c.get("schemaEncoding"),
                    "encoding": c.get("encoding"),
                }
                for c in channels.values()
            ),
            key=lambda c: c["topic"],
        ),
        "counts": dict(sorted(counts.items())),
        "first": first,
        "last": last,
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
