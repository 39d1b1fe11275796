"""Fixtures shared by every test of the repository.

``ros_env``: an environment for node processes with the project's DDS rules and a domain id
unique to the test. ``procs``: a ProcessGroup whose processes are stopped and reaped at the end
of the test, also when it fails (their logs are printed on failure). ``sim_short_ride``: the
real-time ride of the short track on the sim path (tests/integration_graph.py, seed 1), once
per session: the smoke ride of the sim plant, and the CAN ride's yardstick.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bike_common.procs import ProcessGroup
from bike_common.rosenv import dds_env, install_dir, pick_domain_id, release_domain_id

# the ros2 shim's daemon outlives the call that starts it: no test starts one by the way (the
# daemon's own test starts and stops it by pid)
os.environ["BIKE_ROS2_DAEMON"] = "0"

#: Node test modules that assert wall-clock rates, latencies or timeouts of real-time nodes:
#: marker ``realtime``, so ``make test`` runs them one at a time, never beside another test
#: (on two workers beside lockstep rides, 2026-12-24: an estimator at 79 Hz of 100, a plant
#: at 61 Hz, a supervisor that saw its state rate low: the host's load, not the nodes).
REALTIME_MODULES = (
    "src/bike_balance/test/test_balance_node.py",
    "src/bike_balance/test/test_balance_node_bad_input.py",
    "src/bike_balance/test/test_balance_node_bench.py",
    "src/bike_balance/test/test_balance_node_release.py",
    "src/bike_balance/test/test_balance_node_fallback.py",
    "src/bike_sim/test/test_plant_node.py",
    "src/bike_estimation/test/test_estimator_node.py",
    "src/bike_common/test/test_ros2_shim.py",
    "src/bike_common/test/test_executor.py",
    "hardware/bike_can_bridge/test/test_can_bridge_node.py",
    "src/bike_bag/test/test_bag_recorder.py",
    "src/bike_bag/test/test_bag_replay.py",
    "src/bike_bag/test/test_bag_live_view.py",
    "src/bike_supervisor/test/test_supervisor_node.py",
    "src/bike_mpc/test/test_mpc_node.py",
    "bringup/bike_bringup/test/test_preflight.py",
)


def pytest_collection_modifyitems(config, items):
    """Markers by place: ``realtime`` for :data:`REALTIME_MODULES`, ``ride`` for every test
    that uses the session's real-time graph ride (``sim_short_ride``). Then the slow tests
    (marker ``slow``: whole-graph rides) first, so on several workers (``make test``:
    pytest-xdist) the longest ones do not start last and leave one worker idle at the end;
    otherwise the order is kept (every test stands alone).

    Graph rides (marker ``ride``) run in the default selection where the control chain can
    get SCHED_FIFO (as ``bike run`` gives it); without it they are skipped with the reason:
    on 2 shared cores without real-time scheduling about 1 ride in 3 fell (docs/graph.md).
    ``BIKE_RIDE_TESTS=always`` (``make test-ride``) runs them regardless."""
    root = Path(__file__).parent
    for item in items:
        rel = Path(str(item.fspath)).resolve().relative_to(root).as_posix()
        if rel in REALTIME_MODULES:
            item.add_marker(pytest.mark.realtime)
        if "sim_short_ride" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.ride)
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)   # stable
    ride = [item for item in items if item.get_closest_marker("ride") is not None]
    if not ride or os.environ.get("BIKE_RIDE_TESTS", "") == "always":
        return
    from bike_bringup.graph import RT_PRIORITIES
    from bike_common.realtime import realtime_permitted

    # the highest priority bike run asks for (the plant), not just any real-time priority
    ok, why = realtime_permitted(max(RT_PRIORITIES.values()))
    if ok:
        return
    skip = pytest.mark.skip(reason=f"graph ride needs SCHED_FIFO on this machine ({why}); "
                            "`make test-ride` runs it anyway")
    for item in ride:
        item.add_marker(skip)


def _require_workspace() -> None:
    if not (install_dir() / "bike_msgs").is_dir() or "AMENT_PREFIX_PATH" not in os.environ:
        pytest.fail("the workspace is not built or not sourced: run `make setup` and "
                    "`. scripts/env.sh` (make test does both)", pytrace=False)


@pytest.fixture
def ros_env():
    _require_workspace()
    domain = pick_domain_id()  # reserved machine-wide for this test
    yield dds_env(domain)
    release_domain_id(domain)


@pytest.fixture(scope="session")
def sim_short_ride(tmp_path_factory):
    """``(returncode, report or None, stderr, out_dir)`` of one ``tests/integration_graph.py
    --plant sim --seed 1`` ride (the graph, the short track at 14 km/h, every ride check);
    each test asserts what it needs of it."""
    _require_workspace()
    out = tmp_path_factory.mktemp("sim_short_ride") / "run"
    domain = pick_domain_id()
    try:
        proc = subprocess.run(
            [sys.executable, str(Path(__file__).parent / "tests" / "integration_graph.py"),
             "--plant", "sim", "--seed", "1", "--out", str(out)],
            capture_output=True, text=True, timeout=420, env=dds_env(domain))
    finally:
        release_domain_id(domain)
    report = None
    if "{\n" in proc.stdout:
        report = json.loads(proc.stdout[proc.stdout.index("{\n"):])
    if proc.returncode != 0 or report is None or report.get("failures"):
        # raised, not returned: a rerun (flaky) of a test that uses it then rides again
        # (pytest-rerunfailures drops only a fixture's cached error, not its cached value)
        raise RuntimeError(f"the session's sim ride failed (exit {proc.returncode}; "
                           f"checks {report and report.get('failures')}): "
                           f"{proc.stderr[-3000:]}")
    return proc.returncode, report, proc.stderr, out


@pytest.fixture
def procs(tmp_path, request):
    group = ProcessGroup(log_dir=tmp_path / "logs")
    yield group
    group.stop_all()
    failed = getattr(request.node, "rep_call", None)
    if failed is not None and failed.failed:
        for p in group.procs:
            print(f"----- {p.name} (pid {p.pid}, exit {p.returncode}) -----")
            print(p.log_text()[-4000:])


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, "rep_" + rep.when, rep)


#: (test id, the end of its failure report) of every attempt that pytest-rerunfailures ran again
_RERUN_FAILURES: list[tuple[str, str]] = []


def pytest_runtest_logreport(report):
    """Keep why a ``flaky`` test needed its rerun: ``-raR`` names it, but a passing run
    otherwise prints nothing of the first attempt's failure (also on xdist's controller,
    which receives the workers' reports)."""
    if report.outcome == "rerun":
        _RERUN_FAILURES.append((report.nodeid, report.longreprtext[-4000:]))


def pytest_terminal_summary(terminalreporter):
    if not _RERUN_FAILURES:
        return
    terminalreporter.section("why each rerun was needed (the failed attempts, their ends)")
    for nodeid, text in _RERUN_FAILURES:
        terminalreporter.write_line(f"--- {nodeid}")
        terminalreporter.write_line(text)
