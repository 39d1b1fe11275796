"""SimPlant: launcher, release, sensor rates, determinism (no ROS)."""

import math

import numpy as np

from bike_model.plant import PHI, PSI, V, X, Y
from bike_sim.sim_plant import SimPlant, SimPlantConfig


def _count(events, kind):
    return sum(1 for e in events if e.kind == kind)


def test_launcher_holds_upright_and_rolls_straight_until_released():
    sim = SimPlant(config=SimPlantConfig(seed=1), x0=(1.0, 2.0, 0.5), v0=4.0)
    sim.advance_to(2.0)
    s = sim.plant.state
    assert sim.held
    assert s[PHI] == 0.0 and s[PSI] == 0.5 and s[V] == 4.0
    assert math.isclose(s[X], 1.0 + 8.0 * math.cos(0.5), abs_tol=1e-6)
    assert math.isclose(s[Y], 2.0 + 8.0 * math.sin(0.5), abs_tol=1e-6)
    assert math.isclose(sim.plant.distance, 8.0, abs_tol=1e-6)


def test_release_on_first_steer_command_then_unstable_without_control():
    sim = SimPlant(config=SimPlantConfig(seed=2, min_hold_s=0.5), v0=4.0)
    sim.command(steer_rate=0.0)
    sim.advance_to(0.3)
    assert sim.held  # min_hold_s not reached
    sim.advance_to(0.6)
    assert not sim.held
    sim.advance_to(15.0)  # zero steer rate + disturbance: the bike capsizes
    assert sim.fallen


def test_sensor_rates_and_event_times():
    sim = SimPlant(config=SimPlantConfig(seed=3, imu_rate_hz=100, gnss_rate_hz=10), v0=4.0)
    ev = sim.advance_to(2.0)
    # samples at t = 0, 0.01, ..., 2.0 inclusive: the one due at the time reached is returned
    assert _count(ev, "imu") == 201 and _count(ev, "joints") == 201
    assert _count(ev, "gnss") == 21
    assert ev[-1].t == sim.t
    t_imu = np.array([e.t for e in ev if e.kind == "imu"])
    assert np.allclose(np.diff(t_imu), 0.01, atol=1e-9)


def test_same_seed_same_run_and_different_seed_differs():
    def run(seed):
        sim = SimPlant(config=SimPlantConfig(seed=seed), v0=4.0)
        sim.command(steer_rate=0.1)
        ev = sim.advance_to(1.0)
        return sim.plant.state, [e.data.gyro[0] for e in ev if e.kind == "imu"]

    a, ga = run(5)
    b, gb = run(5)
    c, gc = run(6)
    assert np.array_equal(a, b) and ga == gb
    assert not np.array_equal(a, c)


def test_joint_events_carry_encoder_values():
    sim = SimPlant(config=SimPlantConfig(seed=4), v0=3.5)
    ev = [e for e in sim.advance_to(0.5) if e.kind == "joints"]
    last = ev[-1].data
    assert math.isclose(last["wheel_rate"] * sim.sensors.wheel_radius_m, 3.5,
                        abs_tol=sim.sensors.speed_quantum)
    assert last["steer"] == 0.0 and -math.pi <= last["wheel_angle"] < math.pi
