"""Real-time scheduling for the control chain (no rclpy import).

A process asks for ``SCHED_FIFO`` at the priority in ``$BIKE_RT_PRIORITY`` (1..99) with
:func:`apply_realtime`. :func:`bike_common.node.run_node` calls it before ``rclpy.init``, so every
thread the middleware starts afterwards (Fast DDS receive and shared-memory listener threads)
inherits the policy; the CAN server and the virtual ECU call it at the top of their ``main``.

On the bike this is what ``chrt -f`` in the service unit does; here it lets the sensor ->
estimator -> balance -> motor chain run ahead of the recorder and of other jobs on the two
shared cores (docs/graph.md, "Real-time scheduling"; docs/decisions.md). A refused request
(no ``CAP_SYS_NICE``, no
real-time budget in the container) is not an error: the process keeps normal scheduling and
says so on stderr. The kernel's RT throttling (``sched_rt_runtime_us``, 95 % by default) keeps a
runaway real-time process from taking a whole core.
"""

from __future__ import annotations

import os
import sys

__all__ = ["RT_PRIORITY_ENV", "RealtimeError", "apply_realtime", "drop_realtime",
           "env_with_priority", "parse_priority", "realtime_permitted"]

#: Environment variable with the SCHED_FIFO priority (1-99) a process asks for.
RT_PRIORITY_ENV = "BIKE_RT_PRIORITY"


class RealtimeError(ValueError):
    """``$BIKE_RT_PRIORITY`` is not an integer 1..99 (or empty)."""


def env_with_priority(env: dict | None, priority: int | None) -> dict:
    """A child's environment: ``env`` (None: this process's) with ``$BIKE_RT_PRIORITY`` set to
    ``priority``, or removed when it is None (normal scheduling)."""
    out = dict(os.environ if env is None else env)
    out.pop(RT_PRIORITY_ENV, None)
    if priority is not None:
        out[RT_PRIORITY_ENV] = str(priority)
    return out


def parse_priority(raw: str | None) -> int | None:
    """``None`` for empty/unset, else the priority; :class:`RealtimeError` when invalid."""
    if raw is None or raw.strip() == "":
        return None
    try:
        prio = int(raw)
    except ValueError:
        prio = -1
    if not 1 <= prio <= 99:
        raise RealtimeError(f"{RT_PRIORITY_ENV}={raw!r}: must be an integer 1..99 "
                            "(SCHED_FIFO priority) or empty")
    return prio


def apply_realtime(value: str | None = None) -> str:
    """Switch this process to ``SCHED_FIFO`` at the priority ``value`` (default: the
    environment's ``$BIKE_RT_PRIORITY``).

    Returns a one-line description of the scheduling now in effect ("normal scheduling",
    "SCHED_FIFO priority N", or why the request was refused). Raises :class:`RealtimeError`
    for a value that is not an integer 1..99.
    """
    prio = parse_priority(os.environ.get(RT_PRIORITY_ENV) if value is None else value)
    if prio is None:
        return "normal scheduling"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    except OSError as exc:  # PermissionError included
        msg = f"SCHED_FIFO {prio} refused ({exc}); running with normal scheduling"
        print(f"warning: {msg}", file=sys.stderr, flush=True)
        return msg
    return f"SCHED_FIFO priority {prio}"


def realtime_permitted(priority: int = 1) -> tuple[bool, str]:
    """Whether a process started here may switch to ``SCHED_FIFO`` (tried in a short-lived
    child, so the caller's scheduling is untouched). Returns ``(ok, reason)``."""
    import subprocess

    code = ("import os\n"
            f"os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param({int(priority)}))\n")
    try:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             timeout=30)
    except (OSError, subprocess.SubprocessError) as exc:
        return False, f"could not try: {exc}"
    if out.returncode == 0:
        return True, f"SCHED_FIFO {priority} permitted"
    lines = out.stderr.strip().splitlines()
    return False, lines[-1] if lines else f"exit {out.returncode}"


def drop_realtime() -> int:
    """Put every thread of this process back to normal scheduling; returns how many were
    real-time. Called when a node starts to shut down: middleware threads winding down at
    SCHED_FIFO (which does not time-share between equal priorities) must not starve the
    thread that is tearing the node down (seen once: a node hung after its exit summary
    until the SIGKILL 10 s later)."""
    n = 0
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            if os.sched_getscheduler(tid) in (os.SCHED_FIFO, os.SCHED_RR):
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
                n += 1
        except OSError:  # the thread ended meanwhile
            continue
    return n
