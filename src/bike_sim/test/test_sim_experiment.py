"""``bike experiment``: the sweep's outputs, and improved against paper on the same seeds."""

from __future__ import annotations

import argparse
import csv
import json

from bike_sim import cli as sim_cli
from bike_sim.experiment import run_sweep, sweep_specs


def _bike(argv):
    parser = argparse.ArgumentParser(prog="bike")
    sub = parser.add_subparsers(dest="cmd", required=True)
    sim_cli.register(sub)
    args = parser.parse_args(argv)
    return args.func(args)


def test_short_sweep_writes_outputs(tmp_path, capsys):
    out = tmp_path / "exp"
    rc = _bike(["experiment", "paper", "--out", str(out), "--jobs", "2", "--speeds", "12,16",
                "--seeds", "2", "--tracks", "short", "--gokart-seeds", "0"])
    assert rc == 0
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert len(rows) == 4
    assert {(r["speed_kmh"], r["seed"]) for r in rows} == {
        ("12", "0"), ("12", "1"), ("16", "0"), ("16", "1")}
    summ = json.loads((out / "summary.json").read_text())["summary"]
    assert summ["paper"]["short"]["12"]["runs"] == 2
    report = (out / "report.md").read_text()
    assert "1 of 10" in report and "0 of 10" in report  # the paper's reported results
    for f in ("paths_paper_short.png", "mse_paper.png", "hausdorff_paper.png"):
        assert (out / f).stat().st_size > 10_000
    # the progress bar is drawn on a terminal only (bike_common.progress): none in a log
    assert "sim-s" not in capsys.readouterr().err


def test_results_do_not_depend_on_the_number_of_workers():
    specs = sweep_specs(["paper"], ["short"], [18.0], seeds=2, gokart_seeds=0)
    a = run_sweep(specs, jobs=1, progress=False)
    b = run_sweep(specs, jobs=2, progress=False)
    for ra, rb in zip(a, b, strict=True):
        assert (ra["mse"], ra["hausdorff_m"], ra["completed"]) == (
            rb["mse"], rb["hausdorff_m"], rb["completed"])


def test_compare_improved_beats_paper_at_16_and_18_kmh(tmp_path):
    """Point-mass plant, evaluation seeds: improved completes with a lower MSE than paper (at
    10-14 and 20 km/h its bounded lean-setpoint rate and curve speeds cost MSE:
    docs/improvements.md)."""
    out = tmp_path / "cmp"
    rc = _bike(["experiment", "compare", "--configs", "paper,improved", "--out", str(out),
                "--jobs", "2", "--speeds", "16,18", "--seeds", "2", "--tracks", "short",
                "--gokart-seeds", "0", "--no-progress"])
    assert rc == 0
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert len(rows) == 8
    by = {(r["config"], r["speed_kmh"], r["seed"]): r for r in rows}
    for v in ("16", "18"):
        for s in ("0", "1"):
            imp, pap = by[("improved", v, s)], by[("paper", v, s)]
            assert imp["completed"] == "True"
            assert float(imp["mse"]) < float(pap["mse"])
    assert (out / "compare_mse.png").exists() and (out / "compare_hausdorff.png").exists()


def test_bad_config_exits_2(tmp_path, capsys):
    bad = tmp_path / "x.yaml"
    bad.write_text("foo: 1\n")
    rc = _bike(["experiment", "compare", "--configs", f"paper,{bad}", "--out",
                str(tmp_path / "o"), "--jobs", "1"])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error:")


def test_improved_completes_every_seed_at_20_kmh():
    specs = sweep_specs(["improved"], ["short"], [20.0], seeds=10, gokart_seeds=0)
    rows = run_sweep(specs, jobs=2, progress=False)
    assert all(r["completed"] for r in rows)


def test_the_paper_design_on_the_bench_rides_10_kmh_and_falls_in_the_s_curve_at_20():
    """The paper's experiment on this bench (Whipple plant, the paper's Adams contact with mu
    0.7, the steer imposed as Adams did, truths 10 % off the nominal bike, Sec. V-A noise):
    the paper's design completes ``short`` at 10 km/h and falls at 20 km/h, in the S-curve
    (the paper: "the majority of falls takes place at the s-curve"), its front tyre sliding
    out; ``improved`` completes 20 km/h on the same truths with the torque-limited motor.
    The whole table is in docs/improvements.md (reviewed regression: 10/10 at 10 km/h, 0/10
    at 20 km/h)."""
    specs = (sweep_specs(["paper"], ["short"], [10.0, 20.0], seeds=2, gokart_seeds=0,
                         plant="whipple", steer="ideal", truth_perturb=0.1)
             + sweep_specs(["improved"], ["short"], [20.0], seeds=2, gokart_seeds=0,
                           plant="whipple", truth_perturb=0.1))
    rows = run_sweep(specs, jobs=2, progress=False)
    by = {(r["config"], r["speed_kmh"], r["seed"]): r for r in rows}
    for sd in (0, 1):
        r = by[("paper", 10.0, sd)]
        assert r["completed"], r
        r = by[("paper", 20.0, sd)]
        assert not r["completed"] and r["fall_reason"] == "slide-out", r
        # the S-curve of short: x 40-52 m, y 15-40 m (the first curve ends at y 10 m)
        assert 40.0 < r["fall_x"] < 52.0 and 15.0 < r["fall_y"] < 40.0, r
        assert r["slide_max_m"] > 0.5 and r["truth_perturb"] == 0.1
        r = by[("improved", 20.0, sd)]
        assert r["completed"] and r["fall_reason"] == "", r
        assert r["steer"] == "motor" and 0 < r["steer_torque_max_nm"] <= 15.0 + 1e-9

