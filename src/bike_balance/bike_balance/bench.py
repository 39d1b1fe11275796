"""Balance-node latency and jitter benchmark (``bike bench balance``; no rclpy import here).

Starts, on a fresh ``ROS_DOMAIN_ID`` with the project's DDS rules
(:func:`bike_common.rosenv.dds_env`), three processes with
:class:`bike_common.procs.ProcessGroup` (all stopped and reaped at the end):

* ``balance_node`` (the installed node, default parameters; ``--trigger`` selects the timing
  design);
* ``balance_relay``, the floor: a minimal rclpy node answering each BikeState with a
  SteerRateCommand at once (:class:`bike_balance.bench_node.RelayNode`);
* ``balance_bench_driver``: publishes BikeState at 100 Hz to both (the relay half a period
  after the balance node, so the two round trips never overlap and both see the same machine
  load) and timestamps the returning commands.

Reported (ms): ``latency_p50_ms`` / ``latency_p99_ms``, the round trip state publish ->
command callback in the driver for the balance node, ``relay_p50_ms`` / ``relay_p99_ms`` the
same for the relay (same method, nothing subtracted); ``jitter_p99_ms``, the p99 of
``|dt - 10 ms|`` over the inter-arrival times of consecutive balance commands at the driver;
and, as context, ``latency_ratio_p99`` (balance p99 / relay p99), ``relay_jitter_p99_ms``,
``send_jitter_p99_ms`` (the driver's own publish schedule), ``status_jitter_p99_ms`` (from
BalanceStatus.loop_period), ``compute_p50_ms`` / ``compute_p99_ms`` (BalanceStatus.compute_time:
callback entry -> command published), ``lost`` / ``relay_lost`` (states without an answer).
Goals: ``latency_p99_ms <= 1.3 relay_p99_ms`` and ``jitter_p99_ms < 1``.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

__all__ = ["GOAL_JITTER_P99_MS", "GOAL_RATIO_P99", "delay_sensitivity", "handle", "main",
           "run_bench"]

GOAL_RATIO_P99 = 1.3
GOAL_JITTER_P99_MS = 1.0


#: SCHED_FIFO priorities with ``scheduling="realtime"``: balance_node and the relay at the
#: priority ``bike run`` gives balance_node (bike_bringup.graph.RT_PRIORITIES), the driver (the
#: stand-in for the estimator and the plant) above them.
BENCH_RT_PRIORITIES = {"balance_node": 25, "balance_relay": 25, "driver": 30}


def run_bench(duration: float = 60.0, warmup: float = 2.0, trigger: str = "event",
              log_dir: Path | None = None, node_params: dict | None = None,
              scheduling: str = "realtime") -> dict:
    """Run the benchmark once and return the flat result dict (see the module docstring).

    ``node_params``: more ``balance_node`` parameters (name -> value), e.g. for experiments.
    ``scheduling``: ``realtime`` (:data:`BENCH_RT_PRIORITIES`, SCHED_FIFO where permitted: how
    ``bike run`` runs the node) or ``normal``; node and relay always get the same.
    """
    from bike_common.procs import ProcessGroup
    from bike_common.realtime import env_with_priority
    from bike_common.rosenv import dds_env, executable, pick_domain_id

    if scheduling not in ("realtime", "normal"):
        raise ValueError(f"scheduling must be realtime or normal, not {scheduling!r}")
    env = env_with_priority(dds_env(pick_domain_id()), None)

    def env_of(name: str) -> dict:
        return env_with_priority(env, BENCH_RT_PRIORITIES[name]
                                 if scheduling == "realtime" else None)

    with tempfile.TemporaryDirectory(prefix="bench_balance_") as tmp:
        logs = Path(log_dir) if log_dir is not None else Path(tmp)
        with ProcessGroup(log_dir=logs, env=env) as group:
            extra = [a for k, v in (node_params or {}).items() for a in ("-p", f"{k}:={v}")]
            bal = group.start("balance_node", [executable("bike_balance", "balance_node"),
                                               "--ros-args", "-p", f"trigger:={trigger}",
                                               *extra], env=env_of("balance_node"))
            relay = group.start("balance_relay", [
                executable("bike_balance", "balance_relay"), "--ros-args",
                "-p", "state_topic:=/bench/relay/state", "-p", "cmd_topic:=/bench/relay/cmd"],
                env=env_of("balance_relay"))
            drv = group.start("driver", [executable("bike_balance", "balance_bench_driver"),
                                         "--duration", str(duration), "--warmup", str(warmup)],
                              env=env_of("driver"))
            drv.popen.wait(timeout=duration + warmup + 90.0)
            text = drv.log_text()
            alive = {"balance_node": bal.alive(), "balance_relay": relay.alive()}
            if drv.popen.returncode != 0 or not all(alive.values()):
                raise RuntimeError(
                    f"benchmark failed (driver exit {drv.popen.returncode}, alive {alive}):\n"
                    f"{text[-2000:]}\n--- balance_node ---\n{bal.log_text()[-2000:]}")
        raw = json.loads(text.strip().splitlines()[-1])
    b, r, s = raw["balance"], raw["relay"], raw["status"]
    out = {
        "latency_p50_ms": b["p50_ms"], "latency_p99_ms": b["p99_ms"],
        "relay_p50_ms": r["p50_ms"], "relay_p99_ms": r["p99_ms"],
        "jitter_p99_ms": b["jitter_p99_ms"],
        "latency_ratio_p99": b["p99_ms"] / r["p99_ms"],
        "latency_max_ms": b["max_ms"], "relay_max_ms": r["max_ms"],
        "relay_jitter_p99_ms": r["jitter_p99_ms"],
        "send_jitter_p99_ms": b["send_jitter_p99_ms"],
        "status_jitter_p99_ms": s["period_jitter_p99_ms"],
        "compute_p50_ms": s["compute_p50_ms"], "compute_p99_ms": s["compute_p99_ms"],
        "n": b["n"], "lost": b["lost"], "relay_n": r["n"], "relay_lost": r["lost"],
        "trigger": trigger, "duration_s": duration, "scheduling": scheduling,
        "driver_scheduling": raw.get("scheduling", "?"),
    }
    out["goals_met"] = bool(out["latency_ratio_p99"] <= GOAL_RATIO_P99
                            and out["jitter_p99_ms"] < GOAL_JITTER_P99_MS)
    return out


def delay_sensitivity(delays_ms=(0, 2, 5, 8, 10, 12, 15, 20), v_kmh: float = 14.0,
                      seed: int = 1, duration: float = 8.0) -> dict:
    """How much loop delay the Table II loop tolerates (in-process, no ROS).

    :class:`~bike_balance.pid.BalancePid` (defaults) at 100 Hz on the true lean and steer of
    :class:`bike_model.plant.Plant` (1 kHz, Sec. V-A disturbance of ``PaperNoise(seed)``);
    each command reaches the plant ``d`` ms after its sample (``d = 0``: at the sample, as
    in :func:`bike_balance.closed_loop.run_balance`). Lean step 0 -> 5 deg at 2 s. Returns
    ``{d: max |phi - 5 deg| over the last 2 s, in deg}`` (``"fall"`` if it fell).
    """
    import math

    from bike_model.noise import PaperNoise
    from bike_model.plant import DELTA, PHI, Plant, upright_state

    from .pid import BalancePid

    out = {}
    v = v_kmh / 3.6
    for d in delays_ms:
        pid, plant = BalancePid(), Plant(dt=1e-3, disturbance=PaperNoise(seed))
        plant.reset(upright_state(v))
        u, pending, worst = 0.0, [], 0.0
        for k in range(int(round(duration / 1e-3))):
            t = k * 1e-3
            if k % 10 == 0:
                s = plant.state
                ref = math.radians(5.0) if t >= 2.0 else 0.0
                pending.append((k + d, pid.update(ref, s[PHI], s[DELTA], 0.01)))
            while pending and pending[0][0] <= k:
                u = pending.pop(0)[1]
            plant.step(u, v)
            if plant.fallen:
                worst = "fall"
                break
            if t >= duration - 2.0:
                worst = max(worst, abs(math.degrees(plant.state[PHI]) - 5.0))
        out[int(d)] = worst if worst == "fall" else round(worst, 2)
    return out


def _print_table(res: dict) -> None:
    print(f"balance_node ({res['trigger']} trigger) vs minimal relay, {res['duration_s']:g} s "
          f"at 100 Hz, round trip state -> command (ms)")
    print(f"{'':14s}{'p50':>9s}{'p99':>9s}{'max':>9s}{'jitter p99':>12s}{'lost':>6s}")
    print(f"{'balance_node':14s}{res['latency_p50_ms']:9.3f}{res['latency_p99_ms']:9.3f}"
          f"{res['latency_max_ms']:9.3f}{res['jitter_p99_ms']:12.3f}{res['lost']:6d}")
    print(f"{'relay':14s}{res['relay_p50_ms']:9.3f}{res['relay_p99_ms']:9.3f}"
          f"{res['relay_max_ms']:9.3f}{res['relay_jitter_p99_ms']:12.3f}{res['relay_lost']:6d}")
    print(f"p99 ratio {res['latency_ratio_p99']:.2f} (goal <= {GOAL_RATIO_P99}), jitter p99 "
          f"{res['jitter_p99_ms']:.3f} ms (goal < {GOAL_JITTER_P99_MS}); driver send jitter p99 "
          f"{res['send_jitter_p99_ms']:.3f} ms; node compute p50/p99 "
          f"{res['compute_p50_ms']:.3f}/{res['compute_p99_ms']:.3f} ms")


def handle(args) -> int:
    """Handler of ``bike bench balance`` (and ``bench/bench_balance_node.py``)."""
    if getattr(args, "delay_table", False):
        print(json.dumps({"max_abs_lean_error_deg_by_delay_ms": delay_sensitivity()}))
        return 0
    res = run_bench(duration=args.duration, warmup=args.warmup, trigger=args.trigger,
                    scheduling=args.scheduling)
    if args.json:
        print(json.dumps(res))
    else:
        _print_table(res)
    return 0


def add_arguments(p) -> None:
    """The options of the benchmark (shared by the CLI and the bench script)."""
    from bike_common.cli import number_at_least

    p.add_argument("--duration", type=number_at_least(0.0, strict=True), default=60.0,
                   help="measured seconds")
    p.add_argument("--warmup", type=number_at_least(0.0), default=2.0,
                   help="seconds sent first, not counted")
    p.add_argument("--trigger", choices=("event", "timer"), default="event",
                   help="balance_node timing design (event: default)")
    p.add_argument("--scheduling", choices=("realtime", "normal"), default="realtime",
                   help="SCHED_FIFO for node, relay and driver where permitted (default, as "
                   "bike run runs balance_node) or normal scheduling")
    p.add_argument("--delay-table", action="store_true",
                   help="instead: the in-process loop-delay sensitivity of Table II at 14 km/h "
                   "(no ROS; see delay_sensitivity)")
    p.add_argument("--json", action="store_true",
                   help='print one JSON object {"latency_p50_ms","latency_p99_ms",'
                   '"relay_p50_ms","relay_p99_ms","jitter_p99_ms",...}')


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(ap)
    return handle(ap.parse_args(argv))
