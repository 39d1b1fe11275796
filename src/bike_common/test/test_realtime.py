"""SCHED_FIFO for the control chain: parsing, what a process gets, and the refusal paths."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bike_common.realtime import RT_PRIORITY_ENV, RealtimeError, apply_realtime, parse_priority


@pytest.mark.parametrize("raw", [None, "", "  "])
def test_empty_means_normal_scheduling(raw):
    assert parse_priority(raw) is None
    assert apply_realtime("" if raw is None else raw) == "normal scheduling"


@pytest.mark.parametrize("raw,want", [("1", 1), ("25", 25), (" 99 ", 99)])
def test_valid_priorities(raw, want):
    assert parse_priority(raw) == want


@pytest.mark.parametrize("raw", ["0", "100", "-5", "abc", "2.5"])
def test_invalid_priority_is_a_clear_error(raw):
    with pytest.raises(RealtimeError, match=RT_PRIORITY_ENV):
        parse_priority(raw)


_CHILD = """
import json, os, threading
from bike_common.realtime import apply_realtime
msg = apply_realtime()
seen = {}
def probe():
    seen["thread"] = os.sched_getscheduler(threading.get_native_id())
t = threading.Thread(target=probe); t.start(); t.join()
print(json.dumps({"msg": msg, "main": os.sched_getscheduler(0), "thread": seen["thread"],
                  "prio": os.sched_getparam(0).sched_priority}))
"""


#: the children import bike_common from source (these tests need no build)
_SRC = str(Path(__file__).resolve().parents[1])


def _env(value: str) -> dict:
    path = os.pathsep.join(p for p in (_SRC, os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, RT_PRIORITY_ENV: value, "PYTHONPATH": path}


def _child(env_value: str) -> dict:
    env = _env(env_value)
    out = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True,
                         text=True, timeout=60, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_process_and_later_threads_get_the_policy_or_are_told_why_not():
    res = _child("7")
    if res["msg"] == "SCHED_FIFO priority 7":
        assert res["main"] == os.SCHED_FIFO and res["prio"] == 7
        # threads started afterwards (the middleware's) inherit it
        assert res["thread"] == os.SCHED_FIFO
    else:  # a machine without CAP_SYS_NICE: normal scheduling, and the reason
        assert "refused" in res["msg"] and res["main"] == os.SCHED_OTHER


def test_unset_leaves_normal_scheduling():
    res = _child("")
    assert res["msg"] == "normal scheduling" and res["main"] == os.SCHED_OTHER


def test_realtime_permitted_agrees_with_what_a_process_gets():
    from bike_common.realtime import realtime_permitted

    ok, why = realtime_permitted()
    assert isinstance(why, str) and why
    assert ok == (_child("1")["msg"] == "SCHED_FIFO priority 1")


_DROP = """
import json, os, threading, time
from bike_common.realtime import apply_realtime, drop_realtime
msg = apply_realtime()
stop = threading.Event()
t = threading.Thread(target=stop.wait); t.start()
n = drop_realtime()
pols = [os.sched_getscheduler(int(x)) for x in os.listdir("/proc/self/task")]
stop.set(); t.join()
print(json.dumps({"msg": msg, "n": n, "pols": pols}))
"""


def test_drop_realtime_returns_every_thread_to_normal_scheduling():
    env = _env("3")
    out = subprocess.run([sys.executable, "-c", _DROP], env=env, capture_output=True,
                         text=True, timeout=60, check=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert all(p == os.SCHED_OTHER for p in res["pols"])
    if res["msg"].startswith("SCHED_FIFO"):
        assert res["n"] == 2  # the main thread and the one started after the switch
