"""Read a run's MCAP back and compute the paper's metrics and figures (no rclpy).

Uses only the ``mcap`` reader and ``mcap_ros2``'s decoder, as an outside tool would.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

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


@dataclass
class RunData:
    """Time series of a run (t in seconds of the ROS clock)."""

    truth_t: np.ndarray
    truth: np.ndarray          # rows [x, y, psi, v, phi, phi_dot, delta, delta_dot]
    truth_fallen: bool
    state_t: np.ndarray
    state: np.ndarray          # estimated, same columns
    mpc_t: np.ndarray
    mpc_status: np.ndarray
    mpc_progress: np.ndarray
    steer_t: np.ndarray
    steer_rate: np.ndarray
    steer_latency: np.ndarray  # log time - state_stamp [s]
    tracking_t: np.ndarray
    lean_setpoint: np.ndarray
    speed_cmd: np.ndarray
    path_rows: np.ndarray      # [t, psi, x, y] of /bike/reference_path
    counts: dict = field(default_factory=dict)
    log_times: dict = field(default_factory=dict)


def _t(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def read_run(mcap_path: str | Path) -> RunData:
    """Decode the topics the metrics need (every message is decoded, so a bad one raises)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    cols = {k: [] for k in ("truth", "state", "mpc", "steer", "track")}
    fallen = False
    path_rows = []
    counts: dict[str, int] = {}
    log_times: dict[str, list] = {}
    with open(mcap_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, m in reader.iter_decoded_messages():
            topic = channel.topic
            counts[topic] = counts.get(topic, 0) + 1
            log_times.setdefault(topic, []).append(message.log_time * 1e-9)
            if topic in (topics.GROUND_TRUTH, topics.STATE):
                row = [_t(m.header.stamp), m.x, m.y, m.psi, m.v, m.phi, m.phi_dot, m.delta,
                       m.delta_dot]
                if topic == topics.GROUND_TRUTH:
                    cols["truth"].append(row)
                    fallen = fallen or m.fallen
                elif m.valid:
                    cols["state"].append(row)
            elif topic == topics.MPC_STATUS:
                cols["mpc"].append([_t(m.header.stamp), m.status, m.progress])
            elif topic == topics.STEER_RATE_CMD:
                st = _t(m.state_stamp)
                lat = message.log_time * 1e-9 - st if st > 0 else math.nan
                cols["steer"].append([message.log_time * 1e-9, m.steer_rate, lat])
            elif topic == topics.TRACKING_CMD:
                cols["track"].append([message.log_time * 1e-9, m.lean_setpoint, m.speed])
            elif topic == topics.REFERENCE_PATH and not path_rows:
                for ps in m.poses:
                    q = ps.pose.orientation
                    psi = 2.0 * math.atan2(q.z, q.w)
                    path_rows.append([_t(ps.header.stamp), psi, ps.pose.position.x,
                                      ps.pose.position.y])

    def arr(name, width):
        a = np.asarray(cols[name], dtype=float)
        return a if a.size else np.zeros((0, width))

    truth, state, mpc = arr("truth", 9), arr("state", 9), arr("mpc", 3)
    steer, track = arr("steer", 3), arr("track", 3)
    return RunData(truth[:, 0], truth[:, 1:], fallen, state[:, 0], state[:, 1:],
                   mpc[:, 0], mpc[:, 1].astype(int), mpc[:, 2], steer[:, 0], steer[:, 1],
                   steer[:, 2], track[:, 0], track[:, 1], track[:, 2],
                   np.asarray(path_rows, dtype=float).reshape(-1, 4), counts,
                   {k: np.asarray(v) for k, v in log_times.items()})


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


def plot(run: RunData, traj: Trajectory, out_png: str | Path, title: str = "") -> None:
    """Reference and ridden path over the track; lean, steer and speed over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pos_t, pos = (run.truth_t, run.truth) if len(run.truth_t) else (run.state_t, run.state)
    fig = plt.figure(figsize=(12, 7))
    ax = fig.add_subplot(1, 2, 1)
    ax.plot(traj.xy[:, 0], traj.xy[:, 1], "r-", lw=1, label="reference")
    ax.plot(pos[:, 0], pos[:, 1], "b-", lw=1, label="bike")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend()
    ax.set_title(title or traj.name)
    t0 = pos_t[0] if len(pos_t) else 0.0
    for i, (col, label) in enumerate(((4, "lean phi [deg]"), (6, "steer delta [deg]"))):
        a = fig.add_subplot(3, 2, 2 * (i + 1))
        a.plot(pos_t - t0, np.degrees(pos[:, col]), lw=0.8)
        if col == 4 and len(run.tracking_t):
            a.plot(run.tracking_t - t0, np.degrees(run.lean_setpoint), "k--", lw=0.8,
                   label="setpoint")
            a.legend(fontsize=7)
        a.set_ylabel(label)
    a = fig.add_subplot(3, 2, 6)
    a.plot(pos_t - t0, pos[:, 3] * 3.6, lw=0.8, label="speed")
    if len(run.tracking_t):
        a.plot(run.tracking_t - t0, run.speed_cmd * 3.6, "k--", lw=0.8, label="command")
    a.set_ylabel("speed [km/h]")
    a.set_xlabel("t [s]")
    a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)


def write_metrics(path: str | Path, m: RunMetrics, extra: dict | None = None) -> dict:
    """metrics.json: the keys of ``bike sim --json`` first, then ``extra``."""
    d = {k: m.to_dict()[k] for k in ("completed", "fell", "mse", "hausdorff_m",
                                      "cross_track_rms_m", "sim_time_s", "wall_time_s")}
    if extra:
        d.update(extra)
    Path(path).write_text(json.dumps(d, indent=2) + "\n")
    return d


# ---------------------------------------------------------------- replay comparison, summaries

def read_states(mcap_path: str | Path, topic: str = topics.STATE,
                valid_only: bool = True) -> dict[int, np.ndarray]:
    """BikeState messages of ``topic`` by header stamp [ns] -> [x, y, psi, v, phi, phi_dot,
    delta, delta_dot] (the first message of a stamp; with ``valid_only`` only valid ones)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[int, np.ndarray] = {}
    with open(mcap_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _s, _c, _msg, m in reader.iter_decoded_messages(topics=[topic]):
            if valid_only and not m.valid:
                continue
            ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            out.setdefault(ns, np.array([m.x, m.y, m.psi, m.v, m.phi, m.phi_dot, m.delta,
                                         m.delta_dot], float))
    return out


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


def node_summary(log_path: str | Path, name: str) -> dict | None:
    """The JSON of the last ``<name> summary {...}`` line a node printed at exit, or None."""
    path = Path(log_path)
    if not path.exists():
        return None
    found = None
    key = f"{name} summary "
    for line in path.read_text(errors="replace").splitlines():
        i = line.find(key)
        if i >= 0:
            try:
                found = json.loads(line[i + len(key):])
            except ValueError:
                continue
    return found


# ---------------------------------------------------------------- graph benchmark

#: Goals of the graph benchmark (issue 8).
BENCH_GOALS = {"balance_jitter_p99_ms": 2.0, "plant_latency_p99_ms": 5.0,
               "mpc_missed_cycles": 0}
BALANCE_PERIOD_S = 0.01
MPC_MISSED_GAP_S = 0.15


def _pct(a, q) -> float:
    return float(np.percentile(a, q)) if len(a) else math.nan


def bench_figures(mcap_path: str | Path, log_dir: str | Path | None = None) -> dict:
    """Timing figures of one graph run, from its MCAP and the nodes' exit summaries.

    - balance command period: from the header stamps of /bike/cmd/steer_rate (the balance
      node's publish times: the node's own period) and from the recorder's receive times
      (what a subscriber sees); jitter = |period - 10 ms|;
    - sensor-to-actuator latency at the plant: plant_node's own summary (command arrival minus
      the IMU stamp the command answers; the plant drops the first 10), and the same at the
      recorder (``timing``: receive time minus state_stamp); ``plant_arrival_jitter_*``: the
      commands' arrival period at the plant minus 10 ms (what the actuator sees);
      ``plant_tick_jitter_*``: the plant's own 100 Hz timer, |tick interval - 10 ms|;
    - MPC missed cycles: gaps > 150 ms between the header stamps of /bike/tracking_cmd (the
      MPC's own cycle times); ``mpc_rx_*`` the same from the recorder's receive times, which
      include the recorder's scheduling (it runs without real-time priority).
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    steer_stamp, steer_log, steer_lat, track_log, track_stamp = [], [], [], [], []
    with open(mcap_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _s, ch, msg, m in reader.iter_decoded_messages(
                topics=[topics.STEER_RATE_CMD, topics.TRACKING_CMD]):
            if ch.topic == topics.STEER_RATE_CMD:
                steer_stamp.append(_t(m.header.stamp))
                steer_log.append(msg.log_time * 1e-9)
                st = _t(m.state_stamp)
                if st > 0:
                    steer_lat.append(msg.log_time * 1e-9 - st)
            else:
                track_log.append(msg.log_time * 1e-9)
                track_stamp.append(_t(m.header.stamp))
    out: dict = {"steer_commands": len(steer_stamp), "tracking_commands": len(track_log)}
    for name, times in (("balance", np.sort(steer_stamp)), ("balance_rx", np.asarray(steer_log))):
        period = np.diff(times) * 1e3
        jitter = np.abs(period - BALANCE_PERIOD_S * 1e3)
        out[f"{name}_period_p50_ms"] = _pct(period, 50)
        out[f"{name}_period_p99_ms"] = _pct(period, 99)
        out[f"{name}_period_max_ms"] = float(period.max()) if len(period) else math.nan
        out[f"{name}_jitter_p99_ms"] = _pct(jitter, 99)
    lat = np.asarray(steer_lat) * 1e3
    out["recorder_latency_p50_ms"] = _pct(lat, 50)
    out["recorder_latency_p99_ms"] = _pct(lat, 99)
    for name, times in (("mpc", np.sort(track_stamp)), ("mpc_rx", np.asarray(track_log))):
        gaps = np.diff(times)
        out[f"{name}_period_max_ms"] = float(gaps.max() * 1e3) if len(gaps) else math.nan
        out[f"{name}_missed_cycles"] = int(np.sum(gaps > MPC_MISSED_GAP_S)) if len(gaps) else -1
    plant = node_summary(Path(log_dir) / "plant.log", "plant_node") if log_dir else None
    pl = (plant or {}).get("actuation_latency", {})
    out["plant_latency_n"] = pl.get("n", 0)
    out["plant_latency_p50_ms"] = pl.get("p50_ms", math.nan)
    out["plant_latency_p99_ms"] = pl.get("p99_ms", math.nan)
    out["plant_latency_max_ms"] = pl.get("max_ms", math.nan)
    aj = (plant or {}).get("command_arrival_jitter", {})
    out["plant_arrival_jitter_p50_ms"] = aj.get("p50_ms", math.nan)
    out["plant_arrival_jitter_p99_ms"] = aj.get("p99_ms", math.nan)
    tj = (plant or {}).get("tick_jitter", {})
    out["plant_tick_jitter_p99_ms"] = tj.get("p99_ms", math.nan)
    out["plant_tick_jitter_max_ms"] = tj.get("max_ms", math.nan)
    out.update(latency_budget(log_dir) if log_dir else {})
    trace_dir = Path(log_dir).parent / "trace" if log_dir else None
    if trace_dir is not None and trace_dir.is_dir():
        try:
            out.update(slow_cycles(trace_dir))
        except ValueError as exc:   # the figures above stand without it
            out["trace_error"] = str(exc)
    return out


#: The latency budget: (figure prefix, node log, summary key, the stage), in chain order; each
#: is the age of the sensor sample (its header stamp) at that point, ms.
BUDGET_STAGES = (
    ("budget_plant_publish", "plant", "plant_node", "imu_publish_lag", "IMU published"),
    ("budget_estimator_entry", "estimator_node", "estimator_node", "imu_age_at_entry",
     "estimator callback starts"),
    ("budget_estimator_publish", "estimator_node", "estimator_node", "state_age_at_publish",
     "state published"),
    ("budget_balance_entry", "balance_node", "balance_node", "state_age_at_entry",
     "balance callback starts"),
    ("budget_balance_publish", "balance_node", "balance_node", "state_age_at_publish",
     "steer command published"),
    ("budget_plant_arrival", "plant", "plant_node", "actuation_latency",
     "command applied at the plant"),
)


#: The stages of the per-sample trace (bike_common.latency.write_trace), in chain order:
#: (name, node, stage); each step between two is one hop or one node's own work.
TRACE_STAGES = (
    ("plant_tick", "plant_node", "imu_publish_lag"),
    ("plant_published", "plant_node", "imu_publish_done"),
    ("estimator_entry", "estimator_node", "imu_age_at_entry"),
    ("estimator_published", "estimator_node", "state_age_at_publish"),
    ("balance_entry", "balance_node", "state_age_at_entry"),
    ("balance_published", "balance_node", "state_age_at_publish"),
    ("plant_arrival", "plant_node", "actuation_latency"),
)


def slow_cycles(trace_dir: str | Path, over_ms: float | None = None) -> dict:
    """Where the cycles slower than ``over_ms`` (default: the latency goal) lost their time.

    From the nodes' per-sample traces (joined by sensor stamp): ``trace_cycles`` (cycles
    every stage saw), ``slow_cycles`` (actuation latency > ``over_ms``), and for each step
    between two stages (``step_<from>_to_<to>``) its p50 over all cycles and over the slow
    ones, and in how many slow cycles it was the longest step (``slow_worst_step``)."""
    from bike_common.latency import merge_traces

    over = BENCH_GOALS["plant_latency_p99_ms"] if over_ms is None else over_ms
    m = merge_traces(trace_dir, TRACE_STAGES)
    n = len(m["stamp_ns"])
    out: dict = {"trace_cycles": n}
    if n == 0:
        return out
    names = [s[0] for s in TRACE_STAGES]
    steps = {f"{a}_to_{b}": m[b] - m[a] for a, b in zip(names[:-1], names[1:], strict=True)}
    slow = m[names[-1]] > over
    out["slow_cycles"] = int(slow.sum())
    keys = list(steps)
    worst = dict.fromkeys(keys, 0)
    if slow.any():
        for i in np.argmax(np.vstack(list(steps.values()))[:, slow], axis=0):
            worst[keys[i]] += 1
    for k, v in steps.items():
        out[f"step_{k}_p50_ms"] = _pct(v, 50)
        out[f"step_{k}_slow_p50_ms"] = _pct(v[slow], 50)
    out["slow_worst_step"] = worst
    return out


def latency_budget(log_dir: str | Path) -> dict:
    """p50/p99 (ms) of each stage of :data:`BUDGET_STAGES` from the nodes' exit summaries
    (NaN where a summary or stage is missing)."""
    out: dict = {}
    cache: dict = {}
    for prefix, log, node, key, _what in BUDGET_STAGES:
        if log not in cache:
            cache[log] = node_summary(Path(log_dir) / f"{log}.log", node) or {}
        st = cache[log].get(key) or {}
        out[f"{prefix}_p50_ms"] = st.get("p50_ms", math.nan)
        out[f"{prefix}_p99_ms"] = st.get("p99_ms", math.nan)
    return out


def bench_goals(fig: dict) -> dict:
    """Which of :data:`BENCH_GOALS` a run (or the medians) met."""
    g = BENCH_GOALS
    return {"balance_jitter_p99_under_2ms": bool(fig["balance_jitter_p99_ms"]
                                                  < g["balance_jitter_p99_ms"]),
            "plant_latency_p99_under_5ms": bool(fig["plant_latency_p99_ms"]
                                                 < g["plant_latency_p99_ms"]),
            "mpc_never_missed": bool(fig["mpc_missed_cycles"] == g["mpc_missed_cycles"])}
