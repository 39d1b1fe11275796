"""The launch-free integration test script, from pytest; and where ros2 run finds the nodes."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bike_common.rosenv import executable, install_dir, shared_file

SCRIPT = Path(__file__).with_name("integration_graph.py")
NODES = [("bike_sim", "plant_node"), ("bike_sim", "path_publisher"),
         ("bike_estimation", "estimator_node"), ("bike_balance", "balance_node"),
         ("bike_mpc", "mpc_node"), ("bike_bag", "recorder"), ("bike_bag", "replayer")]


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
def test_graph_rides_the_short_track(tmp_path, ros_env):
    """The short track at 14 km/h through the whole graph passes every check of
    :mod:`bike_bringup.ride_check` and the shared ``check_mcap.py``.

    A real ride on 2 shared cores, skipped where SCHED_FIFO is refused (conftest.py;
    ``make test-ride`` runs it anyway).

    Flake data behind ``reruns=2`` (docs/decisions.md, "Ride tests retry twice"): with the control
    chain at SCHED_FIFO, 14 rides, 1 failure (a fall at the start from an estimator
    initialisation bug, fixed since); at normal scheduling about 1 ride in 3 fell (four batches
    of 3: 3/3, 1/3, 3/3, 2/3 completed). No count of this test's own attempts and reruns is
    recorded; the retry stays until one is (each failure is still reported, ``-raR``).
    """
    proc = subprocess.run([sys.executable, SCRIPT, "--out", str(tmp_path / "run")],
                          capture_output=True, text=True, timeout=240, env=ros_env)
    assert proc.stdout.strip(), proc.stderr[-3000:]
    report = json.loads(proc.stdout[proc.stdout.index("{\n"):])
    assert report["failures"] == [], (report, proc.stderr[-3000:])
    assert proc.returncode == 0
    # an outside tool reads the recording the same way
    check = shared_file("tools", "check_mcap.py")
    out = subprocess.run([sys.executable, check, str(tmp_path / "run" / "run.mcap")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
