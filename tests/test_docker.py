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
    for base in ("src", "hardware"):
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
