"""The launch-free integration test script, from pytest; and where ros2 run finds the nodes."""

import subprocess
import sys
from pathlib import Path

import pytest

from bike_common.rosenv import executable, install_dir, shared_file

NODES = [("bike_sim", "plant_node"), ("bike_sim", "path_publisher"),
         ("bike_estimation", "estimator_node"), ("bike_balance", "balance_node"),
         ("bike_mpc", "mpc_node"), ("bike_bag", "recorder"), ("bike_bag", "replayer"),
         ("bike_supervisor", "supervisor")]


@pytest.mark.ros
@pytest.mark.parametrize(("package", "exe"), NODES)
def test_node_executable_is_where_ros2_run_looks(package, exe):
    path = executable(package, exe)
    assert path.is_file(), f"{path} missing"
    assert path.stat().st_mode & 0o111, f"{path} is not executable"
    # ros2 run resolves the package through the ament index of the install space
    marker = install_dir() / package / "share" / "ament_index" / "resource_index" / \
        "packages" / package
    assert marker.exists(), f"{package} is not registered in the ament index"
    from ament_index_python.packages import get_package_prefix

    assert Path(get_package_prefix(package)) == install_dir() / package


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.flaky(reruns=2)
@pytest.mark.ride
def test_graph_rides_the_short_track(sim_short_ride):
    """The short track at 14 km/h through the whole graph (seed 1, the session's
    ``sim_short_ride``, which test_graph_interop.py reads too) passes every check of
    :mod:`bike_bringup.ride_check` and the shared ``check_mcap.py``.

    Flake data behind ``reruns=2`` (sim-path rides at SCHED_FIFO, docs/decisions.md): 14 rides,
    1 failure (an estimator initialisation bug, fixed); no per-test count of runs recorded.
    """
    code, report, stderr, out = sim_short_ride
    assert report is not None, stderr[-3000:]
    assert report["failures"] == [], (report, stderr[-3000:])
    assert code == 0
    # an outside tool reads the recording the same way (tests/mcap_check.py; the shared
    # checker too where it exists)
    from mcap_check import check

    assert check(out / "run.mcap") == []
    # its ride report (bike report; bike run writes it too): modes, exit codes, friction
    res = subprocess.run([sys.executable, "-m", "bike_common.cli", "report",
                          str(out / "run.mcap")], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    page = (out / "report.html").read_text()
    assert "<td>TRACKING</td>" in page and "<th>plant</th><td class='ok'>0</td>" in page
    assert "<th>friction_use</th>" in page and "Not in the recording" not in page
    try:
        shared = shared_file("tools", "check_mcap.py")
    except FileNotFoundError:
        return
    res = subprocess.run([sys.executable, shared, str(out / "run.mcap")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
