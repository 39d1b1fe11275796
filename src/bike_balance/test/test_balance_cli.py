"""``bike tune-pid`` and ``python -m bike_balance.cli``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bike_balance import cli

KEYS = {"Kp", "Ki", "Kd", "N", "crossover_rad_s", "cost", "table2_cost"}
SRC = Path(__file__).resolve().parents[2]


def test_main_json(capsys):
    assert cli.main(["tune-pid", "--seed", "3", "--iterations", "5", "--swarm", "6",
                     "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == KEYS
    assert -200 <= out["Kp"] <= 0 and 10 <= out["N"] <= 1000
    assert out["table2_cost"] == pytest.approx(0.0014216, rel=1e-3)


def test_main_table(capsys):
    assert cli.main(["tune-pid", "--seed", "1", "--iterations", "3", "--swarm", "4"]) == 0
    out = capsys.readouterr().out
    assert "Table II" in out and "cost" in out


def test_bad_arguments():
    with pytest.raises(SystemExit):
        cli.main(["tune-pid", "--iterations", "3"])  # --seed is required
    with pytest.raises(SystemExit):
        cli.main(["tune-pid", "--seed", "1", "--swarm", "1"])


def test_python_m_and_bike_command():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        str(SRC / p) for p in ("bike_balance", "bike_model", "bike_common")))
    res = subprocess.run([sys.executable, "-m", "bike_balance.cli", "tune-pid", "--seed", "2",
                          "--iterations", "4", "--swarm", "5", "--json"], env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert set(json.loads(res.stdout)) == KEYS
    if not (SRC / "bike_common" / "bike_common" / "cli.py").exists():
        pytest.skip("bike_common not present")
    res = subprocess.run([sys.executable, "-c", "import sys; from bike_common.cli import main; "
                          "sys.exit(main(sys.argv[1:]))", "tune-pid", "--seed", "2",
                          "--iterations", "4", "--swarm", "5", "--json"], env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert set(json.loads(res.stdout)) == KEYS
