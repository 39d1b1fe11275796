"""One setup, read by every consumer: the controller nodes started as ``bike run`` starts them
(``bike_bringup.graph.node_specs`` with ``--config improved``) report, through their parameter
services (what ``ros2 param get`` reads), the values of the setup file that ``bike sim
--config improved`` runs; a bad setup stops ``bike run`` before any process starts.

Expected values come from the setup file itself (src/bike_model/config/setup_improved.yaml,
read here as plain YAML), not from the code that maps it."""

from __future__ import annotations

import subprocess
import time

import pytest
import yaml

pytestmark = pytest.mark.ros

CONTROLLERS = ("balance_node", "mpc_node", "estimator_node", "path_publisher")


def _bike(*args) -> list[str]:
    import shutil

    exe = shutil.which("bike")
    assert exe, "the bike command is not on PATH (scripts/env.sh)"
    return [exe, *args]


def _setup_yaml(name: str) -> dict:
    from bike_model.setup_file import setup_path

    return yaml.safe_load(setup_path(name).read_text())


def _read_params(env: dict, node_names, timeout: float = 30.0) -> dict:
    """``{node: {name: value}}`` of every declared parameter, over the parameter services."""
    import os

    import rclpy
    from rclpy.parameter_client import AsyncParameterClient

    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("setup_param_reader", context=ctx)
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)

        def call(request):
            """The answer to ``request()`` (a future), asked again when none comes within 3 s:
            Fast DDS drops a response whose reader the server has not matched yet ("failed
            to send response (timeout)", seen on two busy workers); asking again is safe
            here, the calls only read."""
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                future = request()
                ask_again = time.monotonic() + 3.0
                while not future.done() and time.monotonic() < min(end, ask_again):
                    executor.spin_once(timeout_sec=0.05)
                if future.done():
                    return future.result()
            raise AssertionError(f"no answer from a parameter service in {timeout:g} s")

        out = {}
        for name in node_names:
            client = AsyncParameterClient(node, name)
            assert client.wait_for_services(timeout_sec=timeout), f"{name}: no parameter services"
            names = list(call(lambda c=client: c.list_parameters([], 0)).result.names)
            values = call(lambda c=client, n=names: c.get_parameters(n)).values
            out[name] = {n: rclpy.parameter.parameter_value_to_python(v)
                         for n, v in zip(names, values, strict=True)}
        executor.shutdown()
        node.destroy_node()
        return out
    finally:
        rclpy.try_shutdown(context=ctx)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def test_every_controller_node_runs_the_setup_file(procs, ros_env, tmp_path):
    from bike_bringup.graph import RunConfig, node_specs

    specs = {s.name: s for s in node_specs(RunConfig(config="improved", speed_kmh=16.0),
                                           tmp_path / "run.mcap")}
    for name in CONTROLLERS:
        procs.start(name, specs[name].argv(), env=ros_env)
    got = _read_params(ros_env, CONTROLLERS)
    want = _setup_yaml("improved")
    for name in CONTROLLERS:
        assert got[name]["setup"] == "improved", name

    bal = got["balance_node"]
    for section in ("gains", "options", "limits"):
        for key, value in (want["balance"].get(section) or {}).items():
            assert bal[key] == pytest.approx(value), key
    # what the setup leaves out is the core's (Table II; docs/balance.md)
    assert (bal["Kp"], bal["Ki"], bal["Kd"]) == (-82.6193, -69.4433, -22.4138)
    assert bal["model_params"] == want["model_params"]

    mpc = got["mpc_node"]
    assert mpc["q_weights"] == pytest.approx([float(q) for q in want["mpc"]["Q"]])
    assert mpc["dphi_ref_max"] == pytest.approx(want["mpc"]["du_max"][1])
    assert mpc["dv_max"] == pytest.approx(want["mpc"]["du_max"][0])
    assert mpc["v_max_factor"] == pytest.approx(want["mpc"]["v_max_factor"])
    assert mpc["speed_kmh"] == 16.0
    # the MPC predicts the PID the balance node runs (its N comes from the same section)
    assert bal["N"] == want["balance"]["gains"]["N"]

    est = got["estimator_node"]
    for key, value in want["estimator"].items():
        assert est[key] == pytest.approx(value) if isinstance(value, float) else value, key
    assert est["model_params"] == want["model_params"]
    assert want["speed_profile"]["enabled"] is True
    # path_publisher logs the profile it published
    pp = next(p for p in procs.procs if p.name == "path_publisher")
    end = time.monotonic() + 20.0
    while "curve-speed profile" not in pp.log_text() and time.monotonic() < end:
        time.sleep(0.1)
    assert "curve-speed profile" in pp.log_text(), pp.log_text()[-2000:]


def test_an_explicit_value_wins_over_the_setup(procs, ros_env, tmp_path):
    from bike_bringup.graph import RunConfig, node_specs

    pfile = tmp_path / "override.yaml"
    pfile.write_text("balance_node:\n  ros__parameters:\n    N: 150.0\n")
    cfg = RunConfig(config="improved", ros_params_files=[str(pfile)],
                    node_params={"mpc_node": {"dphi_ref_max": 0.07}})
    specs = {s.name: s for s in node_specs(cfg, tmp_path / "run.mcap")}
    for name in ("balance_node", "mpc_node"):
        procs.start(name, specs[name].argv(), env=ros_env)
    got = _read_params(ros_env, ("balance_node", "mpc_node"))
    assert got["balance_node"]["N"] == 150.0               # the parameter file's
    assert got["balance_node"]["setpoint_slew"] == 0.5     # the setup's
    assert got["mpc_node"]["dphi_ref_max"] == 0.07         # -p's
    assert got["mpc_node"]["q_weights"] == [10.0, 40.0, 20.0, 10.0, 0.0]


@pytest.mark.parametrize("text,needle", [
    ("balance:\n  gains:\n    Kq: 1.0\n", "unknown gains key"),
    ("mpc:\n  Hp: -3\n", "Hp"),
    ("colour: red\n", "unknown key(s) ['colour']"),
])
def test_bike_run_refuses_a_bad_setup_before_starting_anything(tmp_path, text, needle):
    bad = tmp_path / "bad_setup.yaml"
    bad.write_text(text)
    out = tmp_path / "run"
    res = subprocess.run(_bike("run", "--config", str(bad), "--out", str(out), "--no-viz"),
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "bad_setup.yaml" in lines[0], res.stderr
    assert not (out / "logs").exists()   # no process was started


def test_a_missing_setup_is_named():
    res = subprocess.run(_bike("run", "--config", "nonesuch"), capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2 and "nonesuch" in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_the_published_path_is_the_reference_bike_sim_rides():
    """path_publisher's poses with the improved setup are bike sim's curve-speed reference
    points (bike_sim.batch: speed_profile_points on the setup's profile), exactly."""
    import numpy as np

    from bike_model.track import load_track
    from bike_mpc.speed_profile import speed_profile_points
    from bike_sim.path_publisher import reference_rows
    from bike_sim.sim_setup import load_setup

    track = load_track("short")
    setup = load_setup("improved")
    prof = dict(setup.speed_profile)
    assert prof.pop("enabled")
    rows, profiled = reference_rows(track, "improved", 20.0, 0.1)
    want = speed_profile_points(track, 20.0 / 3.6, 0.1, setup.nominal_params().g, **prof)
    assert profiled and np.array_equal(rows[:, 1:], want)
    assert np.allclose(np.diff(rows[:, 0]), 0.1)
    rows, profiled = reference_rows(track, "paper", 20.0, 0.1)
    assert not profiled and np.array_equal(rows, track.reference_rows(20.0 / 3.6, 0.1))
