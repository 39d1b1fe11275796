"""The replayer in its own process against a counting subscriber process, and its errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bike_bag.bagfile import BagWriter
from bike_bag.synthetic import T0, write_synthetic
from bike_common.rosenv import executable
from bike_common.waiting import wait_until

pytestmark = pytest.mark.ros

HERE = Path(__file__).resolve().parent
COUNTER = HERE / "bag_test_counter.py"
SPAN = 2.0


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("bag_replay") / "synthetic.mcap"
    counts = write_synthetic(path, seconds=SPAN, state_hz=50.0, gnss_hz=10.0)
    return path, counts


def _replay(procs, ros_env, tmp_path, file, replay_args, counter_topics, expect,
            clock=False):
    """Replay ``file`` to a counter process; ``expect`` ``{topic: count}`` is what the test
    expects to arrive: the counter is stopped once it has (or 10 s after the replayer ended,
    and the test's own assertions report the difference)."""
    out, ready, live = tmp_path / "counts.json", tmp_path / "ready", tmp_path / "live.json"
    argv = [sys.executable, str(COUNTER), "--out", out, "--ready", ready, "--live", live]
    for t in counter_topics:
        argv += ["--topic", t]
    if clock:
        argv.append("--clock")
    counter = procs.start("counter", argv, env=ros_env)

    def started():
        assert counter.alive(), counter.log_text()
        return ready.exists()

    wait_until(started, timeout=30.0, what="the counter's subscriptions")
    rep = procs.start("replayer", [executable("bike_bag", "replayer"), file,
                                   "--wait-subscribers", "20", "--delay", "0.3",
                                   *replay_args], env=ros_env)
    rep.popen.wait(timeout=60)
    assert rep.popen.returncode == 0, rep.log_text()

    def arrived():
        got = json.loads(live.read_text()) if live.exists() else {}
        return all(got.get(t, 0) >= n for t, n in expect.items())

    try:
        wait_until(arrived, timeout=10.0, what="the expected messages at the counter")
    except TimeoutError:
        pass    # the assertions on the counts say what is missing
    assert counter.stop() == 0, counter.log_text()
    return json.loads(out.read_text()), rep.log_text()


def test_replay_republishes_everything_with_clock(procs, ros_env, tmp_path, recording):
    path, counts = recording
    got, log = _replay(procs, ros_env, tmp_path, path, ["--clock"], [
        "/bike/state=bike_msgs/msg/BikeState", "/bike/gnss=sensor_msgs/msg/NavSatFix",
        "/bike/reference_path=nav_msgs/msg/Path:latched"], counts, clock=True)
    assert {t: got[t]["count"] for t in counts} == counts, log
    span = got["/bike/state"]["last"] - got["/bike/state"]["first"]
    assert span == pytest.approx(SPAN, abs=0.3)
    assert got["/clock"]["count"] > 50
    assert got["/clock"]["last_value"] == pytest.approx((T0 + SPAN * 1e9) / 1e9, abs=0.05)
    assert "published" in log


def test_replay_rate_2_halves_the_duration_and_topics_filter(procs, ros_env, tmp_path,
                                                             recording):
    path, counts = recording
    got, log = _replay(procs, ros_env, tmp_path, path,
                       ["--rate", "2", "--topics", "/bike/state"], [
                           "/bike/state=bike_msgs/msg/BikeState",
                           "/bike/gnss=sensor_msgs/msg/NavSatFix"],
                       {"/bike/state": counts["/bike/state"]})
    assert got["/bike/state"]["count"] == counts["/bike/state"], log
    assert got["/bike/gnss"]["count"] == 0
    span = got["/bike/state"]["last"] - got["/bike/state"]["first"]
    assert span == pytest.approx(SPAN / 2, abs=0.2)


def _bad_files(tmp_path: Path, recording_path: Path) -> dict[str, Path]:
    files = {}
    files["not_mcap"] = tmp_path / "notes.mcap"
    files["not_mcap"].write_text("this is not an mcap file\n")
    data = recording_path.read_bytes()
    files["truncated"] = tmp_path / "truncated.mcap"
    files["truncated"].write_bytes(data[: len(data) // 2])
    files["unknown_schema"] = tmp_path / "unknown.mcap"
    w = BagWriter(files["unknown_schema"])
    cid = w.add_topic("/mystery", "no_such_msgs/msg/Thing", "float64 x\n")
    w.write(cid, T0, b"\x00\x01\x00\x00" + bytes(8))
    w.finish()
    files["missing"] = tmp_path / "missing.mcap"
    return files


def test_bad_files_exit_2_with_one_clear_line(tmp_path, recording, ros_env):
    files = _bad_files(tmp_path, recording[0])
    exe = str(executable("bike_bag", "replayer"))
    running = {name: subprocess.Popen([exe, str(f)], env=ros_env, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True)
               for name, f in files.items()}
    want = {"not_mcap": "not an MCAP file", "truncated": "truncated",
            "unknown_schema": "unknown message type no_such_msgs/msg/Thing",
            "missing": "no such file"}
    try:
        for name, p in running.items():
            out, err = p.communicate(timeout=60)
            lines = [ln for ln in err.splitlines() if ln.strip()]
            assert p.returncode == 2, (name, out, err)
            assert len(lines) == 1 and lines[0].startswith("error: "), (name, err)
            assert want[name] in lines[0], (name, err)
            assert "Traceback" not in err
    finally:
        for p in running.values():
            if p.poll() is None:
                p.kill()
                p.wait()


#: offered_qos_profiles in rosbag2's YAML form (string policies; one with durations, one without)
ROSBAG2_QOS = {
    "/bike/state": "- history: unknown\n  depth: 0\n  reliability: reliable\n"
                   "  durability: volatile\n  deadline:\n    sec: 9223372036\n"
                   "    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n"
                   "  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n"
                   "    nsec: 854775807\n  avoid_ros_namespace_conventions: false\n",
    "/bike/reference_path": "- history: unknown\n  depth: 0\n  reliability: reliable\n"
                            "  durability: transient_local\n"
                            "  liveliness: automatic\n  avoid_ros_namespace_conventions: false\n",
}


def write_rosbag2_layout(path: Path, n_state: int = 40) -> dict[str, int]:
    """An MCAP laid out as rosbag2's MCAP storage plugin writes one, made with the mcap
    library: profile ros2, chunks without compression, one ros2msg schema per type, channels
    with ``offered_qos_profiles`` and ``topic_type_hash``, messages with sequence 0 and
    publish time = log time, the ``rosbag2`` metadata record {ROS_DISTRO: jazzy}."""
    from mcap.writer import CompressionType, Writer

    from bike_bag.synthetic import encoder, stamp

    enc_state, txt_state = encoder("bike_msgs/msg/BikeState")
    enc_path, txt_path = encoder("nav_msgs/msg/Path")
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE)
        w.start(profile="ros2", library="libmcap 1.4.0")
        s_state = w.register_schema("bike_msgs/msg/BikeState", "ros2msg", txt_state.encode())
        s_path = w.register_schema("nav_msgs/msg/Path", "ros2msg", txt_path.encode())
        c_state = w.register_channel("/bike/state", "cdr", s_state, {
            "offered_qos_profiles": ROSBAG2_QOS["/bike/state"],
            "topic_type_hash": "RIHS01_" + "0" * 64})
        c_path = w.register_channel("/bike/reference_path", "cdr", s_path, {
            "offered_qos_profiles": ROSBAG2_QOS["/bike/reference_path"],
            "topic_type_hash": "RIHS01_" + "1" * 64})
        t0 = T0
        w.add_message(c_path, log_time=t0, publish_time=t0, sequence=0, data=bytes(enc_path(
            {"header": {"stamp": stamp(t0), "frame_id": "map"}, "poses": []})))
        for i in range(n_state):
            t = t0 + i * 20_000_000
            w.add_message(c_state, log_time=t, publish_time=t, sequence=0, data=bytes(enc_state(
                {"header": {"stamp": stamp(t), "frame_id": "map"}, "x": float(i),
                 "covariance": [0.0] * 64, "valid": True})))
        w.add_metadata("rosbag2", {"ROS_DISTRO": "jazzy"})
        w.finish()
    return {"/bike/reference_path": 1, "/bike/state": n_state}


def test_replays_a_file_laid_out_as_rosbag2_writes_it(procs, ros_env, tmp_path):
    path = tmp_path / "rosbag2_layout.mcap"
    counts = write_rosbag2_layout(path)
    got, log = _replay(procs, ros_env, tmp_path, path, [], [
        "/bike/state=bike_msgs/msg/BikeState",
        "/bike/reference_path=nav_msgs/msg/Path:latched"], counts)
    assert {t: got[t]["count"] for t in counts} == counts, log
    span = got["/bike/state"]["last"] - got["/bike/state"]["first"]
    assert span == pytest.approx(39 * 0.02, abs=0.2)   # played with the recorded timing
