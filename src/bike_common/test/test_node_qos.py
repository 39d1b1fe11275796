"""Publisher QoS of reliable topics: deeper writer history, same policies (compatible)."""

import pytest

pytestmark = pytest.mark.ros


def test_publisher_qos_deepens_the_history_and_keeps_every_policy():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    from bike_common.node import (
        CONTROL_PUB_QOS,
        CONTROL_QOS,
        DEFAULT_PUB_QOS,
        DEFAULT_QOS,
        LATCHED_QOS,
        PUBLISH_DEPTH,
        publisher_qos,
    )

    for sub, pub in ((CONTROL_QOS, CONTROL_PUB_QOS), (DEFAULT_QOS, DEFAULT_PUB_QOS)):
        assert pub.depth == PUBLISH_DEPTH >= 100 and pub.history == HistoryPolicy.KEEP_LAST
        assert pub.reliability == sub.reliability == ReliabilityPolicy.RELIABLE
        assert pub.durability == sub.durability
    assert CONTROL_QOS.depth == 1          # subscribers of control topics: the newest only
    latched = publisher_qos(LATCHED_QOS)
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL and latched.depth == 100
    from rclpy.qos import QoSProfile

    assert publisher_qos(QoSProfile(depth=500)).depth == 500   # never shallower
