"""bike_sim.value_faults: what a faulty sensor reports (expected values: the module's rules,
worked by hand; the GNSS offset against bike_model.geo's ENU conversion)."""

import pytest

from bike_common.fault_windows import FaultSchedule, FaultWindow
from bike_model.geo import geodetic_to_enu
from bike_sim.value_faults import ValueFaultConfig, ValueFaults


def _faults(**windows):
    sched = FaultSchedule({k: FaultWindow(*v) for k, v in windows.items()})
    sched.t_release = 0.0   # the times below are ride times
    return ValueFaults(sched, ValueFaultConfig(gyro_step_rad_s=0.05, gnss_jump_m=20.0,
                                               gnss_drift_m_s=0.5, steer_offset_rad=0.1))


def test_a_stuck_imu_repeats_its_last_values_and_a_gyro_step_adds_on_every_axis():
    vf = _faults(imu_stuck=(1.0, 0.5), gyro_step=(2.0, 0.0))
    assert vf.imu(0.0, False, (0.1, 0.2, 0.3), (1, 2, 3)) == ((0.1, 0.2, 0.3), (1, 2, 3))
    assert vf.imu(0.99, False, (0.4, 0.5, 0.6), (4, 5, 6)) == ((0.4, 0.5, 0.6), (4, 5, 6))
    assert vf.imu(1.0, False, (9, 9, 9), (9, 9, 9)) == ((0.4, 0.5, 0.6), (4, 5, 6))   # stuck
    assert vf.imu(1.49, False, (8, 8, 8), (8, 8, 8)) == ((0.4, 0.5, 0.6), (4, 5, 6))
    assert vf.imu(1.5, False, (7, 7, 7), (7, 7, 7)) == ((7, 7, 7), (7, 7, 7))   # over
    gyro, _ = vf.imu(2.0, False, (0.0, 0.1, -0.1), (0, 0, 9.81))
    assert gyro == pytest.approx((0.05, 0.15, -0.05))
    assert vf.schedule.counts["imu_stuck"] == 2 and vf.schedule.counts["gyro_step"] == 1


def test_encoders_stuck_and_offset():
    vf = _faults(wheel_stuck=(1.0, 0.0), steer_offset=(1.0, 0.0))
    assert vf.joints(0.5, False, 0.02, 0.1, 3.0, 16.0) == (0.02, 0.1, 3.0, 16.0)
    steer, rate, angle, wheel_rate = vf.joints(1.0, False, 0.03, 0.2, 3.5, 15.0)
    assert (steer, rate, angle, wheel_rate) == (pytest.approx(0.13), 0.2, 3.0, 16.0)


def test_gnss_jump_and_drift_move_the_fix_east_by_the_metres_asked():
    vf = _faults(gnss_jump=(1.0, 0.099), gnss_drift=(3.0, 0.0))
    lat0, lon0 = 59.47979, 17.82856
    assert vf.gnss(0.9, False, lat0, lon0) == (lat0, lon0)
    lat, lon = vf.gnss(1.0, False, lat0, lon0)                 # the one fix of the jump
    e, n, _u = geodetic_to_enu(lat, lon, 0.0, (lat0, lon0, 0.0))
    assert e == pytest.approx(20.0, abs=0.01) and n == pytest.approx(0.0, abs=0.01)
    assert vf.gnss(1.1, False, lat0, lon0) == (lat0, lon0)     # the next: true again
    vf.gnss(3.0, False, lat0, lon0)                            # the drift starts here
    lat, lon = vf.gnss(5.0, False, lat0, lon0)
    e, _n, _u = geodetic_to_enu(lat, lon, 0.0, (lat0, lon0, 0.0))
    assert e == pytest.approx(0.5 * 2.0, abs=0.01)


def test_a_window_edge_on_a_sum_of_periods_counts():
    """Ride times are differences of sums of periods: 2.0 computed a hair short of it (as
    2.07 - 0.07 is) is inside."""
    vf = _faults(gnss_jump=(2.0, 0.099))
    t = 2.07 - 0.07
    assert t < 2.0
    lat, lon = vf.gnss(t, False, 59.0, 17.0)
    assert lon != 17.0


def test_bad_values_are_refused():
    with pytest.raises(ValueError, match="gyro_step_rad_s"):
        ValueFaultConfig(gyro_step_rad_s=float("nan"))
