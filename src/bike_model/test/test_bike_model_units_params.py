import math

import pytest

from bike_model.params import BikeParams, ParamsError, load_params, save_params
from bike_model.units import deg, kmh_to_ms, ms_to_kmh, rad


def test_units_roundtrip():
    assert kmh_to_ms(36.0) == pytest.approx(10.0)
    assert ms_to_kmh(kmh_to_ms(14.0)) == pytest.approx(14.0)
    assert deg(math.pi) == pytest.approx(180.0)
    assert rad(90.0) == pytest.approx(math.pi / 2)


def test_table1_defaults():
    p = BikeParams()
    assert (p.a, p.h, p.g, p.b, p.m, p.c, p.head_angle_deg) == (
        0.473, 0.515, 9.82, 1.080, 23.72, 0.087, 72.95)
    assert p.lam == pytest.approx(math.radians(72.95))
    assert p.p == pytest.approx(0.956049, abs=1e-6)
    assert p.steer_limit_rad == pytest.approx(math.pi / 3)
    assert p.fall_angle_rad == pytest.approx(math.pi / 4)


def test_yaml_roundtrip(tmp_path):
    f = tmp_path / "p.yaml"
    p = BikeParams(a=0.5, drive_tau_s=0.3)
    save_params(p, f)
    text = f.read_text()
    for key in ("a:", "h:", "g:", "b:", "m:", "c:", "head_angle_deg:"):
        assert key in text
    assert load_params(f) == p


def test_yaml_minimal_table1_only(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(
        "a: 0.473\nh: 0.515\ng: 9.82\nb: 1.08\nm: 23.72\nc: 0.087\nhead_angle_deg: 72.95\n"
    )
    assert load_params(f) == BikeParams()


def test_shipped_config_is_table1():
    from pathlib import Path

    cfg = Path(__file__).resolve().parents[1] / "config" / "bike_params.yaml"
    assert load_params(cfg) == BikeParams()


@pytest.mark.parametrize(
    "text, key",
    [
        ("h: 0.515\ng: 9.82\nb: 1.08\nm: 23.72\nc: 0.087\nhead_angle_deg: 72.95\n", "a"),
        ("a: -0.4\nh: 0.515\ng: 9.82\nb: 1.08\nm: 23.72\nc: 0.087\nhead_angle_deg: 72.95\n", "a"),
        ("a: 0.4\nh: 0.515\ng: 9.82\nb: 1.08\nm: 23.72\nc: -0.1\nhead_angle_deg: 72.95\n", "c"),
        ("a: 0.4\nh: 0.515\ng: 9.82\nb: 1.08\nm: 23.72\nc: 0.087\nhead_angle_deg: 95\n",
         "head_angle_deg"),
        ("a: 0.4\nh: 0.515\ng: 9.82\nb: 1.08\nm: 23.72\nc: 0.087\nhead_angle_deg: 0\n",
         "head_angle_deg"),
        ("a: 0.4\nh: x\ng: 9.82\nb: 1.08\nm: 23.72\nc: 0.087\nhead_angle_deg: 72\n", "h"),
        ("a: 0.4\nh: 0.5\ng: 9.82\nb: 1.08\nm: 23.72\nc: 0.087\nhead_angle_deg: 72\nzz: 1\n",
         "zz"),
    ],
)
def test_bad_files_name_the_key(tmp_path, text, key):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ParamsError) as ei:
        load_params(f)
    msg = str(ei.value)
    assert "\n" not in msg
    assert msg.startswith(key + ":")


@pytest.mark.parametrize("text", ["a: [1, 2\n", "- 1\n- 2\n", ""])
def test_not_yaml_mapping(tmp_path, text):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ParamsError) as ei:
        load_params(f)
    assert "\n" not in str(ei.value)
    assert isinstance(ei.value, ValueError)


def test_missing_file(tmp_path):
    with pytest.raises(ParamsError, match="cannot read"):
        load_params(tmp_path / "nope.yaml")
