"""The lockstep graph (``bike run --lockstep``): every node its own process over Fast DDS, the
plant stepped by the answers (bike_common.lockstep). What a user relies on: the ride's outcome
is the same in every ride of a seed (the same control messages, value for value), a silent
node ends the ride with a line naming it, and the recording is complete up to there. The MSE
bound is a reviewed regression (docs/graph.md, "Lockstep"): short at 14 km/h, seed 0,
0.0014804 m^2 in every reproducible ride (the real-time graph: 0.004-0.006)."""

from __future__ import annotations

import json

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _ride(out_dir, **kw):
    from bike_bringup.graph import RunConfig, evaluate, run_graph

    cfg = RunConfig(track="short", speed_kmh=14.0, seed=0, out_dir=out_dir,
                    lockstep=True, viz=False, realtime=False, progress=None, **kw)
    result = run_graph(cfg)
    return result, evaluate(result, "short", plot=False)


def _lockstep_summary(result) -> dict:
    log = (result.out_dir / "logs" / "plant.log").read_text()
    line = next(x for x in log.splitlines() if x.startswith("plant_node summary "))
    return json.loads(line[len("plant_node summary "):])["lockstep"]


def _control_messages(mcap) -> dict:
    """Every steer and tracking command and every state (stamps and values), read back."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = {"/bike/cmd/steer_rate": [], "/bike/tracking_cmd": [], "/bike/state": []}
    with open(mcap, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _s, ch, _m, d in reader.iter_decoded_messages(topics=list(out)):
            if ch.topic == "/bike/state":
                st = d.header.stamp
                row = (st.sec, st.nanosec, d.x, d.y, d.psi, d.v, d.phi, d.delta, d.valid)
            else:
                st = d.state_stamp
                row = ((st.sec, st.nanosec, d.steer_rate, d.enable)
                       if ch.topic == "/bike/cmd/steer_rate"
                       else (st.sec, st.nanosec, d.lean_setpoint, d.speed))
            out[ch.topic].append(row)
    return out


def test_two_rides_of_one_seed_record_the_same_control_messages(tmp_path):
    """Two lockstep rides of one seed, the second with the estimator stopped (SIGSTOP, as a
    host stall of one process) for 1.5 s at 5 s of ride time: the same control messages,
    value for value, and both complete. (Such a stall deadlocked the ride in one of three
    fresh-clone runs before balance's lockstep answers carried their state's stamp; since, 8
    of 8 stalled rides, of the estimator or of balance, six of them two at a time, recorded
    the quiet ride's messages, 2026-12-24.)"""
    quiet, mq = _ride(tmp_path / "first")
    stalled, ms = _ride(tmp_path / "second", fault_at_s=5.0, fault_freeze="estimator_node",
                        fault_freeze_s=1.5, fault_window_s=60.0)
    for result, m in ((quiet, mq), (stalled, ms)):
        assert result.reason == "goal", (result.reason, result.exit_codes)
        assert m["completed"] and not m["fell"], m
        assert m["mse"] < 0.005, m["mse"]
        assert all(c == 0 for c in result.exit_codes.values()), result.exit_codes
    assert _lockstep_summary(quiet)["ticks"] > 3000           # ~39 s of 10 ms ticks
    # the stall did hold the plant: its tick went unanswered for over a second (re-sent)
    assert _lockstep_summary(stalled)["resent"] >= 1, _lockstep_summary(stalled)
    _assert_same_control_messages(quiet.mcap, stalled.mcap)
    assert mq["mse"] == ms["mse"]


def _assert_same_control_messages(mcap_a, mcap_b) -> None:
    """Every steer and tracking command and every state of the two recordings, matched by
    stamp: the recording's first and last moments race the start and the stop of the graph
    (not the ride); every message of a stamp both hold is identical."""
    a, b = _control_messages(mcap_a), _control_messages(mcap_b)
    for topic in a:
        ka = {row[:2]: row for row in a[topic]}
        kb = {row[:2]: row for row in b[topic]}
        common = sorted(set(ka) & set(kb))
        assert len(common) >= 0.95 * max(len(ka), len(kb)) and len(common) > 300, topic
        diff = [k for k in common if ka[k] != kb[k]]
        assert not diff, (topic, diff[:3], [ka[k] for k in diff[:1]], [kb[k] for k in diff[:1]])


#: the sim path's lockstep MSE of ``short`` at 14 km/h, seed 0 (reviewed regression, docs/graph.md)
SIM_LOCKSTEP_MSE = 0.0014804


def _summary(result, log: str, prefix: str) -> dict:
    text = (result.out_dir / "logs" / log).read_text()
    line = next(x for x in text.splitlines() if x.startswith(prefix + " "))
    return json.JSONDecoder().raw_decode(line[len(prefix) + 1:])[0]   # as faults.ecu_summary


def test_the_can_path_in_lockstep_rides_the_same_each_time_and_like_the_sim_path(tmp_path):
    """The CAN path in lockstep (``bike run --plant can --lockstep``: the bridge steps the
    lockstep virtual ECU over python-can-remote on 127.0.0.1, every node its own process): two
    rides of seed 0 record the same control messages, value for value, and complete; the MSE
    is within 1.25x of the sim path's lockstep ride of the same seed (SIM_LOCKSTEP_MSE;
    measured 0.0015655 m^2, 1.06x: the DBC's quantisation of the samples and the drive
    command on the bridge's 20 ms period are what differs, docs/can.md)."""
    rides = [_ride(tmp_path / name, plant="can") for name in ("first", "second")]
    for result, m in rides:
        assert result.reason == "goal", (result.reason, result.exit_codes)
        assert m["completed"] and not m["fell"], m
        assert m["mse"] < 1.25 * SIM_LOCKSTEP_MSE, m["mse"]
        assert all(c == 0 for c in result.exit_codes.values()), result.exit_codes
        assert not (result.out_dir / "logs" / "plant.log").exists()   # no sim plant node
        bridge = _summary(result, "can_bridge_node.log", "can_bridge_node summary")
        ecu = _summary(result, "can_server.log", "virtual_ecu summary")
        # ~39 s of 10 ms ticks, each integrated by the ECU on the bridge's SIM_STEP
        assert bridge["lockstep"]["ticks"] > 3000 and ecu["lockstep"], bridge["lockstep"]
        assert ecu["sim_steps"] >= bridge["lockstep"]["ticks"], ecu
    (first, mf), (second, ms) = rides
    _assert_same_control_messages(first.mcap, second.mcap)
    assert mf["mse"] == ms["mse"]


def test_a_silent_node_ends_the_ride_with_its_name(tmp_path):
    from bike_bringup.graph import RunConfig, readable_recording, run_graph
    from bike_bringup.recording import read_run

    cfg = RunConfig(track="short", speed_kmh=14.0, seed=0, out_dir=tmp_path / "run",
                    lockstep=True, viz=False, realtime=False, progress=None,
                    fault_at_s=3.0, fault_kill="balance_node", fault_window_s=30.0,
                    node_params={"plant": {"lockstep_timeout_s": 1.0}})
    result = run_graph(cfg)
    assert result.reason == "lockstep-timeout", result.reason
    log = (result.out_dir / "logs" / "plant.log").read_text()
    line = next(x for x in log.splitlines() if "lockstep: no " in x)
    assert "balance_node is silent" in line and "/bike/cmd/steer_rate" in line
    assert result.exit_codes["plant"] == 3
    # the recording holds the ride up to the tick the plant waited at
    run = read_run(readable_recording(result))
    assert run.counts.get("/sim/ground_truth", 0) >= 300


def test_bike_run_json_prints_only_the_metrics_on_stdout(tmp_path, ros_env):
    """``bike run --json`` (issue 26 item 7): stdout is one JSON object, the ride's metrics,
    for ``| jq``; progress and the files written go to stderr. A short lockstep ride (4 s:
    it ends by its timeout, exit 1, the metrics still printed)."""
    import subprocess
    import sys

    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "bike_common.cli", "run", "--lockstep",
                           "--no-viz", "--timeout", "4", "--json", "--out", str(out)],
                          capture_output=True, text=True, timeout=180, env=ros_env)
    assert proc.returncode in (0, 1), proc.stderr[-3000:]
    assert proc.stdout.strip(), proc.stderr[-3000:]   # an error exit says why on stderr
    metrics = json.loads(proc.stdout)          # the whole of stdout: nothing else
    assert "mse" in metrics and "completed" in metrics, metrics
    assert "graph matched after" in proc.stderr and "wrote " in proc.stderr, proc.stderr
    assert (out / "metrics.json").exists()


def test_a_silent_node_on_the_can_path_ends_the_ride_with_its_name(tmp_path):
    """The CAN path in lockstep, balance killed at 3 s (nothing answers the bridge's tick any
    more): the bridge names the silent node in one line and exits 3 after its answer timeout
    (1 s here), ``bike run`` reports ``lockstep-timeout``, and the recording holds the ride
    up to that tick."""
    from bike_bringup.graph import RunConfig, readable_recording, run_graph
    from bike_bringup.recording import read_run

    cfg = RunConfig(track="short", speed_kmh=14.0, seed=0, out_dir=tmp_path / "run",
                    plant="can", lockstep=True, viz=False, realtime=False, progress=None,
                    fault_at_s=3.0, fault_kill="balance_node", fault_window_s=30.0,
                    node_params={"can_bridge_node": {"lockstep_timeout_s": 1.0}})
    result = run_graph(cfg)
    assert result.reason == "lockstep-timeout", (result.reason, result.exit_codes)
    log = (result.out_dir / "logs" / "can_bridge_node.log").read_text()
    line = next(x for x in log.splitlines() if "lockstep: no " in x)
    assert "balance_node is silent" in line and "/bike/cmd/steer_rate" in line, line
    assert result.exit_codes["can_bridge_node"] == 3, result.exit_codes
    run = read_run(readable_recording(result))
    assert run.counts.get("/bike/state", 0) >= 300, run.counts
