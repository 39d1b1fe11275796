"""EstimatorConfig validation and the shipped config/estimator.yaml."""

import os

import pytest

from bike_estimation import ConfigError, EstimatorConfig, load_config

CFG = os.path.join(os.path.dirname(__file__), "..", "config", "estimator.yaml")


def test_shipped_yaml_equals_defaults():
    cfg = load_config(CFG)
    ref = EstimatorConfig().to_dict()
    got = cfg.to_dict()
    for key, val in ref.items():
        if isinstance(val, float):
            assert got[key] == pytest.approx(val, rel=1e-4), key
        elif isinstance(val, dict):
            for k2, v2 in val.items():
                assert got[key][k2] == pytest.approx(v2, rel=1e-4), f"{key}.{k2}"
        else:
            assert got[key] == val, key


def test_ros_parameter_wrapper(tmp_path):
    p = tmp_path / "e.yaml"
    p.write_text("estimator_node:\n  ros__parameters:\n    gyro_sigma: 0.01\n")
    assert load_config(p).gyro_sigma == 0.01


@pytest.mark.parametrize("data, key", [
    ({"gyro_sigmaa": 1.0}, "gyro_sigmaa"),
    ({"gyro_sigma": -1.0}, "gyro_sigma"),
    ({"gyro_sigma": float("nan")}, "gyro_sigma"),
    ({"datum": [1.0, 2.0]}, "datum"),
    ({"gate_probability": {"lidar": 0.9}}, "gate_probability.lidar"),
    ({"gate_probability": {"gnss": 1.5}}, "gate_probability.gnss"),
    ({"initial_sigma": {"z": 1.0}}, "initial_sigma.z"),
    ({"lean_sign": 0.5}, "lean_sign"),
    ({"gate_max_consecutive": 0}, "gate_max_consecutive"),
])
def test_bad_values_name_the_key(data, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        EstimatorConfig.from_dict(data)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.yaml")
