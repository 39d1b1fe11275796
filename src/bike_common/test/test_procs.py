"""ProcessGroup: logs, waiting for a log line, stop (SIGINT then SIGKILL) and reaping."""

import os
import sys

import pytest

from bike_common.procs import ProcessGroup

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
