"""BridgeCore on python-can's virtual bus: bad frames, watchdog, heartbeat, envelope, e-stop,
non-blocking transmit, Notifier error handling, fuzzing of the receive path, log replay."""

from __future__ import annotations

import gc
import itertools
import threading
import time

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bike_can_bridge.bridge_core import (
    ERROR,
    OK,
    WARN,
    BridgeConfig,
    BridgeCore,
    Sinks,
)
from bike_can_bridge.canlog import open_writer, read_log
from bike_can_bridge.protocol import (
    CAN_ERR_BUSOFF,
    CAN_ERR_CRTL,
    CAN_ERR_CRTL_ACTIVE,
    CAN_ERR_CRTL_RX_PASSIVE,
    CAN_ERR_RESTARTED,
    RX_REJECT_REASONS,
    Codec,
    error_frame,
)
from bike_common.waiting import wait_until

_chan = itertools.count()
CODEC = Codec()


def channel() -> str:
    return f"core-test-{next(_chan)}"


class FakeClock:
    def __init__(self, t: float = 100.0):
        self.t = t

    def __call__(self) -> float:
        return self.t


class Recorder:
    """A bus stand-in that keeps every sent frame (decoded)."""

    def __init__(self, fail: type[Exception] | None = None):
        self.sent: list = []
        self.fail = fail

    def send(self, msg, timeout=None):
        assert timeout == 0, "the bridge must never block on send"
        if self.fail is not None:
            raise self.fail("Transmit buffer full")
        self.sent.append((CODEC.by_id[msg.arbitration_id].name, CODEC.decode(msg)))

    def names(self):
        return [n for n, _ in self.sent]


def driver_status(**faults) -> can.Message:
    sig = dict.fromkeys(("FaultOvercurrent", "FaultOvertemp", "FaultUndervoltage",
                         "FaultEncoder", "FaultCmdTimeout", "FaultBridgeTimeout", "FaultTilt",
                         "FaultEStop"), 0)
    sig.update(faults)
    sig["DriverState"] = "ENABLED"
    return CODEC.encode("DRIVER_STATUS", sig)


def active_core(clock, **cfg):
    core = BridgeCore(Codec(), BridgeConfig(**cfg), clock=clock, record=True)
    bus = Recorder()
    core.start_streaming(bus, notifier=False, thread=False)
    return core, bus


def assert_counts_add_up(core):
    c = core.counters
    assert c["rx_total"] == c["rx_decoded"] + c["rx_error_frames"] + core.rejected_total()


# ------------------------------------------------------------------------- watchdog (clock)
def test_watchdog_fires_at_50_ms_and_recovers():
    clk = FakeClock()
    core, bus = active_core(clk)
    core.on_message_received(driver_status())
    assert core.command_steer(0.3) == "sent"
    core.command_speed(4.0)
    for dt in (0.005, 0.02, 0.045, 0.05):
        clk.t = 100.0 + dt
        core.tick()
    assert core.level() == OK and core.counters["watchdog_trips"] == 0
    core.on_message_received(driver_status())
    bus.sent.clear()
    clk.t = 100.0 + 0.0551  # first 5 ms tick after the 50 ms timeout
    core.tick()
    assert core.counters["watchdog_trips"] == 1 and core.level() == ERROR
    name, first = bus.sent[0]
    assert name == "STEER_CMD" and first["SteerRateCmd"] == 0.0
    assert first["SteerEnable"] == "DISABLED"
    drive = [v for n, v in bus.sent if n == "DRIVE_CMD"]
    assert drive and drive[0]["DriveMode"] == "STOP" and drive[0]["SpeedCmd"] == 0.0
    assert "steer_timeout" in core.status()["message"]
    # a fresh command clears the (non-latching) steer timeout
    assert core.command_steer(0.1) == "sent"
    core.tick()
    assert core.level() == OK


def test_driver_heartbeat_loss_stops_and_reports_error():
    clk = FakeClock()
    core, bus = active_core(clk, driver_timeout_s=0.1)
    assert core.command_steer(0.2) == "blocked"  # driver not seen yet: WARN, blocked
    assert core.level() == WARN
    core.on_message_received(driver_status())
    for i in range(1, 30):  # commands keep coming, heartbeats stop at t=0
        clk.t = 100.0 + 0.01 * i
        core.command_steer(0.2)
        core.tick()
    assert core.counters["heartbeat_losses"] == 1
    assert core.status()["reasons"] == "driver_heartbeat_lost" and core.level() == ERROR
    assert core.counters["commands_blocked"] >= 18
    assert bus.sent[-1][0] in ("STEER_CMD", "DRIVE_CMD", "BRIDGE_HEARTBEAT")
    assert any(n == "DRIVE_CMD" and v["DriveMode"] == "STOP" for n, v in bus.sent)
    core.on_message_received(driver_status())  # heartbeat back: recovers
    core.command_steer(0.2)
    assert core.level() == OK


def test_driver_fault_and_tilt_stop():
    clk = FakeClock()
    core, bus = active_core(clk)
    core.on_message_received(driver_status(FaultOvertemp=1))
    assert core.command_steer(0.2) == "blocked"
    assert "driver_fault" in core.status()["reasons"]
    core.on_message_received(driver_status(FaultTilt=1))
    assert core.status()["reasons"].split(",") == ["tilt"]


def test_envelope_clamps_and_counts():
    clk = FakeClock()
    core, bus = active_core(clk, steer_rate_max=5.0, speed_max=6.0)
    core.on_message_received(driver_status())
    assert core.command_steer(50.0) == "clamped"
    assert bus.sent[-1][1]["SteerRateCmd"] == 5.0
    assert core.command_steer(-7.0) == "clamped"
    assert bus.sent[-1][1]["SteerRateCmd"] == -5.0
    assert core.command_steer(float("nan")) == "rejected"
    assert core.command_speed(20.0) == "clamped"
    assert core.command_speed(-1.0) == "clamped"
    assert core.command_speed(float("inf")) == "rejected"
    c = core.counters
    assert (c["clamped_steer"], c["clamped_speed"], c["commands_rejected"]) == (2, 2, 2)
    with pytest.raises(ValueError):
        BridgeCore(config=BridgeConfig(steer_rate_max=25.0))


def test_estop_latches_until_reset():
    clk = FakeClock()
    core, bus = active_core(clk)
    core.on_message_received(driver_status())
    core.command_steer(0.2)
    core.on_message_received(CODEC.encode("ESTOP", {"EStopActive": "ACTIVE",
                                                    "EStopSource": "BUTTON"}))
    assert core.estop_latched and core.level() == ERROR
    assert ("DRIVE_CMD", "STOP") in [(n, v.get("DriveMode")) for n, v in bus.sent]
    assert core.command_steer(0.2) == "blocked"
    core.on_message_received(CODEC.encode("ESTOP", {"EStopActive": "RELEASED",
                                                    "EStopSource": "BUTTON"}))
    assert core.estop_latched  # RELEASED alone does not clear the bridge's latch
    assert core.reset_estop() == (False, "e-stop still active on the bus")
    clk.t += 0.5
    core.on_message_received(driver_status())
    ok, _ = core.reset_estop()
    assert ok and not core.estop_latched
    assert bus.sent[-1][0] == "ESTOP" and bus.sent[-1][1]["EStopActive"] == "RELEASED"
    assert core.command_steer(0.2) == "sent"


def test_bus_off_and_error_passive_policy():
    clk = FakeClock()
    core, bus = active_core(clk, bus_off_holdoff_s=0.5)
    core.on_message_received(driver_status())
    core.command_steer(0.1)
    core.on_message_received(error_frame(CAN_ERR_CRTL, bytes([0, CAN_ERR_CRTL_RX_PASSIVE])))
    assert core.error_passive and core.counters["error_passive_events"] == 1
    assert core.level() == OK or core.level() == WARN
    core.on_message_received(error_frame(CAN_ERR_BUSOFF))
    assert core.bus_off and core.level() == ERROR and core.counters["bus_off_events"] == 1
    assert core.command_steer(0.1) == "blocked"
    # traffic alone clears it only after the hold-off
    for _ in range(7):
        clk.t += 0.1
        core.on_message_received(driver_status())
    assert not core.bus_off
    core.on_message_received(error_frame(CAN_ERR_BUSOFF))
    core.on_message_received(error_frame(CAN_ERR_RESTARTED | CAN_ERR_CRTL,
                                         bytes([0, CAN_ERR_CRTL_ACTIVE])))
    assert not core.bus_off and not core.error_passive
    assert core.counters["rx_error_frames"] == 4


# ------------------------------------------------------------------------- transmit
def test_full_transmit_buffer_never_blocks():
    clk = FakeClock()
    core = BridgeCore(clock=clk)
    core.start_streaming(Recorder(fail=can.CanOperationError), notifier=False, thread=False)
    core.on_message_received(driver_status())
    t0 = time.perf_counter()
    for _ in range(200):
        core.command_steer(0.1)
        core.tick()
    dt = time.perf_counter() - t0
    assert core.counters["tx_buffer_full"] >= 200 and core.counters["tx_frames"] == 0
    assert dt < 0.5
    core2 = BridgeCore(clock=clk)
    core2.start_streaming(Recorder(fail=can.CanError), notifier=False, thread=False)
    core2.tick()
    assert core2.counters["tx_error"] >= 1


def test_virtual_bus_full_queue_is_counted():
    """python-can's virtual bus with a bounded receiver queue: sends beyond it fail fast."""
    ch = channel()
    bus = can.Bus(interface="virtual", channel=ch)
    can.Bus(interface="virtual", channel=ch, rx_queue_size=5)  # a peer that never reads
    core = BridgeCore(config=BridgeConfig(require_driver=False))
    core.start_streaming(bus, notifier=False, thread=False)
    t0 = time.perf_counter()
    for _ in range(50):
        core.command_steer(0.1)
    assert time.perf_counter() - t0 < 0.5
    assert core.counters["tx_frames"] + core.counters["tx_buffer_full"] + \
        core.counters["tx_error"] == 50
    bus.shutdown()


# ------------------------------------------------------------------------- bad frames (bus)
def _bad_frames():
    good = CODEC.encode("IMU_GYRO", {"GyroX": 0.1, "GyroY": 0.0, "GyroZ": 0.0})
    bad_len = can.Message(arbitration_id=0x190, is_extended_id=False, data=good.data[:6])
    bad_crc = can.Message(arbitration_id=0x190, is_extended_id=False,
                          data=bytes(good.data[:7]) + bytes([good.data[7] ^ 0x5A]))
    unknown = can.Message(arbitration_id=0x7AB, is_extended_id=False, data=b"\x00" * 8)
    unknown_ext = can.Message(arbitration_id=0x190, is_extended_id=True, data=good.data)
    remote = can.Message(arbitration_id=0x190, is_extended_id=False, is_remote_frame=True,
                         dlc=8)
    echo = CODEC.encode("STEER_CMD", {"SteerRateCmd": 0.0, "SteerEnable": "DISABLED"})
    return good, [("bad_length", bad_len), ("bad_checksum", bad_crc), ("unknown_id", unknown),
                  ("unknown_id", unknown_ext), ("remote_frame", remote),
                  ("repeated_counter", good), ("not_for_us", echo)]


def test_every_bad_frame_class_on_the_bus_is_counted_and_reception_continues():
    ch = channel()
    bridge_bus = can.Bus(interface="virtual", channel=ch)
    inject = can.Bus(interface="virtual", channel=ch)
    core = BridgeCore(config=BridgeConfig(require_driver=False), record=True)
    core.start_streaming(bridge_bus, thread=False)
    try:
        good, bad = _bad_frames()
        inject.send(good)
        for _, msg in bad:
            inject.send(msg)
        inject.send(error_frame(CAN_ERR_CRTL, bytes([0, CAN_ERR_CRTL_RX_PASSIVE])))
        inject.send(error_frame(CAN_ERR_BUSOFF))
        inject.send(CODEC.encode("IMU_GYRO", {"GyroX": 0.2, "GyroY": 0.0, "GyroZ": 0.0},
                                 counter=(good.data[6] >> 4) + 1))
        wait_until(lambda: core.counters["rx_total"] >= len(bad) + 4, timeout=5.0,
                   what="every injected frame received")
        c = core.counters
        for reason in {r for r, _ in bad}:
            assert c[reason] == sum(r == reason for r, _ in bad), reason
        assert c["rx_decoded"] == 2 and c["rx_error_frames"] == 2
        assert core.bus_off and core.error_passive and core.level() == ERROR
        assert "bus_off" in core.status()["message"]
        assert_counts_add_up(core)
    finally:
        core.stop_streaming()
        bridge_bus.shutdown()
        inject.shutdown()


def test_raising_listener_and_recv_errors_do_not_kill_reception():
    ch = channel()
    bridge_bus = can.Bus(interface="virtual", channel=ch)
    inject = can.Bus(interface="virtual", channel=ch)

    class Boom(can.Listener):
        def on_message_received(self, msg):
            raise RuntimeError("listener bug")

    flaky_calls = {"n": 0}
    real_recv = bridge_bus.recv

    def flaky_recv(timeout=None):
        flaky_calls["n"] += 1
        if flaky_calls["n"] % 7 == 0:
            raise can.CanOperationError("recv failed")
        return real_recv(timeout)

    bridge_bus.recv = flaky_recv
    core = BridgeCore(config=BridgeConfig(require_driver=False))
    core.start_streaming(bridge_bus, thread=False, listeners=(Boom(),))
    try:
        for i in range(40):
            inject.send(CODEC.encode("STEER_ENC", {"SteerAngle": 0.01 * i, "SteerRate": 0.0}))
        wait_until(lambda: core.counters["rx_decoded"] >= 40, timeout=5.0,
                   what="40 frames decoded")
        assert core.counters["rx_decoded"] == 40
        assert core.counters["listener_errors"] >= 40  # every Boom + the recv failures
        assert core.notifier.exception is not None  # it happened, and was handled
    finally:
        core.stop_streaming()
        bridge_bus.shutdown()
        inject.shutdown()


# ------------------------------------------------------------------------- watchdog (bus)
@pytest.mark.realtime   # wall-clock timing: make test runs it in the one-at-a-time phase
def test_watchdog_latency_measured_with_frame_timestamps():
    """Commands at 100 Hz, then none: the first drive stop frame on the bus follows the last
    enabled steer frame by at most 60 ms (frame timestamps of the virtual bus).

    64 ms was measured once in a CI rehearsal (cause not proven), and 63 ms in a fresh-clone
    run beside the other node-free tests on two workers: it runs with the timing tests, one
    at a time (marker ``realtime``; the 50 ms itself is tested on an injected clock,
    ``test_watchdog_fires_at_50_ms_and_recovers``). The pytest process holds
    every earlier test's objects, and a full garbage collection there can pause the safety
    thread for several ms; the node freezes its start-up objects (``run_node``:
    ``gc.freeze()``), and the test does the same for its window."""
    gc.collect()
    gc.freeze()
    try:
        _watchdog_latencies()
    finally:
        gc.unfreeze()


def _watchdog_latencies():
    latencies = [_watchdog_latency() for _ in range(3)]
    assert max(latencies) <= 0.060, latencies
    assert min(latencies) >= 0.050, latencies


def _watchdog_latency() -> float:
    """Last enabled steer frame to the first drive stop frame [s], by frame timestamps."""
    ch = channel()
    bridge_bus = can.Bus(interface="virtual", channel=ch)
    mon = can.Bus(interface="virtual", channel=ch)
    core = BridgeCore(config=BridgeConfig(require_driver=False))
    core.start_streaming(bridge_bus)
    frames = []

    def drive_stopped():
        while (m := mon.recv(timeout=0)) is not None:
            frames.append((m.timestamp, CODEC.by_id[m.arbitration_id].name, CODEC.decode(m)))
        return any(n == "DRIVE_CMD" and v["DriveMode"] == "STOP" for _, n, v in frames)

    try:
        core.command_speed(3.0)
        _at_100hz(lambda _: core.command_steer(0.1), 20)
        wait_until(drive_stopped, timeout=2.0, what="the watchdog's drive stop frame")
    finally:
        core.stop_streaming(send_disable=False)
        bridge_bus.shutdown()
        mon.shutdown()
    last = max(t for t, n, v in frames if n == "STEER_CMD" and v["SteerEnable"] == "ENABLED")
    stop = min(t for t, n, v in frames if n == "DRIVE_CMD" and v["DriveMode"] == "STOP")
    assert stop > last
    return stop - last


def _at_100hz(action, n: int) -> None:
    """Call ``action(i)`` for i in 0..n-1 at 100 Hz on absolute deadlines: the command stream
    the node produces (a stimulus rate, not a wait for the code under test)."""
    nxt = time.monotonic()
    for i in range(n):
        action(i)
        nxt += 0.01
        time.sleep(max(0.0, nxt - time.monotonic()))


# ------------------------------------------------------------------------- fuzzing
_frame_ids = st.one_of(st.sampled_from(sorted(CODEC.by_id)), st.integers(0, 0x7FF))


def _valid_frame():
    def build(name, counter, seed):
        m = CODEC.by_name[name]
        vals = {}
        for i, s in enumerate(m.signals):
            if s.name in ("Counter", "Checksum"):
                continue
            if s.choices:
                vals[s.name] = list(s.choices)[0]
            else:
                f = ((seed >> i) % 1000) / 999.0
                vals[s.name] = round((s.minimum + f * (s.maximum - s.minimum)) / s.scale) \
                    * s.scale
                vals[s.name] = min(max(vals[s.name], s.minimum), s.maximum)
        return CODEC.encode(name, vals, counter=counter)
    return st.builds(build, st.sampled_from(sorted(CODEC.by_name)), st.integers(0, 15),
                     st.integers(0, 2**32))


_random_frame = st.builds(
    lambda i, ext, data, ts: can.Message(arbitration_id=i, is_extended_id=ext, data=data,
                                         timestamp=ts),
    _frame_ids, st.booleans(), st.binary(min_size=0, max_size=8), st.floats(0, 10))
_error = st.builds(lambda cls, data: error_frame(cls, data), st.integers(0, 0x3FF),
                   st.binary(min_size=0, max_size=8))
_remote = st.builds(lambda i, dlc: can.Message(arbitration_id=i, is_extended_id=False,
                                               is_remote_frame=True, dlc=dlc),
                    _frame_ids, st.integers(0, 8))
_any_frame = st.one_of(_random_frame, _valid_frame(), _error, _remote)

def test_fuzz_receive_path_over_10000_frames():
    """Random, valid, error and remote frames: the receive path never raises and its
    counters add up; the 120 examples cover at least 10000 frames."""
    seen = []

    @settings(max_examples=120, deadline=None, suppress_health_check=list(HealthCheck))
    @given(st.lists(_any_frame, min_size=90, max_size=110))
    def fuzz(frames):
        core = BridgeCore(clock=FakeClock(), config=BridgeConfig(require_driver=False))
        core.start_streaming(Recorder(), notifier=False, thread=False)
        for f in frames:
            core.on_message_received(f)  # must never raise
        seen.append(len(frames))
        assert core.counters["rx_total"] == len(frames)
        assert_counts_add_up(core)

    fuzz()
    assert sum(seen) >= 10000, sum(seen)


# ------------------------------------------------------------------------- record / replay
@pytest.mark.parametrize("suffix", [".log", ".asc"])
def test_recorded_log_replays_to_the_same_values_and_counters(tmp_path, suffix):
    from bike_can_bridge.ecu import VirtualEcu

    ch = channel()
    bridge_bus = can.Bus(interface="virtual", channel=ch)
    ecu_bus = can.Bus(interface="virtual", channel=ch)
    inject = can.Bus(interface="virtual", channel=ch)
    path = tmp_path / f"rec{suffix}"
    writer = open_writer(path)
    core = BridgeCore(record=True)
    ecu = VirtualEcu(ecu_bus)
    ecu.start_thread()
    core.start_streaming(bridge_bus, listeners=(writer,))
    try:
        def command(i):
            core.command_steer(0.0)
            if i == 20:
                for _, msg in _bad_frames()[1]:
                    inject.send(msg)
                inject.send(error_frame(CAN_ERR_CRTL, bytes([0, CAN_ERR_CRTL_RX_PASSIVE])))

        _at_100hz(command, 60)
        wait_until(lambda: core.counters["bad_checksum"] == 1, timeout=2.0,
                   what="the injected frames received")
    finally:
        core.stop_streaming()
        ecu.stop()
        writer.stop()
        for b in (bridge_bus, ecu_bus, inject):
            b.shutdown()
    assert core.counters["samples_imu"] > 30 and core.counters["bad_checksum"] == 1

    replay = BridgeCore(record=True)
    for msg in read_log(path):
        replay.on_message_received(msg)
    rx_keys = ["rx_total", "rx_decoded", "rx_error_frames", *RX_REJECT_REASONS,
               "counter_jumps", "incomplete_samples", "samples_imu", "samples_joints",
               "samples_gnss"]
    assert {k: replay.counters[k] for k in rx_keys} == {k: core.counters[k] for k in rx_keys}
    assert len(replay.samples) == len(core.samples)
    t0a, t0b = core.samples[0].stamp, replay.samples[0].stamp
    for a, b in zip(core.samples, replay.samples, strict=True):
        assert type(a) is type(b)
        assert abs((a.stamp - t0a) - (b.stamp - t0b)) < 2e-6
        assert {k: v for k, v in vars(a).items() if k != "stamp"} == \
            {k: v for k, v in vars(b).items() if k != "stamp"}
    if suffix == ".log":  # the candump writer keeps the error class: same interpretation
        assert replay.counters["error_passive_events"] == core.counters["error_passive_events"]


# ------------------------------------------------------------------------- virtual ECU
def test_virtual_ecu_obeys_commands_estop_and_heartbeat():
    from bike_can_bridge.ecu import VirtualEcu

    ch = channel()
    bridge_bus = can.Bus(interface="virtual", channel=ch)
    ecu_bus = can.Bus(interface="virtual", channel=ch)
    events = []
    core = BridgeCore(sinks=Sinks(event=lambda lvl, txt: events.append((lvl, txt))))
    sim = VirtualEcu.make_sim(track=None, speed=4.0, disturbance=False, min_hold_s=0.0)
    ecu = VirtualEcu(ecu_bus, sim)
    ecu.start_thread()
    core.start_streaming(bridge_bus)
    try:
        wait_until(lambda: core.driver_seen, timeout=3.0, what="the driver's status")

        def steer_left(_):
            core.command_steer(0.5)
            core.command_speed(4.0)

        _at_100hz(steer_left, 20)
        wait_until(lambda: sim.plant.state[6] > 0.02 and core.counters["samples_imu"] > 5
                   and core.counters["samples_joints"] > 5, timeout=2.0,
                   what="steer moved left, samples arrived")
        assert ecu.first_steer is not None and abs(ecu.first_steer[1] - 0.5) < 1e-9
        assert not sim.held
        ecu.press_estop()
        wait_until(lambda: core.estop_latched and ecu.estop, timeout=2.0, what="e-stop latched")
        assert core.command_steer(0.5) == "blocked"
        # the ECU's own watchdog of the bridge heartbeat
        core.stop_streaming(send_disable=False)
        wait_until(lambda: ecu.bridge_timeout, timeout=2.0, what="the ECU's bridge timeout")
        assert ecu.counters["bridge_timeouts"] == 1
    finally:
        core.stop_streaming(send_disable=False)
        ecu.stop()
        bridge_bus.shutdown()
        ecu_bus.shutdown()
    assert any(lvl == ERROR and "E-STOP" in txt for lvl, txt in events)


def test_threads_stop_cleanly():
    ch = channel()
    bus = can.Bus(interface="virtual", channel=ch)
    core = BridgeCore(config=BridgeConfig(require_driver=False))
    before = threading.active_count()
    core.start_streaming(bus)
    core.stop_streaming()
    bus.shutdown()
    wait_until(lambda: threading.active_count() <= before, timeout=2.0,
               what="the bridge's threads ended")
