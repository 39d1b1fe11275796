"""estimator_node's initialisation and divergence guards, driven in process (no DDS traffic):
a ride fell after the filter initialised with v = -10.4 m/s at 3.9 m/s, diverged, and
published valid-flagged states with a lean of 1.5e5 deg."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bike_estimation.model import DELTA, PHI, PSI, V

pytestmark = pytest.mark.ros  # builds the node (rclpy, bike_msgs from the workspace)


@pytest.fixture
def node(ros_env, monkeypatch):
    import rclpy

    for k, v in ros_env.items():
        monkeypatch.setenv(k, v)
    rclpy.init()
    from bike_estimation.estimator_node import EstimatorNode

    n = EstimatorNode()
    yield n
    n.destroy_node()
    rclpy.try_shutdown()


def _ready_to_initialise(node, v_filter: float, v_wheel: float) -> None:
    """The state the node is in just before it initialises from the path heading: every
    sensor seen, a GNSS fix at the path start, the filter's own speed off."""
    node.est.reset(np.zeros(8), None, t0=1.0)
    node.est.x[V] = v_filter
    node.path = np.array([[0.0, 0.0, 0.3], [1.0, 0.3, 0.3]])
    node._fix = (1.0, 0.1, 0.0)
    node._last_wheel_speed = v_wheel
    node._seen_since_reset = {"gnss", "wheel", "steer"}


def test_initialisation_takes_the_speed_from_the_wheel(node):
    _ready_to_initialise(node, v_filter=-10.4, v_wheel=3.9)
    node._after_measurement()
    assert node.initialised and node.heading_source == "reference_path"
    assert node.est.x[V] == pytest.approx(3.9)
    assert node.est.x[PSI] == pytest.approx(0.3)
    assert math.sqrt(node.est.P[V, V]) <= 0.2
    assert node.filter_failures == 0


@pytest.mark.parametrize(("index", "value"), [(V, 80.0), (PHI, 2573.0), (DELTA, -2.0)])
def test_an_implausible_state_reinitialises_the_filter(node, index, value):
    _ready_to_initialise(node, v_filter=3.9, v_wheel=3.9)
    node._after_measurement()
    assert node.initialised
    node.est.x[index] = value  # finite, but no bike does this
    node._after_measurement()
    assert node.filter_failures == 1
    assert not node.initialised  # so what it publishes is valid=false until initialised again
