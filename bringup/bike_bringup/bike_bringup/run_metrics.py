"""The paper's metrics of a graph run (Eq. 24/25, cross-track), its topic rates and timing,
metrics.json, and the comparison of two runs' estimated states."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from bike_bringup.bench_figures import MPC_MISSED_GAP_S
from bike_bringup.recording import RunData
from bike_common import topics
from bike_model.metrics import (
    RunMetrics,
    cross_track,
    evaluate_run,
    hausdorff_ridden,
    reached_goal,
)
from bike_model.trajectory import Trajectory

MPC_TS = 0.1


#: MpcStatus.status value of "goal reached".
STATUS_GOAL = 3


def metrics(run: RunData, traj: Trajectory, wall_time_s: float = math.nan) -> RunMetrics:
    """Eq. 24/25 etc. for a graph run: the bike position at each MPC cycle (ground truth,
    or the estimate when there is no ground truth, e.g. on the CAN path) against the reference
    point the MPC used (from MpcStatus.progress), over the MPC's active interval."""
    pos_t, pos = (run.truth_t, run.truth) if len(run.truth_t) else (run.state_t, run.state)
    if len(run.mpc_t) < 2 or len(pos_t) < 2:
        raise ValueError("the run has no MPC cycles or no bike positions: nothing to evaluate")
    active = np.isin(run.mpc_status, (0, 1, 2, 3))  # cycles that commanded (not NO_PATH/STATE)
    goal = np.nonzero(run.mpc_status == STATUS_GOAL)[0]
    end = goal[0] + 1 if len(goal) else len(run.mpc_t)
    sel = np.nonzero(active[:end])[0]
    if len(sel) < 2:   # e.g. a fall before the MPC commanded (STANDBY in the soft start)
        raise ValueError("the MPC never commanded (no TRACKING before the run ended): "
                         "nothing to evaluate")
    t = run.mpc_t[sel]
    bike_xy = np.column_stack([np.interp(t, pos_t, pos[:, 0]), np.interp(t, pos_t, pos[:, 1])])
    rx, ry, _, _ = traj.interpolate(run.mpc_progress[sel])
    ref_xy = np.column_stack([rx, ry])
    # the ridden path from the start (the launcher rolls the bike along the track's first
    # metres before the MPC commands) to the end of the MPC's active interval
    ridden = pos[pos_t <= t[-1], :2]
    fell = bool(run.truth_fallen or (len(pos) and np.abs(pos[:, 4]).max() > math.pi / 4))
    return _evaluate(bike_xy, ref_xy, ridden, traj, fell, float(t[-1] - t[0]), wall_time_s)


def _evaluate(bike_xy, ref_xy, ridden, traj, fell, sim_time_s, wall_time_s) -> RunMetrics:
    """As ``bike sim``: Eq. 24 on the 10 Hz MPC samples; Hausdorff (against the track up to
    where the bike ended) and cross-track over the full-rate path."""
    m = evaluate_run(bike_xy, ref_xy, traj, MPC_TS, fell, sim_time_s, wall_time_s)
    if len(ridden) > 1:
        m.hausdorff_m = hausdorff_ridden(ridden, traj)
        m.cross_track_rms_m, m.cross_track_max_m = cross_track(ridden, traj)
        m.completed = bool(not fell and (m.completed or reached_goal(ridden, traj)))
    return m


def rates(run: RunData) -> dict[str, float]:
    """Mean rate [Hz] of every recorded topic (from the log times)."""
    out = {}
    for topic, lt in run.log_times.items():
        if len(lt) > 1 and lt[-1] > lt[0]:
            out[topic] = (len(lt) - 1) / (lt[-1] - lt[0])
    return out


def timing(run: RunData, figures: dict | None = None) -> dict:
    """Timing of a graph run (ms): with ``figures`` (:func:`bench_figures` of the run), its
    balance command period and jitter (header stamps), MPC cycles (its stamps), actuation
    latency at the plant and the latency budget; the recorder-side figures (its receive
    times; the recorder runs without real-time priority) keep their ``recorder_``/``_rx``
    names. Without them, the receive-time figures of ``run`` only."""
    if figures is not None:
        f = figures
        keep = ("balance_period_p50_ms", "balance_jitter_p99_ms", "balance_rx_jitter_p99_ms",
                "plant_latency_p50_ms", "plant_latency_p99_ms", "plant_arrival_jitter_p99_ms",
                "recorder_latency_p50_ms",
                "recorder_latency_p99_ms", "mpc_period_max_ms", "mpc_missed_cycles",
                "balance_rx_period_p50_ms", "mpc_rx_period_max_ms", "mpc_rx_missed_cycles")
        out = {k: f[k] for k in keep if k in f}
        out.update({k: v for k, v in f.items() if k.startswith("budget_")})
        # NaN (a stage without a summary, e.g. no plant_node on the CAN path) -> null in JSON
        return {k: (None if isinstance(v, float) and math.isnan(v) else v)
                for k, v in out.items()}
    out = {}
    lt = run.log_times.get(topics.STEER_RATE_CMD)
    if lt is not None and len(lt) > 10:
        period = np.diff(lt)
        jitter = np.abs(period - 0.01) * 1e3
        out["balance_rx_period_p50_ms"] = float(np.percentile(period, 50) * 1e3)
        out["balance_rx_jitter_p99_ms"] = float(np.percentile(jitter, 99))
    lat = run.steer_latency[np.isfinite(run.steer_latency)] * 1e3
    if lat.size:
        out["recorder_latency_p50_ms"] = float(np.percentile(lat, 50))
        out["recorder_latency_p99_ms"] = float(np.percentile(lat, 99))
    mt = run.log_times.get(topics.TRACKING_CMD)
    if mt is not None and len(mt) > 2:
        gaps = np.diff(mt)
        out["mpc_rx_period_max_ms"] = float(gaps.max() * 1e3)
        out["mpc_rx_missed_cycles"] = int(np.sum(gaps > MPC_MISSED_GAP_S))
    return out


def tyre_figures(mcap_path: str | Path) -> dict:
    """The keys of ``bike sim --json`` that the plant's status carries
    (``bike_msgs/PlantStatus``): ``friction_use`` (the peak over the ride and both wheels of
    ``|F_lat| / (mu N)``), ``friction_use_wheels`` (``rear``, ``front``) and ``fall_reason``
    (the last non-empty one). None where the recording has none: the point mass, the CAN path
    (no tyre forces), a recording made before the status had them."""
    from mcap.reader import make_reader

    from bike_bag.reading import iter_decoded

    peak = {"rear": -math.inf, "front": -math.inf}
    reason = None
    with open(mcap_path, "rb") as f:
        for _s, _c, _m, m in iter_decoded(make_reader(f), topics=[topics.PLANT_STATUS]):
            for wheel in peak:
                v = float(getattr(m, f"friction_use_{wheel}", math.nan))
                if math.isfinite(v):
                    peak[wheel] = max(peak[wheel], v)
            reason = getattr(m, "fall_reason", "") or reason
    wheels = ({k: round(v, 4) for k, v in peak.items()}
              if all(math.isfinite(v) for v in peak.values()) else None)
    return {"fall_reason": reason,
            "friction_use": max(wheels.values()) if wheels else None,
            "friction_use_wheels": wheels}


def write_metrics(path: str | Path, m: RunMetrics, extra: dict | None = None) -> dict:
    """metrics.json: the keys of ``bike sim --json`` first, then ``extra``."""
    d = {k: m.to_dict()[k] for k in ("completed", "fell", "mse", "hausdorff_m",
                                      "cross_track_rms_m", "sim_time_s", "wall_time_s")}
    if extra:
        d.update(extra)
    Path(path).write_text(json.dumps(d, indent=2) + "\n")
    return d


def compare_states(reference: dict[int, np.ndarray], other: dict[int, np.ndarray]) -> dict:
    """Match two state streams by stamp: matched fraction of ``reference`` and the
    median / p95 / max differences of lean [deg], position [m], heading [deg], speed [m/s]."""
    common = sorted(set(reference) & set(other))
    out = {"reference": len(reference), "other": len(other), "matched": len(common),
           "matched_fraction": len(common) / len(reference) if reference else 0.0}
    if not common:
        return out
    a = np.array([reference[k] for k in common])
    b = np.array([other[k] for k in common])
    dpsi = np.degrees(np.abs(np.angle(np.exp(1j * (a[:, 2] - b[:, 2])))))
    diffs = {"phi_deg": np.degrees(np.abs(a[:, 4] - b[:, 4])),
             "pos_m": np.hypot(a[:, 0] - b[:, 0], a[:, 1] - b[:, 1]),
             "psi_deg": dpsi, "v_mps": np.abs(a[:, 3] - b[:, 3])}
    for name, d in diffs.items():
        out[f"{name}_median"] = float(np.median(d))
        out[f"{name}_p95"] = float(np.percentile(d, 95))
        out[f"{name}_max"] = float(d.max())
    return out
