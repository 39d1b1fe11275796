"""``bike bench graph`` reporting: medians per scheduling mode, goals, the text and JSON output
(the rides themselves are replaced by recorded rows; the real runs are in docs/graph.md)."""

from __future__ import annotations

import argparse
import json

import pytest

from bike_sim import cli as sim_cli
from bike_sim import run_analysis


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

    def fake(i, track, speed_kmh, seed, out, timeout_s, progress, realtime):
        calls.append((seed, realtime))
        return _row(i, seed, realtime)

    monkeypatch.setattr(run_analysis, "_bench_run", fake)
    return calls


def test_both_interleaves_the_modes_seed_by_seed(fake_runs):
    rep = run_analysis.bench_graph(runs=3, seed=5, scheduling="both")
    assert fake_runs == [(5, True), (5, False), (6, True), (6, False), (7, True), (7, False)]
    assert rep["scheduling"] == "both"
    assert rep["realtime"]["median"]["plant_latency_p99_ms"] == pytest.approx(8.0)
    assert rep["normal"]["median"]["plant_latency_p99_ms"] == pytest.approx(25.0)
    assert rep["realtime"]["median"]["mse"] == pytest.approx(0.005)
    assert rep["realtime"]["goals_met"] == {"balance_jitter_p99_under_2ms": False,
                                            "plant_latency_p99_under_5ms": False,
                                            "mpc_never_missed": True}
    with pytest.raises(ValueError, match="scheduling"):
        run_analysis.bench_graph(runs=1, scheduling="fast")


@pytest.mark.parametrize("scheduling", ["realtime", "normal", "both"])
def test_cli_prints_text_and_json(fake_runs, capsys, scheduling):
    ns = argparse.Namespace(runs=2, track="short", speed_kmh=14.0, seed=0, out=None,
                            timeout=None, json=False, scheduling=scheduling)
    assert sim_cli._cmd_bench_graph(ns) == 0
    text = capsys.readouterr().out
    assert text.count("plant latency") == (2 if scheduling == "both" else 1)
    ns.json = True
    assert sim_cli._cmd_bench_graph(ns) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["scheduling"] == scheduling
