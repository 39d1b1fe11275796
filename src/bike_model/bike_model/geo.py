"""Geodetic <-> local ENU conversion about a datum (WGS-84, via pymap3d).

``map`` is an ENU frame (x east, y north, z up) with its origin at the datum (REP-103).
A datum is ``(lat_deg, lon_deg, alt_m)``.
"""

from __future__ import annotations

__all__ = ["DEFAULT_DATUM", "geodetic_to_enu", "enu_to_geodetic"]

#: The paper's go-kart track area (footnote 3: openstreetmap.org/#map=18/59.47979/17.82856).
DEFAULT_DATUM = (59.47979, 17.82856, 0.0)


def geodetic_to_enu(lat, lon, alt, datum=DEFAULT_DATUM):
    """WGS-84 geodetic (deg, deg, m) to ENU metres about ``datum``; arrays broadcast.

    Returns ``(e, n, u)``.
    """
    import pymap3d

    lat0, lon0, alt0 = (float(x) for x in datum)
    return pymap3d.geodetic2enu(lat, lon, alt, lat0, lon0, alt0)


def enu_to_geodetic(e, n, u, datum=DEFAULT_DATUM):
    """ENU metres about ``datum`` to WGS-84 geodetic ``(lat_deg, lon_deg, alt_m)``."""
    import pymap3d

    lat0, lon0, alt0 = (float(x) for x in datum)
    return pymap3d.enu2geodetic(e, n, u, lat0, lon0, alt0)
