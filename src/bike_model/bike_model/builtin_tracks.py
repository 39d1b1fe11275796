"""The built-in tracks: the closed go-kart circuit and the open short track with an S-curve."""

from __future__ import annotations

import math

from bike_model.track_builder import TrackBuilder
from bike_model.trajectory import Trajectory


def gokart_track(ds=0.1) -> Trajectory:
    """Built-in go-kart circuit sampled every ~``ds`` m (see :func:`gokart_builder`)."""
    return gokart_builder().build(ds, closed=True, name="gokart")


def gokart_builder() -> TrackBuilder:
    """Primitives of the built-in closed go-kart circuit (~754 m, counter-clockwise),
    starting at the origin heading east on the 275 m main straight.

    Layout: main straight (L1) - wide left 90 deg R 20 - straight (Lv) - wide left 90 deg R 20 -
    50 m - left hairpin 180 deg R 7 - 30 m - right hairpin 180 deg R 7 - 200 m back straight -
    left 20 deg R 40 - 30 m - right 20 deg R 40 - left hairpin 180 deg R 6 back to the start.
    ``L1`` and ``Lv`` are solved so that the circuit closes exactly.
    """
    d20 = math.radians(20.0)

    def make(L1, Lv):
        tb = TrackBuilder()
        tb.straight(L1).arc(20.0, math.pi / 2).straight(Lv).arc(20.0, math.pi / 2)
        tb.straight(50.0).arc(7.0, math.pi).straight(30.0).arc(7.0, -math.pi)
        tb.straight(200.0).arc(40.0, d20).straight(30.0).arc(40.0, -d20)
        tb.arc(6.0, math.pi)
        return tb

    # the end position is affine in (L1, Lv): L1 moves it along +x, Lv along +y
    x0, y0, _ = make(0.0, 0.0).end_pose()
    return make(-x0, -y0)


def short_track(ds=0.1) -> Trajectory:
    """Built-in open short track (~154 m) with a narrow S-curve.

    30 m - left 60 deg R 12 - 15 m - S-curve: left 90 deg R 5.5 then right 90 deg R 5.5 back to
    back - 15 m - right 90 deg R 10 - 20 m - left 60 deg R 8 - 20 m. At 20 km/h the S-curve
    needs ``atan(v^2 / (g R)) = 29.7 deg`` of lean, just inside the MPC's pi/6 limit.
    """
    tb = TrackBuilder()
    tb.straight(30.0).arc(12.0, math.pi / 3).straight(15.0)
    tb.arc(5.5, math.pi / 2).arc(5.5, -math.pi / 2)
    tb.straight(15.0).arc(10.0, -math.pi / 2).straight(20.0).arc(8.0, math.pi / 3)
    tb.straight(20.0)
    return tb.build(ds, closed=False, name="short")


def tuning_track(ds=0.1) -> Trajectory:
    """Built-in open tuning track (~170 m): for tuning controllers only, never for evaluating
    them (evaluation rides ``short`` and ``gokart``; docs/improvements.md).

    25 m - right 75 deg R 9 - 20 m - S-curve: right 90 deg R 6 then left 90 deg R 6 back to
    back - 20 m - left 120 deg R 11 - 15 m - right 45 deg R 15 - 25 m: curves of the radii the
    evaluation tracks have (5.5-20 m), in other orders, directions and lengths.
    """
    tb = TrackBuilder()
    tb.straight(25.0).arc(9.0, -math.radians(75)).straight(20.0)
    tb.arc(6.0, -math.pi / 2).arc(6.0, math.pi / 2)
    tb.straight(20.0).arc(11.0, math.radians(120)).straight(15.0)
    tb.arc(15.0, -math.pi / 4).straight(25.0)
    return tb.build(ds, closed=False, name="tuning")


BUILTIN_TRACKS = {"gokart": gokart_track, "short": short_track, "tuning": tuning_track}
