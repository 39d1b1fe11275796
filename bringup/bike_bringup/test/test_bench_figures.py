"""bench_figures: the graph benchmark's timing figures from a recording and the nodes' exit
summaries (synthetic, so every figure has a known value)."""

import json

import numpy as np
import pytest

from bike_bag.bagfile import BagWriter
from bike_bag.qos import METADATA_KEY, profiles_to_yaml
from bike_bag.synthetic import RELIABLE, T0, encoder, stamp
from bike_bringup.bench_figures import bench_figures, bench_goals
from bike_common import topics

MS = 1_000_000


def _recording(path, steer_pub_ms, state_ms, track_ms, clock: bool = False):
    w = BagWriter(path, chunk_seconds=1.0, clock=lambda: 0.0, overwrite=True)
    if clock:   # a lockstep graph's recording: the plant's /clock is in it
        enc_c, txt_c = encoder("rosgraph_msgs/msg/Clock")
        cc = w.add_topic(topics.CLOCK, "rosgraph_msgs/msg/Clock", txt_c, {})
        w.write(cc, T0, bytes(enc_c({"clock": stamp(0)})))
    enc_s, txt_s = encoder("bike_msgs/msg/SteerRateCommand")
    enc_t, txt_t = encoder("bike_msgs/msg/TrackingCommand")
    meta = {METADATA_KEY: profiles_to_yaml(RELIABLE)}
    cs = w.add_topic(topics.STEER_RATE_CMD, "bike_msgs/msg/SteerRateCommand", txt_s, meta)
    ct = w.add_topic(topics.TRACKING_CMD, "bike_msgs/msg/TrackingCommand", txt_t, meta)
    events = []
    for pub, st in zip(steer_pub_ms, state_ms, strict=True):
        t = int(pub * MS)
        events.append((t + MS // 2, cs, enc_s({"header": {"stamp": stamp(T0 + t),
                                                         "frame_id": "base_link"},
                                              "steer_rate": 0.0, "enable": True,
                                              "state_stamp": stamp(T0 + int(st * MS))})))
    for tr in track_ms:
        t = int(tr * MS)
        events.append((t + MS, ct, enc_t({"header": {"stamp": stamp(T0 + t),
                                                    "frame_id": "base_link"},
                                          "state_stamp": stamp(T0 + t)})))
    for t, cid, data in sorted(events, key=lambda e: e[0]):
        w.write(cid, T0 + t, bytes(data))
    w.finish()


def test_figures_from_stamps_receive_times_and_the_plant_summary(tmp_path):
    n = 400
    state = np.arange(n) * 10.0
    latency = np.full(n, 2.0)
    latency[100] = 5.0           # one late command: periods of 13 and 7 ms around it
    pub = state + latency
    track = list(np.arange(0, 4000, 100.0))
    track.remove(2000.0)         # one missed MPC cycle: a 200 ms gap
    _recording(tmp_path / "run.mcap", pub, state, track)
    logs = tmp_path / "logs"
    logs.mkdir()
    plant = {"actuation_latency": {"n": 390, "p50_ms": 2.5, "p99_ms": 4.5, "max_ms": 6.0},
             "command_arrival_jitter": {"n": 389, "p50_ms": 0.1, "p99_ms": 1.2, "max_ms": 3.0},
             "tick_jitter": {"n": 389, "p50_ms": 0.05, "p99_ms": 0.7, "max_ms": 4.0}}
    (logs / "plant.log").write_text("[INFO] up\nplant_node summary " + json.dumps(plant) + "\n")
    f = bench_figures(tmp_path / "run.mcap", logs)
    assert f["steer_commands"] == n and f["tracking_commands"] == len(track)
    assert f["balance_period_p50_ms"] == pytest.approx(10.0, abs=1e-3)
    assert f["balance_period_max_ms"] == pytest.approx(13.0, abs=1e-3)
    jitter = np.abs(np.diff(pub) - 10.0)
    assert f["balance_jitter_p99_ms"] == pytest.approx(np.percentile(jitter, 99), abs=1e-3)
    assert f["recorder_latency_p50_ms"] == pytest.approx(2.5, abs=1e-3)  # log = pub + 0.5
    assert f["mpc_missed_cycles"] == 1
    assert f["mpc_period_max_ms"] == pytest.approx(200.0, abs=1e-3)
    assert f["plant_latency_p99_ms"] == 4.5
    assert f["plant_arrival_jitter_p99_ms"] == 1.2
    assert f["plant_tick_jitter_p99_ms"] == 0.7 and f["plant_tick_jitter_max_ms"] == 4.0
    goals = bench_goals(f)
    assert goals["plant_latency_p99_under_5ms"] and not goals["mpc_never_missed"]


def test_missing_plant_summary_gives_nan_not_an_error(tmp_path):
    _recording(tmp_path / "run.mcap", [2.0, 12.0, 22.0], [0.0, 10.0, 20.0], [0.0, 100.0])
    (tmp_path / "logs").mkdir()
    f = bench_figures(tmp_path / "run.mcap", tmp_path / "logs")
    assert np.isnan(f["plant_latency_p99_ms"]) and np.isnan(f["plant_arrival_jitter_p99_ms"])
    assert f["mpc_missed_cycles"] == 0


def test_a_lockstep_recording_has_no_recorder_latency(tmp_path):
    """Lockstep: the stamps run on the plant's clock, the receive times on the wall clock
    (in a ride: 1.8e12 ms apart), so their difference is no latency. The same stamps and
    receive times as a real-time recording give 2.5 ms (above); with /clock in the file the
    figure is NaN, and the stamp figures stay."""
    state = np.arange(50) * 10.0
    _recording(tmp_path / "run.mcap", state + 2.0, state, [0.0, 100.0], clock=True)
    (tmp_path / "logs").mkdir()
    f = bench_figures(tmp_path / "run.mcap", tmp_path / "logs")
    assert f["steer_commands"] == 50
    assert np.isnan(f["recorder_latency_p50_ms"]) and np.isnan(f["recorder_latency_p99_ms"])
    assert f["balance_period_p50_ms"] == pytest.approx(10.0, abs=1e-3)


def test_slow_cycles_name_the_step_that_took_the_time(tmp_path):
    from bike_bringup.bench_figures import TRACE_STAGES, slow_cycles
    from bike_common.latency import AgeStats, write_trace

    base = [0.2, 0.4, 1.0, 1.8, 2.1, 2.2, 2.7]    # one cycle's ages along TRACE_STAGES
    stats = {(node, stage): AgeStats(skip=0) for _n, node, stage in TRACE_STAGES}
    for k in range(100):
        ages = list(base)
        if k % 10 == 0:             # every tenth cycle: the estimator takes 3 ms more
            ages = ages[:3] + [a + 3.0 for a in ages[3:]]
        for (_n, node, stage), age in zip(TRACE_STAGES, ages, strict=True):
            stats[(node, stage)].add(age, 1000 + k)
    for node in {n for _x, n, _s in TRACE_STAGES}:
        write_trace(node, {st: a for (nd, st), a in stats.items() if nd == node}, tmp_path)
    out = slow_cycles(tmp_path)
    assert out["trace_cycles"] == 100 and out["slow_cycles"] == 10
    assert out["slow_worst_step"]["estimator_entry_to_estimator_published"] == 10
    key = "step_estimator_entry_to_estimator_published"
    assert out[f"{key}_p50_ms"] == pytest.approx(0.8)
    assert out[f"{key}_slow_p50_ms"] == pytest.approx(3.8)


def test_a_broken_trace_does_not_cost_the_other_figures(tmp_path):
    _recording(tmp_path / "run.mcap", [2.0, 12.0, 22.0], [0.0, 10.0, 20.0], [0.0, 100.0])
    (tmp_path / "logs").mkdir()
    (tmp_path / "trace").mkdir()
    (tmp_path / "trace" / "plant_node.json").write_text("{")
    f = bench_figures(tmp_path / "run.mcap", tmp_path / "logs")
    assert "plant_node.json" in f["trace_error"]
    assert f["steer_commands"] == 3
