"""The ``ros2`` shim's test-day verbs against real nodes (issue 26 item 3): ``node info``,
``param dump``, ``topic pub`` (received by ``topic echo``), ``lifecycle get|set`` on the CAN
bridge, ``interface show`` and ``bag info``; their output in ros2cli's format. The first
verbs (``topic list|echo|hz|info``, ``param get|set|list``, ``service``, ``node list``) are
src/bike_common/test/test_ros2_shim.py's."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import yaml

from bike_common import ros2_shim
from bike_common.rosenv import executable, repo_root
from bike_common.waiting import wait_until

SHIM = repo_root() / "scripts" / "ros2shim" / "ros2"


def _shim(env, *args, timeout=60):
    return subprocess.run([str(SHIM), *args], env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_interface_show_expands_nested_types_like_ros2interface(capsys):
    """ros2interface's layout: the file as installed, each nested type's fields under its
    field one tab deeper, without their comments (checked against std_msgs/Header and
    geometry_msgs/Point's installed files)."""
    assert ros2_shim.main(["interface", "show", "geometry_msgs/msg/PointStamped"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[out.index("std_msgs/Header header") + 1] == "\tbuiltin_interfaces/Time stamp"
    assert "\t\tint32 sec" in out and "\tstring frame_id" in out
    assert out[out.index("Point point") + 1:] == ["\tfloat64 x", "\tfloat64 y", "\tfloat64 z"]
    assert ros2_shim.main(["interface", "show", "std_srvs/srv/SetBool"]) == 0
    srv = capsys.readouterr().out.splitlines()
    assert "---" in srv and srv[0].startswith("bool data")
    assert ros2_shim.main(["interface", "show", "bike_msgs/msg/NoSuch"]) == 1
    assert "Unknown interface 'bike_msgs/msg/NoSuch'" in capsys.readouterr().err
    assert ros2_shim.main(["interface", "show", "bike_msgs"]) == 1


def test_bag_info_is_bike_bag_info(tmp_path):
    from bike_bag.synthetic import write_synthetic

    write_synthetic(tmp_path / "ride.mcap", seconds=1.0)
    env = {**os.environ}
    out = _shim(env, "bag", "info", str(tmp_path / "ride.mcap"))
    assert out.returncode == 0, out
    assert "/bike/state" in out.stdout and "duration:" in out.stdout
    out = _shim(env, "bag", "info", str(tmp_path / "none.mcap"))
    assert out.returncode == 2 and "no such file" in out.stderr


@pytest.mark.ros
def test_node_info_param_dump_and_topic_pub_against_real_nodes(procs, ros_env):
    env = {**ros_env, "PATH": os.environ["PATH"]}
    plant = procs.start("plant", [executable("bike_sim", "plant_node"), "--ros-args",
                                  "-p", "min_hold_s:=0.5", "-p", "seed:=7"], env=env)
    assert plant.wait_for_log("plant on track", 60.0), plant.log_text()

    def info():
        r = _shim(env, "node", "info", "/plant_node")
        return r if r.returncode == 0 and "/bike/imu:" in r.stdout else None
    out = wait_until(info, 30.0, interval=0.5, what="node info")
    lines = out.stdout.splitlines()
    assert lines[0] == "/plant_node" and "  Publishers:" in lines and "  Subscribers:" in lines
    assert "    /bike/imu: sensor_msgs/msg/Imu" in lines
    assert "    /bike/cmd/steer_rate: bike_msgs/msg/SteerRateCommand" in lines
    assert "    /plant_node/get_parameters: rcl_interfaces/srv/GetParameters" in lines
    out = _shim(env, "node", "info", "/no_such_node", "--spin-time", "0.5")
    assert out.returncode == 1 and "Unable to find node '/no_such_node'" in out.stderr

    # param dump: a ROS parameter file that loads as one (the node's values)
    out = _shim(env, "param", "dump", "plant_node")
    assert out.returncode == 0, out
    params = yaml.safe_load(out.stdout)["/plant_node"]["ros__parameters"]
    assert params["seed"] == 7 and params["min_hold_s"] == 0.5 and params["track"] == "short"
    assert _shim(env, "param", "dump", "no_such", "--timeout", "1").returncode == 1

    # topic pub -> topic echo, through the graph
    echo = procs.start("echo", [str(SHIM), "topic", "echo", "/shim_test/text", "--once",
                                "--spin-time", "30"], env=env)
    out = _shim(env, "topic", "pub", "/shim_test/text", "std_msgs/msg/String",
                "{data: hello bike}", "--times", "30", "--rate", "10")
    assert out.returncode == 0, out
    assert out.stdout.startswith("publisher: beginning loop\n"), out
    assert "publishing #1: std_msgs.msg.String(data='hello bike')" in out.stdout
    wait_until(lambda: not echo.alive(), 20.0, what="the echo's end")
    assert "data: hello bike" in echo.log_text(), echo.log_text()
    assert plant.stop() == 0, plant.log_text()


@pytest.mark.ros
def test_lifecycle_get_and_set_on_the_can_bridge(procs, ros_env):
    from bike_can_bridge.plant import bridge_argv, remote_url, start_server

    env = {**ros_env, "PATH": os.environ["PATH"]}
    _server, port = start_server(procs, ros_env)
    bridge = procs.start("can_bridge_node", bridge_argv(remote_url(port),
                                                        {"autostart": False}), env=env)

    def state():
        r = _shim(env, "lifecycle", "get", "/can_bridge_node", "--timeout", "2")
        return r.stdout.strip() if r.returncode == 0 else None
    assert wait_until(state, 30.0, interval=0.5, what="lifecycle get") == "unconfigured [1]"
    out = _shim(env, "lifecycle", "set", "can_bridge_node", "activate")
    assert out.returncode == 1 and "Unknown transition requested 'activate'" in out.stderr
    assert "configure" in out.stderr, out
    out = _shim(env, "lifecycle", "set", "can_bridge_node", "configure")
    assert (out.returncode, out.stdout.strip()) == (0, "Transitioning successful"), out
    assert state() == "inactive [2]"
    out = _shim(env, "lifecycle", "set", "can_bridge_node", "activate")
    assert (out.returncode, out.stdout.strip()) == (0, "Transitioning successful"), out
    assert state() == "active [3]"
    assert _shim(env, "lifecycle", "get", "/nobody", "--timeout", "1").returncode == 1
    assert bridge.stop() == 0, bridge.log_text()


@pytest.mark.ros
def test_the_daemon_answers_warm_calls_like_the_graph(procs, ros_env):
    """``ros2 daemon``: a long-lived node that the shim asks over a Unix socket (warm calls
    at once; bench/bench_ros2_shim.py measures them). Its answers are the graph's: the same
    lines as ``--no-daemon``; a parameter set through it applies; stop ends it (exit 0)."""
    import tempfile

    from bike_common import ros2_daemon

    run_dir = tempfile.TemporaryDirectory(prefix="bd", dir="/tmp")   # a short socket path
    env = {**ros_env, "PATH": os.environ["PATH"], "XDG_RUNTIME_DIR": run_dir.name,
           "BIKE_ROS2_DAEMON": "1"}
    daemon = procs.start("daemon", [sys.executable, "-m", "bike_common.ros2_daemon",
                                    "--idle-exit", "120"], env=env)
    plant = procs.start("plant", [executable("bike_sim", "plant_node"), "--ros-args",
                                  "-p", "min_hold_s:=0.5", "-p", "seed:=3"], env=env)
    assert wait_until(lambda: ros2_daemon.request({"op": "ping"}, env), 30.0,
                      what="the daemon's socket"), daemon.log_text()
    sock = ros2_daemon.socket_path(env)
    assert str(sock).startswith(run_dir.name) and sock.parent.stat().st_mode & 0o077 == 0
    assert plant.wait_for_log("plant on track", 60.0), plant.log_text()
    assert _shim(env, "daemon", "status").stdout.strip() == "The daemon is running"

    def listed():
        r = _shim(env, "topic", "list", "-t")
        return r.stdout if "/bike/imu [sensor_msgs/msg/Imu]" in r.stdout else None
    warm = wait_until(listed, 30.0, interval=0.5, what="the plant's topics via the daemon")
    direct = _shim(env, "topic", "list", "-t", "--no-daemon").stdout
    assert {ln for ln in warm.splitlines() if ln.startswith("/bike/")} == \
        {ln for ln in direct.splitlines() if ln.startswith("/bike/")}
    before = ros2_daemon.request({"op": "ping"}, env)["requests"]
    out = _shim(env, "param", "get", "plant_node", "seed")
    assert (out.returncode, out.stdout.strip()) == (0, "Integer value is: 3"), out
    out = _shim(env, "param", "set", "plant_node", "seed", "5")
    assert out.returncode == 1 and "read-only" in out.stderr, out
    assert "/plant_node" in _shim(env, "node", "list").stdout.split()
    out = _shim(env, "node", "info", "/plant_node")
    assert "    /bike/imu: sensor_msgs/msg/Imu" in out.stdout.splitlines(), out
    assert ros2_daemon.request({"op": "ping"}, env)["requests"] >= before + 4
    out = _shim(env, "param", "get", "no_such_node", "x", "--timeout", "1")
    assert out.returncode == 1 and "Node not found" in out.stderr, out
    assert _shim(env, "daemon", "stop").stdout.strip() == "The daemon has been stopped"
    assert daemon.popen.wait(timeout=20) == 0, daemon.log_text()
    assert not sock.exists()
    assert plant.stop() == 0, plant.log_text()
    run_dir.cleanup()
