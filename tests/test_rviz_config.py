"""config/bike.rviz against the graph: every display reads a topic the graph publishes
(bike_common.topics), with the durability its publisher offers (a latched topic read volatile
shows nothing until it is published again), in the REP 105 frames."""

from __future__ import annotations

from pathlib import Path

import yaml

from bike_common import topics
from bike_common.node import LATCHED_QOS

RVIZ = Path(__file__).resolve().parents[1] / "config" / "bike.rviz"
#: the latched topics (LATCHED_QOS: transient local)
LATCHED = {topics.REFERENCE_PATH, topics.ROBOT_DESCRIPTION}


def _displays():
    cfg = yaml.safe_load(RVIZ.read_text())
    return cfg, cfg["Visualization Manager"]["Displays"]


def test_every_display_reads_a_topic_of_the_graph_with_its_durability():
    _, displays = _displays()
    names = {v for k, v in vars(topics).items() if k.isupper() and isinstance(v, str)
             and v.startswith("/")}
    seen = set()
    for d in displays:
        qos = d.get("Topic") or d.get("Description Topic")
        if qos is None:
            continue
        topic = qos["Value"]
        assert topic in names, (d["Name"], topic)
        want = "Transient Local" if topic in LATCHED else "Volatile"
        assert qos["Durability Policy"] == want, (d["Name"], topic, qos)
        assert qos["Reliability Policy"] == "Reliable", (d["Name"], topic)
        seen.add(topic)
    assert LATCHED_QOS.durability.name.lower() == "transient_local"
    assert {topics.ROBOT_DESCRIPTION, topics.REFERENCE_PATH, topics.MPC_PREDICTION,
            topics.ODOM, topics.MARKERS} <= seen


def test_the_view_is_in_map_following_base_link():
    cfg, displays = _displays()
    vm = cfg["Visualization Manager"]
    assert vm["Global Options"]["Fixed Frame"] == topics.MAP_FRAME
    assert vm["Views"]["Current"]["Target Frame"] == topics.BASE_FRAME
    model = next(d for d in displays if d["Class"] == "rviz_default_plugins/RobotModel")
    assert model["Description Source"] == "Topic" and model["Enabled"]
