"""The paper's Sec. V experiments with the in-process closed loop (:mod:`bike_sim.batch`).

Protocol (Persson et al., Sec. V): speeds 10, 12, 14, 16, 18, 20 km/h; the ``gokart`` track
once per speed (here ``gokart_seeds``, default 1), the ``short`` track ten times per speed;
Sec. V-A noise and disturbance; metrics Eq. 24 (MSE) and Eq. 25 (Hausdorff). Runs are
independent and deterministic per ``(config, track, speed, seed)``, so they run in a process
pool (``jobs``) and the results do not depend on the number of workers or their order.

Outputs in ``out``: ``results.csv`` (one row a run), ``summary.json`` (per config, track and
speed: completed count, mean and std of MSE / Hausdorff over the completed runs),
``paths_<config>_<track>.png`` (Fig. 6 / Fig. 9: ridden paths over the track),
``mse_<config>.png`` / ``hausdorff_<config>.png`` (Fig. 7 / Fig. 8: mean and std against speed,
incomplete speeds marked), ``compare_*.png`` for several configs, and ``report.md`` with the
paper's reported results beside ours.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["RunSpec", "run_sweep", "summarise", "write_outputs", "main_cli", "PAPER_SPEEDS",
           "PAPER_REPORTED"]

PAPER_SPEEDS = (10.0, 12.0, 14.0, 16.0, 18.0, 20.0)

#: What the paper reports (Sec. V-B/C, Fig. 6-9), for report.md.
PAPER_REPORTED = {
    "gokart": {"completed": "all speeds (1 run each)",
               "mse": "highest 4.6 cm at 20 km/h (Fig. 7, blue dots)"},
    "short": {
        "completed": {10: "10/10", 12: "10/10", 14: "10/10", 16: "10/10", 18: "1/10",
                      20: "0/10"},
        "note": "consistent with small variations up to 14 km/h; mean and std of MSE and "
                "Hausdorff considerably higher at 16 km/h; falls at the S-curve above 16 km/h",
    },
}

CSV_FIELDS = ("config", "track", "speed_kmh", "seed", "estimator", "completed", "fell", "mse",
              "hausdorff_m", "cross_track_rms_m", "cross_track_max_m", "sim_time_s",
              "wall_time_s", "fall_x", "fall_y", "max_lean_deg", "min_speed_kmh", "plant",
              "fall_reason", "friction_use_rear", "friction_use_front", "tyre", "steer",
              "truth_perturb", "saturated_s_rear", "saturated_s_front", "slide_max_m",
              "steer_torque_max_nm", "steer_torque_saturated_frac")


@dataclass(frozen=True)
class RunSpec:
    config: str
    track: str
    speed_kmh: float
    seed: int
    estimator: bool = False
    params: str | None = None
    plant: str = "pointmass"
    whipple_params: str = "paper"
    #: None: the plant's default (Whipple 0.7, point mass without friction check)
    mu: float | None = None
    tyre: str = "adams"
    steer: str = "motor"
    truth_perturb: float = 0.0


# worker-process cache: setups, params and trajectories loaded once per process
_CACHE: dict = {}


def _cached(kind, key, make):
    k = (kind, key)
    if k not in _CACHE:
        _CACHE[k] = make()
    return _CACHE[k]


def run_one(spec: RunSpec, keep_path: bool = True) -> dict:
    """One run of the sweep -> a result row (plus the path, decimated, for the figures)."""
    from bike_model.params import load_params
    from bike_model.track import load_track
    from bike_sim.batch import simulate
    from bike_sim.sim_setup import load_setup

    setup = _cached("setup", spec.config, lambda: load_setup(spec.config))
    traj = _cached("track", spec.track, lambda: load_track(spec.track))
    params = (_cached("params", spec.params, lambda: load_params(spec.params))
              if spec.params else None)
    res = simulate(traj, spec.speed_kmh, spec.seed, setup, params, estimator=spec.estimator,
                   plant=spec.plant, whipple_params=spec.whipple_params, mu=spec.mu,
                   tyre=spec.tyre, steer=spec.steer, truth_perturb=spec.truth_perturb)
    m = res.metrics
    fu = res.friction_use_wheels or {}
    ty = res.tyres or {}
    row = {"config": setup.name if spec.config in ("paper", "improved") else spec.config,
           "track": spec.track, "speed_kmh": spec.speed_kmh, "seed": spec.seed,
           "estimator": spec.estimator, "completed": bool(m.completed), "fell": bool(m.fell),
           "mse": float(m.mse), "hausdorff_m": float(m.hausdorff_m),
           "cross_track_rms_m": float(m.cross_track_rms_m),
           "cross_track_max_m": float(m.cross_track_max_m),
           "sim_time_s": float(m.sim_time_s), "wall_time_s": float(m.wall_time_s),
           "fall_x": float(res.truth[-1, 0]) if res.fell else math.nan,
           "fall_y": float(res.truth[-1, 1]) if res.fell else math.nan,
           "max_lean_deg": float(np.degrees(np.abs(res.truth[:, 4]).max())),
           "min_speed_kmh": float(res.truth[:, 3].min() * 3.6),
           "plant": spec.plant, "fall_reason": res.fall_reason or "",
           "friction_use_rear": fu.get("rear", math.nan),
           "friction_use_front": fu.get("front", math.nan),
           "tyre": spec.tyre if spec.plant == "whipple" else "",
           "steer": spec.steer if spec.plant == "whipple" else "",
           "truth_perturb": spec.truth_perturb,
           "saturated_s_rear": ty.get("rear", {}).get("saturated_s", math.nan),
           "saturated_s_front": ty.get("front", {}).get("saturated_s", math.nan),
           "slide_max_m": max((w["slide_max_m"] for w in ty.values()), default=math.nan),
           "steer_torque_max_nm": res.steer_torque_max_nm,
           "steer_torque_saturated_frac": res.steer_torque_saturated_frac}
    if keep_path:
        row["_path"] = res.truth[::10, :2].astype(np.float32)
    return row


def sweep_specs(configs, tracks=("gokart", "short"), speeds=PAPER_SPEEDS, seeds=10,
                gokart_seeds=1, estimator=False, params=None, plant="pointmass",
                whipple_params="paper", mu=None, tyre="adams", steer="motor",
                truth_perturb=0.0, first_seed=0) -> list[RunSpec]:
    """The runs of the protocol: ``seeds`` seeds (0..seeds-1) per speed on ``short`` and
    other tracks, ``gokart_seeds`` on ``gokart``; the same seeds for every config."""
    specs = []
    for cfg in configs:
        for tr in tracks:
            n = gokart_seeds if tr == "gokart" else seeds
            for v in speeds:
                for sd in range(first_seed, first_seed + n):
                    specs.append(RunSpec(cfg, tr, float(v), sd, bool(estimator), params,
                                         plant, whipple_params,
                                         None if mu is None else float(mu), tyre, steer,
                                         float(truth_perturb)))
    return specs


def _expected_cost(spec: RunSpec) -> float:
    """Rough wall-time weight of a run (simulated seconds), for the ETA and scheduling."""
    length = {"gokart": 754.0, "short": 154.0}.get(spec.track, 300.0)
    return length / (spec.speed_kmh / 3.6) * (6.0 if spec.estimator else 1.0)


def run_sweep(specs, jobs: int | None = None, progress: bool = True) -> list[dict]:
    """Run every spec (in a process pool when ``jobs > 1``); rows in the order of ``specs``."""
    from bike_common.progress import progress_bar

    jobs = jobs or os.cpu_count() or 1
    rows: list[dict | None] = [None] * len(specs)
    # longest runs first, so the pool does not end on one long gokart run
    order = sorted(range(len(specs)), key=lambda i: -_expected_cost(specs[i]))
    # the bar counts the runs' expected cost (simulated seconds), so its ETA weighs a gokart
    # run as the long one it is
    total = round(sum(_expected_cost(s) for s in specs), 1)
    with progress_bar(total=total, unit="sim-s", desc=f"{len(specs)} runs", enabled=progress,
                      unit_scale=True) as bar:
        def done(i: int) -> None:
            bar.update(round(_expected_cost(specs[i]), 1))

        if jobs <= 1:
            for i in order:
                rows[i] = run_one(specs[i])
                done(i)
        else:
            import multiprocessing as mp

            ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
            with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
                futs = {pool.submit(run_one, specs[i]): i for i in order}
                for f in as_completed(futs):
                    i = futs[f]
                    rows[i] = f.result()
                    done(i)
    return rows  # type: ignore[return-value]


# ---------------------------------------------------------------------------------------
# summary
# ---------------------------------------------------------------------------------------
def _stats(vals):
    a = np.asarray([v for v in vals if math.isfinite(v)], float)
    if a.size == 0:
        return math.nan, math.nan
    return float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else 0.0


def _friction_max(rows) -> float:
    """The largest friction use of either wheel over ``rows`` (NaN without tyres)."""
    vals = [r.get(k, math.nan) for r in rows for k in ("friction_use_rear", "friction_use_front")]
    vals = [v for v in vals if isinstance(v, float) and math.isfinite(v)]
    return max(vals) if vals else math.nan


def summarise(rows) -> dict:
    """``{config: {track: {speed: {...}}}}``: runs, completed, falls, mean/std of MSE and
    Hausdorff over the completed runs (the paper's Fig. 7-8 statistics) and over all runs."""
    out: dict = {}
    for r in rows:
        d = out.setdefault(r["config"], {}).setdefault(r["track"], {})
        d.setdefault(f"{r['speed_kmh']:g}", []).append(r)
    summary: dict = {}
    for cfg, tracks in out.items():
        for tr, speeds in tracks.items():
            for v, rs in speeds.items():
                comp = [r for r in rs if r["completed"]]
                mse_m, mse_s = _stats([r["mse"] for r in comp])
                h_m, h_s = _stats([r["hausdorff_m"] for r in comp])
                mse_all, _ = _stats([r["mse"] for r in rs])
                summary.setdefault(cfg, {}).setdefault(tr, {})[v] = {
                    "runs": len(rs), "completed": len(comp),
                    "fell": sum(bool(r["fell"]) for r in rs),
                    "mse_mean": mse_m, "mse_std": mse_s, "hausdorff_mean": h_m,
                    "hausdorff_std": h_s, "mse_mean_all_runs": mse_all,
                    "cross_track_rms_mean": _stats([r["cross_track_rms_m"] for r in comp])[0],
                    "max_lean_deg": max(r["max_lean_deg"] for r in rs),
                    "fall_reasons": {k: sum(r.get("fall_reason") == k for r in rs)
                                     for k in sorted({r.get("fall_reason") for r in rs
                                                      if r.get("fall_reason")})},
                    "friction_use_max": _friction_max(rs),
                    "wall_time_s_mean": _stats([r["wall_time_s"] for r in rs])[0],
                }
    return summary


# ---------------------------------------------------------------------------------------
# outputs
# ---------------------------------------------------------------------------------------
def _fmt(x, nd=4):
    return "-" if not (isinstance(x, (int, float)) and math.isfinite(x)) else f"{x:.{nd}f}"


def _sci(x):
    return "-" if not (isinstance(x, (int, float)) and math.isfinite(x)) else f"{x:.2e}"


def write_csv(rows, path: Path) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{r[k]:.6g}" if isinstance(r[k], float) else r[k])
                        for k in CSV_FIELDS})


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_paths(rows, cfg, track, out_png) -> None:
    """Fig. 6 / Fig. 9: the ridden paths of every run over the track, falls marked."""
    from bike_model.track import load_track

    plt = _plt()
    traj = load_track(track)
    sel = [r for r in rows if r["config"] == cfg and r["track"] == track]
    speeds = sorted({r["speed_kmh"] for r in sel})
    cmap = plt.get_cmap("viridis")
    fig, ax = plt.subplots(figsize=(8, 7))
    ax.plot(traj.xy[:, 0], traj.xy[:, 1], "r-", lw=2.5, label="reference", zorder=3)
    for j, v in enumerate(speeds):
        col = cmap(j / max(1, len(speeds) - 1))
        first = True
        for r in sel:
            if r["speed_kmh"] != v or "_path" not in r:
                continue
            p = r["_path"]
            ax.plot(p[:, 0], p[:, 1], "-", color=col, lw=0.8, alpha=0.7,
                    label=f"{v:g} km/h" if first else None, zorder=2)
            first = False
            if r["fell"]:
                ax.plot(r["fall_x"], r["fall_y"], "kx", ms=9, mew=2, zorder=4)
    ax.plot([], [], "kx", ms=9, mew=2, label="fall")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{cfg}: {track} track, ridden paths (all seeds)")
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)


def plot_metric(summary, cfgs, key, ylabel, out_png, title) -> None:
    """Fig. 7 / Fig. 8: mean and std of the metric against speed per track (and config);
    a speed with incomplete runs is drawn with an asterisk and the completed count."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5))
    colours = {"short": "tab:red", "gokart": "tab:blue"}
    styles = ["-", "--", ":", "-."]
    for ci, cfg in enumerate(cfgs):
        for tr, speeds in summary.get(cfg, {}).items():
            vs = sorted(speeds, key=float)
            x = np.array([float(v) for v in vs]) + (ci - (len(cfgs) - 1) / 2) * 0.25
            m = np.array([speeds[v][f"{key}_mean"] for v in vs])
            s = np.array([speeds[v][f"{key}_std"] for v in vs])
            col = colours.get(tr, f"C{ci + 2}")
            ax.errorbar(x, m, yerr=np.nan_to_num(s), fmt="o" + styles[ci % 4], color=col,
                        capsize=3, label=f"{tr} ({cfg})", alpha=0.9 if ci == 0 else 0.6,
                        mfc=col if ci == 0 else "white")
            for xi, v in zip(x, vs, strict=True):
                st = speeds[v]
                if st["completed"] < st["runs"]:
                    yv = st[f"{key}_mean"]
                    if not math.isfinite(yv):
                        yv = np.nanmax(m) if np.isfinite(m).any() else 0.0
                    ax.plot(xi, yv, "*", color="k", ms=12)
                    ax.annotate(f"{st['completed']}/{st['runs']}", (xi, yv),
                                textcoords="offset points", xytext=(5, 5), fontsize=8)
    ax.set_xlabel("nominal speed [km/h]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)


def _table(summary, cfgs) -> list[str]:
    lines = []
    tracks = sorted({tr for c in cfgs for tr in summary.get(c, {})})
    for tr in tracks:
        lines.append(f"\n### {tr}\n")
        head = "| speed km/h |"
        sep = "|---|"
        for c in cfgs:
            head += f" {c}: completed | {c}: MSE mean (std) m^2 | {c}: Hausdorff mean (std) m |"
            sep += "---|---|---|"
        if tr in PAPER_REPORTED:
            head += " paper (reported) |"
            sep += "---|"
        lines += [head, sep]
        speeds = sorted({v for c in cfgs for v in summary.get(c, {}).get(tr, {})}, key=float)
        for v in speeds:
            row = f"| {v} |"
            for c in cfgs:
                st = summary.get(c, {}).get(tr, {}).get(v)
                if st is None:
                    row += " - | - | - |"
                    continue
                row += (f" {st['completed']}/{st['runs']} |"
                        f" {_sci(st['mse_mean'])} ({_sci(st['mse_std'])}) |"
                        f" {_fmt(st['hausdorff_mean'], 3)} ({_fmt(st['hausdorff_std'], 3)}) |")
            if tr == "short":
                row += f" {PAPER_REPORTED['short']['completed'].get(int(float(v)), '?')} |"
            elif tr == "gokart":
                row += " completed" + (", MSE 4.6 cm (highest)" if float(v) == 20 else "") + " |"
            lines.append(row)
    return lines


def write_report(summary, rows, cfgs, out: Path, meta: dict) -> None:
    lines = ["# Sec. V experiments: in-process reproduction", "",
             f"Generated by `{meta.get('command', 'bike experiment')}` in "
             f"{meta.get('wall_s', math.nan):.1f} s wall time ({meta.get('jobs')} jobs, "
             f"{len(rows)} runs, estimator {'on' if meta.get('estimator') else 'off'}).", "",
             (f"Plant: `bike_model` Carvallo-Whipple multibody bicycle (docs/whipple.md): "
              f"tyres `{meta.get('tyre')}`, steer `{meta.get('steer')}`, truth drawn within "
              f"+-{100 * meta.get('truth_perturb', 0.0):g} % of the nominal set per seed "
              f"(`--truth-perturb {meta.get('truth_perturb', 0.0):g}`; the controllers use "
              f"the setup's nominal bike), drive model"
              if meta.get("plant") == "whipple" else
              "Plant: `bike_model` point-mass plant (Eq. 5-7, Eq. 11)"
              + (f", truth drawn within +-{100 * meta['truth_perturb']:g} % of the nominal"
                 if meta.get("truth_perturb") else ""))
             + " at 1 kHz RK4, PID 100 Hz, MPC 10 Hz, Sec. V-A noise (steer-rate disturbance "
             "N(0, 0.701^2) rad/s, lean noise std 10^-1.5 deg). The paper's plant is an "
             "Adams multibody model, so the numbers are not expected to agree exactly: the "
             "comparison is of the trends.",
             "", "MSE is Eq. 24 in m^2 (bike sample k against the reference point k-1 the "
             "MPC used), Hausdorff Eq. 25 in m between the ridden 100 Hz path and the track "
             "up to where the bike ended; means and standard deviations over the completed "
             "runs, as in the paper's Fig. 7-8. The paper prints its go-kart MSE as '4.6 cm'; "
             "we read it as an MSE of 0.046 (unit unclear in the paper).", "",
             "## Results", ""]
    lines += _table(summary, cfgs)
    lines += ["", "## The paper's reported results (Sec. V-B, V-C)", "",
              "- go-kart track: completed at all speeds; highest MSE 4.6 cm at 20 km/h.",
              "- short track: results consistent with small variations up to 14 km/h; mean "
              "and standard deviation of MSE and Hausdorff considerably higher at 16 km/h; "
              "1 of 10 repetitions completed at 18 km/h and 0 of 10 at 20 km/h (falls at the "
              "S-curve).", ""]
    falls = [r for r in rows if r["fell"]]
    lines += ["## Falls", ""]
    if not falls:
        lines.append("No run fell.")
    else:
        for r in falls:
            why = f" ({r['fall_reason']})" if r.get("fall_reason") else ""
            fu = ""
            if math.isfinite(r.get("friction_use_front", math.nan)):
                fu = (f", friction use rear {r['friction_use_rear']:.2f} front "
                      f"{r['friction_use_front']:.2f}")
            lines.append(f"- {r['config']} {r['track']} {r['speed_kmh']:g} km/h seed "
                         f"{r['seed']}: fell{why} at ({r['fall_x']:.1f}, {r['fall_y']:.1f}) m "
                         f"after {r['sim_time_s']:.1f} s{fu}")
    lines += ["", "## Figures", ""]
    for f in sorted(out.glob("*.png")):
        lines.append(f"- ![{f.stem}]({f.name})")
    (out / "report.md").write_text("\n".join(lines) + "\n")


def write_outputs(rows, out: Path, cfgs, meta: dict) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    write_csv(rows, out / "results.csv")
    summary = summarise(rows)
    (out / "summary.json").write_text(json.dumps(
        {"meta": meta, "summary": summary}, indent=2, default=float))
    for c in cfgs:
        for tr in sorted({r["track"] for r in rows if r["config"] == c}):
            plot_paths(rows, c, tr, out / f"paths_{_safe(c)}_{_safe(tr)}.png")
    if len(cfgs) == 1:
        c = cfgs[0]
        plot_metric(summary, cfgs, "mse", "MSE Eq. 24 [m^2]", out / f"mse_{_safe(c)}.png",
                    f"{c}: MSE against speed (mean, std over completed runs)")
        plot_metric(summary, cfgs, "hausdorff", "Hausdorff Eq. 25 [m]",
                    out / f"hausdorff_{_safe(c)}.png",
                    f"{c}: Hausdorff distance against speed")
    else:
        plot_metric(summary, cfgs, "mse", "MSE Eq. 24 [m^2]", out / "compare_mse.png",
                    "MSE against speed: " + " vs ".join(cfgs))
        plot_metric(summary, cfgs, "hausdorff", "Hausdorff Eq. 25 [m]",
                    out / "compare_hausdorff.png", "Hausdorff against speed: "
                    + " vs ".join(cfgs))
    write_report(summary, rows, cfgs, out, meta)
    return summary


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in Path(name).stem)


def main_cli(args) -> int:
    """``bike experiment paper|compare``; exit 2 on bad inputs (one line)."""
    from bike_model.params import ParamsError, load_params
    from bike_model.track import TrackError, load_track
    from bike_sim.sim_setup import SimSetupError, load_setup

    if args.experiment_cmd == "paper":
        cfgs = [args.config]
    else:
        cfgs = [c.strip() for c in args.configs.split(",") if c.strip()]
    try:
        speeds = [float(v) for v in args.speeds.split(",") if v.strip()]
        tracks = [t.strip() for t in args.tracks.split(",") if t.strip()]
        if not speeds or any(not (math.isfinite(v) and v > 0) for v in speeds):
            raise ValueError(f"--speeds: positive numbers expected, got {args.speeds!r}")
        if not cfgs:
            raise ValueError("--configs: no configuration given")
        names = []
        for c in cfgs:
            names.append(load_setup(c).name)
        if len(set(names)) != len(names):
            raise ValueError(f"configurations with the same name: {names}")
        for t in tracks:
            load_track(t)
        if args.params:
            load_params(args.params)
        if args.seeds < 1 or args.gokart_seeds < 0:
            raise ValueError("--seeds must be >= 1 and --gokart-seeds >= 0")
        if args.first_seed < 0:
            raise ValueError(f"--first-seed must be >= 0, got {args.first_seed}")
        from bike_sim.plant_args import EXPERIMENT_TRUTH_PERTURB, check_plant_args, plant_options

        check_plant_args(args, whipple_default=EXPERIMENT_TRUTH_PERTURB)
        popts = plant_options(args, whipple_default=EXPERIMENT_TRUTH_PERTURB)
    except (ValueError, SimSetupError, TrackError, ParamsError, OSError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("runs") / time.strftime("exp_%Y%m%d_%H%M%S")
    specs = sweep_specs(cfgs, tracks, speeds, args.seeds, args.gokart_seeds,
                        args.estimator == "on", args.params, args.plant, args.whipple_params,
                        args.mu, **popts, first_seed=args.first_seed)
    jobs = args.jobs or os.cpu_count() or 1
    t0 = time.monotonic()
    rows = run_sweep(specs, jobs, progress=not args.no_progress)
    wall = time.monotonic() - t0
    for r, c in zip(rows, [s.config for s in specs], strict=True):
        r["config"] = _cached("setup", c, lambda c=c: load_setup(c)).name
    cfg_names = list(dict.fromkeys(r["config"] for r in rows))
    cmd = (f"bike experiment {args.experiment_cmd} "
           + (f"--config {args.config}" if args.experiment_cmd == "paper"
              else f"--configs {args.configs}")
           + f" --jobs {jobs} --speeds {args.speeds} --seeds {args.seeds} "
           + (f"--first-seed {args.first_seed} " if args.first_seed else "")
           + f"--gokart-seeds {args.gokart_seeds} --tracks {args.tracks}"
           + (f" --params {args.params}" if args.params else "")
           + (" --estimator on" if args.estimator == "on" else "")
           + (f" --plant whipple --whipple-params {args.whipple_params} --tyre {popts['tyre']}"
              f" --steer {popts['steer']} --truth-perturb {popts['truth_perturb']:g}"
              if args.plant == "whipple" else "")
           + (f" --mu {args.mu:g}" if args.mu is not None else ""))
    meta = {"command": cmd, "wall_s": wall, "jobs": jobs, "runs": len(rows),
            "plant": args.plant, **({k: popts[k] for k in ("tyre", "steer")}
                                   if args.plant == "whipple" else {}),
            "truth_perturb": popts["truth_perturb"],
            "estimator": args.estimator == "on", "speeds": speeds, "tracks": tracks,
            "seeds": args.seeds, "gokart_seeds": args.gokart_seeds, "configs": cfgs,
            "first_seed": args.first_seed}
    summary = write_outputs(rows, out, cfg_names, meta)
    for c in cfg_names:
        for tr, sp in summary[c].items():
            done = ", ".join(f"{v}: {st['completed']}/{st['runs']}" for v, st in sp.items())
            print(f"{c} {tr}: completed {done}")
    print(f"wrote {out}/results.csv, summary.json, report.md and figures "
          f"({len(rows)} runs in {wall:.1f} s)")
    return 0
