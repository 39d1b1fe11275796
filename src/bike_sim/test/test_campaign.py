"""``bike campaign``: spec errors, case expansion, determinism across backends, lost workers,
resume, and the loop options it relies on (delay, noise scale, friction, perturbed plant)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bike_sim.batch import simulate
from bike_sim.campaign import cli as campaign_cli
from bike_sim.campaign.backends import DaskBackend, LocalPool
from bike_sim.campaign.cases import expand
from bike_sim.campaign.run import run_campaign
from bike_sim.campaign.spec import load_spec, parse_spec
from bike_sim.campaign.store import deterministic, read_table
from bike_sim.campaign.tracks import build

#: short cases (~0.1-0.3 s each): an 8 m straight, an S-curve, 5 m straight
SMALL = """
name: small
configs: [paper, improved]
plant: pointmass
tracks: [{s_curve: {radius_m: [6, 9], straight_m: 8, exit_m: 5}}]
speeds_kmh: [12, 18]
seeds: 1
perturb: {mu: [0.8], delay_ms: [0, 15]}
"""
N_SMALL = 2 * 2 * 2 * 2


def _write(tmp_path, text, name="spec.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _wait_for(cond, timeout, what):
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


def _same(rows_a, rows_b):
    """Bit-for-bit equality of result rows without wall time (NaN equal to NaN)."""
    assert len(rows_a) == len(rows_b)
    for a, b in zip(rows_a, rows_b, strict=True):
        da, db = deterministic(a), deterministic(b)
        assert da.keys() == db.keys()
        for k in da:
            x, y = da[k], db[k]
            if isinstance(x, float) and math.isnan(x):
                assert isinstance(y, float) and math.isnan(y), k
            else:
                assert x == y, (k, x, y)


def _csv_without_wall(path):
    lines = Path(path).read_text().splitlines()
    col = lines[0].split(",").index("wall_time_s")
    return [",".join(c for i, c in enumerate(line.split(",")) if i != col) for line in lines]


# ---------------------------------------------------------------------------- spec errors
@pytest.mark.parametrize("text, msg", [
    ("configs: [paper]\ntracks: [short]\nspeeds_kmh: [12]\nbogus: 1\n", "unknown key(s) ['bogus']"),
    ("configs: [paper]\ntracks: [short]\n", "speeds_kmh: required"),
    ("configs: [paper]\ntracks: [short]\nspeeds_kmh: [-3]\n", "speeds_kmh: values must be"),
    ("configs: [paper]\ntracks: [short]\nspeeds_kmh: [12]\nplant: [pointmass, rocket]\n",
     "unknown plant 'rocket'"),
    ("configs: [nope]\ntracks: [short]\nspeeds_kmh: [12]\n", "configs: unknown setup 'nope'"),
    ("configs: [paper]\ntracks: [moon]\nspeeds_kmh: [12]\n", "tracks[0]: unknown track 'moon'"),
    ("configs: [paper]\ntracks: [{s_curve: {radius: 5}}]\nspeeds_kmh: [12]\n",
     "s_curve: unknown key(s) ['radius']"),
    ("configs: [paper]\ntracks: [{hairpin: {straight_m: 5}}]\nspeeds_kmh: [12]\n",
     "hairpin: radius_m is required"),
    ("configs: [paper]\ntracks: [short]\nspeeds_kmh: [12]\nperturb: {gravity: [1]}\n",
     "perturb: unknown factor(s) ['gravity']"),
    ("configs: [paper]\ntracks: [short]\nspeeds_kmh: [12]\nperturb: {mu: [0]}\n",
     "perturb: mu: values must be > 0"),
    ("configs: [paper]\ntracks: [short]\nspeeds_kmh: [12]\nperturb: {mu: {gauss: [1, 2]}}\n",
     "perturb: mu: a distribution is"),
    ("configs: [paper]\ntracks: [short]\nspeeds_kmh: [12]\nperturb: {mu: {normal: [1, -1]}}\n",
     "normal: std must be >= 0"),
    ("configs: [paper]\ntracks: [short]\nspeeds_kmh: [12]\n"
     "perturb: {delay_ms: {uniform: [20, 10]}}\n", "uniform: lo must be <= hi"),
    ("configs: [paper]\ntracks: [short]\nspeeds_kmh: [12]\nperturb: {estimator: [maybe]}\n",
     "expected on/off"),
    ("configs: [paper]\ntracks: [short]\nspeeds_kmh: [12]\nseeds: 0\n", "seeds: a count"),
    ("configs: [paper]\ntracks: [short]\nspeeds_kmh: [12]\nsamples: 3\n",
     "samples: > 1 needs a distribution factor"),
    ("configs: [paper]\ntracks: [short]\nspeeds_kmh: [12, 'fast']\n",
     "speeds_kmh: expected a finite number"),
    ("[1, 2\n", "invalid YAML"),
])
def test_spec_errors_are_one_line_exit_2(tmp_path, capsys, text, msg):
    spec = _write(tmp_path, text)
    rc = campaign_cli.main(["run", str(spec), "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert msg in err, err
    assert not (tmp_path / "out").exists()


def test_backend_option_errors(tmp_path, capsys):
    spec = _write(tmp_path, SMALL)
    for opt in (["--local-workers", "0"], ["--cluster", "udp://x"], ["--cluster", "local:0"]):
        assert campaign_cli.main(["run", str(spec), "--no-progress", *opt]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1


# --------------------------------------------------------------------------- expansion
def test_issue_example_expands_to_the_full_grid_with_stable_ids(tmp_path):
    text = """
name: envelope
configs: [paper, improved]
plant: pointmass
tracks: [{s_curve: {radius_m: [5, 7, 9]}}, short]
speeds_kmh: [12, 16, 20]
seeds: 2
perturb: {mass_scale: [0.8, 1.2], mu: [0.5, 0.7]}
"""
    cases = expand(load_spec(_write(tmp_path, text)))
    assert len(cases) == 2 * 4 * 3 * 2 * 2 * 2
    ids = [c["case_id"] for c in cases]
    assert len(set(ids)) == len(ids)
    assert [c["case_id"] for c in expand(load_spec(_write(tmp_path, text, "b.yaml")))] == ids
    assert {c["track"] for c in cases} == {"s_curve_r5", "s_curve_r7", "s_curve_r9", "short"}
    assert {c["mu"] for c in cases} == {0.5, 0.7}


def test_distributions_are_drawn_from_the_spec_seed_and_shared_by_the_cells():
    base = {"configs": ["paper", "improved"], "tracks": [{"hairpin": {"radius_m": 6}}],
            "speeds_kmh": [12, 16], "samples": 4,
            "perturb": {"noise_scale": {"normal": [1.0, 0.5]},
                        "trail_scale": {"uniform": [0.5, 1.5]}}}
    a = expand(parse_spec(base))
    b = expand(parse_spec(base))
    c = expand(parse_spec({**base, "seed": 1}))
    assert len(a) == 2 * 2 * 4
    assert [x["noise_scale"] for x in a] == [x["noise_scale"] for x in b]
    assert [x["noise_scale"] for x in a] != [x["noise_scale"] for x in c]
    assert all(x["noise_scale"] >= 0 and 0.5 <= x["trail_scale"] <= 1.5 for x in a)
    by_draw = {}
    for x in a:  # every config and speed sees the same perturbed bikes
        by_draw.setdefault(x["draw"], set()).add((x["noise_scale"], x["trail_scale"]))
    assert len(by_draw) == 4 and all(len(v) == 1 for v in by_draw.values())


def test_generated_tracks():
    s = build({"kind": "s_curve", "radius_m": 6.0, "straight_m": 8.0, "exit_m": 5.0,
               "angle_deg": 90.0})
    assert s.length == pytest.approx(8 + 2 * 6 * math.pi / 2 + 5)
    assert s.min_radius() == pytest.approx(6.0)
    h = build({"kind": "hairpin", "radius_m": 4.0, "straight_m": 10.0, "exit_m": 10.0})
    assert h.xy[-1, 0] == pytest.approx(0.0, abs=1e-6)  # back west after the 180 deg
    assert h.xy[-1, 1] == pytest.approx(8.0, abs=1e-6)


# ------------------------------------------------------------------ determinism, backends
@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small campaign on one local worker: the reference the other backends match."""
    tmp = tmp_path_factory.mktemp("ref")
    spec = load_spec(_write(tmp, SMALL))
    summary = run_campaign(spec, tmp / "out", LocalPool(1), progress=False)
    return tmp / "out", summary


def test_one_worker_campaign_outputs(reference):
    out, summary = reference
    assert summary["cases"] == N_SMALL and summary["ran"] == N_SMALL
    rows = read_table(out / "results.parquet")
    assert len(rows) == N_SMALL
    assert {r["fail_reason"] for r in rows} <= {"", "lean", "slide-out", "off-track",
                                                 "timeout"}
    assert any(r["completed"] for r in rows) and any(not r["completed"] for r in rows)
    assert all(r["completed"] == (r["fail_reason"] == "") for r in rows)
    assert all(math.isfinite(r["friction_use"]) for r in rows)
    js = json.loads((out / "summary.json").read_text())
    assert js["cases"] == N_SMALL and set(js["per_config"]) == {"pointmass/paper",
                                                                "pointmass/improved"}
    report = (out / "report.md").read_text()
    assert "## Success envelopes" in report and "## paper vs improved" in report
    assert (out / "figures" / "envelope_pointmass_paper.png").stat().st_size > 1000
    assert (out / "figures" / "factor_delay_ms_pointmass_improved.png").exists()


def test_two_workers_and_dask_local_cluster_give_identical_results(reference, tmp_path,
                                                                     capsys):
    ref_out, _ = reference
    ref = read_table(ref_out / "results.parquet")
    spec = _write(tmp_path, SMALL)
    rc = campaign_cli.main(["run", str(spec), "--out", str(tmp_path / "two"),
                            "--local-workers", "2", "--json", "--no-progress"])
    assert rc == 0
    js = json.loads(capsys.readouterr().out)
    assert set(js) == {"cases", "completed", "failed_cases", "wall_time_s", "results"}
    assert js["cases"] == N_SMALL and js["completed"] + js["failed_cases"] == N_SMALL
    _same(ref, js["results"])
    _same(ref, read_table(tmp_path / "two" / "results.parquet"))
    run_campaign(load_spec(spec), tmp_path / "dask", DaskBackend("local:2"), progress=False)
    _same(ref, read_table(tmp_path / "dask" / "results.parquet"))
    assert (_csv_without_wall(ref_out / "results.csv")
            == _csv_without_wall(tmp_path / "dask" / "results.csv"))


# --------------------------------------------------------------------- lost workers, resume
def _campaign_proc(spec, out, *extra):
    return subprocess.Popen([sys.executable, "-m", "bike_sim.campaign.cli", "run", str(spec),
                             "--out", str(out), "--no-progress", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _reap(proc):
    if proc.poll() is None:
        proc.kill()
    proc.communicate(timeout=30)


def _n_done(out):
    d = Path(out) / "cases"
    return len(list(d.glob("*.json"))) if d.exists() else 0


def test_killed_pool_worker_cases_rerun_none_lost_or_duplicated(reference, tmp_path):
    import psutil

    ref = read_table(reference[0] / "results.parquet")
    spec, out = _write(tmp_path, SMALL), tmp_path / "out"
    proc = _campaign_proc(spec, out, "--local-workers", "2")
    try:
        _wait_for(lambda: _n_done(out) >= 1 or proc.poll() is not None, 60, "a first case")
        workers = [c for c in psutil.Process(proc.pid).children()
                   if "resource_tracker" not in " ".join(c.cmdline())]
        assert workers and _n_done(out) < N_SMALL, "the campaign ended before the kill"
        os.kill(workers[0].pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
    finally:
        _reap(proc)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["pool_restarts"] >= 1 and summary["missing"] == 0
    rows = read_table(out / "results.parquet")
    assert len({r["case_id"] for r in rows}) == len(rows) == N_SMALL
    _same(ref, rows)


def test_killed_dask_worker_cases_rerun(reference, tmp_path):
    ref = read_table(reference[0] / "results.parquet")
    spec, out = load_spec(_write(tmp_path, SMALL)), tmp_path / "out"
    backend = DaskBackend("local:2")
    result, error = {}, []

    def go():
        try:
            result["summary"] = run_campaign(spec, out, backend, progress=False)
        except BaseException as exc:  # noqa: BLE001 - reported by the main thread
            error.append(exc)

    th = threading.Thread(target=go)
    th.start()
    try:
        _wait_for(lambda: _n_done(out) >= 1 or not th.is_alive(), 60, "a first case")
        assert _n_done(out) < N_SMALL, "the campaign ended before the kill"
        os.kill(backend.worker_pids()[0], signal.SIGKILL)
    finally:
        th.join(timeout=120)
    assert not th.is_alive() and not error, error
    assert result["summary"]["missing"] == 0
    rows = read_table(out / "results.parquet")
    assert len({r["case_id"] for r in rows}) == len(rows) == N_SMALL
    _same(ref, rows)


def test_interrupted_campaign_resumes_and_runs_only_what_is_missing(reference, tmp_path,
                                                                     capsys):
    ref = read_table(reference[0] / "results.parquet")
    spec, out = _write(tmp_path, SMALL), tmp_path / "out"
    proc = _campaign_proc(spec, out, "--local-workers", "1")
    try:
        _wait_for(lambda: _n_done(out) >= 2 or proc.poll() is not None, 60, "two cases")
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=60)
        assert proc.returncode == 130
    finally:
        _reap(proc)
    have = _n_done(out)
    assert 2 <= have < N_SMALL and not (out / "results.parquet").exists()
    # without --resume the directory is refused
    assert campaign_cli.main(["run", str(spec), "--out", str(out), "--no-progress"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert campaign_cli.main(["run", str(spec), "--out", str(out), "--resume",
                              "--local-workers", "2", "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["resumed_from"] == have and summary["ran"] == N_SMALL - have
    rows = read_table(out / "results.parquet")
    assert len({r["case_id"] for r in rows}) == N_SMALL
    _same(ref, rows)
    # a resume with nothing missing runs nothing; another spec is refused
    assert campaign_cli.main(["run", str(spec), "--out", str(out), "--resume",
                              "--no-progress"]) == 0
    assert json.loads((out / "summary.json").read_text())["ran"] == 0
    other = _write(tmp_path, SMALL.replace("seeds: 1", "seeds: 2"), "other.yaml")
    assert campaign_cli.main(["run", str(other), "--out", str(out), "--resume",
                              "--no-progress"]) == 2
    assert "different spec" in capsys.readouterr().err


# ------------------------------------------------------------------------ the loop options
def _det(res):
    d = res.metrics.to_dict()
    d.pop("wall_time_s")
    return d, res.truth.tobytes()


def test_default_options_are_the_plain_loop_and_each_option_acts():
    from bike_model.params import BikeParams

    track = build({"kind": "s_curve", "radius_m": 8.0, "straight_m": 8.0, "exit_m": 5.0,
                   "angle_deg": 90.0})
    base = simulate(track, 14.0, 1, "improved")
    same = simulate(track, 14.0, 1, "improved", delay_ms=0.0, noise_scale=1.0, mu=None,
                    plant_params=BikeParams())
    assert _det(base) == _det(same)
    assert base.fall_reason == "" and base.lat_accel_max > 0 and math.isnan(base.friction_use)
    for kw in ({"delay_ms": 10.0}, {"delay_ms": 4.0}, {"noise_scale": 2.0},
               {"plant_params": BikeParams(h=0.6)}):
        assert _det(simulate(track, 14.0, 1, "improved", **kw)) != _det(base), kw
    # no noise at all: the seed no longer matters
    quiet = [simulate(track, 14.0, s, "improved", noise_scale=0.0) for s in (1, 2)]
    assert _det(quiet[0]) == _det(quiet[1])
    # friction: the check does not change the dynamics until it ends the run
    loose = simulate(track, 14.0, 1, "improved", mu=5.0)
    assert _det(loose) == _det(base) and loose.friction_use == pytest.approx(
        base.lat_accel_max / (5.0 * 9.82))
    slip = simulate(track, 14.0, 1, "improved", mu=0.1)
    assert slip.fell and slip.fall_reason == "slide-out" and not slip.metrics.completed
    # a long computation delay destabilises the lean loop: a fall
    late = simulate(track, 14.0, 1, "improved", delay_ms=150.0)
    assert late.fell and late.fall_reason == "lean"
    with pytest.raises(ValueError, match="delay_ms"):
        simulate(track, 14.0, 1, "improved", delay_ms=-1.0)


def test_whipple_plant_cases():
    """The Whipple plant is a campaign factor: its perturbed set scales the ``paper`` set's
    masses, inertias, frame and fork CoM heights and trail; a case reports the tyres' friction
    use (max of the two wheels) and a slide-out on slippery ground."""
    from bike_model.whipple_params import resolve
    from bike_sim.campaign import plants
    from bike_sim.campaign.runner import run_case

    base = resolve("paper")
    scaled = plants.whipple_params({"mass_scale": 1.2, "com_height_scale": 0.9,
                                    "trail_scale": 1.5})
    assert scaled["mB"] == pytest.approx(1.2 * base["mB"])
    assert scaled["IHxz"] == pytest.approx(1.2 * base["IHxz"])
    assert scaled["zB"] == pytest.approx(0.9 * base["zB"])
    assert scaled["c"] == pytest.approx(1.5 * base["c"])
    assert scaled["rR"] == base["rR"] and scaled["w"] == base["w"]
    resolve(scaled)  # still a valid set
    case = {"case_id": "w0", "plant": "whipple", "config": "improved", "track": "s",
            "track_spec": {"kind": "s_curve", "radius_m": 8.0, "straight_m": 8.0,
                           "exit_m": 5.0, "angle_deg": 90.0},
            "radius_m": 8.0, "speed_kmh": 12.0, "seed": 0, "draw": 0, "mass_scale": 1.0,
            "com_height_scale": 1.0, "trail_scale": 1.0, "mu": None, "noise_scale": 1.0,
            "delay_ms": 0.0, "estimator": False, "t_max_s": 4.0}
    row = run_case(case)
    assert row["error"] == "" and 0.0 < row["friction_use"] < 5.0, row
    slip = run_case(dict(case, mu=0.05, case_id="w1"))
    assert slip["fell"] and slip["fail_reason"] == "slide-out", slip
