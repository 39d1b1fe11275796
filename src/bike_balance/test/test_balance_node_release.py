"""balance_node with ``release_age_s`` in its own process: each command leaves when the state it
answers is that old (never before), so the command stream keeps the states' period whatever
the chain's latency; the node reports what it held and what came in late."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from bike_common.procs import ProcessGroup
from bike_common.realtime import RT_PRIORITY_ENV
from bike_common.rosenv import dds_env, executable, pick_domain_id

pytestmark = pytest.mark.ros
PROBE = Path(__file__).with_name("release_probe.py")
RELEASE_MS = 4.0


def test_commands_leave_at_the_release_age_of_their_state(tmp_path):
    env = dds_env(pick_domain_id())
    group = ProcessGroup(log_dir=tmp_path)
    try:
        bal = group.start("balance", [executable("bike_balance", "balance_node"), "--ros-args",
                                      "-p", f"release_age_s:={RELEASE_MS * 1e-3}"],
                          env={**env, RT_PRIORITY_ENV: "25"})
        probe = group.start("probe", [sys.executable, PROBE, "--duration", "2.0"],
                            env={**env, RT_PRIORITY_ENV: "30"})
        probe.popen.wait(timeout=60)
        lines = [ln for ln in probe.log_text().splitlines() if ln.startswith("{")]
        assert lines, probe.log_text()
        out = json.loads(lines[-1])
        assert bal.stop() == 0, bal.log_text()
    finally:
        group.stop_all()
    ages = np.asarray(out["ages_ms"])
    assert len(ages) >= 150, out
    # never before the release time (the stamps are the node clock at publish)
    assert ages.min() >= RELEASE_MS - 0.01, ages.min()
    # held to it: the median is the release age plus the wake-up of a sleep, not the
    # sub-millisecond transport of the unheld loop
    assert np.median(ages) < RELEASE_MS + 1.5, np.median(ages)
    summary = json.loads(bal.log_text().split("balance_node summary ", 1)[1].splitlines()[0])
    assert summary["release_age_s"] == pytest.approx(RELEASE_MS * 1e-3)
    # every PID command went through the hold (the rest are the watchdog's zero commands
    # after the probe stopped)
    assert summary["released_held"] + summary["released_late"] == \
        summary["commands"] - summary["commands_disabled"]
    assert summary["released_held"] >= 0.9 * len(ages), summary
