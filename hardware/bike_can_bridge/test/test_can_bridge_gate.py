"""The bridge's drive tied to control health (BridgeCore, injected clock, a recording bus).

What the bike relies on (docs/safety.md): the DRIVE_CMD speed never exceeds the supervisor's
speed limit; it ramps down at ``stop_decel`` (1 m/s^2) when speed commands stop for 300 ms or
a supervisor seen once is silent for 200 ms; steer commands that keep arriving DISABLED stop
the drive like a steer timeout does. Expected values come from the BridgeConfig defaults.
"""

from __future__ import annotations

import math

import pytest

from bike_can_bridge.bridge_core import ERROR, OK, BridgeConfig, BridgeCore
from bike_can_bridge.protocol import Codec
from bike_common.command_gate import STOPPING, TRACKING
from bike_model.plant import V

CODEC = Codec()


class Clock:
    def __init__(self, t: float = 100.0):
        self.t = t

    def __call__(self) -> float:
        return self.t


class Bus:
    def __init__(self):
        self.sent: list = []

    def send(self, msg, timeout=None):
        assert timeout == 0
        self.sent.append((CODEC.by_id[msg.arbitration_id].name, CODEC.decode(msg)))

    def drive(self):
        """DRIVE_CMD frames as {SpeedCmd, DriveMode} (without counter and checksum)."""
        return [{"SpeedCmd": v["SpeedCmd"], "DriveMode": v["DriveMode"]}
                for n, v in self.sent if n == "DRIVE_CMD"]


def _core(**cfg):
    clk = Clock()
    core = BridgeCore(Codec(), BridgeConfig(require_driver=False, **cfg), clock=clk)
    bus = Bus()
    core.start_streaming(bus, notifier=False, thread=False)
    return core, bus, clk


def _ride(core, clk, seconds, steer=True, speed=None, status=None, enable=True):
    """Advance in 5 ms ticks with steer commands at 100 Hz, speed commands and supervisor
    statuses at 10 Hz / 20 Hz where given."""
    n = int(round(seconds / 0.005))
    for k in range(n):
        clk.t = round(clk.t + 0.005, 6)
        if steer and k % 2 == 0:
            core.command_steer(0.0, enable=enable)
        if speed is not None and k % 20 == 0:
            core.command_speed(speed)
        if status is not None and k % 10 == 0:
            core.on_supervisor(*status)
        core.tick()


def test_speed_commands_timing_out_ramp_the_drive_down():
    core, bus, clk = _core()
    _ride(core, clk, 1.0, speed=4.0)
    assert bus.drive()[-1] == {"SpeedCmd": pytest.approx(4.0, abs=0.01), "DriveMode": "RUN"}
    _ride(core, clk, 1.3)   # steer keeps coming, speed commands stopped (the MPC died)
    last = bus.drive()[-1]
    # 300 ms timeout, then 1 m/s^2: 4.0 - 1.0 * (1.3 - 0.3 - ~0.1 since the last command)
    assert last["DriveMode"] == "RUN" and 2.9 <= last["SpeedCmd"] <= 3.2, last
    assert core.counters["own_stops"] == 1
    _ride(core, clk, 4.0)
    assert bus.drive()[-1]["SpeedCmd"] == pytest.approx(0.0, abs=0.01)
    assert core.status()["gate"] == "speed_timeout"


def test_supervisor_limit_and_loss():
    core, bus, clk = _core()
    _ride(core, clk, 0.5, speed=4.0, status=(TRACKING, math.inf, 0.5))
    assert bus.drive()[-1]["SpeedCmd"] == pytest.approx(4.0, abs=0.01)
    _ride(core, clk, 0.5, speed=4.0, status=(STOPPING, 2.0, 0.0))
    assert bus.drive()[-1]["SpeedCmd"] == pytest.approx(2.0, abs=0.01)
    # the supervisor dies: 200 ms later the bridge ramps down on its own from 2 m/s
    _ride(core, clk, 1.2, speed=4.0)
    assert bus.drive()[-1]["SpeedCmd"] == pytest.approx(1.0, abs=0.06)
    assert core.status()["gate"] == "supervisor_lost"
    assert not core.on_supervisor(17, 1.0, 0.1) and core.counters["supervisor_rejected"] == 1


def test_disabled_steer_frames_do_not_keep_the_drive_running():
    core, bus, clk = _core()
    _ride(core, clk, 0.5, speed=4.0)
    assert core.level() == OK
    bus.sent.clear()
    _ride(core, clk, 0.2, speed=4.0, enable=False)   # balance's zero, disabled commands
    assert core.level() == ERROR and "steer_disabled" in core.status()["reasons"]
    assert core.counters["steer_disabled_trips"] == 1
    drive = bus.drive()
    assert drive[-1] == {"SpeedCmd": 0.0, "DriveMode": "STOP"}
    # within steer_timeout_s (50 ms) of the last enabled command the drive still ran
    assert drive[0]["DriveMode"] == "RUN"
    _ride(core, clk, 0.1, speed=4.0)   # enabled commands again: the stop clears
    assert core.level() == OK and bus.drive()[-1]["DriveMode"] == "RUN"


def test_virtual_ecu_ramps_the_drive_down_without_drive_commands():
    """The ECU's own line of defence: no DRIVE_CMD RUN for 300 ms (drive_cmd_timeout_s) and
    its drive decelerates at 1 m/s^2 instead of keeping the last speed."""
    import can

    from bike_can_bridge.ecu import VirtualEcu

    clk = Clock(50.0)
    bus = can.Bus(interface="virtual", channel="gate-test-ecu")
    try:
        ecu = VirtualEcu(bus, VirtualEcu.make_sim(track=None, speed=4.0, disturbance=False,
                                                  min_hold_s=0.0), clock=clk)
        # released (the drive timeout is armed by RUN frames after the launch rig's release)
        ecu.handle(CODEC.encode("STEER_CMD", {"SteerRateCmd": 0.0, "SteerEnable": "ENABLED"}),
                   now=clk.t)
        ecu.step(clk.t + 0.002)
        for _ in range(10):   # 200 ms of drive commands at 50 Hz (a new counter each)
            clk.t = round(clk.t + 0.02, 6)
            ecu.handle(CODEC.encode("DRIVE_CMD", {"SpeedCmd": 4.0, "DriveMode": "RUN"}),
                       now=clk.t)
            ecu.step(clk.t)
        t_last = clk.t
        assert ecu.sim.speed_cmd == pytest.approx(4.0)
        while clk.t < t_last + 1.3:
            clk.t = round(clk.t + 0.01, 6)
            ecu.step(clk.t)
        assert ecu.counters["drive_timeouts"] == 1
        assert ecu.sim.speed_cmd == pytest.approx(3.0, abs=0.02)   # 4 - 1 m/s^2 x 1.0 s
        ecu.handle(CODEC.encode("DRIVE_CMD", {"SpeedCmd": 2.0, "DriveMode": "RUN"}),
                   now=clk.t)
        ecu.step(clk.t)
        assert ecu.sim.speed_cmd == pytest.approx(2.0) and not ecu.drive_timeout
    finally:
        bus.shutdown()


def test_virtual_ecu_keeps_the_launch_speed_while_the_rig_holds_the_bike():
    """Drive stops and speeds while the launch rig holds the bike (the bridge heartbeat lost
    for 200 ms, a STOP frame, a ramped-down RUN speed and then 400 ms without drive frames,
    as stalls while the nodes start gave) are counted, not applied, and arm no drive timeout:
    the bike is released at the launch speed, as from the sim plant node. After the release
    the frames apply again. (Before: CAN rides started up to 0.9 m/s slow, MSE 4x the sim
    ride's.)"""
    from bike_can_bridge.ecu import VirtualEcu

    clk = Clock(50.0)
    bus = Bus()
    ecu = VirtualEcu(bus, VirtualEcu.make_sim(track=None, speed=4.0, disturbance=False,
                                              min_hold_s=0.0), clock=clk)
    hb = {"BridgeState": "ACTIVE"}
    ecu.handle(CODEC.encode("BRIDGE_HEARTBEAT", hb), now=clk.t)
    while clk.t < 50.3:              # no heartbeat for 300 ms: the ECU's bridge timeout
        clk.t = round(clk.t + 0.01, 6)
        ecu.step(clk.t)
    assert ecu.bridge_timeout and ecu.sim.held
    ecu.handle(CODEC.encode("DRIVE_CMD", {"SpeedCmd": 0.0, "DriveMode": "STOP"}), now=clk.t)
    ecu.handle(CODEC.encode("BRIDGE_HEARTBEAT", hb), now=clk.t)
    ecu.handle(CODEC.encode("DRIVE_CMD", {"SpeedCmd": 3.0, "DriveMode": "RUN"}), now=clk.t)
    t_run = clk.t
    while clk.t < t_run + 0.4:       # past drive_cmd_timeout_s without drive frames
        clk.t = round(clk.t + 0.01, 6)
        ecu.handle(CODEC.encode("BRIDGE_HEARTBEAT", hb), now=clk.t)
        ecu.step(clk.t)
    assert ecu.counters["held_drive"] == 3 and ecu.counters["drive_timeouts"] == 0
    assert ecu.sim.speed_cmd == 4.0
    ecu.handle(CODEC.encode("STEER_CMD", {"SteerRateCmd": 0.0, "SteerEnable": "ENABLED"}),
               now=clk.t)
    for _ in range(50):              # 0.5 s ridden, heartbeats and steer commands at 100 Hz
        clk.t = round(clk.t + 0.01, 6)
        ecu.handle(CODEC.encode("BRIDGE_HEARTBEAT", hb), now=clk.t)
        ecu.handle(CODEC.encode("STEER_CMD", {"SteerRateCmd": 0.0,
                                              "SteerEnable": "ENABLED"}), now=clk.t)
        ecu.step(clk.t)
    assert not ecu.sim.held
    assert ecu.sim.speed_cmd == 4.0 and ecu.sim.plant.state[V] == pytest.approx(4.0, abs=0.01)
    ecu.handle(CODEC.encode("DRIVE_CMD", {"SpeedCmd": 3.5, "DriveMode": "RUN"}), now=clk.t)
    assert ecu.sim.speed_cmd == 3.5
    ecu.handle(CODEC.encode("DRIVE_CMD", {"SpeedCmd": 0.0, "DriveMode": "STOP"}), now=clk.t)
    assert ecu.sim.speed_cmd == 0.0 and ecu.counters["held_drive"] == 3


def test_virtual_ecu_waiting_for_the_bridge_starts_its_plant_at_the_first_bridge_frame():
    """``wait_for_bridge`` (the server and the ``virtual_ecu`` script): before the bridge's
    first frame the plant does not run and nothing is sent; plant time 0 is that frame, so
    the launch rig rolls the bike from when the bridge is up, as the sim plant node does from
    its own start."""
    from bike_can_bridge.ecu import VirtualEcu

    clk = Clock(50.0)
    bus = Bus()
    ecu = VirtualEcu(bus, VirtualEcu.make_sim(track=None, speed=4.0, disturbance=False),
                     clock=clk, wait_for_bridge=True)
    for _ in range(200):             # 2 s before the bridge is up
        clk.t = round(clk.t + 0.01, 6)
        ecu.step(clk.t)
    assert ecu.sim.t == 0.0 and bus.sent == [] and ecu.next_due() > clk.t
    ecu.handle(CODEC.encode("BRIDGE_HEARTBEAT", {"BridgeState": "IDLE"}), now=clk.t)
    t_up = clk.t
    for _ in range(50):
        clk.t = round(clk.t + 0.01, 6)
        ecu.step(clk.t)
    assert ecu.t0 == t_up and ecu.sim.t == pytest.approx(0.5, abs=0.002)
    names = [n for n, _v in bus.sent]
    assert names.count("IMU_GYRO") >= 49 and "DRIVER_STATUS" in names
    assert ecu.sim.plant.state[0] == pytest.approx(2.0, abs=0.02)   # rolled 4 m/s x 0.5 s


def _ecu_with_fault(name: str):
    """A virtual ECU (injected clock, recording bus) with fault ``name`` from ride time 0.2 s
    for 0.3 s, released by a first enabled steer command (ride time 0 there)."""
    from bike_can_bridge.ecu import VirtualEcu
    from bike_common.fault_windows import FaultWindow

    clk = Clock(50.0)
    bus = Bus()
    ecu = VirtualEcu(bus, VirtualEcu.make_sim(track=None, speed=4.0, disturbance=False,
                                              min_hold_s=0.0),
                     clock=clk, faults={name: FaultWindow(0.2, 0.3)})
    ecu.handle(CODEC.encode("STEER_CMD", {"SteerRateCmd": 0.0, "SteerEnable": "ENABLED"}),
               now=clk.t)
    return ecu, bus, clk


@pytest.mark.parametrize("name, kind, frames", [("imu-dropout", "imu", ("IMU_GYRO", "IMU_ACCEL")),
                                                ("gnss-loss", "gnss", ("GNSS_LAT", "GNSS_LON",
                                                                       "GNSS_ACC"))])
def test_virtual_ecu_sensor_faults_cut_that_sensors_frames_only(name, kind, frames):
    """``bike faults run imu-dropout:S / gnss-loss:S --plant can``: from ride time 0.2 s for
    0.3 s the ECU sends none of that sensor's frames (counted), every other frame goes on,
    and the plant integrates throughout, as the sim plant node's faults of the same names."""
    ecu, bus, clk = _ecu_with_fault(name)
    sent_at = []                     # (plant time after the step, frame name)
    for _ in range(80):              # 0.8 s
        clk.t = round(clk.t + 0.01, 6)
        n = len(bus.sent)
        ecu.handle(CODEC.encode("BRIDGE_HEARTBEAT", {"BridgeState": "ACTIVE"}), now=clk.t)
        ecu.handle(CODEC.encode("STEER_CMD", {"SteerRateCmd": 0.0, "SteerEnable": "ENABLED"}),
                   now=clk.t)
        ecu.step(clk.t)
        sent_at += [(ecu.sim.t, nm) for nm, _v in bus.sent[n:]]
    t_rel = ecu.faults_injected.t_release      # ride time = plant time - t_rel
    assert t_rel is not None
    inside = [nm for t, nm in sent_at if 0.22 <= t - t_rel <= 0.48]
    before = [nm for t, nm in sent_at if t - t_rel < 0.18]
    after = [nm for t, nm in sent_at if t - t_rel > 0.52]
    assert not set(frames) & set(inside), inside
    assert "STEER_ENC" in inside and "DRIVER_STATUS" in inside      # the others go on
    for part in (before, after):
        assert set(frames) <= set(part), part
    period = 0.01 if kind == "imu" else 0.1
    assert ecu.counters["sensor_fault_dropped"] == pytest.approx(0.3 / period, abs=1)
    assert ecu.sim.t == pytest.approx(0.8, abs=0.02)


@pytest.mark.parametrize("name", ["bus-off", "silent"])
def test_virtual_ecu_fault_windows_cut_its_frames_while_the_physics_goes_on(name):
    """``bike faults run``'s CAN faults (ecu --fault): from ride time 0.2 s for 0.3 s the ECU
    sends nothing (bus-off and silent) and, bus-off only, takes no frame; before and after it
    sends its 100 Hz sensor frames; the plant integrates throughout."""
    ecu, bus, clk = _ecu_with_fault(name)
    t_rel = None
    sent_in, sent_out, applied_in = 0, 0, 0
    for k in range(1, 81):   # 0.8 s at 100 Hz
        clk.t = round(50.0 + 0.01 * k, 6)
        n0 = len(bus.sent)
        cmds0 = ecu.counters["steer_cmds"]
        ecu.handle(CODEC.encode("STEER_CMD", {"SteerRateCmd": 0.0, "SteerEnable": "ENABLED"}),
                   now=clk.t)
        ecu.step(clk.t)
        if t_rel is None and not ecu.sim.held:
            t_rel = ecu.faults_injected.t_release
        ride = ecu.sim.t - (t_rel if t_rel is not None else ecu.sim.t)
        if 0.22 <= ride < 0.48:   # (a frame is taken before the step to its time)
            sent_in += len(bus.sent) - n0
            applied_in += ecu.counters["steer_cmds"] - cmds0
        elif ride >= 0.52:
            sent_out += len(bus.sent) - n0
    assert t_rel is not None
    assert sent_in == 0 and ecu.counters["tx_fault_dropped"] > 0
    assert sent_out > 0                       # the window ended: frames again
    if name == "bus-off":
        assert applied_in == 0 and ecu.counters["rx_fault_dropped"] > 0
    else:
        assert applied_in > 0                 # silent: it still listens
    assert ecu.sim.t == pytest.approx(0.8, abs=0.02)   # the physics never paused
