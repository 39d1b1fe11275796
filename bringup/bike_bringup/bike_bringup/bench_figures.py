"""The timing figures of a graph run: balance command period and jitter, actuation latency at
the plant, MPC missed cycles, the latency budget per stage, the slowest cycles, and the goals
(``bike bench graph``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bike_bringup.node_logs import node_summary
from bike_bringup.recording import stamp_s
from bike_common import topics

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

    In a lockstep recording (one with ``/clock``) the stamps are the plant's clock and the
    receive times the wall clock: the recorder-side latency is then undefined (NaN), and the
    ``_rx`` periods are the pace of the graph, not a timing figure.
    """
    from mcap.reader import make_reader

    from bike_bag.reading import iter_decoded

    steer_stamp, steer_log, steer_lat, track_log, track_stamp = [], [], [], [], []
    lockstep = False
    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        for _s, ch, msg, m in iter_decoded(reader,
                topics=[topics.STEER_RATE_CMD, topics.TRACKING_CMD, topics.CLOCK]):
            if ch.topic == topics.CLOCK:
                lockstep = True
            elif ch.topic == topics.STEER_RATE_CMD:
                steer_stamp.append(stamp_s(m.header.stamp))
                steer_log.append(msg.log_time * 1e-9)
                st = stamp_s(m.state_stamp)
                if st > 0:
                    steer_lat.append(msg.log_time * 1e-9 - st)
            else:
                track_log.append(msg.log_time * 1e-9)
                track_stamp.append(stamp_s(m.header.stamp))
    out: dict = {"steer_commands": len(steer_stamp), "tracking_commands": len(track_log)}
    for name, times in (("balance", np.sort(steer_stamp)), ("balance_rx", np.asarray(steer_log))):
        period = np.diff(times) * 1e3
        jitter = np.abs(period - BALANCE_PERIOD_S * 1e3)
        out[f"{name}_period_p50_ms"] = _pct(period, 50)
        out[f"{name}_period_p99_ms"] = _pct(period, 99)
        out[f"{name}_period_max_ms"] = float(period.max()) if len(period) else math.nan
        out[f"{name}_jitter_p99_ms"] = _pct(jitter, 99)
    lat = np.asarray([] if lockstep else steer_lat) * 1e3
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
