"""``bike identify roll`` (bike_bringup.identify, bike_model.roll_id): on a recording written
here with the project's own writer (bike_bag.synthetic's CDR encoder) from an in-process ride
(bike_sim.batch: the Whipple plant, its truth 10 % off the nominal and 10 % higher), and,
marker ``ros``, on the session's graph ride (the sim plant's truth is the nominal ``paper``
set there). Expected values: the fit of the same samples in-process, the truth's
centre-of-mass height."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from bike_bag.bagfile import BagWriter
from bike_bag.synthetic import RELIABLE, SENSOR, T0, stamp, topic, write_synthetic
from bike_common import topics
from bike_model import roll_id as R
from bike_model.whipple_params import load, paper_set, perturb, validate

NOMINAL = validate(paper_set())


def _write_ride_bag(path, run, fall_at=None) -> None:
    """The estimate of ``run`` as /bike/state at 100 Hz (its steer also as the steer
    encoder's /bike/joint_states of the same stamps), and a steer command enabled from t = 1 s
    (the launcher lets go there); states from ``fall_at`` on are marked fallen."""
    now = {"t": 0.0}
    w = BagWriter(path, chunk_seconds=1.0, clock=lambda: now["t"], overwrite=True)
    c_s, enc_s = topic(w, topics.STATE, "bike_msgs/msg/BikeState", RELIABLE)
    c_c, enc_c = topic(w, topics.STEER_RATE_CMD, "bike_msgs/msg/SteerRateCommand", RELIABLE)
    c_j, enc_j = topic(w, topics.JOINT_STATES, "sensor_msgs/msg/JointState", SENSOR)
    for t, e in zip(run.t, run.estimate, strict=True):
        ns = int(round(t * 1e9))
        now["t"] = t
        fallen = fall_at is not None and t >= fall_at
        w.write(c_s, T0 + ns, bytes(enc_s({
            "header": {"stamp": stamp(T0 + ns), "frame_id": "map"},
            "x": float(e[0]), "y": float(e[1]), "psi": float(e[2]), "v": float(e[3]),
            "phi": float(e[4]), "phi_dot": float(e[5]), "delta": float(e[6]),
            "delta_dot": float(e[7]), "covariance": [0.0] * 64, "valid": True,
            "fallen": fallen})))
        w.write(c_j, T0 + ns, bytes(enc_j({
            "header": {"stamp": stamp(T0 + ns), "frame_id": "base_link"},
            "name": [topics.JOINT_STEER, topics.JOINT_REAR_WHEEL],
            "position": [float(e[6]), 0.0], "velocity": [float(e[7]), float(e[3]) / 0.34],
            "effort": []})))
        w.write(c_c, T0 + ns + 1, bytes(enc_c({
            "header": {"stamp": stamp(T0 + ns), "frame_id": "base_link"},
            "steer_rate": 0.0, "enable": t >= 1.0, "state_stamp": stamp(T0 + ns)})))
    w.finish()


def _identify(*args):
    return subprocess.run([sys.executable, "-m", "bike_common.cli", "identify", "roll",
                           *map(str, args)], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def ride():
    from bike_sim.batch import simulate

    truth = R.with_com_height(perturb(NOMINAL, 0.1, 22), 1.1 * R.com_height(NOMINAL))
    return simulate("short", 14.0, seed=22, setup="improved", estimator=True,
                    plant="whipple", whipple_params=truth), truth


def test_the_command_fits_what_the_recording_holds(tmp_path, ride):
    run, truth = ride
    bag = tmp_path / "run.mcap"
    _write_ride_bag(bag, run)
    out = _identify(bag, "--json", "-o", tmp_path / "bike.yaml")
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    keep = run.t >= 1.0 + 0.5                    # after the launcher, as the command reads it
    e = run.estimate[keep]
    ref = R.fit_roll(R.RollData(run.t[keep], e[:, 4], e[:, 5], e[:, 6], e[:, 7], e[:, 3]),
                     NOMINAL)
    assert res["h"] == pytest.approx(ref.h, abs=1e-5) and res["c"] == pytest.approx(ref.c,
                                                                                   abs=1e-5)
    assert res["h"] == pytest.approx(R.com_height(truth), rel=0.05)   # measured -2.4 %
    bike = load(tmp_path / "bike.yaml")        # a bike file a setup can name
    assert R.com_height(bike) == pytest.approx(res["h"], abs=1e-4)
    assert {k for k in NOMINAL if bike[k] != pytest.approx(NOMINAL[k])} == {"zB", "c"}
    from bike_sim.sim_setup import load_setup, setup_from_dict

    named = setup_from_dict({**load_setup("improved").to_dict(),
                             "model_params": str(tmp_path / "bike.yaml")})
    assert named.nominal_set()["c"] == pytest.approx(res["c"], abs=1e-5)


def test_a_fall_ends_the_data(tmp_path, ride):
    run, _truth = ride
    bag = tmp_path / "fell.mcap"
    _write_ride_bag(bag, run, fall_at=8.0)    # 6.5 s of riding before the "fall"
    out = _identify(bag)
    assert out.returncode == 1 and "needs at least 10 s" in out.stderr, out.stderr


def test_an_output_that_cannot_be_written_is_named(tmp_path, ride):
    bag = tmp_path / "run.mcap"
    _write_ride_bag(bag, ride[0])
    out = _identify(bag, "-o", tmp_path / "no_such_dir" / "bike.yaml")
    assert out.returncode == 2 and "cannot write" in out.stderr and "bike.yaml" in out.stderr
    assert "Traceback" not in out.stderr


def test_bad_recordings_are_named_not_fitted(tmp_path):
    no_encoder = tmp_path / "states_only.mcap"      # states, but no steer encoder
    write_synthetic(no_encoder, seconds=12.0, state_hz=100.0)
    out = _identify(no_encoder, "--json")
    assert out.returncode == 2 and topics.JOINT_STATES in out.stderr and not out.stdout
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a recording")
    out = _identify(junk)
    assert out.returncode == 2 and "junk.mcap" in out.stderr, out.stderr
    out = _identify(tmp_path / "missing.mcap")
    assert out.returncode == 2 and "missing.mcap" in out.stderr
    out = _identify(no_encoder, "--nominal", tmp_path / "nope.yaml")
    assert out.returncode == 2 and "--nominal" in out.stderr and "nope.yaml" in out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.ros
@pytest.mark.ride   # the session's real-time ride (conftest.sim_short_ride)
def test_on_the_graph_ride_the_nominal_comes_back(sim_short_ride, tmp_path):
    """The session's sim ride (tests/integration_graph.py --plant sim, real time: the
    Whipple plant, adams tyres, truth = the nominal paper set, 0.515 m). Measured: 0.527 m on
    one such ride, 0.534 m on a lockstep ride; the bound is the in-process rides' spread
    (test_roll_id_sim.py: up to 7.7 %)."""
    _code, _report, _stderr, out_dir = sim_short_ride
    out = _identify(out_dir / "run.mcap", "--json")
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert res["h"] == pytest.approx(0.515, rel=0.08), res
    assert res["seconds"] > 20.0, res
