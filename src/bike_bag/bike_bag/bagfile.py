"""Writing and opening the project's MCAP recordings (no rclpy import).

:class:`BagWriter` wraps ``mcap.writer.Writer`` with the ros2 profile, one schema per type and
one channel per topic, and closes the chunk in progress on a time budget (:class:`ChunkTimer`)
as well as on size, then flushes the file object. After a SIGKILL the file therefore holds
every chunk closed before the kill: at most ``chunk_seconds`` (plus one write) of messages is
lost, and ``bike bag salvage`` recovers the rest. A flush hands the bytes to the kernel only;
a power loss also loses what the kernel has not written yet, so the writer also calls
``fsync`` on a closed chunk at most ``fsync_seconds`` after it closed (:class:`SyncTimer`).

Closing a chunk: mcap 1.6 has the public ``Writer.flush()`` ("finishes the chunk in progress,
writes everything buffered and flushes the stream"). Older versions have no public call; then
the writer's private ``__finalize_chunk`` is used, guarded by checking that the attribute
exists (checked once at construction: :func:`chunk_closer`), else the recorder refuses to start
with a clear message instead of silently never closing chunks.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from mcap.writer import CompressionType, Writer

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
LIBRARY = "bike_bag"
#: The metadata record rosbag2's MCAP storage plugin writes when it closes a bag (its
#: ``update_metadata``): name ``rosbag2``, one key ``ROS_DISTRO``; ``ros2 bag info`` reads the
#: distribution from it. Channels carry ``offered_qos_profiles`` and ``topic_type_hash``.
ROSBAG2_METADATA = "rosbag2"
TYPE_HASH_KEY = "topic_type_hash"


def ros_distro() -> str:
    """``$ROS_DISTRO`` (set by /opt/ros/jazzy/setup.bash), else ``jazzy`` (the wheels' ROS)."""
    return os.environ.get("ROS_DISTRO", "").strip() or "jazzy"
MAGIC = b"\x89MCAP0\r\n"


class BagError(RuntimeError):
    """A recording cannot be read or written; the message is one line for the user."""


class StorageError(BagError):
    """Writing the file failed (disk full, file size limit, I/O error): the writer stops.

    What was written before stays readable: its complete records (``bike bag salvage``)."""


def mcap_version() -> str:
    try:
        from importlib.metadata import version

        return version("mcap")
    except Exception:  # noqa: BLE001 - metadata missing: unknown version
        return "0"


def chunk_closer(writer: Writer) -> Callable[[], None]:
    """A callable that closes the writer's chunk in progress and flushes its stream.

    Uses ``Writer.flush`` (public since mcap 1.2) when present; otherwise the private
    ``_Writer__finalize_chunk`` plus a stream flush, if this mcap version has it.

    Raises
    ------
    BagError
        When neither exists (an mcap version this code does not know).
    """
    public = getattr(writer, "flush", None)
    if callable(public):
        return public
    finalize = getattr(writer, "_Writer__finalize_chunk", None)
    stream = getattr(writer, "_Writer__stream", None)
    if callable(finalize) and stream is not None:
        def close() -> None:
            finalize()
            stream.flush()
        return close
    raise BagError(f"mcap {mcap_version()} has neither Writer.flush nor the private chunk "
                   "finaliser: cannot close chunks on time; pin mcap>=1.2")


@dataclass
class ChunkTimer:
    """When to close the chunk in progress: every ``period`` seconds while it holds messages.

    A chunk is due once it has been open for ``period - margin``: the caller checks on every
    message and on a timer ticking every ``margin / 2`` (or faster), so that the interval
    between closes stays within ``period`` also when the timer and the messages are late by
    up to a tick. Pure bookkeeping on a monotonic clock given by the caller.
    """

    period: float = 1.0
    margin: float = 0.0
    opened_at: float | None = None
    closes: list[float] = field(default_factory=list)
    #: largest age of a chunk when it was closed [s]: how long a message can wait in memory
    max_age: float = 0.0

    def on_message(self, now: float) -> bool:
        """Record a message written at ``now``; True when the chunk is due to close."""
        if self.opened_at is None:
            self.opened_at = now
        return now - self.opened_at >= self.period - self.margin

    def due(self, now: float) -> bool:
        """True when a chunk with messages is open for ``period`` or longer (timer check)."""
        return self.opened_at is not None and now - self.opened_at >= self.period - self.margin

    def closed(self, now: float) -> None:
        if self.opened_at is not None:
            self.max_age = max(self.max_age, now - self.opened_at)
        self.closes.append(now)
        if len(self.closes) > 10_000:
            del self.closes[:5_000]
        self.opened_at = None

    def max_interval(self) -> float:
        """Largest time between consecutive closes seen (0 with fewer than two); includes
        idle time without messages, unlike :attr:`max_age`."""
        c = self.closes
        return max((b - a for a, b in zip(c, c[1:], strict=False)), default=0.0)


@dataclass
class SyncTimer:
    """When to ``fsync`` the file: a closed chunk reaches the disk within ``period``.

    After a chunk close, the file is synced when the last sync is ``period - margin`` old
    or older; the caller's timer check (:meth:`due`) syncs the chunks closed since then once
    the oldest of them is that old. ``period`` 0: only at the end of the file. Keeps the
    durations of the syncs (the cost of each on the recorder's thread)."""

    period: float = 1.0
    margin: float = 0.0
    synced_at: float | None = None
    pending_since: float | None = None
    count: int = 0
    durations: list[float] = field(default_factory=list)

    def closed(self, now: float) -> bool:
        """A chunk closed at ``now``; True when the file should be synced now."""
        if self.period <= 0:
            return False
        if self.pending_since is None:
            self.pending_since = now
        return self.synced_at is None or now - self.synced_at >= self.period - self.margin

    def due(self, now: float) -> bool:
        return (self.period > 0 and self.pending_since is not None
                and now - self.pending_since >= self.period - self.margin)

    def synced(self, now: float, took_s: float) -> None:
        self.synced_at, self.pending_since = now, None
        self.count += 1
        self.durations.append(took_s)
        if len(self.durations) > 10_000:
            del self.durations[:5_000]

    def summary(self) -> dict:
        """``fsyncs`` and the median and largest duration of one [ms]."""
        d = sorted(self.durations)
        return {"fsyncs": self.count,
                "fsync_median_ms": round(1e3 * d[len(d) // 2], 3) if d else 0.0,
                "fsync_max_ms": round(1e3 * d[-1], 3) if d else 0.0}


@dataclass
class TopicStats:
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0


class BagWriter:
    """One MCAP recording: ros2 profile, ros2msg schemas, CDR channels, timed chunks.

    Parameters
    ----------
    path : path
        Output file; its directory is created. An existing file is refused unless
        ``overwrite``.
    chunk_seconds : float
        Close the chunk in progress once it is this old (and at ``chunk_bytes``).
    chunk_margin : float
        Close this much earlier than ``chunk_seconds`` (see :class:`ChunkTimer`).
    compression : {"zstd", "lz4", "none"}
    fsync_seconds : float
        ``fsync`` a closed chunk within this time (0: only when the file is finished).
    clock : callable
        Monotonic clock in seconds (for the chunk and sync timers).
    """

    def __init__(self, path: str | os.PathLike, chunk_seconds: float = 1.0,
                 chunk_bytes: int = 4 * 1024 * 1024, compression: str = "zstd",
                 chunk_margin: float = 0.0, fsync_seconds: float = 1.0,
                 overwrite: bool = False, clock: Callable[[], float] = time.monotonic,
                 metadata: dict[str, str] | None = None):
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise BagError(f"{self.path} exists; choose another output or allow overwrite")
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE, "": CompressionType.NONE}.get(compression.lower())
        if comp is None:
            raise BagError(f"unknown compression {compression!r} (zstd, lz4, none)")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed in finish()
        try:
            self._writer = Writer(self._file, chunk_size=chunk_bytes, compression=comp)
            self._close_chunk = chunk_closer(self._writer)
            self._writer.start(profile=PROFILE, library=LIBRARY)
            if metadata:
                self._writer.add_metadata("bike_bag", {k: str(v) for k, v in metadata.items()})
        except Exception:
            self._file.close()
            raise
        self._file.flush()
        self._clock = clock
        self.timer = ChunkTimer(period=float(chunk_seconds), margin=float(chunk_margin))
        self.sync = SyncTimer(period=float(fsync_seconds), margin=float(chunk_margin))
        self._schemas: dict[str, int] = {}
        self.channels: dict[int, str] = {}
        self.stats: dict[int, TopicStats] = {}
        self.written = 0
        self.chunks = 0
        self.finished = False
        #: the OSError that stopped the writer (disk full ...), or None
        self.failed: OSError | None = None

    def _storage_failed(self, exc: OSError) -> StorageError:
        """Stop writing after ``exc``: nothing more goes to the file (a half-written record
        would follow), the handle is closed without a summary."""
        self.failed = exc
        self.finished = True
        try:
            self._file.close()
        except OSError:
            pass   # the buffered bytes that did not fit are lost with the close
        return StorageError(f"writing {self.path} failed ({exc.strerror or exc}); the "
                            "recording stopped, `bike bag salvage` reads what was written")

    def add_topic(self, topic: str, type_name: str, definition: str,
                  metadata: dict[str, str] | None = None) -> int:
        """Register the schema (once per type) and a channel; returns the channel id."""
        sid = self._schemas.get(type_name)
        if sid is None:
            sid = self._writer.register_schema(name=type_name, encoding=SCHEMA_ENCODING,
                                               data=definition.encode("utf-8"))
            self._schemas[type_name] = sid
        cid = self._writer.register_channel(topic=topic, message_encoding=MESSAGE_ENCODING,
                                            schema_id=sid, metadata=dict(metadata or {}))
        self.channels[cid] = topic
        self.stats[cid] = TopicStats()
        return cid

    def write(self, channel_id: int, log_time: int, data: bytes,
              publish_time: int | None = None, sequence: int = 0) -> None:
        """Add one serialized message; closes the chunk when the timer says so.

        Raises :class:`StorageError` once writing has failed (and on the failing write)."""
        if self.failed is not None:
            raise StorageError(f"{self.path}: not recording since a write failed "
                               f"({self.failed.strerror or self.failed})")
        try:   # a chunk over chunk_bytes is written here
            self._writer.add_message(
                channel_id=channel_id, log_time=log_time, data=data,
                publish_time=log_time if publish_time is None else publish_time,
                sequence=sequence)
        except OSError as exc:
            raise self._storage_failed(exc) from exc
        self.written += 1
        st = self.stats[channel_id]
        if st.count == 0:
            st.first_ns = log_time
        st.count += 1
        st.last_ns = log_time
        now = self._clock()
        if self.timer.on_message(now):
            self.close_chunk(now)

    def poll(self) -> bool:
        """Timer check: close the chunk if it is due (True when one was closed), and sync the
        file when a closed chunk waits for it."""
        now = self._clock()
        if self.timer.due(now):
            self.close_chunk(now)
            return True
        if self.sync.due(now):
            self.fsync(now)
        return False

    def fsync(self, now: float | None = None) -> None:
        """``fsync`` what was written (the closed chunks) to the disk."""
        if self.failed is not None:
            return
        t0 = time.perf_counter()
        try:
            os.fsync(self._file.fileno())
        except OSError as exc:
            raise self._storage_failed(exc) from exc
        self.sync.synced(self._clock() if now is None else now, time.perf_counter() - t0)

    def close_chunk(self, now: float | None = None) -> None:
        """Write the chunk in progress (if it has messages) and flush the file object."""
        if self.failed is not None:
            return
        try:
            self._close_chunk()
        except OSError as exc:
            raise self._storage_failed(exc) from exc
        self.chunks += 1
        now = self._clock() if now is None else now
        self.timer.closed(now)
        if self.sync.closed(now):
            self.fsync(now)

    def finish(self) -> None:
        """The ``rosbag2`` metadata record (as rosbag2 writes it on closing a bag), last chunk,
        summary (schemas, channels, statistics, indexes), footer; close."""
        if self.finished:
            if self.failed is not None:
                raise StorageError(f"{self.path} is unfinished: a write failed "
                                   f"({self.failed.strerror or self.failed})")
            return
        self.finished = True
        try:
            self._writer.add_metadata(ROSBAG2_METADATA, {"ROS_DISTRO": ros_distro()})
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()


# ------------------------------------------------------------------------------- reading
def check_file(path: str | os.PathLike) -> None:
    """Raise :class:`BagError` (one line) unless ``path`` is a complete MCAP file."""
    p = Path(path)
    if not p.is_file():
        raise BagError(f"{p}: no such file")
    size = p.stat().st_size
    with open(p, "rb") as f:
        head = f.read(8)
        if head != MAGIC:
            raise BagError(f"{p}: not an MCAP file (bad magic)")
        if size < 8 + 9 + 8:
            raise BagError(f"{p}: truncated MCAP file ({size} bytes)")
        f.seek(size - 8)
        tail = f.read(8)
    if tail != MAGIC:
        raise BagError(f"{p}: truncated MCAP file (no footer: the writer did not finish); "
                       f"recover the complete chunks with `bike bag salvage {p} OUT.mcap`")


def open_reader(f, path):
    """A seeking mcap reader on the open file ``f`` with the summary checked."""
    from mcap.reader import make_reader

    try:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
    except Exception as exc:  # noqa: BLE001 - any parse error is a bad file
        raise BagError(f"{path}: corrupt MCAP file ({type(exc).__name__}: {exc})") from exc
    if summary is None:
        raise BagError(f"{path}: MCAP file without summary; rewrite it with "
                       f"`bike bag salvage {path} OUT.mcap`")
    return reader, header, summary
