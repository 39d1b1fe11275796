import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bike_model.cli import main

PKG = Path(__file__).resolve().parents[1]


def test_model_closed_loop_json(capsys):
    assert main(["model", "closed-loop", "--speed-kmh", "14", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["speed_kmh"] == 14.0 and out["stable"] is True
    assert len(out["eigenvalues"]) == 6
    assert max(re for re, _ in out["eigenvalues"]) == pytest.approx(-1.2527, abs=1e-3)


def test_model_closed_loop_bad_params(tmp_path, capsys):
    f = tmp_path / "p.yaml"
    f.write_text("a: 1\n")
    assert main(["model", "closed-loop", "--speed-kmh", "14", "--params", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: h:") and "\n" not in err


def test_track_info_json_and_text(capsys):
    assert main(["track", "info", "gokart", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["closed"] is True and 600 <= info["length_m"] <= 1000
    assert info["min_radius_m"] == pytest.approx(6.0)
    assert main(["track", "info", "short"]) == 0
    assert "closed:     no" in capsys.readouterr().out


def test_track_import_and_errors(tmp_path, capsys):
    osm = ('<osm version="0.6"><node id="1" lat="59.48" lon="17.82"/>'
           '<node id="2" lat="59.4801" lon="17.82"/><node id="3" lat="59.4801" lon="17.8202"/>'
           '<way id="5"><nd ref="1"/><nd ref="2"/><nd ref="3"/></way></osm>')
    src = tmp_path / "a.osm"
    src.write_text(osm)
    out = tmp_path / "a.csv"
    assert main(["track", "import", str(src), "--way", "5", "-o", str(out)]) == 0
    assert out.exists() and "# datum:" in out.read_text()
    assert main(["track", "info", str(out), "--json"]) == 0
    capsys.readouterr()
    assert main(["track", "import", str(src), "--way", "6", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "way 6 not found" in err and err.count("\n") == 1
    assert main(["track", "info", "nonexistent_track"]) == 2


def test_module_subprocess(tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(PKG) + os.pathsep + env.get("PYTHONPATH", "")
    r = subprocess.run([sys.executable, "-m", "bike_model.cli", "model", "closed-loop",
                        "--speed-kmh", "20", "--json"], capture_output=True, text=True,
                       env=env, timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["stable"] is True
    bad = tmp_path / "bad.csv"
    bad.write_text("1,1\n")
    r = subprocess.run([sys.executable, "-m", "bike_model.cli", "track", "info", str(bad)],
                       capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 2
    assert r.stderr.startswith("error: ") and r.stderr.count("\n") == 1
