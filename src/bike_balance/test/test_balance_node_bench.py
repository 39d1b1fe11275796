"""``bike bench balance``: registration (no ROS) and one short run of the real benchmark."""

import argparse
import json
import math
import subprocess
import sys

import pytest

from bike_balance.cli import register_bench

KEYS = ("latency_p50_ms", "latency_p99_ms", "relay_p50_ms", "relay_p99_ms", "jitter_p99_ms")


def test_register_bench_adds_balance_with_its_options():
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="bench")
    register_bench(sub)
    args = parser.parse_args(["balance", "--json", "--duration", "3", "--trigger", "timer"])
    assert args.json and args.duration == 3.0 and args.trigger == "timer"
    assert callable(args.func)
    assert parser.parse_args(["balance"]).duration == 60.0
    with pytest.raises(SystemExit):
        parser.parse_args(["balance", "--trigger", "sometimes"])


@pytest.mark.ros
def test_bike_bench_balance_json_runs_and_reaps_its_processes():
    proc = subprocess.run([sys.executable, "-m", "bike_common.cli", "bench", "balance", "--json",
                           "--duration", "2", "--warmup", "0.5"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in KEYS:
        assert math.isfinite(res[key]) and res[key] > 0, (key, res)
    assert res["latency_p50_ms"] <= res["latency_p99_ms"]
    assert res["relay_p50_ms"] <= res["relay_p99_ms"]
    assert res["n"] >= 150 and res["relay_n"] >= 150, res           # 200 states each
    assert res["lost"] <= 10 and res["relay_lost"] <= 10, res
    assert res["trigger"] == "event"
    # the processes were reaped: none of the benchmark's executables is left running
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    assert "balance_bench_driver" not in ps and "balance_relay" not in ps
