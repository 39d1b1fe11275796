"""Recording and replaying CAN traffic with python-can's log formats (no rclpy).

``open_writer(path)`` is ``can.Logger(path)`` (``.asc``, ``.blf``, ``.csv``, ...) except for the
candump ``.log`` format, where python-can's writer replaces every error frame's class by
``CAN_ERR_BUSERROR`` and its reader drops the data bytes; :class:`CandumpWriter` writes the
real class (``candump -L`` does the same) and :func:`read_log` reads it back, so error frames
replay with their meaning (bus-off, error-passive). Every other line goes through python-can's
``CanutilsLogReader``. In ``.asc`` python-can keeps only the fact of an error frame (replayed
as a generic bus error).
"""

from __future__ import annotations

import copy
import io
import threading
from collections.abc import Iterator
from pathlib import Path

import can
from can.io.canutils import CAN_ERR_FLAG, CanutilsLogReader, CanutilsLogWriter

__all__ = ["CandumpWriter", "FrameLog", "open_writer", "read_log"]


class CandumpWriter(CanutilsLogWriter):
    """candump ``-L`` writer that keeps error frames' class bits and data."""

    def on_message_received(self, msg: can.Message) -> None:
        if not msg.is_error_frame:
            super().on_message_received(msg)
            return
        ts = msg.timestamp if msg.timestamp and msg.timestamp >= self.last_timestamp \
            else self.last_timestamp
        self.last_timestamp = ts
        channel = msg.channel if msg.channel is not None else self.channel
        if isinstance(channel, int) or (isinstance(channel, str) and channel.isdigit()):
            channel = f"can{channel}"
        can_id = CAN_ERR_FLAG | (msg.arbitration_id & 0x1FFFFFFF)
        self.file.write(f"({ts:f}) {channel} {can_id:08X}#{bytes(msg.data).hex().upper()}\n")


def open_writer(path: str | Path, channel: str = "can0"):
    """A listener that writes every frame to ``path`` (format from the suffix)."""
    path = Path(path)
    if path.suffix == ".log":
        return CandumpWriter(path, channel=channel)
    return can.Logger(path)


class FrameLog(can.Listener):
    """A log writer for both directions: received frames as a Notifier listener, sent frames
    through :meth:`sent` (written with ``is_rx`` false: candump's ``T``); one lock, since the
    Notifier thread and the senders' threads write to the same file."""

    def __init__(self, writer):
        self.writer = writer
        self._lock = threading.Lock()
        self._stopped = False   # frames after stop() are not logged (the file is closed)

    def on_message_received(self, msg: can.Message) -> None:
        with self._lock:
            if not self._stopped:
                self.writer.on_message_received(msg)

    def sent(self, msg: can.Message) -> None:
        tx = copy.copy(msg)
        tx.is_rx = False
        self.on_message_received(tx)

    def stop(self) -> None:
        with self._lock:
            if not self._stopped:
                self._stopped = True
                self.writer.stop()


def _error_line(line: str) -> can.Message | None:
    try:
        ts_part, channel, frame = line.split()[:3]
        can_id_s, data_s = frame.split("#", 1)
        can_id = int(can_id_s, 16)
    except ValueError:
        return None
    if not can_id & CAN_ERR_FLAG:
        return None
    return can.Message(timestamp=float(ts_part.strip("()")), arbitration_id=can_id & 0x1FFFFFFF,
                       is_error_frame=True, is_extended_id=True, channel=channel,
                       data=bytes.fromhex(data_s.strip()))


def read_log(path: str | Path) -> Iterator[can.Message]:
    """Frames of a log file in order (``can.LogReader``; ``.log`` with error classes)."""
    path = Path(path)
    if path.suffix != ".log":
        yield from can.LogReader(path)
        return
    with open(path) as f:
        for line in f:
            if not line.strip() or line.startswith("#"):
                continue
            err = _error_line(line)
            if err is not None:
                yield err
                continue
            yield from CanutilsLogReader(io.StringIO(line))
