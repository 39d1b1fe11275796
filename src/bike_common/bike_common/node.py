"""rclpy helpers every node of the stack uses: QoS profiles, typed parameters with ranges,
stamps, diagnostics, and ``run_node`` (the ``main()`` with clean shutdown)."""

from __future__ import annotations

import faulthandler
import gc
import math
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.signals import SignalHandlerOptions

from bike_common.executor import executor_kind, make_executor
from bike_common.realtime import RealtimeError, apply_realtime, drop_realtime

# ---------------------------------------------------------------------------- QoS (design table)
#: /bike/imu, /bike/joint_states, /bike/gnss: best effort, keep last 5.
SENSOR_QOS = qos_profile_sensor_data
#: /bike/state, /bike/tracking_cmd, /bike/cmd/steer_rate: reliable, keep last 1.
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
#: /bike/reference_path: reliable, transient local (late joiners get the last path).
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: status, prediction, diagnostics: the ROS default (reliable, keep last 10).
DEFAULT_QOS = QoSProfile(depth=10)

#: Writer history of the publishers of reliable topics (samples). Fast DDS makes a reliable
#: writer whose history is full of samples some reader has not acknowledged wait in publish()
#: for up to max_blocking_time (100 ms) per call; the recorder runs without real-time priority
#: and acknowledges late when the chain keeps both cores busy (measured: one /sim/ground_truth
#: publish took 327 ms with depth 10, stalling the plant; /bike/state had depth 1). 100 samples
#: is a second at 100 Hz. The depth is not part of QoS compatibility, so subscriptions keep
#: their own (depth 1 for the control topics: the newest sample only).
PUBLISH_DEPTH = 100


def publisher_qos(qos: QoSProfile) -> QoSProfile:
    """``qos`` with a writer history of at least :data:`PUBLISH_DEPTH` (keep last)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(qos.depth, PUBLISH_DEPTH),
                      reliability=qos.reliability, durability=qos.durability,
                      deadline=qos.deadline, lifespan=qos.lifespan, liveliness=qos.liveliness,
                      liveliness_lease_duration=qos.liveliness_lease_duration)


#: Publisher side of CONTROL_QOS and DEFAULT_QOS (see PUBLISH_DEPTH).
CONTROL_PUB_QOS = publisher_qos(CONTROL_QOS)
DEFAULT_PUB_QOS = publisher_qos(DEFAULT_QOS)


# ---------------------------------------------------------------------------- stamps
def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def stamp_to_sec(stamp) -> float:
    """builtin_interfaces/Time -> float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def take_before(pending: list, stamp_ns: int) -> list:
    """Remove and return, in order, the messages of ``pending`` whose header stamp is before
    ``stamp_ns`` (lockstep: a status of the state stamped t applies from the next state on)."""
    ready = [m for m in pending if stamp_to_ns(m.header.stamp) < stamp_ns]
    pending[:] = [m for m in pending if stamp_to_ns(m.header.stamp) >= stamp_ns]
    return ready


def all_finite(*values: float) -> bool:
    """True when every value is a finite float (no NaN, no Inf)."""
    return all(math.isfinite(v) for v in values)


# ---------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class ParamSpec:
    """A node parameter: name, default, description and (for numbers) an inclusive range."""

    name: str
    default: float | int | bool | str
    description: str
    min: float | int | None = None
    max: float | int | None = None
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(description=self.description, read_only=self.read_only)
        if self.min is not None and self.max is not None:
            if isinstance(self.default, bool):
                raise TypeError(f"parameter {self.name}: a bool has no range")
            if isinstance(self.default, int):
                d.integer_range = [IntegerRange(from_value=int(self.min), to_value=int(self.max),
                                                step=0)]
            else:
                d.floating_point_range = [FloatingPointRange(from_value=float(self.min),
                                                             to_value=float(self.max), step=0.0)]
        return d


class ParameterError(ValueError):
    """A parameter value was refused (out of range or wrong type)."""


def package_config(package: str, filename: str) -> Path | None:
    """``share/<package>/config/<filename>`` of the installed package, or None."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:  # pragma: no cover - always present with rclpy
        return None
    try:
        path = Path(get_package_share_directory(package)) / "config" / filename
    except PackageNotFoundError:
        return None
    return path if path.is_file() else None


def yaml_defaults(path: Path | None, node_name: str) -> dict:
    """The ``ros__parameters`` of ``node_name`` (or ``/**``) in a ROS parameter YAML file."""
    if path is None:
        return {}
    data = yaml.safe_load(Path(path).read_text()) or {}
    out: dict = {}
    for key in ("/**", node_name, "/" + node_name):
        section = data.get(key) or {}
        out.update(section.get("ros__parameters") or {})
    return out


def declare_parameters(node: Node, specs: Sequence[ParamSpec],
                       defaults: dict | None = None, read_only: bool = False) -> dict:
    """Declare every spec on ``node`` (YAML ``defaults`` override the spec defaults, command-line
    overrides win over both) and return ``{name: value}``.

    ``read_only``: every parameter is read-only (``ros2 param set`` is refused with rclpy's
    "read-only" reason), for a node that reads its parameters once at start: a node applies a
    set or refuses it, never accepts and ignores it (tests/test_node_params.py).

    A value outside its range or of the wrong type raises :class:`ParameterError` naming the
    parameter, the value and the allowed range; later ``set_parameters`` calls outside the range
    are refused by rclpy with the descriptor's range.
    """
    defaults = defaults or {}
    values = {}
    overrides = getattr(node, "_parameter_overrides", None)  # rclpy keeps --ros-args -p here
    for spec in specs:
        if node.has_parameter(spec.name):   # declared ahead (a node's ``setup``)
            values[spec.name] = node.get_parameter(spec.name).value
            continue
        if (isinstance(overrides, dict) and isinstance(spec.default, float)
                and spec.name in overrides
                and overrides[spec.name].type_ == Parameter.Type.INTEGER):
            # `-p speed_kmh:=14` arrives as an integer: accept it for a float parameter
            overrides[spec.name] = Parameter(spec.name, value=float(overrides[spec.name].value))
        default = defaults.get(spec.name, spec.default)
        if isinstance(spec.default, float) and isinstance(default, int):
            default = float(default)
        descriptor = spec.descriptor()
        descriptor.read_only = descriptor.read_only or read_only
        try:
            param = node.declare_parameter(spec.name, default, descriptor)
        except Exception as exc:  # rclpy raises several exception types here
            rng = f" (allowed {spec.min} .. {spec.max})" if spec.min is not None else ""
            raise ParameterError(f"parameter '{spec.name}' refused{rng}: {exc}") from exc
        values[spec.name] = param.value
    return values


# ---------------------------------------------------------------------------- diagnostics
#: the longest NaN window a node takes (``fault_nan_s``) [s]
MAX_NAN_FAULT_S = 10.0


class NanFault:
    """Fault injection into a node's own outputs (``bike faults run --fault nan:NODE``): a
    node that publishes NaN for a while, as a numerical bug would.

    Parameters it declares on ``node``: ``fault_injection`` (bool, read-only, default false:
    set by ``bike faults run`` at start, never on the bike) and ``fault_nan_s`` (s): setting
    it to S > 0 makes :meth:`active` true for the next S seconds of the node's clock (plant
    time in lockstep, so a ride is the same on any host). With ``fault_injection`` false a
    set is refused with its reason. The node asks :meth:`active` before each publish and
    writes NaN where it would have written its numbers."""

    def __init__(self, node: Node):
        from rcl_interfaces.msg import SetParametersResult

        self._result = SetParametersResult
        self.node = node
        node.declare_parameter("fault_injection", False, ParameterDescriptor(
            read_only=True, description="allow fault_nan_s (bike faults run; never on the "
            "bike)"))
        node.declare_parameter("fault_nan_s", 0.0, ParameterDescriptor(
            description="fault injection: publish NaN for this many seconds of the node "
            "clock from now (needs fault_injection)",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=MAX_NAN_FAULT_S,
                                                     step=0.0)]))
        self.enabled = bool(node.get_parameter("fault_injection").value)
        self.until_ns: int | None = None
        self.windows = 0       # windows started
        self.published = 0     # outputs written with NaN
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, params):
        for q in params:
            if q.name != "fault_nan_s":
                continue
            if not self.enabled:
                return self._result(successful=False, reason="fault_nan_s: fault injection "
                                    "is off (the node's fault_injection parameter, set at "
                                    "start by bike faults run)")
            secs = float(q.value)
            if secs > 0.0:
                self.until_ns = self.node.get_clock().now().nanoseconds + int(secs * 1e9)
                self.windows += 1
                self.node.get_logger().warn(f"fault injection: publishing NaN for {secs:g} s")
        return self._result(successful=True)

    def active(self) -> bool:
        """True while a NaN window runs (counted as one output written with NaN)."""
        if self.until_ns is None:
            return False
        if self.node.get_clock().now().nanoseconds < self.until_ns:
            self.published += 1
            return True
        self.until_ns = None
        self.node.get_logger().warn("fault injection: NaN window over")
        return False

    def summary(self) -> dict:
        return {"windows": self.windows, "published": self.published}


def diagnostic_array(node: Node, level: int, message: str, values: dict,
                     name: str | None = None) -> DiagnosticArray:
    """One-status DiagnosticArray for ``node``; level is DiagnosticStatus.OK/WARN/ERROR/STALE."""
    status = DiagnosticStatus(level=bytes([level]), name=name or node.get_fully_qualified_name(),
                              message=message, hardware_id=node.get_name())
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    arr = DiagnosticArray()
    arr.header.stamp = node.get_clock().now().to_msg()
    arr.status = [status]
    return arr


OK, WARN, ERROR, STALE = (DiagnosticStatus.OK[0], DiagnosticStatus.WARN[0],
                          DiagnosticStatus.ERROR[0], DiagnosticStatus.STALE[0])


# ---------------------------------------------------------------------------- main()
#: ``rclpy``: run_node leaves SIGINT and SIGTERM to rclpy's handler (for the comparison in
#: bench/bench_stop_signals.py); anything else: :class:`StopSignals`
SIGNALS_ENV = "BIKE_SIGNALS"


class StopSignals:
    """SIGINT and SIGTERM stop a node in order, on its main thread, between two callbacks.

    rclpy's own handler hands a signal to a thread of its own, which shuts the context down
    while the main thread goes on through the node's shutdown (its exit summary, the
    recorder's file, ``destroy_node``): the two ran at the same time, and a node died of
    SIGSEGV at its stop now and then (issue 25 item 7; bench/bench_stop_signals.py,
    tests/test_stop_signals.py). Here a first signal is only noted: a watcher thread woken
    by it (``signal.set_wakeup_fd``) wakes the executor, :meth:`spin` returns after the
    callback that runs, and the node shuts down alone: executor, ``on_shutdown``,
    ``destroy_node``, and the context last. Nothing is raised inside a callback or inside
    the node's constructor (a KeyboardInterrupt raised inside the recorder's write lost the
    chunk it was closing, about a second of a ride, in a fresh-clone CI run; one raised in a
    constructor left no node to shut down). A second signal raises KeyboardInterrupt
    wherever the main thread is, as a second Ctrl-C does.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: int | None = None
        self._lock = threading.Lock()
        self._executor = None
        self._r, self._w = os.pipe()
        os.set_blocking(self._w, False)
        self._old = {s: signal.signal(s, self._handler) for s in self.SIGNALS}
        self._old_fd = signal.set_wakeup_fd(self._w, warn_on_full_buffer=False)
        self._thread = threading.Thread(target=self._watch, name="bike-stop-signals",
                                        daemon=True)
        self._thread.start()

    #: the longest wait of one :meth:`spin` step: the stop's latency when a wake-up is lost
    STEP_S = 0.05

    def _handler(self, signum, _frame) -> None:
        if self.received is None:
            self.received = signum   # the spin ends after the callback that runs
            return
        raise KeyboardInterrupt      # a second signal: now

    def spin(self, executor) -> None:
        """Spin ``executor`` until a signal came (or the context went)."""
        while self.received is None and rclpy.ok(context=executor.context):
            executor.spin_once(timeout_sec=self.STEP_S)

    def _watch(self) -> None:
        while True:
            try:
                data = os.read(self._r, 64)
            except OSError:
                return
            if not data:
                return
            with self._lock:
                if self._executor is not None:
                    try:
                        self._executor.wake()
                    except Exception:  # noqa: BLE001 - shutting down: nothing to wake
                        pass

    def attach(self, executor) -> None:
        """Wake ``executor`` on a signal (until :meth:`detach`)."""
        with self._lock:
            self._executor = executor

    def detach(self) -> None:
        """Stop waking the executor: before it is shut down (its guard condition goes)."""
        with self._lock:
            self._executor = None

    def close(self) -> None:
        """Give the signals back to their previous handlers and end the watcher."""
        self.detach()
        signal.set_wakeup_fd(self._old_fd)
        for s, h in self._old.items():
            signal.signal(s, h)
        os.close(self._w)   # the watcher reads end of file and returns
        self._thread.join(timeout=1.0)
        os.close(self._r)


class _RclpySignals:
    """``$BIKE_SIGNALS=rclpy``: rclpy's own signal handling, kept only to measure against
    (bench/bench_stop_signals.py); nothing to attach or close."""

    def attach(self, executor) -> None:
        pass

    def detach(self) -> None:
        pass

    received = None

    def spin(self, executor) -> None:
        executor.spin()

    def close(self) -> None:
        pass


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Create the node, spin it, and shut down cleanly on Ctrl-C / SIGTERM / external shutdown.

    Returns the process exit code: 0 on a clean stop, 2 when a parameter,
    ``$BIKE_RT_PRIORITY`` or ``$BIKE_EXECUTOR`` was refused, 1 on any other error during
    construction or when ``node.on_shutdown()`` failed. Use as
    ``def main(args=None): sys.exit(run_node(...))``.

    Before ``rclpy.init`` it applies ``$BIKE_RT_PRIORITY`` (:mod:`bike_common.realtime`); once
    the node is built it freezes the garbage collector's view of the start-up objects and spins
    it on the executor ``$BIKE_EXECUTOR`` names (:mod:`bike_common.executor`: ``lean`` by
    default); when shutting down it first returns every thread to normal scheduling. SIGINT
    and SIGTERM are handled by :class:`StopSignals`, not by rclpy, so that the shutdown runs
    in one thread and the context goes last.
    """
    # a crash in the middleware (SIGSEGV, SIGABRT) leaves the Python stacks in the node's log
    faulthandler.enable()
    try:
        kind = executor_kind()
        sched = apply_realtime()
    except (RealtimeError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if os.environ.get(SIGNALS_ENV, "").strip() == "rclpy":   # the comparison's old way
        stops = _RclpySignals()
        rclpy.init(args=args)
    else:
        stops = StopSignals()
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    code = 0
    try:
        node = factory()
        if stops.received is not None:   # a signal while the node was built: no spin
            raise KeyboardInterrupt
        if sched != "normal scheduling":
            node.get_logger().info(sched)
        # everything built at start-up moves out of the collector's way: later collections
        # only walk what the callbacks allocate (full collections took 1-2 ms, 39 ms once in
        # mpc_node, during graph rides)
        gc.collect()
        gc.freeze()
        executor = make_executor(kind)
        executor.add_node(node)
        stops.attach(executor)
        stops.spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 2
    except Exception:
        # A callback that was already running when the signal handler shut the context down
        # fails to publish ("context is invalid"): that is part of a clean stop, not an error.
        if rclpy.ok():
            raise
    finally:
        if sched.startswith("SCHED_FIFO priority"):  # applied (not the refusal message)
            drop_realtime()
        stops.detach()
        if executor is not None:   # its wait set goes before the node and the context
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            on_shutdown = getattr(node, "on_shutdown", None)
            if callable(on_shutdown):
                try:
                    on_shutdown()
                except BaseException as exc:  # noqa: BLE001 - report, finish shutting down
                    # e.g. the recorder could not finish its file: not a clean stop
                    print(f"error: on_shutdown failed: {exc!r}", file=sys.stderr, flush=True)
                    code = code or 1
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
        stops.close()
    return code
