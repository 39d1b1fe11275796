"""Replay a recorded graph run's sensor topics into a fresh estimator and compare its states.

1. ``bike run --timeout 8``: the whole graph (sim plant, estimator, balance, MPC, path
   publisher, recorder) rides the first ~8 s of the short track at 14 km/h into run.mcap.
2. A fresh ``estimator_node`` and a second recorder (``/bike/state`` only) are started; the
   bike_bag replayer publishes ONLY the estimator's inputs from run.mcap (sensors, the latched
   reference path and the two command topics) with the original timing and the original
   serialized messages, so their header stamps are the recorded ones.
3. The estimator stamps each state with the IMU stamp it was computed at, so the recorded
   and the replayed /bike/state are matched by stamp and compared.

Why the match is not exact: the filter is deterministic, but what it fuses before each IMU
sample depends on arrival order and timing, which the replay reproduces only approximately:
a steer-rate command or joint state that arrived just before an IMU sample in the live run can
arrive just after it in the replay (the replayer schedules by log time, on another loaded
process), best-effort sensor samples can be lost or late, and the first states (before the
filter is initialised from GNSS, wheel, steer and the path heading) can initialise at a
different sample. Measured (see BOUNDS) the differences are small but not zero.
"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from bike_bringup.recording import read_states
from bike_bringup.run_metrics import compare_states
from bike_common import topics
from bike_common.rosenv import executable

#: Topics the estimator subscribes to (docs: estimator_node.py); nothing else is replayed.
REPLAYED = [topics.IMU, topics.JOINT_STATES, topics.GNSS, topics.REFERENCE_PATH,
            topics.STEER_RATE_CMD, topics.TRACKING_CMD]
#: Measured (2 shared cores, 2026-12-23): 100 % of the recorded valid states matched. The
#: default graph (Whipple plant, improved's kinematic filter; 6 runs): lean difference median
#: 0.01-0.76 deg, p95 0.11-2.74 deg; position median 0.2-1.6 mm, p95 10-13 mm. (The point mass
#: with the paper's MPC and the Eq. 7 EKF, 5 runs: lean median 0.14-1.28 deg, p95 1.0-3.0 deg.)
#: The lean no longer reproduces to the 0.001-0.043 deg it did before the IMU had its lever
#: arm: the accelerometer 0.54 m up sees the lean acceleration that the steer-rate commands
#: cause, the filter holds each command from the newest sensor sample at its arrival (an order
#: the replayer reproduces only roughly), and the replayed filter starts at the recording's
#: first sample while the live one started 1.4-6 s later (the graph's start on a loaded host),
#: a difference the filter forgets over seconds. The lean bounds are set for that; a broken
#: replay (a topic missing, stamps wrong) gives no states, metres and tens of degrees.
BOUNDS = {"matched_fraction_min": 0.90, "phi_median_deg": 2.5, "phi_p95_deg": 6.0,
          "pos_median_m": 0.1, "pos_p95_m": 0.2}
RIDE_S = 8.0


def record_run(out_dir, env, ride_s: float = RIDE_S):
    """The graph for ``ride_s`` seconds of riding (``bike run --timeout``); the MCAP path."""
    proc = subprocess.run([sys.executable, "-m", "bike_common.cli", "run", "--track", "short",
                           "--speed-kmh", "14", "--seed", "1", "--timeout", str(ride_s),
                           "--out", str(out_dir)],
                          capture_output=True, text=True, timeout=180, env=env)
    mcap = out_dir / "run.mcap"
    # ending by timeout (not at the goal) makes `bike run` exit 1; the recording is complete
    assert mcap.exists(), proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "stopped (timeout)" in proc.stdout + proc.stderr, proc.stdout[-2000:] + \
        proc.stderr[-3000:]
    return mcap


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.ride
def test_replayed_sensors_reproduce_the_estimate(tmp_path, procs, ros_env):
    """The recorded sensors, replayed to a fresh estimator, reproduce the recorded estimate.

    Flake data behind ``reruns=2`` (sim-path rides at SCHED_FIFO, docs/decisions.md): 14 rides,
    1 failure (an estimator initialisation bug, fixed); no per-test count of runs recorded.
    """
    t0 = time.monotonic()
    recorded_mcap = record_run(tmp_path / "run", ros_env)
    recorded = read_states(recorded_mcap)
    assert len(recorded) > 0.8 * 100 * RIDE_S, f"only {len(recorded)} valid states recorded"

    replay_mcap = tmp_path / "replay.mcap"
    recorder = procs.start("recorder", [executable("bike_bag", "recorder"), "--ros-args",
                                        "-p", f"output:={replay_mcap}",
                                        "-p", "topics_regex:=^/bike/state$"], env=ros_env)
    # the estimator as the run configured it (its params.yaml)
    params = recorded_mcap.parent / "params.yaml"
    assert params.exists(), "bike run wrote no params.yaml"
    estimator = procs.start("estimator_node",
                            [executable("bike_estimation", "estimator_node"), "--ros-args",
                             "--params-file", str(params)], env=ros_env)
    # the recorder's graph poll subscribes /bike/state once the estimator's publisher is up; the
    # fixed 2 s wait that was here could lose the first replayed states on a slow start (a
    # suspect for the one retry of this test in CI, whose first failure was not printed)
    assert recorder.wait_for_log(f"recording {topics.STATE} ", timeout=60.0), \
        recorder.log_text()[-3000:] + estimator.log_text()[-3000:]
    play = subprocess.run([executable("bike_bag", "replayer"), str(recorded_mcap),
                           "--topics", *REPLAYED, "--wait-subscribers", "20", "--delay", "1.0"],
                          capture_output=True, text=True, timeout=120, env=ros_env)
    assert play.returncode == 0, play.stdout + play.stderr
    # no wait here: a stop finishes the callback that runs and what is queued, and the
    # recorder, stopped after the estimator, writes every state it received; a state or two
    # of the last sample lost would still leave the matched fraction far above its bound
    assert estimator.alive(), estimator.log_text()[-3000:]
    assert estimator.stop() == 0, estimator.log_text()[-3000:]
    assert recorder.stop() == 0, recorder.log_text()[-3000:]

    replayed = read_states(replay_mcap)
    c = compare_states(recorded, replayed)
    print(f"replay comparison ({time.monotonic() - t0:.0f} s): {c}")
    assert c["matched_fraction"] >= BOUNDS["matched_fraction_min"], c
    assert c["phi_deg_median"] < BOUNDS["phi_median_deg"], c
    assert c["phi_deg_p95"] < BOUNDS["phi_p95_deg"], c
    assert c["pos_m_median"] < BOUNDS["pos_median_m"], c
    assert c["pos_m_p95"] < BOUNDS["pos_p95_m"], c
