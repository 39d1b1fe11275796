"""Schema text resolution (rosbag2 layout) and decoding with mcap_ros2 (no rclpy)."""

from __future__ import annotations

import os

import pytest
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from bike_bag.schema import (
    SEPARATOR,
    SchemaError,
    definition_text,
    dependency_names,
    field_dependencies,
    find_msg_file,
    full_type_name,
)

HAVE_PREFIX = bool(os.environ.get("AMENT_PREFIX_PATH"))
needs_ament = pytest.mark.skipif(not HAVE_PREFIX, reason="AMENT_PREFIX_PATH not set")

CASES = {
    "bike_msgs/msg/BikeState": {"std_msgs/Header", "builtin_interfaces/Time"},
    "sensor_msgs/msg/Imu": {"std_msgs/Header", "builtin_interfaces/Time",
                            "geometry_msgs/Quaternion", "geometry_msgs/Vector3"},
    "nav_msgs/msg/Path": {"std_msgs/Header", "builtin_interfaces/Time",
                          "geometry_msgs/PoseStamped", "geometry_msgs/Pose",
                          "geometry_msgs/Point", "geometry_msgs/Quaternion"},
    "diagnostic_msgs/msg/DiagnosticArray": {"std_msgs/Header", "builtin_interfaces/Time",
                                            "diagnostic_msgs/DiagnosticStatus",
                                            "diagnostic_msgs/KeyValue"},
}


@needs_ament
@pytest.mark.parametrize("type_name", sorted(CASES))
def test_definition_has_every_dependency_once(type_name):
    text = definition_text(type_name)
    deps = dependency_names(text)
    assert set(deps) == CASES[type_name]
    assert len(deps) == len(set(deps))
    assert text.count(SEPARATOR + "\nMSG: ") == len(deps)
    # the root section is the type's own installed .msg text, unchanged
    pkg, _, name = type_name.split("/")
    own = find_msg_file(pkg, name).read_text().rstrip("\n")
    assert text.split("\n" + SEPARATOR)[0] == own


@needs_ament
def test_bikestate_round_trip_through_mcap_ros2():
    name = "bike_msgs/msg/BikeState"
    text = definition_text(name)
    assert "# [m] rear contact point" in text  # comments stay in
    enc = serialize_dynamic(name, text)[name]
    dec = generate_dynamic(name, text)[name]
    data = enc({"header": {"stamp": {"sec": 3, "nanosec": 7}, "frame_id": "map"}, "x": 1.5,
                "phi": -0.1, "covariance": [float(i) for i in range(64)], "valid": True})
    msg = dec(bytes(data))
    assert msg.header.stamp.sec == 3 and msg.header.frame_id == "map"
    assert msg.x == 1.5 and msg.phi == -0.1 and list(msg.covariance)[63] == 63.0
    assert msg.valid is True and msg.fallen is False


@needs_ament
def test_constants_parse_with_mcap_ros2():
    # NavSatFix/NavSatStatus carry constants (COVARIANCE_TYPE_*, STATUS_*)
    name = "sensor_msgs/msg/NavSatFix"
    text = definition_text(name)
    assert "COVARIANCE_TYPE_DIAGONAL_KNOWN" in text and "SERVICE_GALILEO = 8" in text
    enc = serialize_dynamic(name, text)[name]
    msg = generate_dynamic(name, text)[name](bytes(enc({"latitude": 59.5,
                                                        "position_covariance": [0.0] * 9})))
    assert msg.latitude == 59.5


def test_field_dependencies_rules():
    text = ("# comment with pkg/Type inside\nHeader header\nint32 A=1\nstring<=5 s\n"
            "Point[] pts\nother_pkg/Thing[3] t  # trailing\nfloat64[<=4] f\n"
            "string S=\"a # b\"\nother_pkg/msg/Deep d\n")
    assert field_dependencies(text, "mypkg") == [
        ("std_msgs", "Header"), ("mypkg", "Point"), ("other_pkg", "Thing"),
        ("other_pkg", "Deep")]


def test_local_prefix_and_missing(tmp_path):
    share = tmp_path / "share"
    (share / "a_msgs" / "msg").mkdir(parents=True)
    (share / "b_msgs" / "msg").mkdir(parents=True)
    (share / "a_msgs" / "msg" / "Outer.msg").write_text("b_msgs/Inner[] inner\nInner2 i2\n")
    (share / "a_msgs" / "msg" / "Inner2.msg").write_text("b_msgs/Inner x\n")
    (share / "b_msgs" / "msg" / "Inner.msg").write_text("# c\nint8 V=3\nfloat64 v\n")
    text = definition_text("a_msgs/msg/Outer", prefixes=[tmp_path])
    assert dependency_names(text) == ["b_msgs/Inner", "a_msgs/Inner2"]
    dec = generate_dynamic("a_msgs/msg/Outer", text)["a_msgs/msg/Outer"]
    enc = serialize_dynamic("a_msgs/msg/Outer", text)["a_msgs/msg/Outer"]
    msg = dec(bytes(enc({"inner": [{"v": 2.0}], "i2": {"x": {"v": 1.0}}})))
    assert msg.inner[0].v == 2.0 and msg.i2.x.v == 1.0
    with pytest.raises(SchemaError, match="no definition of nope_msgs/msg/X"):
        definition_text("nope_msgs/msg/X", prefixes=[tmp_path])
    (share / "a_msgs" / "msg" / "Broken.msg").write_text("c_msgs/Missing m\n")
    with pytest.raises(SchemaError, match="c_msgs/msg/Missing"):
        definition_text("a_msgs/Broken", prefixes=[tmp_path])


def test_type_names():
    assert full_type_name("sensor_msgs/Imu") == "sensor_msgs/msg/Imu"
    assert full_type_name("sensor_msgs/msg/Imu") == "sensor_msgs/msg/Imu"
    with pytest.raises(SchemaError):
        full_type_name("Imu")
