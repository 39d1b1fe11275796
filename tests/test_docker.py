"""The Dockerfile cannot be built here (no Docker engine): check what can be checked."""

import re
import shlex
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCKERFILE = ROOT / "docker" / "Dockerfile"


def _instructions():
    text = DOCKERFILE.read_text().replace("\\\n", " ")
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            yield word.upper(), rest.strip()


def _workspace_packages() -> set[str]:
    pkgs = set()
    for base in ("src", "hardware", "bringup"):
        for xml in (ROOT / base).glob("*/package.xml"):
            m = re.search(r"<name>\s*([\w-]+)\s*</name>", xml.read_text())
            assert m, f"{xml} has no <name>"
            pkgs.add(m.group(1))
    return pkgs


def test_from_ros_jazzy_base():
    first = next(_instructions())
    assert first == ("FROM", "ros:jazzy-ros-base")


def test_every_copied_path_exists():
    copies = [rest for word, rest in _instructions() if word == "COPY"]
    assert copies, "the Dockerfile copies nothing"
    for rest in copies:
        args = [a for a in shlex.split(rest) if not a.startswith("--")]
        for src in args[:-1]:
            assert (ROOT / src).exists(), f"Dockerfile copies {src}, which does not exist"


def test_builds_the_same_package_set_as_the_workspace():
    args = dict(rest.split("=", 1) for word, rest in _instructions() if word == "ARG")
    listed = set(args["BIKE_PACKAGES"].strip('"').split())
    assert listed == _workspace_packages()
    assert "colcon_defaults.yaml" in DOCKERFILE.read_text()


def test_installs_the_pinned_python_requirements():
    runs = " ".join(rest for word, rest in _instructions() if word == "RUN")
    assert "-r requirements/python.txt" in runs and "-c requirements/constraints.txt" in runs


def test_entrypoint_sources_env():
    assert "scripts/env.sh" in (ROOT / "docker" / "entrypoint.sh").read_text()


def test_colcon_runs_under_the_venv_interpreter():
    """The entry points' shebang is then the venv's python, which sees /opt/ros/jazzy
    (--system-site-packages) and the venv (scripts/venv_colcon.py; tests/test_entry_points.py
    runs the same split here)."""
    runs = [rest for word, rest in _instructions() if word == "RUN"]
    venv = next(r for r in runs if "python3 -m venv" in r)
    assert "--system-site-packages" in venv and ".venv/bin/pip install" in venv
    build = next(r for r in runs if "venv_colcon.py build" in r)
    assert "/opt/bike/.venv/bin/python /opt/bike/scripts/venv_colcon.py build" in build
    assert not re.search(r"(^|&&)\s*colcon\b", build), "plain colcon writes /usr/bin/python3"
    assert (ROOT / "scripts" / "venv_colcon.py").is_file()


TEST_TOOLS = ("pytest", "hypothesis", "ruff", "dynamicisttoolkit")


def test_no_test_tools_in_the_runtime_image():
    runs = " ".join(rest for word, rest in _instructions() if word == "RUN")
    assert "requirements/dev.txt" not in runs
    runtime = [ln.split("==")[0].strip().lower() for ln in
               (ROOT / "requirements" / "python.txt").read_text().splitlines()
               if ln.strip() and not ln.startswith("#")]
    assert runtime and not [r for r in runtime if r.startswith(TEST_TOOLS)], runtime
    dev = (ROOT / "requirements" / "dev.txt").read_text()
    assert all(t in dev for t in TEST_TOOLS)


def test_dockerignore_keeps_local_state_out_of_the_context():
    ignored = {ln.strip().rstrip("/") for ln in
               (ROOT / ".dockerignore").read_text().splitlines()
               if ln.strip() and not ln.startswith("#")}
    assert {".git", ".venv", "ros2_ws/build", "ros2_ws/install", "ros2_ws/log",
            "runs"} <= ignored
    copied = [shlex.split(rest)[0] for word, rest in _instructions() if word == "COPY"]
    for src in copied:
        assert src.rstrip("/") not in ignored, f"{src} is copied but ignored"
