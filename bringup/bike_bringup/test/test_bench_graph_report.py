"""``bike bench graph`` reporting: medians per scheduling mode, goals, the text and JSON output
(the rides themselves are replaced by recorded rows; the real runs are in docs/graph.md)."""

from __future__ import annotations

import argparse
import json

import pytest

from bike_bringup import bench
from bike_bringup import cli as bringup_cli


def _row(i, seed, realtime):
    lat99 = 7.0 if realtime else 24.0
    return {"run": i, "seed": seed, "reason": "goal", "exit_codes": {"plant": 0},
            "out_dir": f"/x/{i}", "metrics": {"completed": True, "fell": False,
                                             "mse": 0.004 + 0.001 * i, "hausdorff_m": 0.1,
                                             "cross_track_rms_m": 0.04},
            "balance_jitter_p99_ms": 3.0 + i, "plant_latency_p50_ms": 4.0,
            "plant_latency_p99_ms": lat99 + i, "mpc_missed_cycles": 0,
            "balance_period_p50_ms": 10.0, "balance_period_p99_ms": 13.0}


@pytest.fixture
def fake_runs(monkeypatch):
    calls = []

    def fake(i, track, speed_kmh, seed, out, timeout_s, progress, realtime, executor,
             node_params=None, view=False):
        call = (seed, realtime) if executor == "lean" else (seed, realtime, executor)
        if node_params:
            call += (node_params,)
        if view:
            call += ("view",)
        calls.append(call)
        return _row(i, seed, realtime)

    monkeypatch.setattr(bench, "_bench_run", fake)
    return calls


def test_both_interleaves_the_modes_seed_by_seed(fake_runs):
    rep = bench.bench_graph(runs=3, seed=5, scheduling="both")
    assert fake_runs == [(5, True), (5, False), (6, True), (6, False), (7, True), (7, False)]
    assert rep["scheduling"] == "both"
    assert rep["realtime"]["median"]["plant_latency_p99_ms"] == pytest.approx(8.0)
    assert rep["normal"]["median"]["plant_latency_p99_ms"] == pytest.approx(25.0)
    assert rep["realtime"]["median"]["mse"] == pytest.approx(0.005)
    assert rep["realtime"]["goals_met"] == {"balance_jitter_p99_under_2ms": False,
                                            "plant_latency_p99_under_5ms": False,
                                            "mpc_never_missed": True}
    with pytest.raises(ValueError, match="scheduling"):
        bench.bench_graph(runs=1, scheduling="fast")
    with pytest.raises(ValueError, match="executor"):
        bench.bench_graph(runs=1, executor="fast")


def test_executor_both_and_both_by_both(fake_runs):
    rep = bench.bench_graph(runs=2, seed=1, executor="both")
    assert fake_runs == [(1, True), (1, True, "standard"), (2, True), (2, True, "standard")]
    assert rep["variants"] == ["lean", "standard"] and rep["executor"] == "both"
    assert rep["lean"]["median"]["plant_latency_p99_ms"] == pytest.approx(7.5)
    fake_runs.clear()
    rep = bench.bench_graph(runs=1, seed=3, scheduling="both", executor="both")
    assert rep["variants"] == ["realtime-lean", "realtime-standard", "normal-lean",
                               "normal-standard"]
    assert fake_runs == [(3, True), (3, True, "standard"), (3, False), (3, False, "standard")]


@pytest.mark.parametrize(("scheduling", "executor", "sections"),
                         [("realtime", "lean", 1), ("normal", "lean", 1), ("both", "lean", 2),
                          ("realtime", "both", 2), ("both", "both", 4)])
def test_cli_prints_text_and_json(fake_runs, capsys, scheduling, executor, sections):
    ns = argparse.Namespace(runs=2, track="short", speed_kmh=14.0, seed=0, out=None,
                            timeout=None, json=False, scheduling=scheduling, executor=executor)
    assert bringup_cli._cmd_bench_graph(ns) == 0
    text = capsys.readouterr().out
    assert text.count("plant latency") == sections
    ns.json = True
    assert bringup_cli._cmd_bench_graph(ns) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["scheduling"] == scheduling


def test_ab_over_a_node_parameter_with_common_params(fake_runs):
    rep = bench.bench_graph(runs=2, seed=1, node_params={"mpc_node": {"x": 1}},
                                   ab=("plant", "imu_first", [True, False]))
    both = {"mpc_node": {"x": 1}}
    assert fake_runs == [(1, True, {**both, "plant": {"imu_first": True}}),
                         (1, True, {**both, "plant": {"imu_first": False}}),
                         (2, True, {**both, "plant": {"imu_first": True}}),
                         (2, True, {**both, "plant": {"imu_first": False}})]
    assert rep["variants"] == ["plant.imu_first=True", "plant.imu_first=False"]
    assert rep["ab"] == {"param": "plant.imu_first", "values": [True, False]}
    with pytest.raises(ValueError, match="two values"):
        bench.bench_graph(runs=1, ab=("plant", "imu_first", [True]))


def test_cli_parses_node_params_and_ab_and_refuses_bad_ones(fake_runs, capsys):
    ns = argparse.Namespace(runs=1, track="short", speed_kmh=14.0, seed=4, out=None,
                            timeout=None, json=True, scheduling="realtime", executor="lean",
                            node_param=["estimator_node.watchdog_rate_hz=50.0"],
                            ab="plant.imu_first=true,false")
    assert bringup_cli._cmd_bench_graph(ns) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["variants"] == ["plant.imu_first=True", "plant.imu_first=False"]
    assert fake_runs[0] == (4, True, {"estimator_node": {"watchdog_rate_hz": 50.0},
                                      "plant": {"imu_first": True}})
    ns.node_param = ["no_dot=3"]
    assert bringup_cli._cmd_bench_graph(ns) == 2
    assert "PROC.NAME=VALUE" in capsys.readouterr().err


def test_view_both_rides_each_seed_without_and_with_the_view(fake_runs):
    rep = bench.bench_graph(runs=2, seed=5, view="both")
    assert rep["variants"] == ["view-off", "view-on"] and rep["view"] == "both"
    assert fake_runs == [(5, True), (5, True, "view"), (6, True), (6, True, "view")]
    with pytest.raises(ValueError, match="view"):
        bench.bench_graph(runs=1, view="sometimes")
