"""The project's ``ros2`` (scripts/ros2shim, bike_common.ros2_shim) against real nodes: viz_node
started with ``ros2 run`` (its ``--ros-args`` passed through), the plant for a 100 Hz topic;
``topic list|echo|hz``, ``param get|set`` (applied, or refused with the reason), ``service
list|call`` and ``node list``."""

import os
import re
import shutil
import subprocess

import pytest

from bike_common import ros2_shim
from bike_common.rosenv import executable, repo_root
from bike_common.waiting import wait_until

SHIM = repo_root() / "scripts" / "ros2shim" / "ros2"


def test_unsupported_verbs_exit_2_with_one_line(capsys):
    assert ros2_shim.main(["launch", "bike_bringup", "sim.launch.xml"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert ros2_shim.SUPPORTED in err[0] and "apt" in err[0]
    assert "service list|call" in ros2_shim.SUPPORTED
    assert ros2_shim.main(["action", "send_goal", "/follow", "bike_msgs/action/X"]) == 2
    assert ros2_shim.main(["topic", "pub", "/x", "std_msgs/msg/NoSuch", "--once"]) == 2
    assert ros2_shim.main(["topic", "pub", "/x", "std_msgs/msg/String", "{data: 1}"]) == 2
    assert ros2_shim.main(["topic", "pub", "/x", "std_msgs/msg/String", "-r", "0"]) == 2
    assert ros2_shim.main([]) == 2


def test_a_request_is_filled_from_yaml_and_bad_fields_are_named(capsys):
    from rcl_interfaces.srv import GetParameters, SetParameters

    req = GetParameters.Request()
    ros2_shim.fill_message(req, {"names": ["path_ahead_m", "wheel_radius"]})
    assert list(req.names) == ["path_ahead_m", "wheel_radius"]
    req = SetParameters.Request()
    with pytest.raises(ValueError, match="no field 'nmes'"):
        ros2_shim.fill_message(GetParameters.Request(), {"nmes": ["x"]})
    with pytest.raises(ValueError, match="field 'names'"):
        ros2_shim.fill_message(GetParameters.Request(), {"names": 3})
    # on the command line: one line, exit 2, before any node starts
    assert ros2_shim.main(["service", "call", "/x", "std_srvs/srv/NoSuch"]) == 2
    assert ros2_shim.main(["service", "call", "/x", "rcl_interfaces/srv/GetParameters",
                           "{nmes: [x]}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "not found" in err[0] and "no field 'nmes'" in err[1], err


@pytest.mark.ros  # the ament index of the built workspace
def test_run_lookup():
    path = ros2_shim.find_executable("bike_sim", "plant_node")
    assert path == executable("bike_sim", "plant_node")
    with pytest.raises(LookupError, match="No executable 'nope'.*plant_node"):
        ros2_shim.find_executable("bike_sim", "nope")
    with pytest.raises(LookupError, match="Package 'no_such_pkg' not found"):
        ros2_shim.find_executable("no_such_pkg", "x")
    # --prefix goes in front, every argument after EXE (--ros-args ...) is passed through
    out = subprocess.run([str(SHIM), "run", "--prefix", "echo PREFIX", "bike_sim",
                          "path_publisher", "--ros-args", "-p", "track:=short"],
                         capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["PREFIX", str(path).replace("plant_node", "path_publisher"),
                                  "--ros-args", "-p", "track:=short"], out
    out = subprocess.run([str(SHIM), "run", "bike_sim", "nope"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 1 and "No executable 'nope'" in out.stderr


def test_hz_figures():
    s = ros2_shim.hz_stats([0.0, 0.01, 0.02, 0.04])
    assert s["rate"] == pytest.approx(1 / (0.04 / 3))
    assert (s["min"], s["max"], s["window"]) == (pytest.approx(0.01), pytest.approx(0.02), 4)
    assert ros2_shim.hz_stats([1.0]) is None


def _shim(env, *args, timeout=60):
    return subprocess.run([str(SHIM), *args], env=env, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.ros
def test_against_the_real_nodes(procs, ros_env):
    env = {**ros_env, "PATH": os.environ["PATH"]}
    # env.sh puts the shim on PATH only where no real ros2 exists
    assert shutil.which("ros2", path=env["PATH"]) in (str(SHIM), None) or \
        "ros2shim" not in env["PATH"]
    viz = procs.start("viz", [str(SHIM), "run", "bike_viz", "viz_node", "--ros-args",
                              "-p", "path_ahead_m:=12.0"], env=env)
    procs.start("plant", [executable("bike_sim", "plant_node"), "--ros-args",
                          "-p", "min_hold_s:=0.5"], env=env)
    assert viz.wait_for_log("viz_node up", 30.0), viz.log_text()

    out = _shim(env, "param", "get", "viz_node", "path_ahead_m")
    assert (out.returncode, out.stdout.strip()) == (0, "Double value is: 12.0"), out
    out = _shim(env, "param", "set", "/viz_node", "path_ahead_m", "5.0")
    assert (out.returncode, out.stdout.strip()) == (0, "Set parameter successful"), out
    assert _shim(env, "param", "get", "viz_node", "path_ahead_m").stdout.strip() == \
        "Double value is: 5.0"
    out = _shim(env, "param", "set", "viz_node", "wheel_radius", "0.3")
    assert out.returncode == 1 and "read-only" in out.stderr, out
    out = _shim(env, "param", "set", "viz_node", "path_ahead_m", "5000.0")
    assert out.returncode == 1 and "Setting parameter failed" in out.stderr, out
    # the plant reads its parameters once at start: a set is refused, not ignored
    out = _shim(env, "param", "set", "plant_node", "seed", "5")
    assert out.returncode == 1 and "read-only" in out.stderr, out
    out = _shim(env, "param", "get", "no_such_node", "x", "--timeout", "1")
    assert out.returncode == 1 and "Node not found" in out.stderr

    # service call: ros2service's output, the response's fields
    out = _shim(env, "service", "call", "/viz_node/get_parameters",
                "rcl_interfaces/srv/GetParameters", "{names: [path_ahead_m]}")
    assert out.returncode == 0, out
    assert "requester: making request: rcl_interfaces.srv.GetParameters_Request(names=" \
        in out.stdout and "response:" in out.stdout and "double_value=5.0" in out.stdout, out
    out = _shim(env, "service", "call", "/no_such/service", "std_srvs/srv/Trigger",
                "--timeout", "1")
    assert out.returncode == 1 and "no service /no_such/service" in out.stderr, out

    def services():
        r = _shim(env, "service", "list", "-t")
        return r.stdout if "/plant_node/get_parameters" in r.stdout else None
    text = wait_until(services, 30.0, interval=0.5, what="service list")
    assert "/viz_node/set_parameters [rcl_interfaces/srv/SetParameters]" in text
    nodes = _shim(env, "node", "list").stdout.split()
    assert {"/viz_node", "/plant_node"} <= set(nodes), nodes
    out = _shim(env, "param", "list", "viz_node")
    assert out.returncode == 0 and out.stdout.startswith("/viz_node:\n"), out
    assert "  path_ahead_m" in out.stdout.splitlines(), out
    out = _shim(env, "topic", "info", "/robot_description", "-v")
    assert out.returncode == 0, out
    assert "Type: std_msgs/msg/String" in out.stdout and "Publisher count: 1" in out.stdout
    assert "Node name: viz_node" in out.stdout and "Durability: TRANSIENT_LOCAL" in out.stdout
    assert _shim(env, "topic", "info", "/no/such/topic", "--spin-time", "0.5").returncode == 1

    def listed():
        r = _shim(env, "topic", "list", "-t")
        return r.stdout if "/sim/ground_truth/odom [nav_msgs/msg/Odometry]" in r.stdout \
            else None
    text = wait_until(listed, 30.0, interval=0.5, what="topic list")
    assert "/robot_description [std_msgs/msg/String]" in text
    assert "/tf_static [tf2_msgs/msg/TFMessage]" in text

    out = _shim(env, "topic", "echo", "/robot_description", "--once")
    assert out.returncode == 0 and "riderless_bicycle" in out.stdout and "---" in out.stdout
    out = _shim(env, "topic", "echo", "/sim/ground_truth/odom", "-n", "2")
    assert out.returncode == 0 and out.stdout.count("---") == 2, out
    assert "child_frame_id: base_link" in out.stdout and "frame_id: map" in out.stdout

    hz = procs.start("hz", [str(SHIM), "topic", "hz", "/sim/ground_truth/odom"], env=env)
    text = wait_until(lambda: hz.log_text() if hz.log_text().count("average rate:") >= 3
                      else None, 30.0, interval=0.2, what="three rate lines")
    rate = float(re.findall(r"average rate: ([\d.]+)", text)[-1])
    # the plant's 100 Hz truth, converted by viz_node; wide bounds: the host is shared, the
    # test checks the shim's figure, not the machine's timing
    assert rate == pytest.approx(100.0, rel=0.3)
    assert hz.stop() == 0
    assert viz.stop() == 0, viz.log_text()   # SIGINT reached the node itself (exec)
