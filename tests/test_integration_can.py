"""End to end through the CAN path in real time: the smoke ride of the CAN plant (issue 24: the
real-time rides are for what only real time shows). The short track at 14 km/h with the CAN
bridge and the virtual ECU (python-can-remote on 127.0.0.1) in place of the sim plant node
passes every check of the integration script (bike_bringup.ride_check), and its ride report
says what that path cannot record. How the CAN path tracks against the sim path is a lockstep
comparison, the same on any host (tests/test_lockstep_graph.py: two CAN lockstep rides record
the same control messages and ride within 1.25x of the sim path's MSE)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).with_name("integration_graph.py")
SEED = 1


def _ride(out: Path, plant: str, env: dict) -> dict:
    proc = subprocess.run([sys.executable, SCRIPT, "--plant", plant, "--seed", str(SEED),
                           "--out", str(out)], capture_output=True, text=True, timeout=420,
                          env=env)
    assert proc.stdout.strip(), proc.stderr[-3000:]
    report = json.loads(proc.stdout[proc.stdout.index("{\n"):])
    assert report["failures"] == [], (plant, report["failures"], proc.stderr[-3000:])
    assert proc.returncode == 0
    return report


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.flaky(reruns=2)
@pytest.mark.ride
def test_can_path_rides_the_short_track(tmp_path, ros_env):
    """The CAN path (one more hop each way: bridge <-> python-can-remote server <-> ECU) rides
    the short track in real time within the integration script's bounds (ride_check.BOUNDS).
    Skipped where SCHED_FIFO is refused (conftest.py). ``reruns=2``: a real-time ride follows
    the shared host's load (before the pair comparison moved to lockstep, a pair at load 3.3
    gave the sim ride 4x its quiet-host MSE); each failure is still reported (``-raR``).
    """
    _ride(tmp_path / "can", "can", ros_env)
    # the bridge stood in for the plant node: its exit summary is in the logs
    assert (tmp_path / "can" / "logs" / "can_bridge_node.log").exists()
    assert not (tmp_path / "can" / "logs" / "plant.log").exists()
    # the ride report of the CAN ride says what that path cannot record
    res = subprocess.run([sys.executable, "-m", "bike_common.cli", "report",
                          str(tmp_path / "can" / "run.mcap")], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    page = (tmp_path / "can" / "report.html").read_text()
    assert "the CAN path has no ground truth" in page and "<td>TRACKING</td>" in page
