"""The benchmark and its CLI registration run (no timing assertions)."""

import argparse
import json

from bike_estimation.bench import main, run_bench
from bike_estimation.cli import register_bench


def test_run_bench_reports_the_keys():
    out = run_bench(duration=1.0, repeats=1)
    for key in ("update_p50_ms", "update_p99_ms", "cycle_share_p50", "cycle_share_p99"):
        assert out[key] > 0.0
    assert out["imu_messages"] == 100


def test_register_bench_adds_estimator(capsys):
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="bench")
    register_bench(sub)
    args = ap.parse_args(["estimator", "--json", "--duration", "0.5", "--repeats", "1"])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert "update_p50_ms" in out and "update_p99_ms" in out
    assert main(["--duration", "0.3", "--repeats", "1"]) == 0
