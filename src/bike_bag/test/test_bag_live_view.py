"""The live view (bike_bag live_view, foxglove-sdk) seen by a WebSocket client that speaks the
Foxglove protocol (subprotocol ``foxglove.sdk.v1``, foxglove-sdk 0.30's): /tf, /bike/state and
/robot_description are advertised with their ros2msg schemas, and what arrives after
subscribing decodes with those schemas (mcap_ros2's CDR decoder) to the values published."""

import json
import re
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from bike_bag.qos import live_view_policies
from bike_common.netcheck import bound_addresses, non_local
from bike_common.rosenv import executable
from bike_common.waiting import wait_until

PROBE = Path(__file__).with_name("live_view_probe.py")
REL_TL = {"reliability": "reliable", "durability": "transient_local"}
REL_V = {"reliability": "reliable", "durability": "volatile"}


def test_live_view_reads_best_effort_except_latched_topics():
    assert live_view_policies([REL_V]) == ("best_effort", "volatile")
    assert live_view_policies([REL_TL]) == ("reliable", "transient_local")
    assert live_view_policies([REL_TL, REL_V]) == ("best_effort", "volatile")
    assert live_view_policies([]) == ("best_effort", "volatile")


def _decoder(channel):
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    assert channel["schemaEncoding"] == "ros2msg" and channel["encoding"] == "cdr"
    return DecoderFactory().decoder_for("cdr", Schema(
        id=channel["id"], name=channel["schemaName"], encoding="ros2msg",
        data=channel["schema"].encode()))


@pytest.mark.ros
def test_a_foxglove_client_sees_decodes_tf_and_state(procs, ros_env):
    import websocket

    procs.start("viz", [executable("bike_viz", "viz_node")], env=ros_env)
    view = procs.start("view", [executable("bike_bag", "live_view"), "--ros-args",
                                "-p", "port:=0", "-p", "poll_period:=0.2",
                                "-p", "topics_regex:=^/(tf|bike/state|robot_description)$"],
                       env=ros_env)
    procs.start("probe", [sys.executable, PROBE], env=ros_env)
    line = wait_until(lambda: re.search(r"live view on ws://127\.0\.0\.1:(\d+)",
                                        view.log_text()), 30.0, what="live view up")
    port = int(line.group(1))
    # the WebSocket server listens on loopback only (the default host), like every DDS socket
    tcp = [s for s in bound_addresses(view.pid) if s[0].startswith("tcp")]
    assert ("tcp", "127.0.0.1", port) in tcp and non_local(tcp) == [], tcp
    ws = websocket.create_connection(f"ws://127.0.0.1:{line.group(1)}",
                                     subprotocols=["foxglove.sdk.v1"], timeout=2.0)
    try:
        channels: dict[str, dict] = {}
        frames: dict[int, bytes] = {}
        subs: dict[int, str] = {}
        log: list = []
        want = {"/tf", "/bike/state", "/robot_description"}

        def pump():
            try:
                op, data = ws.recv_data()
            except websocket.WebSocketTimeoutException:
                return False
            if op == websocket.ABNF.OPCODE_TEXT:
                msg = json.loads(data)
                log.append({k: v for k, v in msg.items() if k != "channels"} | {
                    "channels": [(c["id"], c["topic"]) for c in msg.get("channels", [])]})
                bad = re.match(r"Unknown channel ID: (\d+)", str(msg.get("message", "")))
                if msg.get("op") == "status" and bad:
                    # foxglove-sdk 0.30 can refuse a subscription sent right after the
                    # channel's advertise (seen about 1 run in 5): subscribe once more
                    cid = int(bad.group(1))
                    sid = next(s for s, topic in subs.items() if channels[topic]["id"] == cid)
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": sid, "channelId": cid}]}))
                if msg.get("op") == "advertise":
                    for ch in msg["channels"]:
                        channels[ch["topic"]] = ch
                        if ch["topic"] in want and ch["topic"] not in subs.values():
                            sid = len(subs) + 1
                            subs[sid] = ch["topic"]
                            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": sid, "channelId": ch["id"]}]}))
            elif op == websocket.ABNF.OPCODE_BINARY and data[0] == 0x01:
                sid, _t = struct.unpack_from("<IQ", data, 1)
                frames.setdefault(sid, bytes(data[13:]))
            return len(frames) == len(want)

        try:
            wait_until(pump, 40.0, interval=0.0, what="a message on /tf, /bike/state and "
                       "/robot_description")
        except TimeoutError as exc:
            raise AssertionError(f"{exc}: advertised {sorted(channels)}, subscribed "
                                 f"{subs}, received {sorted(frames)}; text messages {log}") from exc
    finally:
        ws.close()
    assert channels["/tf"]["schemaName"] == "tf2_msgs/msg/TFMessage"
    by_topic = {subs[sid]: payload for sid, payload in frames.items()}
    state = _decoder(channels["/bike/state"])(by_topic["/bike/state"])
    assert (state.x, state.y, state.valid) == (7.5, -2.0, True)
    tf = _decoder(channels["/tf"])(by_topic["/tf"])
    base = next(t for t in tf.transforms if t.child_frame_id == "base_link")
    assert (base.header.frame_id, base.transform.translation.x) == ("odom", 7.5)
    desc = _decoder(channels["/robot_description"])(by_topic["/robot_description"])
    assert "riderless_bicycle" in desc.data
    # the headless client of bike_bag.view_client, after the first client left
    out = subprocess.run([sys.executable, "-m", "bike_bag.view_client",
                          f"ws://127.0.0.1:{line.group(1)}", "--seconds", "3",
                          "--topics", "^/(tf|bike/state)$"], capture_output=True, text=True,
                         timeout=60, env=ros_env)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1].split(" ", 2)[2])
    assert summary["subscribed"] == 2 and set(summary["messages"]) == {"/tf", "/bike/state"}
    assert view.stop() == 0, view.log_text()
    assert "live_view summary" in view.log_text()



def test_a_viewer_still_connected_when_the_live_view_ends_leaves_with_its_summary(tmp_path):
    """``bike_bag.view_client`` without a time limit, its live view stopped under it (the
    graph's ride ended): it prints its summary and exits 0, no traceback (it used to die in
    websocket's recv with WebSocketConnectionClosedException). The server is foxglove-sdk's
    own, in this process, with one JSON channel."""
    import foxglove

    from bike_common.waiting import wait_until

    subscribed = []

    class Listener(foxglove.ServerListener):
        def on_subscribe(self, client, channel) -> None:
            subscribed.append(channel.topic)

    server = foxglove.start_server(name="test", host="127.0.0.1", port=0,
                                   server_listener=Listener())
    client = None
    try:
        channel = foxglove.Channel("/demo", message_encoding="json")
        client = subprocess.Popen([sys.executable, "-m", "bike_bag.view_client",
                                   f"ws://127.0.0.1:{server.port}", "--seconds", "0"],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_until(lambda: subscribed, 30.0, what="the client's subscription")
        for k in range(3):
            channel.log(json.dumps({"k": k}).encode())
        server.stop()
        out, err = client.communicate(timeout=30)
    finally:
        if client is not None and client.poll() is None:
            client.kill()
            client.wait()
        server.stop()
    assert client.returncode == 0, err
    assert "Traceback" not in err and "closed the connection" in err, err
    summary = json.loads(out.strip().splitlines()[-1].split(" ", 2)[2])
    assert summary["subscribed"] == 1 and summary["messages"].get("/demo", 0) <= 3


LAYOUT = Path(__file__).resolve().parents[3] / "config" / "foxglove_layout.json"
MSG_DIR = Path(__file__).resolve().parents[2] / "bike_msgs" / "msg"
PLOTTED = {"/bike/state": "BikeState", "/sim/ground_truth": "BikeState",
           "/bike/tracking_cmd": "TrackingCommand", "/bike/cmd/steer_rate": "SteerRateCommand"}


def _fields(msg: str) -> set[str]:
    out = set()
    for line in (MSG_DIR / f"{msg}.msg").read_text().splitlines():
        parts = line.split("#", 1)[0].split()
        if len(parts) >= 2 and "=" not in parts[1]:
            out.add(parts[1])
    return out


def test_the_layout_shows_the_graphs_topics_and_fields():
    from bike_common import topics

    layout = json.loads(LAYOUT.read_text())
    panels = set(layout["configById"])

    def leaves(node):
        return [node] if isinstance(node, str) else [*leaves(node["first"]),
                                                     *leaves(node["second"])]
    assert set(leaves(layout["layout"])) == panels
    names = {v for k, v in vars(topics).items() if k.isupper() and isinstance(v, str)
             and v.startswith("/")}
    three_d = layout["configById"]["3D!bike"]
    assert three_d["followTf"] == topics.BASE_FRAME and three_d["fixedFrame"] == topics.MAP_FRAME
    assert set(three_d["topics"]) <= names
    plotted = [p["value"] for k, c in layout["configById"].items() if k.startswith("Plot!")
               for p in c["paths"]]
    assert {"/bike/state.phi", "/bike/tracking_cmd.lean_setpoint", "/bike/state.delta",
            "/bike/state.v"} <= set(plotted)
    for path in plotted:
        topic, field = path.rsplit(".", 1)
        assert field in _fields(PLOTTED[topic]), path
    assert layout["configById"]["map!gnss"]["followTopic"] == topics.GNSS
    assert layout["configById"]["DiagnosticSummary!diag"]["topicToRender"] == topics.DIAGNOSTICS
