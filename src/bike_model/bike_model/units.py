"""Unit conversions. SI and radians everywhere; km/h only at the CLI edge."""

import math

__all__ = ["kmh_to_ms", "ms_to_kmh", "deg", "rad"]


def kmh_to_ms(v_kmh):
    """Convert km/h to m/s (``v / 3.6``)."""
    return float(v_kmh) / 3.6


def ms_to_kmh(v):
    """Convert m/s to km/h (``v * 3.6``)."""
    return float(v) * 3.6


def deg(x):
    """Radians to degrees (``math.degrees``); scalars only, use ``numpy.degrees`` for arrays."""
    return math.degrees(x)


def rad(x):
    """Degrees to radians (``math.radians``); scalars only, use ``numpy.radians`` for arrays."""
    return math.radians(x)
