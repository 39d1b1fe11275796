"""ProcessGroup: logs, waiting for a log line, stop (SIGINT then SIGKILL) and reaping."""

import os
import sys

import pytest

from bike_common.procs import ProcessGroup
from bike_common.waiting import wait_until

PRINT_THEN_WAIT = ("import sys, time; time.sleep(float(sys.argv[1])); print('ready', flush=True);"
                   " time.sleep(60)")
IGNORE_SIGINT = ("import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN);"
                 " print('ignoring', flush=True); time.sleep(60)")


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_wait_for_log_sees_a_late_line_and_times_out_on_a_missing_one(tmp_path):
    with ProcessGroup(log_dir=tmp_path) as group:
        p = group.start("late", [sys.executable, "-c", PRINT_THEN_WAIT, "0.5"])
        assert not p.wait_for_log("ready", timeout=0.1)
        assert p.wait_for_log("ready", timeout=20.0)
        assert not p.wait_for_log("never printed", timeout=0.3)
        q = group.start("quits", [sys.executable, "-c", "print('bye')"])
        q.popen.wait(timeout=20)
        assert not q.wait_for_log("never printed", timeout=20.0)   # returns at once: ended
        assert q.wait_for_log("bye", timeout=1.0)


def test_a_process_ignoring_sigint_is_killed_and_everything_is_reaped_on_error(tmp_path):
    pids = []
    with pytest.raises(RuntimeError):
        with ProcessGroup(log_dir=tmp_path) as group:
            stubborn = group.start("stubborn", [sys.executable, "-c", IGNORE_SIGINT])
            other = group.start("other", [sys.executable, "-c", PRINT_THEN_WAIT, "0"])
            pids = [stubborn.pid, other.pid]
            assert stubborn.wait_for_log("ignoring", timeout=20.0)
            raise RuntimeError("the test body failed")
    assert all(_gone(pid) for pid in pids)
    assert stubborn.returncode == -9          # SIGINT ignored -> SIGKILL
    assert other.returncode not in (None, 0)  # stopped by SIGINT (KeyboardInterrupt)


STARTER = """
import sys, time
from pathlib import Path
from bike_common.procs import ProcessGroup
group = ProcessGroup(log_dir=Path(sys.argv[1]))
child = group.start("child", [sys.executable, "-c", "import time; time.sleep(60)"])
print(child.pid, flush=True)
time.sleep(60)
"""


def _dead(pid: int) -> bool:
    """Gone, or a zombie waiting for whoever adopted it."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux")
def test_children_end_when_their_starter_is_killed(tmp_path):
    import signal
    import subprocess

    starter = subprocess.Popen([sys.executable, "-c", STARTER, str(tmp_path)],
                               stdout=subprocess.PIPE, text=True)
    child = None
    try:
        child = int(starter.stdout.readline())
        assert not _dead(child)
        starter.send_signal(signal.SIGKILL)     # no chance to stop its group
        starter.wait(timeout=10)
        wait_until(lambda: _dead(child), timeout=10.0,
                   what="the child's end after its starter was SIGKILLed")
    finally:
        if starter.poll() is None:
            starter.kill()
            starter.wait(timeout=10)
        if child is not None and not _dead(child):
            os.kill(child, signal.SIGKILL)
