"""Every console script the workspace installs (``install/<pkg>/lib/<pkg>/<exe>``, what
``ros2 run`` starts) runs under an interpreter that imports its module with every dependency.

Where ROS comes from apt, an apt colcon would write ``#!/usr/bin/python3``, which does not see
the venv's osqp, filterpy or mcap; ``make build`` and docker/Dockerfile run colcon under the
venv's interpreter (scripts/venv_colcon.py). This test reads each script's shebang and imports
the script's entry-point module with exactly that interpreter.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "ros2_ws" / "install"

pytestmark = pytest.mark.ros


def console_scripts() -> list[tuple[str, str, str]]:
    """``(package, executable, module)`` of every package's setup.py entry points."""
    out = []
    for setup in sorted([*ROOT.glob("src/*/setup.py"), *ROOT.glob("hardware/*/setup.py"),
                         *ROOT.glob("bringup/*/setup.py")]):
        tree = ast.parse(setup.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.keyword) and node.arg == "entry_points":
                scripts = ast.literal_eval(node.value).get("console_scripts", [])
                for item in scripts:
                    exe, _, target = (s.strip() for s in item.partition("="))
                    out.append((setup.parent.name, exe, target.split(":")[0]))
    return out


def test_the_setup_files_declare_the_graph_executables():
    found = {(p, e) for p, e, _ in console_scripts()}
    assert {("bike_mpc", "mpc_node"), ("bike_viz", "viz_node"), ("bike_bag", "recorder"),
            ("bike_estimation", "estimator_node")} <= found


def test_each_shebang_interpreter_imports_its_module():
    if not INSTALL.is_dir():
        pytest.fail("the workspace is not built: run `make setup`", pytrace=False)
    by_interpreter: dict[str, list[str]] = {}
    bad = []
    for pkg, exe, module in console_scripts():
        path = INSTALL / pkg / "lib" / pkg / exe
        if not (path.is_file() and os.access(path, os.X_OK)):
            bad.append(f"{pkg}/{exe}: not installed at {path}")
            continue
        first = path.read_text().splitlines()[0]
        assert first.startswith("#!"), f"{path}: no shebang"
        interp = first[2:].strip().split()[0]
        by_interpreter.setdefault(interp, []).append(module)
    assert not bad, "\n".join(bad)
    code = ("import importlib, json, sys\nbad = {}\nfor m in sys.argv[1:]:\n"
            "    try:\n        importlib.import_module(m)\n"
            "    except Exception as exc:\n        bad[m] = repr(exc)\nprint(json.dumps(bad))\n")
    for interp, modules in by_interpreter.items():
        assert Path(interp).is_file(), f"shebang interpreter {interp} does not exist"
        out = subprocess.run([interp, "-c", code, *sorted(set(modules))], capture_output=True,
                             text=True, timeout=120, env=dict(os.environ))
        assert out.returncode == 0, out.stderr
        failed = json.loads(out.stdout.strip().splitlines()[-1])
        assert not failed, f"{interp} cannot import: {failed}"
