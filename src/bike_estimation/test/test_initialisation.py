"""The estimate's initialisation and divergence guards (bike_estimation.initialisation), without
rclpy. The regression case: a ride initialised with the filter's v = -10.4 m/s while the wheel
said 3.9 m/s, diverged, and published valid-flagged states with a lean of 1.5e5 deg."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bike_estimation.initialisation import (
    InitSigmas,
    heading_prior,
    implausible,
    initial_state,
    path_heading_near,
    path_rows,
)
from bike_estimation.model import DELTA, PHI, PSI, V, X, Y

PATH = np.array([[0.0, 0.0, 0.3], [1.0, 0.3, 0.3]])
SIGMAS = InitSigmas(heading=0.05, wheel=0.05)


def test_initial_state_takes_the_speed_from_the_wheel_and_the_path_heading():
    x = np.zeros(8)
    x[V] = -10.4
    psi, src = heading_prior(None, PATH, (1.0, 0.1, 0.0), radius=3.0)
    assert (psi, src) == (0.3, "reference_path")
    x0, P0 = initial_state(x, np.eye(8), t=1.0, psi=psi, wheel_speed=3.9,
                           fix=(1.0, 0.1, 0.0), sigmas=SIGMAS)
    assert x0[V] == pytest.approx(3.9)
    assert x0[PSI] == pytest.approx(0.3)
    assert math.sqrt(P0[V, V]) == pytest.approx(0.1)   # the wheel sigma, at least 0.1
    assert math.sqrt(P0[PSI, PSI]) == pytest.approx(0.05)
    assert P0[PSI, V] == 0.0 and P0[X, PHI] == 0.0      # decorrelated
    assert x[V] == -10.4                                 # the input is not modified


def test_position_is_carried_from_the_fix_along_the_heading():
    # 0.5 s after a fix at (2, 1), at 4 m/s along +y: 2 m further north (closed form)
    x0, P0 = initial_state(np.zeros(8), np.eye(8), t=10.5, psi=math.pi / 2, wheel_speed=4.0,
                           fix=(10.0, 2.0, 1.0), sigmas=SIGMAS)
    assert (x0[X], x0[Y]) == pytest.approx((2.0, 3.0))
    assert P0[X, X] == P0[Y, Y] == pytest.approx(0.25)
    # without a fix the position stays the filter's, with its covariance
    x1, P1 = initial_state(np.full(8, 0.5), 2 * np.eye(8), t=1.0, psi=0.0, wheel_speed=1.0,
                           fix=None, sigmas=SIGMAS)
    assert (x1[X], x1[Y], P1[X, X]) == (0.5, 0.5, 2.0)


@pytest.mark.parametrize(("index", "value"), [(V, 80.0), (PHI, 2573.0), (DELTA, -2.0)])
def test_an_implausible_state_is_named(index, value):
    x = np.zeros(8)
    assert implausible(x, np.eye(8), max_speed=25.0) is None
    x[index] = value  # finite, but no bike does this
    assert implausible(x, np.eye(8), max_speed=25.0).startswith("implausible state")


def test_a_non_finite_state_or_covariance_is_named():
    P = np.eye(8)
    P[2, 3] = math.nan
    assert implausible(np.zeros(8), P, 25.0) == "state or covariance not finite"
    assert implausible(np.full(8, math.inf), np.eye(8), 25.0) == "state or covariance not finite"


def test_heading_prior_parameter_first_then_a_near_path_pose():
    assert heading_prior(1.2, PATH, (0.0, 0.0, 0.0), 3.0) == (1.2, "parameter")
    assert heading_prior(None, PATH, (0.0, 50.0, 0.0), 3.0) == (None, "")   # too far
    assert heading_prior(None, None, (0.0, 0.0, 0.0), 3.0) == (None, "")
    assert heading_prior(None, PATH, None, 3.0) == (None, "")
    assert path_heading_near(PATH, 0.9, 0.3, 0.5) == 0.3


def test_path_rows_from_quaternions_and_from_the_next_pose():
    yaw = 0.7   # a pure yaw quaternion (0, 0, sin(yaw/2), cos(yaw/2))
    rows = path_rows([(0.0, 0.0, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)),
                      (1.0, 0.0, 0.0, 0.0, 0.0, 0.0),          # unset: towards the next
                      (1.0, 1.0, 0.0, 0.0, 0.0, 0.0),          # unset, last: dropped
                      (math.nan, 0.0, 0.0, 0.0, 0.0, 1.0)])    # not finite: dropped
    assert rows.shape == (2, 3)
    assert rows[0, 2] == pytest.approx(yaw)
    assert rows[1, 2] == pytest.approx(math.pi / 2)
    assert path_rows([]) is None
    assert path_rows([(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)]) is None
