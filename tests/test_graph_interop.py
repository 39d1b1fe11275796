"""A graph recording read back by outside tools: the ``mcap`` reader with the
``mcap-ros2-support`` DecoderFactory, as Foxglove / rosbag2 tooling would read it.

The checks of ``<repo>/../shared/tools/check_mcap.py`` written out with the project's own
reader (the shared script itself runs in test_integration_graph.py): header profile ``ros2``,
every schema ``ros2msg``,
every channel ``cdr``, every message decodes, the control and sensor topics at their rates
(+-15 %). Also: the summary's statistics agree with the messages read, schema names are
``pkg/msg/Type`` and each channel carries ``offered_qos_profiles``.
"""

from __future__ import annotations

import time
from collections import Counter

import pytest

#: topic -> nominal rate [Hz] (check_mcap.py's list)
RATES = {"/bike/imu": 100, "/bike/state": 100, "/bike/cmd/steer_rate": 100,
         "/bike/tracking_cmd": 10, "/bike/joint_states": 100}
RATE_TOLERANCE = 0.15


def check_recording(path) -> dict:
    """The conformance checks; returns the counts (raises AssertionError on a failure)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    count, first, last = Counter(), {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2", f"profile {header.profile!r}"
        summary = reader.get_summary()
        assert summary is not None, "no summary section"
        for schema in summary.schemas.values():
            assert schema.encoding == "ros2msg", f"{schema.name}: {schema.encoding}"
            assert schema.name.count("/msg/") == 1, f"schema name {schema.name!r}"
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr", f"{ch.topic}: {ch.message_encoding}"
            assert "offered_qos_profiles" in ch.metadata, f"{ch.topic}: no QoS metadata"
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr", \
                f"{channel.topic} encoded {schema.encoding}/{channel.message_encoding}"
            assert decoded is not None, f"{channel.topic}: message did not decode"
            t = channel.topic
            count[t] += 1
            first.setdefault(t, message.log_time)
            last[t] = message.log_time
    stats = summary.statistics
    assert stats is not None and stats.message_count == sum(count.values()), \
        (stats, sum(count.values()))
    bad = []
    for t, hz in RATES.items():
        if count[t] < 10:
            bad.append(f"{t} missing ({count[t]} messages)")
            continue
        rate = (count[t] - 1) / ((last[t] - first[t]) / 1e9)
        if abs(rate - hz) / hz > RATE_TOLERANCE:
            bad.append(f"{t} at {rate:.1f} Hz, want {hz}")
    assert not bad, "; ".join(bad)
    return dict(count)


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.ride
def test_graph_recording_reads_with_mcap_ros2(sim_short_ride):
    """The session's graph recording (conftest.sim_short_ride: the short track at 14 km/h,
    viz_node on) reads with the ``mcap`` reader and ``mcap_ros2``."""
    t0 = time.monotonic()
    _code, _report, stderr, out = sim_short_ride
    mcap = out / "run.mcap"
    assert mcap.exists(), stderr[-3000:]
    try:
        counts = check_recording(mcap)
    except AssertionError as exc:  # say what the nodes logged
        logs = "".join(f"\n--- {p.name}\n" + p.read_text(errors="replace")[-1500:]
                       for p in sorted((out / "logs").glob("*.log")))
        raise AssertionError(f"{exc}{logs}") from exc
    print(f"{sum(counts.values())} messages on {len(counts)} topics decode "
          f"({time.monotonic() - t0:.0f} s)")
    assert counts.get("/bike/reference_path", 0) >= 1  # latched, published before the ride
    # the bike as ROS tools see it (viz_node): frames, odometry, description, markers (the
    # ride lasts ~40 s: at least 6 s of each at its rate)
    assert counts.get("/tf_static", 0) >= 1 and counts.get("/robot_description", 0) >= 1
    for topic in ("/tf", "/bike/odom", "/sim/ground_truth/odom"):
        assert counts.get(topic, 0) > 0.8 * 100 * 6, (topic, counts.get(topic))
    assert counts.get("/bike/markers", 0) > 0.5 * 10 * 6, counts.get("/bike/markers")
