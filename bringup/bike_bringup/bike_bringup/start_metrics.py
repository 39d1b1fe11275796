"""The start of a ride from its MCAP (no rclpy): does the command chain jump at launch?

The ride starts when the plant's launcher releases the bike: at the first
``/bike/cmd/steer_rate`` command (the launcher holds the bike until then and for at least
``min_hold_s``). Over the first ``window_s`` (3 s) after it this reports the largest
``|lean setpoint|`` the balance controller used (``/bike/balance/status``, after the
supervisor's gate), the largest the MPC commanded (``/bike/tracking_cmd``), the largest true
``|steer|`` (``/sim/ground_truth``; the state estimate where there is no ground truth) and the
supervisor's mode changes (``/bike/supervisor/status``). Issue 16's goal: lean setpoint
<= 2 deg and steer <= 3 deg (docs/safety.md).

Times are the recorder's receive times, except in a lockstep recording (one with ``/clock``):
there the graph runs as fast as it answers, so 3 s of receive time held 4-5 s of ride, and
the times are the messages' header stamps (every node stamps on the plant's clock).
"""

from __future__ import annotations

import math
from pathlib import Path

from bike_common import topics

GOAL_LEAN_DEG = 2.0
GOAL_STEER_DEG = 3.0


def start_figures(mcap_path: str | Path, window_s: float = 3.0) -> dict:
    """See the module docstring; times are MCAP log times [s], relative to the release."""
    from mcap.reader import make_reader

    from bike_bag.reading import iter_decoded

    wanted = [topics.STEER_RATE_CMD, topics.BALANCE_STATUS, topics.TRACKING_CMD,
              topics.GROUND_TRUTH, topics.STATE, topics.SUPERVISOR_STATUS]
    rows: dict[str, list] = {k: [] for k in wanted}
    lockstep = False
    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        for _s, channel, message, m in iter_decoded(reader, topics=wanted + [topics.CLOCK]):
            topic = channel.topic
            if topic == topics.CLOCK:
                lockstep = True
                continue
            # both times; the time base is chosen once the whole file is read
            t = (message.log_time * 1e-9, m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
            if topic == topics.STEER_RATE_CMD:
                rows[topic].append((t, 0.0))
            elif topic in (topics.BALANCE_STATUS, topics.TRACKING_CMD):
                rows[topic].append((t, m.lean_setpoint))
            elif topic in (topics.GROUND_TRUTH, topics.STATE):
                if topic == topics.GROUND_TRUTH or m.valid:
                    rows[topic].append((t, m.delta))
            else:
                rows[topic].append((t, m.mode_name))
    if not rows[topics.STEER_RATE_CMD]:
        return {"released": False}
    base = 1 if lockstep else 0
    rows = {k: [(t[base], v) for t, v in r] for k, r in rows.items()}
    t0 = rows[topics.STEER_RATE_CMD][0][0]

    def peak(topic):
        vals = [abs(v) for t, v in rows[topic] if t0 <= t <= t0 + window_s]
        return round(math.degrees(max(vals)), 3) if vals else None

    steer_topic = topics.GROUND_TRUTH if rows[topics.GROUND_TRUTH] else topics.STATE
    modes, last = [], None
    for t, name in rows[topics.SUPERVISOR_STATUS]:
        if name != last:
            modes.append([round(t - t0, 3), name])
            last = name
    out = {"released": True, "window_s": window_s,
           "time_base": "header stamps (lockstep)" if lockstep else "receive time",
           "max_lean_setpoint_deg": peak(topics.BALANCE_STATUS),
           "max_mpc_lean_setpoint_deg": peak(topics.TRACKING_CMD),
           "max_steer_deg": peak(steer_topic), "steer_from": steer_topic,
           "first_tracking_cmd_s": next((round(t - t0, 3) for t, _ in rows[topics.TRACKING_CMD]
                                         if t >= t0), None),
           "supervisor_modes": modes}
    lean, steer = out["max_lean_setpoint_deg"], out["max_steer_deg"]
    out["goal_met"] = (lean is not None and steer is not None and lean <= GOAL_LEAN_DEG
                       and steer <= GOAL_STEER_DEG)
    return out


def main(argv=None) -> int:
    """``python -m bike_bringup.start_metrics RUN.mcap``: the figures as JSON."""
    import argparse
    import json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mcap")
    ap.add_argument("--window", type=float, default=3.0)
    a = ap.parse_args(argv)
    print(json.dumps(start_figures(a.mcap, a.window), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
