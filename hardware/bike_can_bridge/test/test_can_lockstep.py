"""The CAN path in lockstep, below ROS: the lockstep virtual ECU (``VirtualEcu(lockstep=True)``)
and the bridge's tick bookkeeping (:class:`bike_can_bridge.lockstep_link.LockstepLink`).

What a lockstep ride relies on (docs/can.md, "Lockstep"): the ECU sends nothing before tick 0,
integrates exactly one 10 ms tick per ``SIM_STEP`` of the next tick number (a repeated or
skipped one changes nothing), stamps the tick's samples ``1 s + plant time`` and ends them with
``SIM_TICK``; its protections age on plant time, however much wall time passes; an injected
bus-off silences the bike's frames but never the two simulator frames. The bridge publishes a
tick's samples in the sim plant's order with the tick's stamp and steps on at once when a
tick has no IMU sample. Expected values: the DBC's periods (IMU 100 Hz, GNSS 10 Hz, driver
status 50 Hz) and EcuConfig's 100 ms steer-command timeout.
"""

from __future__ import annotations

import time

import pytest

from bike_can_bridge.ecu import EcuConfig, VirtualEcu
from bike_can_bridge.lockstep_link import END_S, T0_NS, TICK_NS, LockstepLink
from bike_can_bridge.protocol import Codec
from bike_common.fault_windows import FaultWindow

CODEC = Codec()


class Bus:
    """What the ECU sends, decoded: (name, values, timestamp)."""

    def __init__(self):
        self.sent: list = []

    def send(self, msg, timeout=None):  # noqa: ARG002
        self.sent.append((CODEC.by_id[msg.arbitration_id].name, CODEC.decode(msg),
                          msg.timestamp))

    def take(self) -> list:
        out, self.sent = self.sent, []
        return out


def _ecu(faults=None, min_hold_s=1.0):
    bus = Bus()
    sim = VirtualEcu.make_sim(track="short", speed=14 / 3.6, seed=3, min_hold_s=min_hold_s)
    return VirtualEcu(bus, sim, lockstep=True, faults=faults), bus


def _step(ecu, tick):
    ecu.handle(CODEC.encode("SIM_STEP", {"Tick": tick}))


def _steer(ecu, rate=0.1):
    ecu.handle(CODEC.encode("STEER_CMD", {"SteerRateCmd": rate, "SteerEnable": "ENABLED"}))
    ecu.handle(CODEC.encode("BRIDGE_HEARTBEAT", {"BridgeState": "ACTIVE"}))


def test_the_lockstep_ecu_sends_nothing_before_tick_0_then_one_tick_per_step():
    ecu, bus = _ecu()
    _steer(ecu)
    assert bus.take() == [] and ecu.sim.t == 0.0       # nothing before tick 0
    _step(ecu, 0)
    tick0 = bus.take()
    names = [n for n, _, _ in tick0]
    assert names[-1] == "SIM_TICK" and tick0[-1][1]["Tick"] == 0
    # every sensor at plant time 0 (the GNSS too), and the driver's status
    assert {"STEER_ENC", "WHEEL_SPEED", "IMU_GYRO", "IMU_ACCEL", "GNSS_LAT", "GNSS_LON",
            "GNSS_ACC", "DRIVER_STATUS"} <= set(names)
    assert all(ts == pytest.approx(1.0, abs=1e-9) for n, _, ts in tick0 if n.startswith("IMU"))
    for k in range(1, 11):
        _step(ecu, k)
        frames = bus.take()
        names = [n for n, _, _ in frames]
        assert names[-1] == "SIM_TICK" and frames[-1][1]["Tick"] == k
        assert names.count("IMU_GYRO") == 1                        # 100 Hz: one per tick
        assert names.count("GNSS_LAT") == (1 if k % 10 == 0 else 0)  # 10 Hz
        assert names.count("DRIVER_STATUS") == (1 if k % 2 == 0 else 0)   # 50 Hz
        stamp = next(ts for n, _, ts in frames if n == "IMU_GYRO")
        assert stamp == pytest.approx(1.0 + 0.01 * k, abs=1e-9)
        assert ecu.sim.t == pytest.approx(0.01 * k, abs=1e-9)
    # a repeated step and one that skips ticks change nothing
    for tick in (10, 9, 12):
        _step(ecu, tick)
        assert bus.take() == [] and ecu.sim.t == pytest.approx(0.1, abs=1e-9)
    assert ecu.counters["sim_steps"] == 11 and ecu.counters["sim_steps_ignored"] == 3


def test_the_protections_age_on_plant_time_not_on_the_wall_clock():
    """EcuConfig's 100 ms steer-command timeout: a wall-clock pause longer than it changes
    nothing; 100 ms of ticks without a STEER_CMD trips it at the tick after."""
    ecu, bus = _ecu()
    assert EcuConfig().steer_cmd_timeout_s == 0.1
    _step(ecu, 0)
    _steer(ecu)                          # at plant time 0
    time.sleep(0.15)                     # wall time passes: nothing ages
    _step(ecu, 1)
    assert ecu.counters["cmd_timeouts"] == 0
    for k in range(2, 12):               # protections at t = 0.01 .. 0.10 s: not yet
        _step(ecu, k)
    assert ecu.counters["cmd_timeouts"] == 0
    _step(ecu, 12)                       # at t = 0.11 s: 110 ms without a command
    assert ecu.counters["cmd_timeouts"] == 1 and ecu.sim.steer_rate_cmd == 0.0
    bus.take()


def test_a_bus_off_silences_the_bikes_frames_but_not_the_simulator_frames():
    ecu, bus = _ecu(faults={"bus-off": FaultWindow(0.0, 0.0)}, min_hold_s=0.0)
    _step(ecu, 0)
    _steer(ecu)          # releases the launch rig: ride time starts, the bus goes off
    bus.take()
    for k in range(1, 4):
        _step(ecu, k)
        frames = bus.take()
        assert [n for n, _, _ in frames] == ["SIM_TICK"], frames
    assert ecu.counters["tx_fault_dropped"] > 0
    assert ecu.sim.t == pytest.approx(0.03, abs=1e-9)   # the physics goes on


def test_the_link_publishes_a_tick_in_the_sim_plants_order_and_steps_on_without_imu():
    link = LockstepLink(timeout_s=5.0, supervisor=True)
    assert link.on_tick(1, released=False, wall=0.0) is None      # tick 0 comes first
    link.add("gnss", "g0")
    link.add("imu", "i0")
    link.add("joints", "j0")
    samples, waits = link.on_tick(0, released=False, wall=0.0)
    assert samples == [("joints", "j0"), ("imu", "i0"), ("gnss", "g0")] and waits
    assert link.stamp_ns() == T0_NS and link.status_due()
    # before the first command the estimator's state answers; on the 50 ms and 100 ms grid
    # also the supervisor and the MPC
    assert not link.waits.on_state(T0_NS)
    assert not link.waits.on_mpc_status(T0_NS, commanded=False)
    assert link.waits.on_supervisor(T0_NS)
    assert link.next_tick() == 1
    link.add("joints", "j1")              # no IMU frame this tick (a dropout)
    samples, waits = link.on_tick(1, released=True, wall=0.01)
    assert samples == [("joints", "j1")] and not waits and link.waits.unanswered == 1
    assert link.plant_time() == pytest.approx(0.01) and not link.status_due()
    assert link.on_tick(5, released=True, wall=0.02) is None and link.out_of_order == 2
    # a tick unanswered for a second is sent again; the timeout names the silent node
    link.add("imu", "i2")
    link.on_tick(2, released=True, wall=1.0)
    assert not link.resend_due(1.5) and link.resend_due(2.1) and link.resent == 1
    assert link.overdue(5.0) is None
    assert "balance_node is silent" in link.overdue(6.5)
    # the goal (or a fall): END_S more of plant time, then no more steps
    link.end()
    end_tick = 2 + round(END_S * 1e9 / TICK_NS)
    assert link.next_tick() == 3
    link.tick = end_tick
    assert link.next_tick() is None and link.ended
