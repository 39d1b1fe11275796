"""``recorder``: every topic of the graph to one MCAP file (rosbag2's ros2 profile).

Topics are found by polling the graph (late joiners too), each is subscribed with raw CDR and a
QoS that matches its publishers (``bike_bag.qos.subscription_policies``), and the serialized
bytes go straight into :class:`bike_bag.bagfile.BagWriter`, which closes a chunk at least every
``chunk_seconds``. SIGINT / SIGTERM finish the file (summary, footer). See docs/bag.md.

Why just over 300 lines: the graph poll (late joiners, hidden topics, per-topic QoS), the drain
of queued messages at a stop and the counters of the exit summary; the file format is
:mod:`bike_bag.bagfile`, the QoS choice :mod:`bike_bag.qos`.
"""

from __future__ import annotations

import sys
import time
from datetime import datetime
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from bike_bag import qos as bagqos
from bike_bag.bagfile import TYPE_HASH_KEY, BagError, BagWriter, StorageError
from bike_bag.schema import SchemaError, definition_text, full_type_name
from bike_bag.selection import TopicFilter
from bike_common import topics
from bike_common.msgfill import message_class as _message_class
from bike_common.node import (
    DEFAULT_PUB_QOS,
    ERROR,
    OK,
    WARN,
    ParameterError,
    ParamSpec,
    declare_parameters,
    diagnostic_array,
    run_node,
)

SPECS = (
    ParamSpec("output", "", "MCAP file to write; empty: runs/<YYYYmmdd-HHMMSS>/run.mcap "
              "(relative to the working directory)", read_only=True),
    ParamSpec("topics_regex", "", "record only topics matching this regex (re.search); "
              "empty: every topic", read_only=True),
    ParamSpec("exclude_regex", "", "never record topics matching this regex", read_only=True),
    ParamSpec("include_hidden", False, "also record hidden topics (a name part starting "
              "with '_')", read_only=True),
    ParamSpec("chunk_seconds", 1.0, "close the chunk in progress at least this often [s] "
              "(bounds what a SIGKILL loses)", 0.05, 10.0, read_only=True),
    ParamSpec("fsync_seconds", 1.0, "fsync a closed chunk to the disk within this time [s] "
              "(bounds what a power loss loses); 0: only when the file is finished", 0.0, 10.0,
              read_only=True),
    ParamSpec("poll_period", 0.2, "graph polling period for new topics and publishers [s]",
              0.02, 10.0, read_only=True),
    ParamSpec("depth", 1000, "subscription history depth (keep last)", 10, 100000,
              read_only=True),
    ParamSpec("compression", "zstd", "chunk compression: zstd, lz4 or none", read_only=True),
    ParamSpec("overwrite", False, "replace an existing output file", read_only=True),
    ParamSpec("status_period", 1.0, "recorder status on /diagnostics [s]", 0.1, 60.0,
              read_only=True),
)

_REL = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}
_DUR = {"transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
        "volatile": DurabilityPolicy.VOLATILE}


def default_output(now: datetime | None = None) -> Path:
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    return Path("runs") / stamp / "run.mcap"


def _ns(d) -> int | None:
    """rclpy Duration -> ns (None for the 'infinite'/unset default)."""
    try:
        ns = int(d.nanoseconds)
    except AttributeError:
        return None
    return ns if ns > 0 else None


def profile_dict(q: QoSProfile) -> dict:
    """rclpy QoSProfile -> the plain dict of ``bike_bag.qos``."""
    return {
        "history": int(q.history), "depth": int(q.depth),
        "reliability": int(q.reliability), "durability": int(q.durability),
        "deadline": _ns(q.deadline), "lifespan": _ns(q.lifespan),
        "liveliness": int(q.liveliness),
        "liveliness_lease_duration": _ns(q.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions),
    }


class TopicRecord:
    """One recorded topic: its channel, subscription and counters."""

    __slots__ = ("topic", "type_name", "channel", "sub", "reliability", "durability",
                 "received", "publishers")

    def __init__(self, topic, type_name, channel, reliability, durability):
        self.topic = topic
        self.type_name = type_name
        self.channel = channel
        self.sub = None
        self.reliability = reliability
        self.durability = durability
        self.received = 0
        self.publishers = 0


class Recorder(Node):
    def __init__(self):
        super().__init__("recorder")
        p = declare_parameters(self, SPECS)
        self.p = p
        try:
            self._wanted = TopicFilter(p["topics_regex"], p["exclude_regex"],
                                       p["include_hidden"])
        except ValueError as exc:
            raise ParameterError(f"parameter topics_regex/exclude_regex: {exc}") from exc
        output = Path(p["output"]) if p["output"] else default_output()
        # the chunk timer ticks 10 times per chunk period (at most every 50 ms) and a chunk
        # closes two ticks early, so that closes stay within chunk_seconds of each other
        tick = min(0.05, p["chunk_seconds"] / 10.0)
        try:
            self.writer = BagWriter(output, chunk_seconds=p["chunk_seconds"],
                                    chunk_margin=2.0 * tick,
                                    fsync_seconds=p["fsync_seconds"],
                                    compression=p["compression"], overwrite=p["overwrite"],
                                    metadata={"recorder": self.get_fully_qualified_name(),
                                              "started": datetime.now().isoformat()})
        except (BagError, OSError) as exc:
            raise ParameterError(f"parameter output: {exc}") from exc
        self.output = output
        self.topics: dict[str, TopicRecord] = {}
        self._skipped: dict[str, str] = {}
        self.received = 0
        self.write_errors = 0
        self.storage_error: str | None = None   # why the recording stopped (disk full ...)
        self._started = time.monotonic()
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                               DEFAULT_PUB_QOS)
        self._poll()
        self.create_timer(p["poll_period"], self._poll)
        self.create_timer(tick, self._chunk_tick)
        self.create_timer(p["status_period"], self._status)
        self.get_logger().info(
            f"recording to {output} (chunks closed every {p['chunk_seconds']:.2f} s, "
            f"polling the graph every {p['poll_period']:.2f} s)")

    # ------------------------------------------------------------------ discovery
    def _poll(self) -> None:
        if self.writer.finished:
            return
        for topic, types in self.get_topic_names_and_types():
            rec = self.topics.get(topic)
            if rec is not None:
                self._check_publishers(rec)
                continue
            if topic in self._skipped or not self._wanted(topic):
                continue
            self._add_topic(topic, types)

    def _add_topic(self, topic: str, types: list[str]) -> None:
        infos = list(self.get_publishers_info_by_topic(topic))
        if not infos:
            return  # only subscribers so far: retry at the next poll
        type_name = full_type_name(types[0])
        if len(types) > 1:
            self.get_logger().warning(f"{topic} has several types {types}: recording "
                                      f"{type_name} only")
            infos = [i for i in infos if full_type_name(i.topic_type) == type_name]
        try:
            definition = definition_text(type_name)
        except SchemaError as exc:
            self._skipped[topic] = str(exc)
            self.get_logger().error(f"not recording {topic}: {exc}")
            return
        try:
            msg_type = _message_class(type_name)
        except (ImportError, AttributeError) as exc:
            self._skipped[topic] = str(exc)
            self.get_logger().error(f"not recording {topic}: cannot import {type_name}: {exc}")
            return
        offered = [profile_dict(i.qos_profile) for i in infos]
        rel, dur = bagqos.subscription_policies(offered)
        # rosbag2's channel metadata: the offered QoS and the type hash (RIHS01_...)
        hashes = sorted({str(i.topic_type_hash) for i in infos if i.topic_type_hash})
        cid = self.writer.add_topic(topic, type_name, definition, {
            bagqos.METADATA_KEY: bagqos.profiles_to_yaml(offered),
            TYPE_HASH_KEY: hashes[0] if hashes else ""})
        rec = TopicRecord(topic, type_name, cid, rel, dur)
        rec.publishers = len(infos)
        rec.sub = self._subscribe(rec, msg_type)
        self.topics[topic] = rec
        self.get_logger().info(f"recording {topic} [{type_name}] {rel}/{dur} "
                               f"({len(infos)} publisher{'s' if len(infos) != 1 else ''})")

    def _subscribe(self, rec: TopicRecord, msg_type):
        profile = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(self.p["depth"]),
                             reliability=_REL[rec.reliability], durability=_DUR[rec.durability])
        writer = self.writer
        cid = rec.channel

        def callback(data, info, rec=rec, log_time=None):
            # Cheap on purpose: a clock read, two counters and an append to the chunk.
            now = log_time or time.time_ns()
            rec.received += 1
            self.received += 1
            if writer.finished:
                return
            src = info.get("source_timestamp", 0) if isinstance(info, dict) else 0
            try:
                writer.write(cid, now, data, publish_time=src or now)
            except StorageError as exc:
                self._storage_failed(exc)
            except Exception as exc:  # noqa: BLE001 - count, report, keep recording
                self.write_errors += 1
                if self.write_errors <= 3:
                    self.get_logger().error(f"write failed on {rec.topic}: {exc}")

        return self.create_subscription(msg_type, rec.topic, callback, profile, raw=True)

    def _check_publishers(self, rec: TopicRecord) -> None:
        n = self.count_publishers(rec.topic)
        if n == rec.publishers:
            return
        rec.publishers = n
        if n == 0:
            return
        offered = [profile_dict(i.qos_profile) for i in self.get_publishers_info_by_topic(
            rec.topic)]
        bad = [o for o in offered if not bagqos.compatible(o, rec.reliability, rec.durability)]
        if bad and rec.reliability == "reliable" and any(
                bagqos.normalise(o)["reliability"] == "best_effort" for o in bad):
            # a best-effort publisher joined a reliable topic: re-subscribe best effort
            self.get_logger().warning(f"{rec.topic}: a best-effort publisher joined; "
                                      "re-subscribing best effort")
            self.destroy_subscription(rec.sub)
            rec.reliability = "best_effort"
            rec.sub = self._subscribe(rec, _message_class(rec.type_name))
        late_latched = [o for o in offered if bagqos.normalise(o)["durability"]
                        == "transient_local" and rec.durability == "volatile"]
        if late_latched:
            self.get_logger().warning(f"{rec.topic}: a transient-local publisher joined a "
                                      "topic recorded volatile; its past samples are missed")

    # ------------------------------------------------------------------ chunks, status
    def _chunk_tick(self) -> None:
        if not self.writer.finished:
            try:
                self.writer.poll()
            except StorageError as exc:
                self._storage_failed(exc)

    def _storage_failed(self, exc: StorageError) -> None:
        """Disk full (or any write failure of the file): the node stays up, says so once,
        and counts what it can no longer record (``dropped``); the file holds what was
        written (``bike bag salvage``)."""
        self.write_errors += 1
        if self.storage_error is None:
            self.storage_error = str(exc)
            self.get_logger().error(str(exc))
            self._status()

    def counters(self) -> dict:
        return {
            "received": self.received,
            "written": self.writer.written,
            "dropped": self.received - self.writer.written,
            "write_errors": self.write_errors,
            "storage_error": self.storage_error or "",
            "topics": len(self.topics),
            "chunks": self.writer.chunks,
            "max_chunk_age_s": round(self.writer.timer.max_age, 3),
            **self.writer.sync.summary(),
            "seconds": round(time.monotonic() - self._started, 1),
            "output": str(self.output),
        }

    def _status(self) -> None:
        c = self.counters()
        level = OK if c["dropped"] == 0 and c["write_errors"] == 0 else WARN
        msg = (f"recording {c['topics']} topics: {c['written']} written of "
               f"{c['received']} received")
        if self.storage_error is not None:
            level, msg = ERROR, f"recording stopped: {self.storage_error}"
        self._diag_pub.publish(diagnostic_array(self, level, msg, c, name="bike_bag/recorder"))

    def drain(self, budget_s: float = 2.0) -> int:
        """Record what the subscriptions still hold and return how many messages.

        A stop can come while this node is behind (it runs without real-time priority): the
        messages are then waiting in its reader queues (up to ``depth`` per topic), and
        taking them still works after a signal has shut the context down. Each is recorded
        with its DDS reception time as log time."""
        n = 0
        end = time.monotonic() + budget_s
        for rec in list(self.topics.values()):
            sub = rec.sub
            while time.monotonic() < end:
                try:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                except Exception:  # noqa: BLE001 - a destroyed handle: nothing more here
                    break
                if taken is None:
                    break
                data, info = taken
                sub.callback(data, info, log_time=info.get("received_timestamp") or None)
                n += 1
        return n

    def on_shutdown(self) -> None:
        if self.storage_error is not None:
            c = self.counters()
            line = (f"recorder: {c['output']} is unfinished ({self.storage_error}): received "
                    f"{c['received']}, written {c['written']} before the failure")
            print(f"[ERROR] [{self.get_name()}]: {line}", file=sys.stderr, flush=True)
            return
        if self.writer.finished:
            return
        drained = 0
        try:
            drained = self.drain()
            self.writer.finish()
        finally:
            c = self.counters()
            per_topic = ", ".join(f"{t}={r.received}" for t, r in sorted(self.topics.items()))
            line = (f"recorder: finished {c['output']}: received {c['received']}, written "
                    f"{c['written']}, dropped {c['dropped']}, write errors "
                    f"{c['write_errors']}, {c['topics']} topics, {c['chunks']} chunks "
                    f"(closed at most {c['max_chunk_age_s']} s after their first message), "
                    f"{c['fsyncs']} fsyncs (median {c['fsync_median_ms']} ms, max "
                    f"{c['fsync_max_ms']} ms), "
                    f"{c['seconds']} s, {drained} taken from the queues at the stop; "
                    f"per topic: {per_topic}")
            if self.context.ok():
                self.get_logger().info(line)
            else:  # after SIGINT/SIGTERM the context is down: /rosout is gone
                print(f"[INFO] [{self.get_name()}]: {line}", file=sys.stderr, flush=True)


def main(args=None) -> None:
    sys.exit(run_node(Recorder, args=args))

