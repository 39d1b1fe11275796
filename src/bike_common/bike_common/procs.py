"""Start and stop node processes by pid, and always reap them (no rclpy import).

A :class:`ProcessGroup` is a context manager: every process it started is stopped on exit
(SIGINT, then SIGKILL after a timeout) and reaped, also when the body raised. On Linux each
child also gets SIGTERM when the thread that started it dies (``PR_SET_PDEATHSIG``), so a
starter that is itself SIGKILLed (a test runner's timeout, ``kill -9`` of ``bike run``) does
not leave its nodes running.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class NodeProcess:
    """One child process with its log file."""

    name: str
    popen: subprocess.Popen
    log_path: Path | None = None
    returncode: int | None = field(default=None)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT, wait ``timeout`` s, then SIGKILL; returns the exit code (reaped)."""
        if self.popen.poll() is None:
            try:
                self.popen.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass
            try:
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout=5.0)
        self.returncode = self.popen.returncode
        return self.returncode

    def wait_exit(self, timeout: float = 20.0) -> int:
        """The exit code once the process ends by itself (after a signal sent elsewhere);
        :meth:`stop` (SIGINT, then SIGKILL) only when it does not within ``timeout``."""
        try:
            self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            pass
        return self.stop()

    def log_text(self) -> str:
        if self.log_path is None or not self.log_path.exists():
            return ""
        return self.log_path.read_text(errors="replace")

    def wait_for_log(self, text: str, timeout: float = 20.0, poll: float = 0.05) -> bool:
        """Wait until ``text`` appears in the log; False on timeout or when the process ended
        without printing it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.log_text():
                return True
            if not self.alive():
                return text in self.log_text()
            time.sleep(poll)
        return False


_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent_pid: int):
    """A ``preexec_fn``: SIGTERM to the child when its parent (thread) dies; if the parent is
    already gone by then, SIGTERM at once."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)

    def preexec() -> None:
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != parent_pid:
            os.kill(os.getpid(), signal.SIGTERM)

    return preexec


class ProcessGroup:
    """Processes started together and stopped together, in reverse start order."""

    def __init__(self, log_dir: Path | None = None, env: dict[str, str] | None = None):
        self.log_dir = Path(log_dir) if log_dir else None
        self.env = env
        self.procs: list[NodeProcess] = []

    def start(self, name: str, argv: Sequence[str], env: dict[str, str] | None = None,
              cwd: str | os.PathLike | None = None) -> NodeProcess:
        """Start ``argv`` with stdout and stderr into ``<log_dir>/<name>.log``.

        The child gets SIGTERM when the calling *thread* ends (Linux): call it from the
        thread that outlives the processes (the main thread everywhere in this project)."""
        log_path = None
        out = subprocess.DEVNULL
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            log_path = self.log_dir / f"{name}.log"
            out = open(log_path, "wb")  # noqa: SIM115 - closed after Popen duplicates it
        try:
            popen = subprocess.Popen(
                [str(a) for a in argv], stdout=out, stderr=subprocess.STDOUT,
                env=env if env is not None else self.env, cwd=cwd,
                start_new_session=True,
                preexec_fn=(_die_with_parent(os.getpid()) if sys.platform.startswith("linux")
                            else None),
            )
        finally:
            if out is not subprocess.DEVNULL:
                out.close()
        proc = NodeProcess(name, popen, log_path)
        self.procs.append(proc)
        return proc

    def stop_all(self, timeout: float = 10.0) -> dict[str, int]:
        """Stop every process (SIGINT to all first, then wait, then SIGKILL); exit codes."""
        for p in reversed(self.procs):
            if p.alive():
                try:
                    p.popen.send_signal(signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + timeout
        codes = {}
        for p in reversed(self.procs):
            remaining = max(0.1, deadline - time.monotonic())
            try:
                p.popen.wait(timeout=remaining)
            except subprocess.TimeoutExpired:
                p.popen.kill()
                p.popen.wait(timeout=5.0)
            p.returncode = p.popen.returncode
            codes[p.name] = p.returncode
        return codes

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()
