"""A headless Foxglove WebSocket client (no rclpy): connects to a live view, subscribes to every
advertised channel (or those matching ``--topics``) and counts what arrives per topic.

``python -m bike_bag.view_client ws://127.0.0.1:8765 [--seconds S] [--topics REGEX]`` prints
``view_client summary {json}`` (messages and bytes per topic) when the time is up or on
SIGINT/SIGTERM; exit 0, or 1 when the server cannot be reached. ``bike bench graph --view``
runs it during the rides so the view's cost is measured with a viewer attached.

Protocol (subprotocol ``foxglove.sdk.v1``): JSON ``advertise`` lists channels ``{id, topic,
encoding, schemaName, schema, schemaEncoding}``; the client sends ``subscribe`` with its own
subscription ids; each message arrives as a binary frame ``0x01``, uint32 subscription id,
uint64 timestamp [ns], payload (little endian). foxglove-sdk 0.30 may answer a subscription
sent right after the advertise with the status "Unknown channel ID: N": the client subscribes
again.
"""

from __future__ import annotations

import argparse
import json
import re
import signal
import struct
import sys
import time

SUBPROTOCOL = "foxglove.sdk.v1"


class ViewClient:
    def __init__(self, url: str, topics: str = "", timeout: float = 2.0):
        import websocket

        self._ws_mod = websocket
        self.ws = websocket.create_connection(url, subprotocols=[SUBPROTOCOL], timeout=timeout)
        self.pattern = re.compile(topics) if topics else None
        self.channels: dict[int, dict] = {}      # channel id -> advertised channel
        self.subs: dict[int, int] = {}           # subscription id -> channel id
        self.counts: dict[str, int] = {}
        self.bytes: dict[str, int] = {}
        self.first: dict[str, bytes] = {}        # topic -> first payload (CDR)

    def _subscribe(self, sid: int, cid: int) -> None:
        self.ws.send(json.dumps({"op": "subscribe",
                                 "subscriptions": [{"id": sid, "channelId": cid}]}))

    def pump(self) -> bool:
        """Handle one frame; False on a read timeout."""
        ws = self._ws_mod
        try:
            op, data = self.ws.recv_data()
        except ws.WebSocketTimeoutException:
            return False
        if op == ws.ABNF.OPCODE_TEXT:
            msg = json.loads(data)
            if msg.get("op") == "advertise":
                for ch in msg["channels"]:
                    self.channels[ch["id"]] = ch
                    if self.pattern is None or self.pattern.search(ch["topic"]):
                        sid = len(self.subs) + 1
                        self.subs[sid] = ch["id"]
                        self._subscribe(sid, ch["id"])
            elif msg.get("op") == "status":
                bad = re.match(r"Unknown channel ID: (\d+)", str(msg.get("message", "")))
                if bad:
                    cid = int(bad.group(1))
                    for sid, c in self.subs.items():
                        if c == cid:
                            self._subscribe(sid, cid)
        elif op == ws.ABNF.OPCODE_BINARY and len(data) >= 13 and data[0] == 0x01:
            sid, _stamp = struct.unpack_from("<IQ", data, 1)
            cid = self.subs.get(sid)
            if cid is not None:
                topic = self.channels[cid]["topic"]
                self.counts[topic] = self.counts.get(topic, 0) + 1
                self.bytes[topic] = self.bytes.get(topic, 0) + len(data) - 13
                self.first.setdefault(topic, bytes(data[13:]))
        return True

    def close(self) -> None:
        self.ws.close()

    def summary(self) -> dict:
        return {"channels": len(self.channels), "subscribed": len(self.subs),
                "messages": dict(sorted(self.counts.items())),
                "bytes": dict(sorted(self.bytes.items()))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bike_bag.view_client",
                                 description="headless Foxglove WebSocket client")
    ap.add_argument("url", help="ws://HOST:PORT of the live view")
    ap.add_argument("--seconds", type=float, default=0.0, help="stop after S s (0: on signal)")
    ap.add_argument("--topics", default="", help="subscribe only to topics matching this regex")
    ap.add_argument("--connect-timeout", type=float, default=30.0,
                    help="keep trying to connect this long [s]")
    args = ap.parse_args(argv)
    import websocket

    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(1))
    deadline = time.monotonic() + args.connect_timeout
    client = None
    while client is None:
        try:
            client = ViewClient(args.url, args.topics, timeout=0.2)
        except (OSError, websocket.WebSocketException) as exc:
            if time.monotonic() >= deadline or stop:
                print(f"error: cannot connect to {args.url}: {exc}", file=sys.stderr)
                return 1
            time.sleep(0.2)
    end = time.monotonic() + args.seconds if args.seconds > 0 else None
    closed = None
    try:
        while not stop and (end is None or time.monotonic() < end):
            client.pump()
    except (OSError, websocket.WebSocketConnectionClosedException) as exc:
        # the live view went away (its graph ended): the end of what there is to see
        closed = str(exc) or type(exc).__name__
    finally:
        client.close()
        print("view_client summary " + json.dumps(client.summary()), flush=True)
    if closed is not None:
        print(f"view_client: the live view closed the connection ({closed})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
