"""The project's DDS and workspace environment, applied from Python (no rclpy import).

``scripts/env.sh`` sets the same variables for shells. Tests and the ``bike run`` orchestrator
use :func:`node_env` to start node processes with the loopback-only Fast DDS profile and a
domain id of their own, so that parallel or leftover processes never cross-talk.
"""

from __future__ import annotations

import os
import random
from pathlib import Path

#: Fast DDS computes ports as 7400 + 250 * domain + ...; domains above 232 overflow 65535.
MAX_DOMAIN_ID = 232


def repo_root() -> Path:
    """The repository root: ``$BIKE_ROOT`` if set, else found from this file's location."""
    env = os.environ.get("BIKE_ROOT")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "scripts" / "env.sh").is_file() and (parent / "ros2_ws").is_dir():
            return parent
    raise RuntimeError(f"cannot find the repository root above {here}; set BIKE_ROOT")


def shared_file(*parts: str) -> Path:
    """A file of the project's shared material, ``<repo root>/../shared/<parts>`` (a checkout
    sits next to ``shared/``); ``FileNotFoundError`` naming the path when it is not there."""
    path = repo_root().parent.joinpath("shared", *parts)
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing (expected next to the repository, in "
                                f"{repo_root().parent / 'shared'})")
    return path


def dds_profile() -> Path:
    """Path of the loopback-only Fast DDS profile."""
    return repo_root() / "config" / "fastdds_loopback.xml"


def install_dir() -> Path:
    """The colcon install space of the workspace."""
    return repo_root() / "ros2_ws" / "install"


_held_domains: dict[int, object] = {}


def pick_domain_id(rng: random.Random | None = None) -> int:
    """A domain id for one test or run, in [100, MAX_DOMAIN_ID], reserved machine-wide.

    Each id is reserved by an exclusive ``flock`` on ``$TMPDIR/bike-ros-domain-<id>.lock``
    held by this process until it exits (or :func:`release_domain_id`), so parallel test
    sessions and runs on one machine never share a domain. The interactive default of env.sh
    (42) is outside the range.
    """
    import fcntl
    import tempfile

    rng = rng or random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), "little"))
    ids = list(range(100, MAX_DOMAIN_ID + 1))
    rng.shuffle(ids)
    lock_dir = Path(tempfile.gettempdir())
    for domain in ids:
        if domain in _held_domains:
            continue
        fh = open(lock_dir / f"bike-ros-domain-{domain}.lock", "a")  # noqa: SIM115 - held
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        _held_domains[domain] = fh
        return domain
    raise RuntimeError("no free ROS_DOMAIN_ID in 100..232: too many runs on this machine")


def release_domain_id(domain: int) -> None:
    """Give a reserved domain id back (it is released at process exit anyway)."""
    fh = _held_domains.pop(domain, None)
    if fh is not None:
        fh.close()


def dds_env(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment with the project's DDS rules for a process on ``domain_id``.

    Parameters
    ----------
    domain_id : int
        ROS_DOMAIN_ID, 0..MAX_DOMAIN_ID.
    base : dict, optional
        Environment to start from (default: ``os.environ``).
    """
    if not 0 <= int(domain_id) <= MAX_DOMAIN_ID:
        raise ValueError(f"ROS_DOMAIN_ID {domain_id} outside 0..{MAX_DOMAIN_ID}")
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(dds_profile())
    # With the profile in force, this variable makes rmw_fastrtps open sockets on other
    # interfaces (measured): keep it unset.
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.setdefault("PYTHONUNBUFFERED", "1")
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    return env


def executable(package: str, name: str) -> Path:
    """Where ``ros2 run package name`` finds a node: ``install/<pkg>/lib/<pkg>/<exe>``."""
    return install_dir() / package / "lib" / package / name
