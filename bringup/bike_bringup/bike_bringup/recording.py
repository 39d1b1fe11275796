"""A graph run's MCAP read back (no rclpy), with only the ``mcap`` reader and ``mcap_ros2``'s
decoder, as an outside tool would: the time series the metrics need, the estimated states."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bike_common import topics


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
    #: topic -> messages that did not decode (counted and left out: bike_bag.reading)
    undecodable: dict = field(default_factory=dict)


def stamp_s(stamp) -> float:
    """A ``builtin_interfaces/Time`` in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


#: the series kept by their own stamps (truth, states, MPC statuses): a message sent again
#: (a lockstep tick re-sent after a stall, the estimator's state published again) is one sample
_STAMPED = ("truth", "state", "mpc")


def _once(rows: list) -> list:
    """``rows`` in their order, each distinct row once: a message recorded twice (sent again,
    identical) counts once; a sample of the same stamp with other values (a plant clock step
    back onto stamps already used) is kept."""
    seen: set = set()
    out = []
    for r in rows:
        key = tuple(r)
        if key not in seen:
            seen.add(key)
            out.append(r)
    return out


def read_run(mcap_path: str | Path) -> RunData:
    """Decode the topics the metrics need (a message that does not decode is counted in
    ``undecodable`` and left out)."""
    from mcap.reader import make_reader

    from bike_bag.reading import iter_decoded

    cols = {k: [] for k in ("truth", "state", "mpc", "steer", "track")}
    fallen = False
    path_rows = []
    counts: dict[str, int] = {}
    log_times: dict[str, list] = {}
    skipped: dict[str, int] = {}
    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, message, m in iter_decoded(reader, skipped=skipped):
            topic = channel.topic
            counts[topic] = counts.get(topic, 0) + 1
            log_times.setdefault(topic, []).append(message.log_time * 1e-9)
            if topic in (topics.GROUND_TRUTH, topics.STATE):
                row = [stamp_s(m.header.stamp), m.x, m.y, m.psi, m.v, m.phi, m.phi_dot, m.delta,
                       m.delta_dot]
                if topic == topics.GROUND_TRUTH:
                    cols["truth"].append(row)
                    fallen = fallen or m.fallen
                elif m.valid:
                    cols["state"].append(row)
            elif topic == topics.MPC_STATUS:
                cols["mpc"].append([stamp_s(m.header.stamp), m.status, m.progress])
            elif topic == topics.STEER_RATE_CMD:
                st = stamp_s(m.state_stamp)
                lat = message.log_time * 1e-9 - st if st > 0 else math.nan
                cols["steer"].append([message.log_time * 1e-9, m.steer_rate, lat])
            elif topic == topics.TRACKING_CMD:
                cols["track"].append([message.log_time * 1e-9, m.lean_setpoint, m.speed])
            elif topic == topics.REFERENCE_PATH and not path_rows:
                for ps in m.poses:
                    q = ps.pose.orientation
                    psi = 2.0 * math.atan2(q.z, q.w)
                    path_rows.append([stamp_s(ps.header.stamp), psi, ps.pose.position.x,
                                      ps.pose.position.y])

    def arr(name, width):
        a = np.asarray(_once(cols[name]) if name in _STAMPED else cols[name], dtype=float)
        return a if a.size else np.zeros((0, width))

    truth, state, mpc = arr("truth", 9), arr("state", 9), arr("mpc", 3)
    steer, track = arr("steer", 3), arr("track", 3)
    return RunData(truth[:, 0], truth[:, 1:], fallen, state[:, 0], state[:, 1:],
                   mpc[:, 0], mpc[:, 1].astype(int), mpc[:, 2], steer[:, 0], steer[:, 1],
                   steer[:, 2], track[:, 0], track[:, 1], track[:, 2],
                   np.asarray(path_rows, dtype=float).reshape(-1, 4), counts,
                   {k: np.asarray(v) for k, v in log_times.items()}, skipped)


# ---------------------------------------------------------------- replay comparison, summaries

def read_states(mcap_path: str | Path, topic: str = topics.STATE,
                valid_only: bool = True) -> dict[int, np.ndarray]:
    """BikeState messages of ``topic`` by header stamp [ns] -> [x, y, psi, v, phi, phi_dot,
    delta, delta_dot] (the first message of a stamp; with ``valid_only`` only valid ones)."""
    from mcap.reader import make_reader

    from bike_bag.reading import iter_decoded

    out: dict[int, np.ndarray] = {}
    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        for _s, _c, _msg, m in iter_decoded(reader, topics=[topic]):
            if valid_only and not m.valid:
                continue
            ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            out.setdefault(ns, np.array([m.x, m.y, m.psi, m.v, m.phi, m.phi_dot, m.delta,
                                         m.delta_dot], float))
    return out
