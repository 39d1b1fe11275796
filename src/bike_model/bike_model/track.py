"""A track by name or path: the built-in tracks (:mod:`bike_model.builtin_tracks`) or a track
file (:mod:`bike_model.track_files`), as a :class:`bike_model.trajectory.Trajectory`."""

from __future__ import annotations

import os

from bike_model.builtin_tracks import BUILTIN_TRACKS
from bike_model.track_files import load_track_file
from bike_model.trajectory import TrackError, Trajectory

__all__ = ["TrackError", "load_track"]


def load_track(name_or_path, way=None, datum=None, ds=0.1) -> Trajectory:
    """Load a built-in track (``gokart``, ``short``) or a track file (by extension).

    Parameters
    ----------
    name_or_path : str or path
    way : int or str, optional
        OSM way id (default: the longest way).
    datum : (lat, lon, alt), optional
        ENU origin for geodetic files (default: their first point at altitude 0).
    ds : float
        Resampling step, m.

    Raises
    ------
    TrackError
        Unknown name, missing file, unknown extension, or bad content.
    """
    key = str(name_or_path)
    if key in BUILTIN_TRACKS and not os.path.exists(key):
        return BUILTIN_TRACKS[key](ds)
    if not os.path.exists(key):
        names = ", ".join(sorted(BUILTIN_TRACKS))
        raise TrackError(f"unknown track {key!r}: not a built-in ({names}) and no such file")
    return load_track_file(key, way=way, datum=datum, ds=ds)
