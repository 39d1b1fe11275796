"""The bike record / replay / bag commands: argument handling and the pure commands."""

from __future__ import annotations

import argparse

import pytest

from bike_bag.cli import record_ros_args, register
from bike_bag.selection import TopicFilter, is_hidden
from bike_bag.synthetic import write_synthetic


def _parser():
    p = argparse.ArgumentParser(prog="bike")
    register(p.add_subparsers(dest="command"))
    return p


def test_record_options_become_recorder_parameters():
    a = _parser().parse_args(["record", "--output", "x y.mcap", "--topics", "^/bike/(imu|st)",
                              "--exclude", "it's", "--chunk-seconds", "1", "--poll-period",
                              "0.5", "--fsync-seconds", "0"])
    assert record_ros_args(a) == [
        "--ros-args", "-p", "output:='x y.mcap'", "-p", "topics_regex:='^/bike/(imu|st)'",
        "-p", "exclude_regex:='it''s'", "-p", "chunk_seconds:=1.0", "-p",
        "fsync_seconds:=0.0", "-p", "poll_period:=0.5"]
    assert record_ros_args(_parser().parse_args(["record"])) == ["--ros-args"]


def test_replay_options():
    a = _parser().parse_args(["replay", "f.mcap", "--rate", "2", "--topics", "/a", "/b",
                              "--start", "1.5", "--duration", "3", "--loop", "--clock"])
    assert (a.file, a.rate, a.topics, a.start, a.duration, a.loop, a.clock) == (
        "f.mcap", 2.0, ["/a", "/b"], 1.5, 3.0, True, True)


def test_bag_info_and_salvage_commands(tmp_path, capsys):
    write_synthetic(tmp_path / "cut.mcap", seconds=3.0, chunk_seconds=0.5, finish=False)
    p = _parser()
    a = p.parse_args(["bag", "salvage", str(tmp_path / "cut.mcap"), str(tmp_path / "ok.mcap")])
    assert a.func(a) == 0
    assert "recovered" in capsys.readouterr().out
    a = p.parse_args(["bag", "info", str(tmp_path / "ok.mcap")])
    assert a.func(a) == 0
    out = capsys.readouterr().out
    assert "/bike/state" in out and "bike_msgs/msg/BikeState" in out
    (tmp_path / "junk.mcap").write_text("junk")
    a = p.parse_args(["bag", "info", str(tmp_path / "junk.mcap")])
    assert a.func(a) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "not an MCAP" in err[0]


def test_topic_filter():
    f = TopicFilter()
    assert f("/bike/imu") and not f("/bike/_action/status") and is_hidden("/_x")
    f = TopicFilter(include="^/bike/", exclude="status$")
    assert f("/bike/imu") and not f("/bike/mpc/status") and not f("/diagnostics")
    assert TopicFilter(include_hidden=True)("/a/_hidden")
    with pytest.raises(ValueError, match="bad include regex"):
        TopicFilter(include="(")
