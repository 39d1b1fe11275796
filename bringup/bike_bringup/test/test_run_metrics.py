"""run_metrics.metrics on hand-made runs (no graph, no rclpy)."""

from __future__ import annotations

import numpy as np
import pytest

from bike_bringup.recording import RunData
from bike_bringup.run_metrics import metrics
from bike_model.track import load_track


def _run(mpc_status):
    n = 50
    t = np.arange(n) * 0.01
    truth = np.zeros((n, 8))
    truth[:, 0] = 3.9 * t
    truth[:, 3] = 3.9
    m = len(mpc_status)
    e = np.zeros(0)
    return RunData(truth_t=t, truth=truth, truth_fallen=True, state_t=e,
                   state=np.zeros((0, 8)), mpc_t=np.arange(m) * 0.1,
                   mpc_status=np.asarray(mpc_status), mpc_progress=np.zeros(m),
                   steer_t=e, steer_rate=e, steer_latency=e, tracking_t=e, lean_setpoint=e,
                   speed_cmd=e, path_rows=np.zeros((0, 4)))


def test_a_fall_before_the_mpc_ever_commanded_is_a_clear_error_not_a_crash():
    """The Whipple graph ride that slid out in the soft start: every MPC cycle NO_STATE (5)
    or STANDBY (6); ``bike run`` printed an IndexError traceback there."""
    with pytest.raises(ValueError, match="never commanded"):
        metrics(_run([6, 5, 5, 5]), load_track("short"))


@pytest.mark.ros   # the message definitions come from the installed bike_msgs
def test_an_unfinished_recording_is_evaluated_from_its_salvaged_records(tmp_path):
    """A recorder stopped before its summary (seen once in a `bike bench graph` run: the
    evaluation died on the unreadable footer): evaluate reads the complete chunks instead and
    says so (``recording``); a finished file is used as it is."""
    from pathlib import Path

    from bike_bag.bagfile import BagWriter
    from bike_bag.synthetic import encoder, stamp
    from bike_bringup.graph import RunResult, readable_recording

    path = tmp_path / "run.mcap"
    w = BagWriter(path, chunk_seconds=1e9, overwrite=True)
    enc, text = encoder("bike_msgs/msg/BikeState")
    cid = w.add_topic("/sim/ground_truth", "bike_msgs/msg/BikeState", text, {})
    for k in range(20):
        w.write(cid, 1_000 + k, bytes(enc({"header": {"stamp": stamp(1_000 + k)},
                                           "covariance": [0.0] * 64})))
        if k == 9:
            w.close_chunk()
    w.finish()
    ok = RunResult(tmp_path, path, {}, "goal", 1.0)
    assert readable_recording(ok) == path and ok.recording == "ok"
    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: len(data) // 2 + 200])   # inside the second chunk or after
    res = RunResult(tmp_path, cut, {}, "goal", 1.0)
    fixed = readable_recording(res)
    assert fixed == Path(tmp_path / "cut.salvaged.mcap") and res.recording.startswith("salvaged")
    from mcap.reader import make_reader

    with open(fixed, "rb") as f:
        n = sum(1 for _ in make_reader(f).iter_messages())
    assert 10 <= n <= 20
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError, match="cannot be salvaged"):
        readable_recording(RunResult(tmp_path, junk, {}, "goal", 1.0))


def test_a_sample_recorded_twice_counts_once_and_a_stepped_back_stamp_stays(tmp_path):
    """A lockstep tick sent again after a stall is recorded twice (the same message, a second
    later in the file): read_run keeps it once, in its first place. With the copy in the
    series a fresh-clone CI run's stalled ride evaluated to MSE 0.00187 against 0.00148 for
    the same trajectory. A sample whose stamp repeats with other values (a plant clock
    stepped back onto stamps already used, ``clock-jump:-5``) is a sample and stays."""
    from bike_bag.bagfile import BagWriter
    from bike_bag.synthetic import encoder, stamp
    from bike_bringup.recording import read_run

    path = tmp_path / "run.mcap"
    w = BagWriter(path, chunk_seconds=1e9, overwrite=True)
    enc, text = encoder("bike_msgs/msg/BikeState")
    cid = w.add_topic("/sim/ground_truth", "bike_msgs/msg/BikeState", text, {})
    rows = [(k, float(k)) for k in range(10)] + [(5, 5.0), (3, 99.0)]
    for i, (k, x) in enumerate(rows):
        w.write(cid, 1_000 + i, bytes(enc({"header": {"stamp": stamp(10_000_000 * (k + 1))},
                                           "x": x, "covariance": [0.0] * 64})))
    w.finish()
    run = read_run(path)
    assert list(run.truth[:, 0]) == [float(k) for k in range(10)] + [99.0]
    assert run.counts["/sim/ground_truth"] == 12     # what the file holds, all counted


@pytest.mark.ros   # the message definitions come from the installed bike_msgs
def test_evaluate_reads_the_start_figures_from_the_salvaged_file_too(tmp_path, monkeypatch):
    """A recording cut mid-chunk (the recorder's crash at shutdown, issue 25): the start
    figures were read from the damaged file and ``bike run`` died with a traceback
    (RecordLengthLimitExceeded); every reader in evaluate now gets the salvaged file."""
    import bike_bringup.bench_figures as bench_figures
    import bike_bringup.recording as recording
    import bike_bringup.run_metrics as run_metrics
    from bike_bag.bagfile import BagWriter
    from bike_bag.synthetic import encoder, stamp
    from bike_bringup.graph import RunResult
    from bike_bringup.ride_eval import evaluate
    from bike_model.metrics import RunMetrics

    path = tmp_path / "run.mcap"
    w = BagWriter(path, chunk_seconds=1e9, overwrite=True)
    enc, text = encoder("bike_msgs/msg/SteerRateCommand")
    cid = w.add_topic("/bike/cmd/steer_rate", "bike_msgs/msg/SteerRateCommand", text, {})
    for k in range(40):
        t = 1_000_000_000 + k * 10_000_000
        w.write(cid, t, bytes(enc({"header": {"stamp": stamp(t)}})))
        if k == 19:
            w.close_chunk()
    w.finish()
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2 + 200])
    # the parts of evaluate that need a whole ride are not under test here
    monkeypatch.setattr(recording, "read_run", lambda mcap: _run([0, 0]))
    monkeypatch.setattr(run_metrics, "metrics", lambda *a: RunMetrics(
        True, False, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0))
    monkeypatch.setattr(run_metrics, "timing", lambda *a: {})
    monkeypatch.setattr(run_metrics, "rates", lambda *a: {})
    monkeypatch.setattr(bench_figures, "bench_figures", lambda *a: {})
    res = RunResult(tmp_path, cut, {}, "goal", 1.0)
    out = evaluate(res, "short", plot=False)
    assert res.recording.startswith("salvaged") and out["start"]["released"] is True, out


@pytest.mark.ros   # the message definitions come from the installed bike_msgs
def test_tyre_figures_from_the_plant_status(tmp_path):
    """``bike run``'s metrics carry ``bike sim --json``'s tyre keys from the plant's status:
    the peak per wheel over the ride, the worse wheel as ``friction_use``, the fall reason;
    None where the statuses have NaN (the point mass, the CAN bridge)."""
    import math

    from bike_bag.bagfile import BagWriter
    from bike_bag.synthetic import encoder, stamp
    from bike_bringup.run_metrics import tyre_figures

    def bag(name, rows):
        path = tmp_path / name
        w = BagWriter(path, chunk_seconds=1e9, overwrite=True)
        enc, text = encoder("bike_msgs/msg/PlantStatus")
        cid = w.add_topic("/bike/plant/status", "bike_msgs/msg/PlantStatus", text, {})
        for i, (rear, front, reason) in enumerate(rows):
            w.write(cid, 1_000 + i, bytes(enc({"header": {"stamp": stamp(100_000_000 * i)},
                                               "friction_use_rear": rear,
                                               "friction_use_front": front,
                                               "fallen": bool(reason),
                                               "fall_reason": reason})))
        w.finish()
        return path

    f = tyre_figures(bag("whipple.mcap", [(0.1, 0.2, ""), (0.5, 0.97, ""), (0.3, 0.4, ""),
                                          (1.0, 1.0, "slide-out")]))
    assert f == {"fall_reason": "slide-out", "friction_use": 1.0,
                 "friction_use_wheels": {"rear": 1.0, "front": 1.0}}
    f = tyre_figures(bag("upright.mcap", [(0.1, 0.2, ""), (0.5, 0.97, "")]))
    assert f == {"fall_reason": None, "friction_use": 0.97,
                 "friction_use_wheels": {"rear": 0.5, "front": 0.97}}
    f = tyre_figures(bag("pointmass.mcap", [(math.nan, math.nan, ""), (math.nan, math.nan,
                                                                       "lean")]))
    assert f == {"fall_reason": "lean", "friction_use": None, "friction_use_wheels": None}
