"""Tracks of a campaign: built-in names, track files, and generated S-curves and hairpins.

A track of a case is a plain mapping (it travels to the workers):

* ``{"kind": "named", "name": "short"}`` (a built-in) or ``{"kind": "file", "path": ...}``;
* ``{"kind": "s_curve", "radius_m": R, "straight_m": L, "exit_m": E, "angle_deg": A}``:
  ``L`` m straight, a left arc of radius ``R`` through ``A`` degrees, a right arc of the same
  radius and angle back to back, ``E`` m straight;
* ``{"kind": "hairpin", "radius_m": R, "straight_m": L, "exit_m": E}``: ``L`` m straight,
  a left 180 degree arc of radius ``R``, ``E`` m straight.
"""

from __future__ import annotations

import math

from . import simapi

GENERATED = {
    "s_curve": {"radius_m": None, "straight_m": 15.0, "exit_m": 10.0, "angle_deg": 90.0},
    "hairpin": {"radius_m": None, "straight_m": 15.0, "exit_m": 10.0},
}


def label(track: dict) -> str:
    """A short name of the track for tables and figures."""
    kind = track["kind"]
    if kind == "named":
        return track["name"]
    if kind == "file":
        return track["path"]
    extra = "".join(f"_{k[0]}{track[k]:g}" for k in sorted(GENERATED[kind])
                    if k != "radius_m" and track[k] != GENERATED[kind][k])
    return f"{kind}_r{track['radius_m']:g}{extra}"


def build(track: dict):
    """The :class:`Trajectory` of a track mapping (raises TrackError / ValueError)."""
    kind = track["kind"]
    if kind == "named":
        return simapi.load_track(track["name"])
    if kind == "file":
        return simapi.load_track(track["path"])
    tb = simapi.TrackBuilder()
    r = float(track["radius_m"])
    tb.straight(float(track["straight_m"]))
    if kind == "s_curve":
        ang = math.radians(float(track["angle_deg"]))
        tb.arc(r, ang).arc(r, -ang)
    else:
        tb.arc(r, math.pi)
    tb.straight(float(track["exit_m"]))
    return tb.build(0.1, closed=False, name=label(track))


def radius(track: dict, traj) -> float:
    """The curve radius of a generated track, else the track's smallest radius."""
    if track["kind"] in GENERATED:
        return float(track["radius_m"])
    return float(traj.min_radius())
