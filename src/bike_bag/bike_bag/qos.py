"""Offered QoS profiles as rosbag2 channel metadata, and the subscription QoS to record with.

No rclpy import: a profile is a plain dict with the keys rosbag2 writes to the MCAP channel
metadata ``offered_qos_profiles`` (a YAML list, one entry per publisher)::

    - history: keep_last
      depth: 1
      reliability: reliable
      durability: transient_local
      deadline: {sec: 2147483647, nsec: 4294967295}
      lifespan: {sec: 2147483647, nsec: 4294967295}
      liveliness: automatic
      liveliness_lease_duration: {sec: 2147483647, nsec: 4294967295}
      avoid_ros_namespace_conventions: false

Policies are written as strings (rosbag2 since Iron); the reader also takes the integer enum
values older rosbag2 wrote. Infinite durations are rosbag2's ``{sec: 2147483647, nsec:
4294967295}``. The node converts rclpy ``QoSProfile`` objects to and from these dicts.
"""

from __future__ import annotations

from collections.abc import Sequence

import yaml

METADATA_KEY = "offered_qos_profiles"

#: rmw enum values (rmw/types.h) <-> rosbag2 strings.
HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown",
               4: "best_available"}
DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown",
              4: "best_available"}
LIVELINESS = {0: "system_default", 1: "automatic", 3: "manual_by_topic", 4: "unknown",
              5: "best_available"}

INFINITE_SEC = 2147483647
INFINITE_NSEC = 4294967295
INFINITE = {"sec": INFINITE_SEC, "nsec": INFINITE_NSEC}
_POLICIES = {"history": HISTORY, "reliability": RELIABILITY, "durability": DURABILITY,
             "liveliness": LIVELINESS}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")


def duration_to_yaml(nanoseconds: int | None) -> dict:
    """Nanoseconds (None or >= the rmw infinite value: infinite) -> ``{sec, nsec}``."""
    if nanoseconds is None or nanoseconds <= 0 or nanoseconds >= 0x7FFFFFFFFFFFFFFF:
        # 0 is "default" in rmw; rosbag2 writes the defaults of the profiles as infinite too
        return dict(INFINITE)
    sec, nsec = divmod(int(nanoseconds), 1_000_000_000)
    if sec >= INFINITE_SEC:
        return dict(INFINITE)
    return {"sec": sec, "nsec": nsec}


def duration_from_yaml(value) -> int | None:
    """``{sec, nsec}`` -> nanoseconds, None when infinite or missing."""
    if not isinstance(value, dict):
        return None
    sec, nsec = int(value.get("sec", 0)), int(value.get("nsec", 0))
    if sec >= INFINITE_SEC or (sec == 0 and nsec == 0):
        return None
    return sec * 1_000_000_000 + nsec


def _policy_name(kind: str, value) -> str:
    table = _POLICIES[kind]
    if isinstance(value, str):
        name = value.strip().lower()
        if name not in table.values():
            raise ValueError(f"unknown {kind} policy {value!r}")
        return name
    try:
        return table[int(value)]
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"unknown {kind} policy {value!r}") from exc


def normalise(profile: dict) -> dict:
    """A complete profile dict with string policies and ``{sec, nsec}`` durations."""
    out = {
        "history": _policy_name("history", profile.get("history", "keep_last")),
        "depth": int(profile.get("depth", 0)),
        "reliability": _policy_name("reliability", profile.get("reliability", "reliable")),
        "durability": _policy_name("durability", profile.get("durability", "volatile")),
    }
    for key in _DURATIONS:
        v = profile.get(key)
        out[key] = duration_to_yaml(v) if (v is None or isinstance(v, int)) else (
            duration_to_yaml(duration_from_yaml(v)))
    out["liveliness"] = _policy_name("liveliness", profile.get("liveliness", "automatic"))
    # rearrange to rosbag2's key order
    ordered = {k: out[k] for k in ("history", "depth", "reliability", "durability", "deadline",
                                   "lifespan", "liveliness", "liveliness_lease_duration")}
    ordered["avoid_ros_namespace_conventions"] = bool(
        profile.get("avoid_ros_namespace_conventions", False))
    return ordered


def profiles_to_yaml(profiles: Sequence[dict]) -> str:
    """The ``offered_qos_profiles`` metadata value for a list of publisher profiles."""
    if not profiles:
        return ""
    return yaml.safe_dump([normalise(p) for p in profiles], sort_keys=False,
                          default_flow_style=False)


def profiles_from_yaml(text: str) -> list[dict]:
    """Parse ``offered_qos_profiles`` metadata (strings or rmw integers) into normalised dicts."""
    if not text or not text.strip():
        return []
    data = yaml.safe_load(text)
    if data is None:
        return []
    if isinstance(data, dict):
        data = [data]
    if not isinstance(data, list):
        raise ValueError("offered_qos_profiles is not a YAML list")
    return [normalise(p) for p in data if isinstance(p, dict)]


def subscription_policies(offered: Sequence[dict]) -> tuple[str, str]:
    """(reliability, durability) a recorder subscribes with to receive from every publisher.

    rosbag2's rule: reliable only if every publisher is reliable (a reliable reader does not
    match a best-effort writer), transient local only if every publisher is transient local
    (then the latched samples are received on joining); otherwise best effort / volatile.
    With no publishers known: reliable, volatile.
    """
    offered = [normalise(p) for p in offered]
    if not offered:
        return "reliable", "volatile"
    rel = "reliable" if all(p["reliability"] == "reliable" for p in offered) else "best_effort"
    dur = ("transient_local" if all(p["durability"] == "transient_local" for p in offered)
           else "volatile")
    return rel, dur


def live_view_policies(offered: Sequence[dict]) -> tuple[str, str]:
    """(reliability, durability) of the live view's subscriptions: best effort, so a viewer
    never makes a writer of the control chain wait for acknowledgements, except on latched
    topics (every publisher transient local), which are read reliable and transient local (as
    the recorder does) so a late viewer gets the last sample."""
    rel, dur = subscription_policies(offered)
    if dur == "transient_local" and offered:
        return rel, dur
    return "best_effort", "volatile"


def compatible(offered: dict, reliability: str, durability: str) -> bool:
    """Whether a subscription with these policies matches a publisher offering ``offered``."""
    p = normalise(offered)
    if reliability == "reliable" and p["reliability"] == "best_effort":
        return False
    return not (durability == "transient_local" and p["durability"] == "volatile")


def replay_profile(offered: Sequence[dict], min_depth: int = 100) -> dict:
    """The publisher profile a replayer uses for a recorded topic.

    Reliability and durability of the recorded publishers (if they differ: the more permissive
    best effort / volatile). A latched (transient local) topic keeps the recorded depth, so a
    late subscriber receives what the original publisher kept; a volatile one gets at least
    ``min_depth`` so that bursts at a high replay rate are not overwritten in the history.
    """
    offered = [normalise(p) for p in offered]
    rel, dur = subscription_policies(offered) if offered else ("reliable", "volatile")
    depth = max((p["depth"] for p in offered), default=10) or 10
    if dur != "transient_local":
        depth = max(depth, min_depth)
    return {"history": "keep_last", "depth": depth, "reliability": rel, "durability": dur}
