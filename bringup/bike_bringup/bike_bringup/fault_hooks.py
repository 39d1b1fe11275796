"""Faults the orchestrator injects at a ride time (``bike faults run``, the fault tests):
SIGKILL of a process, a full disk under the recorder, a frozen (SIGSTOP) process thawed after
a while. Every signal goes to a process the run started, by its pid."""

from __future__ import annotations

import math
import signal
import time
from pathlib import Path


def disk_full(proc, path: Path) -> int:
    """The recorder's file system is full from now on: its file size limit (RLIMIT_FSIZE,
    set by pid) becomes the size its file has now, so every later write of it fails (EFBIG,
    as ENOSPC on a full disk). Returns that size."""
    import resource

    size = path.stat().st_size if path.exists() else 0
    resource.prlimit(proc.popen.pid, resource.RLIMIT_FSIZE, (size, size))
    return size


class FaultHooks:
    """The faults of one run (:class:`bike_bringup.graph_spec.RunConfig` ``fault_*``)."""

    def __init__(self, cfg, group, mcap_path: Path):
        self.cfg, self.group, self.mcap_path = cfg, group, mcap_path
        self.frozen = None
        self.thaw_at = math.inf
        #: lockstep: the plant holds at the fault's tick (``lockstep_hold_at_s``) while the
        #: fault is injected, and resumes once it is (a killed process reaped first)
        hold_at = (cfg.node_params or {}).get("plant", {}).get("lockstep_hold_at_s", -1.0)
        self.lockstep_hold = bool(cfg.lockstep and hold_at >= 0.0
                                  and (cfg.fault_kill or cfg.fault_disk_full or cfg.fault_nan))
        self.of_recording = bool(cfg.fault_disk_full or cfg.fault_kill == "recorder")

    def _proc(self, name: str):
        return next(p for p in self.group.procs if p.name == name)

    def inject(self, monitor=None) -> str:
        """Inject every configured fault now (``monitor``: the run's ROS node, for a
        parameter set); what was done, for the progress line. RuntimeError when a node does
        not take its fault."""
        cfg, what = self.cfg, ""
        if cfg.fault_nan:
            why = monitor.set_parameter(cfg.fault_nan, "fault_nan_s", float(cfg.fault_nan_s),
                                        time.monotonic() + 10.0)
            if why:
                raise RuntimeError(f"{cfg.fault_nan} did not take fault_nan_s: {why}")
            what = f": {cfg.fault_nan} publishes NaN for {cfg.fault_nan_s:g} s"
        if cfg.fault_kill:
            proc = self._proc(cfg.fault_kill)
            proc.popen.kill()   # SIGKILL, by pid; reaped by stop_all
            what = f": SIGKILL {cfg.fault_kill}"
            if self.lockstep_hold:   # gone before the plant resumes: nothing more of it
                proc.popen.wait(timeout=10.0)
        if cfg.fault_freeze:
            self.frozen = self._proc(cfg.fault_freeze)
            self.frozen.popen.send_signal(signal.SIGSTOP)   # by pid; SIGCONT in poll/close
            self.thaw_at = time.monotonic() + cfg.fault_freeze_s
            what = f": SIGSTOP {cfg.fault_freeze} for {cfg.fault_freeze_s:g} s"
        if cfg.fault_disk_full:
            what = f": disk full at {disk_full(self._proc('recorder'), self.mcap_path)} bytes"
        return what

    def poll(self) -> str | None:
        """Thaw a frozen process once its time is up; what was done, or None."""
        if self.frozen is not None and time.monotonic() >= self.thaw_at:
            name = self.close()
            return f"SIGCONT {name}"
        return None

    def close(self) -> str | None:
        """Never leave a stopped process behind: SIGCONT a frozen one."""
        if self.frozen is None:
            return None
        self.frozen.popen.send_signal(signal.SIGCONT)
        name, self.frozen = self.frozen.name, None
        return name
