"""``bike bench graph``: the whole graph ridden several times, side by side in variants
(scheduling, executor, one parameter's values), with the timing figures of each run, their
medians and the goals they meet."""

from __future__ import annotations

import itertools
import math
import time
from datetime import datetime
from pathlib import Path

import numpy as np

from bike_bringup.bench_figures import BENCH_GOALS, bench_figures, bench_goals
from bike_bringup.graph import RunConfig, evaluate, run_graph


def bench_graph(runs: int = 3, track: str = "short", speed_kmh: float = 14.0, seed: int = 0,
                out_dir: str | Path | None = None, timeout_s: float | None = None,
                progress=None, scheduling: str = "realtime", executor: str = "lean",
                node_params: dict | None = None, ab: tuple | None = None,
                view: str = "off") -> dict:
    """Run the graph ``runs`` times (sim plant) and report the timing figures and metrics of
    each run, their medians and whether the medians meet :data:`BENCH_GOALS`.

    ``scheduling``: ``realtime`` (the control chain at SCHED_FIFO, as ``bike run``), ``normal``,
    or ``both``; ``executor``: ``lean`` (bike_common.executor, the nodes' default),
    ``standard`` (rclpy's SingleThreadedExecutor) or ``both``; ``node_params``: extra
    parameters ``{proc: {name: value}}`` of every run; ``ab``: ``(proc, name, [values])``, one
    variant per value; ``view``: ``off``, ``on`` (the live view with a headless viewer
    subscribed to every channel, bike_bag.view_client) or ``both``. Every combination is a
    variant; each seed is ridden once in each
    variant, interleaved, so they are measured side by side under the same machine load. With
    more than one variant the report has one section per variant, named by what differs
    (``realtime``/``normal``, ``lean``/``standard``, ``plant.imu_first=False``, joined by ``-``).
    """
    if scheduling not in ("realtime", "normal", "both"):
        raise ValueError(f"scheduling must be realtime, normal or both, not {scheduling!r}")
    if executor not in ("lean", "standard", "both"):
        raise ValueError(f"executor must be lean, standard or both, not {executor!r}")
    if view not in ("off", "on", "both"):
        raise ValueError(f"view must be off, on or both, not {view!r}")
    base = Path(out_dir) if out_dir else (
        Path("runs") / f"bench-graph-{datetime.now().strftime('%Y%m%d-%H%M%S')}")
    scheds = ["realtime", "normal"] if scheduling == "both" else [scheduling]
    execs = ["lean", "standard"] if executor == "both" else [executor]
    views = ["off", "on"] if view == "both" else [view]
    abvals = [None]
    if ab is not None:
        proc, name, values = ab
        if len(values) < 2:
            raise ValueError("ab needs at least two values")
        abvals = [(proc, name, v) for v in values]
    variants = []   # (label, realtime, executor, node params, view)
    for sc, ex, abv, vw in itertools.product(scheds, execs, abvals, views):
        parts = ([sc] if len(scheds) > 1 else []) + ([ex] if len(execs) > 1 else [])
        parts += [f"view-{vw}"] if len(views) > 1 else []
        params = {k: dict(v) for k, v in (node_params or {}).items()}
        if abv is not None:
            params.setdefault(abv[0], {})[abv[1]] = abv[2]
            parts.append(f"{abv[0]}.{abv[1]}={abv[2]}")
        variants.append(("-".join(parts) or sc, sc == "realtime", ex, params, vw == "on"))
    per_variant: dict[str, list] = {v[0]: [] for v in variants}
    for i in range(runs):
        for label, realtime, ex, params, vw in variants:
            sub = base / (f"run{i}" if len(variants) == 1 else f"{label}-run{i}")
            per_variant[label].append(_bench_run(i, track, speed_kmh, seed + i, sub, timeout_s,
                                                 progress, realtime, ex, node_params=params,
                                                 view=vw))
    sections = {label: _bench_summary(rows) for label, rows in per_variant.items()}
    head = {"track": track, "speed_kmh": speed_kmh, "scheduling": scheduling,
            "executor": executor, "view": view, "node_params": node_params or {},
            "ab": None if ab is None else {"param": f"{ab[0]}.{ab[1]}", "values": list(ab[2])}}
    if len(variants) == 1:
        return {**head, **sections[variants[0][0]]}
    return {**head, "variants": [v[0] for v in variants], **sections}


def _bench_run(i: int, track: str, speed_kmh: float, seed: int, out: Path,
               timeout_s: float | None, progress, realtime: bool, executor: str,
               node_params: dict | None = None, view: bool = False) -> dict:
    t0 = time.monotonic()
    res = run_graph(RunConfig(track=track, speed_kmh=speed_kmh, seed=seed, out_dir=out,
                              timeout_s=timeout_s, progress=progress, realtime=realtime,
                              executor=executor, node_params=node_params or {},
                              view=view, view_port=0, view_client=view))
    wall = time.monotonic() - t0
    row = {"run": i, "seed": seed, "reason": res.reason, "exit_codes": res.exit_codes,
           "out_dir": str(res.out_dir)}
    if res.mcap.exists():
        try:
            m = evaluate(res, track, wall, plot=False)
            row["metrics"] = {k: m[k] for k in ("completed", "fell", "mse", "hausdorff_m",
                                                "cross_track_rms_m", "sim_time_s",
                                                "wall_time_s")}
        except ValueError as exc:
            row["metrics"] = {"error": str(exc)}
        row.update(res.figures or bench_figures(res.mcap, res.out_dir / "logs"))
    if view:
        row["viewer_messages"] = viewer_messages(Path(res.out_dir) / "logs" / "view_client.log")
    return row


def viewer_messages(log: Path) -> int | None:
    """Messages the headless viewer received in a run (its exit summary), None without one."""
    import json

    if not log.is_file():
        return None
    for line in reversed(log.read_text(errors="replace").splitlines()):
        if line.startswith("view_client summary "):
            return sum(json.loads(line.split(" ", 2)[2])["messages"].values())
    return None


def _bench_summary(per_run: list[dict]) -> dict:
    """Medians over the runs of one mode and the goals they meet."""
    keys = [k for k, v in per_run[0].items()
            if isinstance(v, (int, float)) and not isinstance(v, bool)
            and k not in ("run", "seed")]
    med = {}
    for k in keys:
        vals = [r[k] for r in per_run if isinstance(r.get(k), (int, float))]
        med[k] = float(np.nanmedian(vals)) if vals else math.nan
    for k in ("mse", "hausdorff_m", "cross_track_rms_m"):
        vals = [r["metrics"][k] for r in per_run if k in r.get("metrics", {})]
        if vals:
            med[k] = float(np.median(vals))
    med["mpc_missed_cycles_max"] = max((r.get("mpc_missed_cycles", -1) for r in per_run),
                                       default=-1)
    goals = bench_goals({**med, "mpc_missed_cycles": med["mpc_missed_cycles_max"]}) \
        if "balance_jitter_p99_ms" in med else {}
    return {"runs": per_run, "median": med, "goals": BENCH_GOALS, "goals_met": goals,
            "completed_all": all(r.get("metrics", {}).get("completed") for r in per_run)}
