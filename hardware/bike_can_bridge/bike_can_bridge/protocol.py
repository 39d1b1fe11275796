"""The bike's CAN protocol: DBC codec, CRC-8 checksum, rolling counters, receive validation and
SocketCAN error-frame interpretation (pure Python: python-can + cantools, no rclpy).

Every frame of ``bike.dbc`` ends with two protection signals:

* ``Counter``: 4-bit rolling counter, one sequence per frame ID (0..15, wraps). A receiver
  rejects a frame whose counter equals the previous one of that ID (a stuck or replayed
  sender) and counts, but accepts, jumps (lost frames). After ``counter_reset_gap_s`` without
  that ID the sequence restarts (a rebooted sender may start anywhere).
* ``Checksum``: CRC-8 SAE J1850 (polynomial 0x1D, init 0xFF, final xor 0xFF, not reflected,
  check value 0x4B for ``b"123456789"``) over ``[id & 0xFF, id >> 8]`` followed by every
  payload byte except the checksum byte (the last one). Including the ID (as AUTOSAR E2E
  profiles do with their data ID) catches a payload delivered under the wrong ID.

Decoding is strict: the DLC must equal the DBC length (no truncated or excess bytes), and every
decoded physical value must lie inside the signal's DBC ``[min|max]`` range; choices are
decoded to their names (``NamedSignalValue``; compare with ``==`` to the string or ``.value``).
"""

from __future__ import annotations

import errno
import os
from dataclasses import dataclass, field
from pathlib import Path

import can
import cantools

__all__ = [
    "crc8_j1850", "dbc_path", "load_dbc", "Codec", "RxValidator", "RxResult", "ErrorInfo",
    "interpret_error_frame", "RX_REJECT_REASONS", "TX_NAMES", "RX_NAMES", "safe_send",
    "open_bus", "delay_summary",
]

#: Frames the bridge sends (the driver receives them) and frames the bridge receives.
TX_NAMES = ("STEER_CMD", "DRIVE_CMD", "BRIDGE_HEARTBEAT")
RX_NAMES = ("ESTOP", "STEER_ENC", "WHEEL_SPEED", "IMU_GYRO", "IMU_ACCEL", "GNSS_LAT",
            "GNSS_LON", "GNSS_ACC", "DRIVER_STATUS")

#: Why a frame was not decoded (each is a counter of the receive path).
RX_REJECT_REASONS = ("unknown_id", "remote_frame", "fd_frame", "bad_length", "bad_checksum",
                     "repeated_counter", "out_of_range", "decode_error", "not_for_us")

# ----------------------------------------------------------------------------- CRC-8 J1850
_CRC_TABLE = []
for _b in range(256):
    _c = _b
    for _ in range(8):
        _c = ((_c << 1) ^ 0x1D) & 0xFF if _c & 0x80 else (_c << 1) & 0xFF
    _CRC_TABLE.append(_c)
_CRC_TABLE = bytes(_CRC_TABLE)


def crc8_j1850(data: bytes | bytearray, crc: int = 0xFF) -> int:
    """CRC-8 SAE J1850: poly 0x1D, init 0xFF, xorout 0xFF, no reflection (``123456789`` ->
    0x4B)."""
    table = _CRC_TABLE
    for b in data:
        crc = table[crc ^ b]
    return crc ^ 0xFF


def frame_checksum(frame_id: int, payload: bytes | bytearray) -> int:
    """Checksum of a frame: CRC-8 J1850 over the 2 ID bytes and ``payload[:-1]``."""
    return crc8_j1850(bytes((frame_id & 0xFF, (frame_id >> 8) & 0xFF)) + bytes(payload[:-1]))


# ----------------------------------------------------------------------------- DBC
def dbc_path() -> Path:
    """The DBC: ``$BIKE_CAN_DBC``, else ``share/bike_can_bridge/bike.dbc`` of the installed
    package, else the source tree's ``hardware/bike_can_bridge/bike.dbc``."""
    env = os.environ.get("BIKE_CAN_DBC")
    if env:
        return Path(env)
    src = Path(__file__).resolve().parent.parent / "bike.dbc"
    if src.is_file():
        return src
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory("bike_can_bridge")) / "bike.dbc"
        if share.is_file():
            return share
    except Exception:  # noqa: BLE001 - not installed: fall through to the error
        pass
    raise FileNotFoundError("bike.dbc not found (set BIKE_CAN_DBC)")


def load_dbc(path: str | os.PathLike | None = None) -> cantools.database.can.Database:
    """Load the DBC with cantools' strict checks (overlapping signals etc. are errors)."""
    return cantools.database.load_file(str(path or dbc_path()), strict=True)


class Codec:
    """Encode and decode the bike's frames with the DBC (scaling and choices from the DBC).

    Parameters
    ----------
    db : cantools Database, optional
        Default: :func:`load_dbc`.
    """

    def __init__(self, db=None):
        self.db = db if db is not None else load_dbc()
        self.by_id = {m.frame_id: m for m in self.db.messages}
        self.by_name = {m.name: m for m in self.db.messages}
        for m in self.db.messages:
            names = [s.name for s in m.signals]
            if "Counter" not in names or "Checksum" not in names:
                raise ValueError(f"{m.name}: every frame needs Counter and Checksum")
            if m.get_signal_by_name("Checksum").start != 8 * (m.length - 1):
                raise ValueError(f"{m.name}: the Checksum must be the last byte")
            cnt = m.get_signal_by_name("Counter")
            if cnt.start != 8 * (m.length - 2) + 4 or cnt.length != 4:
                raise ValueError(f"{m.name}: the Counter must be the high nibble of byte L-2")
        self._tx_counter: dict[int, int] = {}

    def message(self, name: str):
        return self.by_name[name]

    def cycle_time_s(self, name: str) -> float:
        """``GenMsgCycleTime`` of the frame in seconds (0 when event-driven)."""
        return (self.by_name[name].cycle_time or 0) / 1000.0

    def signal_range(self, name: str, signal: str) -> tuple[float, float]:
        s = self.by_name[name].get_signal_by_name(signal)
        return float(s.minimum), float(s.maximum)

    def next_counter(self, frame_id: int) -> int:
        c = (self._tx_counter.get(frame_id, 15) + 1) & 0x0F
        self._tx_counter[frame_id] = c
        return c

    def encode(self, name: str, signals: dict, counter: int | None = None,
               timestamp: float = 0.0) -> can.Message:
        """A ready-to-send frame: ``signals`` (physical values or choice names) encoded strictly
        (out-of-range raises ``cantools.database.EncodeError``), the rolling ``counter`` (the
        next one of this ID when None) and the checksum filled in."""
        m = self.by_name[name]
        if counter is None:
            counter = self.next_counter(m.frame_id)
        sig = dict(signals)
        sig["Counter"] = counter & 0x0F
        sig["Checksum"] = 0
        data = bytearray(m.encode(sig, scaling=True, padding=False, strict=True))
        data[-1] = frame_checksum(m.frame_id, data)
        return can.Message(arbitration_id=m.frame_id, is_extended_id=False, data=data,
                           timestamp=timestamp)

    def decode(self, msg: can.Message) -> dict:
        """Strict decode (exact length, choices decoded, every value inside its DBC range);
        no counter or checksum check (see :class:`RxValidator`). Raises ``ValueError``."""
        m = self.by_id.get(msg.arbitration_id)
        if m is None or msg.is_extended_id:
            raise ValueError(f"unknown frame id 0x{msg.arbitration_id:X}")
        if len(msg.data) != m.length:
            raise ValueError(f"{m.name}: length {len(msg.data)} != {m.length}")
        values = m.decode(bytes(msg.data), decode_choices=True, scaling=True,
                          allow_truncated=False, allow_excess=False)
        check_ranges(m, values)
        return values


def check_ranges(m, values: dict) -> None:
    """Raise ``ValueError`` when a decoded value is outside its signal's DBC range (or a
    numeric value has no choice name where the signal defines choices for it: allowed)."""
    for s in m.signals:
        v = values[s.name]
        if isinstance(v, str) or hasattr(v, "name"):
            continue  # a choice name: inside the enumeration
        lo, hi = s.minimum, s.maximum
        tol = 0.5 * abs(s.scale)
        if (lo is not None and v < lo - tol) or (hi is not None and v > hi + tol):
            raise ValueError(f"{m.name}.{s.name} = {v} outside [{lo}, {hi}]")


# ----------------------------------------------------------------------------- receive path
@dataclass
class RxResult:
    """Outcome of :meth:`RxValidator.check`: ``status`` is ``"ok"``, ``"error_frame"`` or one
    of :data:`RX_REJECT_REASONS`; ``name``/``values`` are set for ``ok``."""

    status: str
    name: str | None = None
    values: dict | None = None
    counter_jump: int = 0
    detail: str = ""


@dataclass
class RxValidator:
    """Length, checksum, counter and range checks of received frames.

    Parameters
    ----------
    codec : Codec
    accept : iterable of frame names this receiver consumes (others known to the DBC are
        ``not_for_us``, e.g. the bridge's own commands echoed back).
    counter_reset_gap_s : float
        A frame arriving this long (by frame timestamps) after the previous one of its ID
        starts a new counter sequence.
    """

    codec: Codec
    accept: tuple[str, ...] = RX_NAMES
    counter_reset_gap_s: float = 1.0
    _last: dict = field(default_factory=dict)

    def __post_init__(self):
        self._accept_ids = {self.codec.by_name[n].frame_id for n in self.accept}

    def reset(self) -> None:
        self._last.clear()

    def check(self, msg: can.Message) -> RxResult:
        if msg.is_error_frame:
            return RxResult("error_frame")
        if msg.is_remote_frame:
            return RxResult("remote_frame")
        if msg.is_fd:
            return RxResult("fd_frame")
        m = None if msg.is_extended_id else self.codec.by_id.get(msg.arbitration_id)
        if m is None:
            return RxResult("unknown_id", detail=f"0x{msg.arbitration_id:X}")
        if m.frame_id not in self._accept_ids:
            return RxResult("not_for_us", m.name)
        data = msg.data
        if len(data) != m.length or msg.dlc != m.length:
            return RxResult("bad_length", m.name, detail=f"{len(data)} != {m.length}")
        if data[-1] != frame_checksum(m.frame_id, data):
            return RxResult("bad_checksum", m.name)
        counter = (data[(m.length - 2)] >> 4) & 0x0F  # Counter: high nibble of byte L-2
        ts = float(msg.timestamp or 0.0)
        last = self._last.get(m.frame_id)
        jump = 0
        if last is not None and abs(ts - last[1]) < self.counter_reset_gap_s:
            if counter == last[0]:
                return RxResult("repeated_counter", m.name, detail=str(counter))
            jump = ((counter - last[0]) & 0x0F) - 1
        try:
            values = m.decode(bytes(data), decode_choices=True, scaling=True,
                              allow_truncated=False, allow_excess=False)
        except Exception as exc:  # noqa: BLE001 - cantools raises several types
            return RxResult("decode_error", m.name, detail=str(exc))
        try:
            check_ranges(m, values)
        except ValueError as exc:
            return RxResult("out_of_range", m.name, detail=str(exc))
        self._last[m.frame_id] = (counter, ts)
        return RxResult("ok", m.name, values, counter_jump=jump)


# ----------------------------------------------------------------------------- error frames
# Linux include/uapi/linux/can/error.h: error class (in the CAN id) and data bytes.
CAN_ERR_TX_TIMEOUT = 0x001
CAN_ERR_LOSTARB = 0x002
CAN_ERR_CRTL = 0x004
CAN_ERR_PROT = 0x008
CAN_ERR_TRX = 0x010
CAN_ERR_ACK = 0x020
CAN_ERR_BUSOFF = 0x040
CAN_ERR_BUSERROR = 0x080
CAN_ERR_RESTARTED = 0x100
CAN_ERR_CNT = 0x200
# data[1] controller status
CAN_ERR_CRTL_RX_OVERFLOW = 0x01
CAN_ERR_CRTL_TX_OVERFLOW = 0x02
CAN_ERR_CRTL_RX_WARNING = 0x04
CAN_ERR_CRTL_TX_WARNING = 0x08
CAN_ERR_CRTL_RX_PASSIVE = 0x10
CAN_ERR_CRTL_TX_PASSIVE = 0x20
CAN_ERR_CRTL_ACTIVE = 0x40

_CLASS_NAMES = ((CAN_ERR_TX_TIMEOUT, "tx_timeout"), (CAN_ERR_LOSTARB, "lost_arbitration"),
                (CAN_ERR_CRTL, "controller"), (CAN_ERR_PROT, "protocol"),
                (CAN_ERR_TRX, "transceiver"), (CAN_ERR_ACK, "no_ack"),
                (CAN_ERR_BUSOFF, "bus_off"), (CAN_ERR_BUSERROR, "bus_error"),
                (CAN_ERR_RESTARTED, "restarted"), (CAN_ERR_CNT, "error_counters"))


@dataclass
class ErrorInfo:
    """What a SocketCAN error frame says."""

    classes: tuple[str, ...]
    bus_off: bool = False
    error_passive: bool = False
    warning: bool = False
    back_to_active: bool = False
    restarted: bool = False
    overflow: bool = False
    tx_errors: int | None = None
    rx_errors: int | None = None

    def describe(self) -> str:
        parts = list(self.classes) or ["unspecified"]
        if self.error_passive:
            parts.append("error_passive")
        if self.warning:
            parts.append("error_warning")
        if self.back_to_active:
            parts.append("error_active")
        if self.tx_errors is not None:
            parts.append(f"tec={self.tx_errors} rec={self.rx_errors}")
        return ",".join(parts)


def interpret_error_frame(msg: can.Message) -> ErrorInfo:
    """Decode a SocketCAN error frame (``msg.arbitration_id`` = error class mask, data per
    ``linux/can/error.h``). Frames without class bits (e.g. from log formats that keep only
    the fact of an error frame) read as a generic ``bus_error``."""
    cls = int(msg.arbitration_id) & 0x1FFFFFFF
    data = bytes(msg.data) + bytes(8)
    classes = tuple(n for bit, n in _CLASS_NAMES if cls & bit) or ("bus_error",)
    info = ErrorInfo(classes)
    info.bus_off = bool(cls & CAN_ERR_BUSOFF)
    info.restarted = bool(cls & CAN_ERR_RESTARTED)
    if cls & CAN_ERR_CRTL:
        st = data[1]
        info.error_passive = bool(st & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE))
        info.warning = bool(st & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING))
        info.back_to_active = bool(st & CAN_ERR_CRTL_ACTIVE)
        info.overflow = bool(st & (CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_OVERFLOW))
    if cls & CAN_ERR_CNT:
        info.tx_errors, info.rx_errors = data[6], data[7]
    return info


def error_frame(classes: int, data: bytes = b"", timestamp: float = 0.0) -> can.Message:
    """Build a SocketCAN-style error frame (tests, the virtual ECU's fault injection)."""
    return can.Message(arbitration_id=classes, is_error_frame=True, is_extended_id=True,
                       data=(bytes(data) + bytes(8))[:8], timestamp=timestamp)


# ----------------------------------------------------------------------------- transmit
def safe_send(bus: can.BusABC, msg: can.Message) -> str | None:
    """Send without blocking (``timeout=0``). Returns None when queued, else the failure kind:
    ``"tx_buffer_full"`` (``can.CanOperationError``: ENOBUFS, queue full) or ``"tx_error"``
    (any other ``can.CanError`` or OSError, e.g. the interface went down)."""
    try:
        bus.send(msg, timeout=0)
    except can.CanOperationError as exc:
        text = str(exc).lower()
        full = "buffer" in text or getattr(exc, "error_code", None) == errno.ENOBUFS
        return "tx_buffer_full" if full else "tx_error"
    except (can.CanError, OSError, ValueError):
        return "tx_error"
    return None


# ----------------------------------------------------------------------------- bus, timing
#: Interfaces whose bus is simulated in software: their frames are timestamped by the sender
#: (``preserve_timestamps``) instead of at the software bus's send call.
SENDER_STAMPED = ("remote", "virtual")


def open_bus(interface: str, channel: str, bitrate: int = 500000) -> can.BusABC:
    """``can.Bus`` for the bridge and the virtual ECU.

    On ``remote`` (python-can-remote: the server opens a python-can ``virtual`` bus per client
    with the client's options) and ``virtual`` the bus keeps the timestamp the sender put on
    the frame (``preserve_timestamps=True``). Both senders stamp with the wall clock
    (``time.time()``): the virtual ECU with the time of the sensor sample, the bridge with its
    send time. Otherwise the software bus would stamp a frame when the server's thread got
    round to forwarding it, after the sender's and the server's scheduling delays (a real bus
    has the frame on the wire at the sample instant and the kernel stamps it within
    microseconds). SocketCAN keeps its kernel receive timestamps.
    """
    kwargs = {"preserve_timestamps": True} if interface in SENDER_STAMPED else {}
    return can.Bus(interface=interface, channel=channel, bitrate=bitrate, **kwargs)


def close_bus(bus: can.BusABC) -> str | None:
    """Shut ``bus`` down; the error text if its interface could not (e.g. python-can-remote
    when the server went first: "Transport endpoint is not connected"), None otherwise.

    Either way the bus is marked shut down (``BusABC.shutdown``), so its ``__del__`` does not
    try again and print a traceback at interpreter exit."""
    try:
        bus.shutdown()
        return None
    except (OSError, can.CanError) as exc:
        can.BusABC.shutdown(bus)
        return repr(exc)


def delay_summary(delays_s, skip: int = 10) -> dict:
    """``{"n", "p50_ms", "p99_ms", "max_ms"}`` of delays in seconds (the first ``skip``
    dropped: start-up)."""
    d = sorted(float(x) * 1e3 for x in list(delays_s)[skip:])
    if not d:
        return {"n": 0}

    def pct(q: float) -> float:
        return round(d[min(len(d) - 1, int(round(q * (len(d) - 1))))], 3)

    return {"n": len(d), "p50_ms": pct(0.5), "p99_ms": pct(0.99), "max_ms": round(d[-1], 3)}
