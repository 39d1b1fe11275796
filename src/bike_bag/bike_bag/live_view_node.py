"""``live_view``: a Foxglove WebSocket server (foxglove-sdk) that relays the graph's topics live.

Every topic of the graph (``topics_regex`` / ``exclude_regex`` as the recorder's) becomes a
Foxglove channel with the ROS 2 ``ros2msg`` schema the recorder writes
(:func:`bike_bag.schema.definition_text`) and message encoding ``cdr``; each message is
relayed as the serialized CDR the subscription received (``raw=True``: no decode and
re-encode). Subscriptions are best effort except on latched topics
(:func:`bike_bag.qos.live_view_policies`), so a viewer never holds up a control-chain writer.
A topic's ROS subscription is taken when a client first subscribes to its channel (at the next
poll), so until a viewer connects the node costs the graph nothing but discovery. It is kept
after the viewer leaves: the lean executor (bike_common.executor) fails on a subscription
destroyed while it spins ("subscription argument is null"), and relaying to no client is cheap.
A latched topic's last message (``/robot_description``, ``/tf_static``, the reference path) is
kept and sent again when another client subscribes, as a late ROS subscriber would get it.

The server listens on ``host``:``port`` (parameters; default ``127.0.0.1:8765``; port 0 picks a
free port, logged as ``live view on ws://HOST:PORT``). On the bike, apt's Jazzy ships
``foxglove_bridge`` (``ros-jazzy-foxglove-bridge``), which does the same natively (README).
"""

from __future__ import annotations

import json
import sys
import time
from collections import deque

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from bike_bag import qos as bagqos
from bike_bag.recorder_node import profile_dict
from bike_bag.schema import SchemaError, definition_text, full_type_name
from bike_bag.selection import TopicFilter
from bike_common.msgfill import message_class
from bike_common.node import ParameterError, ParamSpec, declare_parameters, run_node

PARAMS = (
    ParamSpec("host", "127.0.0.1", "address the WebSocket server binds (the bike's network: "
              "its own address)", read_only=True),
    ParamSpec("port", 8765, "TCP port (0: any free port)", 0, 65535, read_only=True),
    ParamSpec("topics_regex", "", "relay only topics matching this regex (empty: every topic)",
              read_only=True),
    ParamSpec("exclude_regex", "", "never relay topics matching this regex", read_only=True),
    ParamSpec("poll_period", 0.5, "how often the graph is polled for new topics [s]", 0.05, 10.0,
              read_only=True),
)

_REL = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}
_DUR = {"transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
        "volatile": DurabilityPolicy.VOLATILE}


class LiveView(Node):
    def __init__(self):
        super().__init__("live_view")
        p = declare_parameters(self, PARAMS)
        try:
            self._wanted = TopicFilter(p["topics_regex"], p["exclude_regex"])
        except ValueError as exc:
            raise ParameterError(f"parameter topics_regex/exclude_regex: {exc}") from exc
        import foxglove

        self._fox = foxglove
        self.latched: dict[str, bytes] = {}     # topic -> last message of a latched topic
        # (topic, +1 | -1) from the SDK's thread; the executor applies them at the next poll
        self.events: deque = deque()
        view = self

        class Listener(foxglove.ServerListener):
            def on_subscribe(self, client, channel) -> None:
                view.events.append((channel.topic, 1))

            def on_unsubscribe(self, client, channel) -> None:
                view.events.append((channel.topic, -1))

        try:
            self.server = foxglove.start_server(name="bike", host=p["host"], port=p["port"],
                                                server_listener=Listener())
        except Exception as exc:  # the SDK raises its own error types for bind failures
            raise ParameterError(f"parameter host/port: cannot listen on "
                                 f"{p['host']}:{p['port']}: {exc}") from exc
        self.channels: dict[str, object] = {}
        self.specs: dict[str, tuple] = {}        # topic -> (message class, QoS, latched)
        self.viewers: dict[str, int] = {}
        self.subs: dict[str, object] = {}
        self.skipped: dict[str, str] = {}
        self.relayed = 0
        self._poll()
        self.create_timer(p["poll_period"], self._poll)
        self.get_logger().info(f"live view on ws://{p['host']}:{self.server.port}")

    def _poll(self) -> None:
        self._advertise_new_topics()
        resend = set()
        while self.events:
            topic, delta = self.events.popleft()
            self.viewers[topic] = max(0, self.viewers.get(topic, 0) + delta)
            if delta > 0:
                resend.add(topic)
        for topic, n in self.viewers.items():
            if n > 0 and topic not in self.subs and topic in self.specs:
                self._subscribe(topic)      # a latched topic's last sample arrives with it
            elif n > 0 and topic in resend and topic in self.latched:
                self.channels[topic].log(self.latched[topic], log_time=time.time_ns())

    def _advertise_new_topics(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.channels or topic in self.skipped or not self._wanted(topic):
                continue
            infos = list(self.get_publishers_info_by_topic(topic))
            if not infos:
                continue
            type_name = full_type_name(types[0])
            try:
                definition = definition_text(type_name)
                msg_type = message_class(type_name)
            except (SchemaError, ImportError, AttributeError) as exc:
                self.skipped[topic] = str(exc)
                self.get_logger().error(f"not relaying {topic}: {exc}")
                continue
            rel, dur = bagqos.live_view_policies([profile_dict(i.qos_profile) for i in infos])
            self.channels[topic] = self._fox.Channel(
                topic, message_encoding="cdr", schema=self._fox.Schema(
                    name=type_name, encoding="ros2msg", data=definition.encode()))
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=_REL[rel], durability=_DUR[dur])
            self.specs[topic] = (msg_type, qos, dur == "transient_local")
            self.get_logger().info(f"advertising {topic} [{type_name}] {rel}/{dur}")

    def _subscribe(self, topic: str) -> None:
        """The ROS subscription of a channel, from its first viewer on."""
        msg_type, qos, latched = self.specs[topic]
        channel = self.channels[topic]

        def relay(data, channel=channel, topic=topic, latched=latched):
            data = bytes(data)
            if latched:
                self.latched[topic] = data
            channel.log(data, log_time=time.time_ns())
            self.relayed += 1

        self.subs[topic] = self.create_subscription(msg_type, topic, relay, qos, raw=True)

    def on_shutdown(self) -> None:
        self.server.stop()
        print("live_view summary " + json.dumps({"channels": len(self.channels),
                                                 "relayed": self.relayed,
                                                 "skipped": self.skipped}), flush=True)


def main(args=None):
    sys.exit(run_node(LiveView, args))


if __name__ == "__main__":
    main()
