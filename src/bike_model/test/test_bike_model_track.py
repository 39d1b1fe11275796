import json
import math

import numpy as np
import pytest

from bike_model.builtin_tracks import gokart_builder, gokart_track, short_track
from bike_model.geo import enu_to_geodetic
from bike_model.track import load_track
from bike_model.track_builder import TrackBuilder
from bike_model.track_files import save_csv
from bike_model.trajectory import TrackError, Trajectory

DATUM = (59.47979, 17.82856, 0.0)


def circle(R=10.0, n=200):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([R * np.cos(th), R * np.sin(th)])


def test_from_points_circle_geometry():
    t = Trajectory.from_points(circle(10.0, 60), closed=True, ds=0.1)
    assert t.closed and t.length == pytest.approx(2 * math.pi * 10, rel=1e-4)
    np.testing.assert_allclose(t.kappa, 0.1, rtol=1e-3)
    assert t.min_radius() == pytest.approx(10.0, rel=1e-3)
    assert np.diff(t.s) == pytest.approx(t.ds_actual)
    assert t.ds_actual == pytest.approx(0.1, rel=0.01)
    assert np.all(np.diff(t.psi) > 0)  # unwrapped, CCW
    assert t.psi[-1] - t.psi[0] == pytest.approx(2 * math.pi - t.ds_actual / 10.0, abs=1e-3)


def test_from_points_straight_and_closure_detection():
    t = Trajectory.from_points([[0, 0], [10, 0]], ds=0.5)
    assert not t.closed and t.length == pytest.approx(10.0)
    assert len(t.s) == 21 and t.min_radius() == math.inf
    sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]], dtype=float)
    assert Trajectory.from_points(sq).closed


def test_nearest_signed_cross_track():
    t = Trajectory.from_points([[0, 0], [10, 0]], ds=0.1)
    i, s, d = t.nearest(3.05, 2.0)
    assert s == pytest.approx(3.05) and d == pytest.approx(2.0) and i in (30, 31)
    assert t.nearest(7.0, -1.5)[2] == pytest.approx(-1.5)


def test_reference_points_spacing():
    t = Trajectory.from_points([[0, 0], [100, 0]], ds=0.1)
    v, Ts = 14 / 3.6, 0.1
    ref = t.reference_points(v, Ts)
    assert ref.shape[1] == 3
    np.testing.assert_allclose(np.diff(ref[:, 1]), v * Ts, rtol=1e-9)
    assert len(ref) == int(100 // (v * Ts)) + 1
    np.testing.assert_allclose(ref[:, 0], 0.0)
    g = gokart_track()
    r2 = g.reference_points(5.0, 0.1, laps=2)
    assert len(r2) == pytest.approx(2 * g.length / 0.5, abs=1)
    # heading is continuous across the lap boundary (no 2 pi jumps)
    assert np.abs(np.diff(r2[:, 0])).max() <= 0.5 / 6.0 + 1e-6
    assert r2[-1, 0] - r2[0, 0] == pytest.approx(4 * math.pi, abs=0.1)


def test_gokart_builtin():
    g = gokart_track()
    assert g.closed and 600 <= g.length <= 1000
    # geometric closure of the primitives (exact end pose) and of the samples
    x, y, psi = gokart_builder().end_pose()
    assert (x, y, psi) == pytest.approx((0.0, 0.0, 2 * math.pi), abs=1e-9)
    assert np.hypot(*(g.xy[-1] - g.xy[0])) == pytest.approx(g.ds_actual, abs=1e-4)
    assert g.min_radius() == pytest.approx(6.0)
    radii = np.unique(np.round(1 / np.abs(g.kappa[g.kappa != 0]), 6))
    hairpins = [r for r in radii if 6 <= r <= 8]
    assert len(hairpins) >= 2
    wide = [r for r in radii if r >= 15]
    assert len(wide) >= 2
    assert np.all((radii <= 8) | (radii >= 15))
    # long straights: >= 150 m of zero curvature in one piece, twice
    zero = np.abs(g.kappa) < 1e-12
    runs, cur = [], 0
    for z in zero:
        cur = cur + 1 if z else 0
        runs.append(cur)
    assert max(runs) * g.ds_actual >= 250
    assert sum(1 for a, b in zip(runs[:-1], runs[1:], strict=False)
               if a * g.ds_actual >= 150 and b == 0) >= 2
    assert g.psi[-1] - g.psi[0] == pytest.approx(2 * math.pi - g.ds_actual / 6.0, abs=1e-6)


def test_gokart_does_not_self_intersect():
    g = gokart_track(ds=1.0)
    from scipy.spatial import cKDTree

    tree = cKDTree(g.xy)
    n = len(g.xy)
    for i, j in tree.query_pairs(5.0):
        gap = min(abs(i - j), n - abs(i - j))
        assert gap * g.ds_actual < 12.0  # only neighbours along the path are that close


def test_builder_closure_exact():
    tb = TrackBuilder().straight(10).arc(5, math.pi / 2).straight(10).arc(5, math.pi / 2)
    tb.straight(10).arc(5, math.pi / 2).straight(10).arc(5, math.pi / 2)
    x, y, psi = tb.end_pose()
    assert (x, y, psi) == pytest.approx((0.0, 0.0, 2 * math.pi), abs=1e-12)
    assert tb.length == pytest.approx(40 + 10 * math.pi)


def test_short_builtin():
    t = short_track()
    assert not t.closed and 100 <= t.length <= 200
    assert 5.0 <= t.min_radius() <= 6.0
    # S-curve: an arc of R 5-6 m immediately followed by the opposite one
    k = t.kappa
    tight = np.abs(k) >= 1 / 6.0
    idx = np.flatnonzero(tight)
    signs = np.sign(k[idx])
    flips = np.flatnonzero(np.diff(signs) != 0)
    assert len(flips) >= 1
    f = flips[0]
    assert idx[f + 1] - idx[f] == 1  # back to back
    v = 20 / 3.6
    lean = math.atan(v**2 / (9.82 * t.min_radius()))
    assert math.radians(25) < lean < math.pi / 6


def test_csv_roundtrip(tmp_path):
    g = gokart_track()
    f = tmp_path / "g.csv"
    save_csv(g, f)
    g2 = load_track(f)
    assert g2.closed
    assert g2.length == pytest.approx(g.length, rel=1e-4)
    assert g2.min_radius() == pytest.approx(6.0, rel=0.02)
    s = short_track()
    save_csv(s, tmp_path / "s.csv")
    s2 = load_track(tmp_path / "s.csv")
    assert not s2.closed and s2.length == pytest.approx(s.length, rel=1e-4)


def _geo_square(side=50.0, n_per_side=5):
    pts = []
    corners = [(0, 0), (side, 0), (side, side), (0, side)]
    for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
        for k in range(n_per_side):
            t = k / n_per_side
            pts.append((a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])))
    pts.append(pts[0])
    e, n = np.array(pts).T
    lat, lon, _ = enu_to_geodetic(e, n, np.zeros_like(e), DATUM)
    return lat, lon


def test_geojson_gpx_osm_import(tmp_path):
    lat, lon = _geo_square()
    gj = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "LineString",
                                         "coordinates": [[lo, la] for la, lo in
                                                         zip(lat, lon, strict=True)]}},
        {"type": "Feature", "geometry": {"type": "LineString",
                                         "coordinates": [[lon[0], lat[0]], [lon[1], lat[1]]]}},
    ]}
    (tmp_path / "t.geojson").write_text(json.dumps(gj))
    t = load_track(tmp_path / "t.geojson", datum=DATUM)
    assert t.closed and t.datum == DATUM
    # the interpolating spline rounds (and slightly overshoots) the 200 m square
    assert 190 < t.length < 205
    np.testing.assert_allclose(t.xy[0], [0.0, 0.0], atol=1e-6)

    trk = "".join(f'<trkpt lat="{la:.9f}" lon="{lo:.9f}"><ele>3</ele></trkpt>'
                  for la, lo in zip(lat[:6], lon[:6], strict=True))
    (tmp_path / "t.gpx").write_text(
        '<?xml version="1.0"?><gpx version="1.1" xmlns="http://www.topografix.com/GPX/1/1">'
        f"<trk><name>x</name><trkseg>{trk}</trkseg></trk></gpx>")
    t = load_track(tmp_path / "t.gpx", datum=DATUM)
    assert not t.closed and t.length == pytest.approx(50.0, rel=1e-3)

    nodes = "".join(f'<node id="{i + 1}" lat="{la:.9f}" lon="{lo:.9f}"/>'
                    for i, (la, lo) in enumerate(zip(lat[:-1], lon[:-1], strict=True)))
    refs = "".join(f'<nd ref="{i + 1}"/>' for i in range(len(lat) - 1)) + '<nd ref="1"/>'
    short_way = '<way id="7"><nd ref="1"/><nd ref="2"/></way>'
    osm = (f'<?xml version="1.0"?><osm version="0.6">{nodes}{short_way}'
           f'<way id="42">{refs}<tag k="highway" v="raceway"/></way></osm>')
    (tmp_path / "t.osm").write_text(osm)
    t = load_track(tmp_path / "t.osm")  # longest way, datum = its first node
    assert t.closed and 190 < t.length < 205
    t7 = load_track(tmp_path / "t.osm", way=7)
    assert not t7.closed and t7.length == pytest.approx(10.0, rel=1e-3)
    with pytest.raises(TrackError, match="way 99 not found"):
        load_track(tmp_path / "t.osm", way=99)


@pytest.mark.parametrize(
    "name, text, match",
    [
        ("empty.csv", "", "no points"),
        ("one.csv", "x,y\n1,2\n", "only one point"),
        ("nan.csv", "x,y\n1,2\nnan,3\n4,5\n", "not finite"),
        ("rep.csv", "1,2\n1,2\n1,2\n", "repeated points"),
        ("text.csv", "hello world\n", "header"),
        ("bad.geojson", "{not json", "not valid JSON"),
        ("noline.geojson", '{"type": "Point", "coordinates": [1, 2]}', "no GeoJSON LineString"),
        ("bad.gpx", "<gpx><trk></trk>", "not valid XML"),
        ("empty.gpx", "<gpx></gpx>", "no track or route points"),
        ("html.osm", "<html></html>", "not an OpenStreetMap"),
        ("t.kml", "<kml/>", "unknown track format"),
    ],
)
def test_bad_input_one_line_error(tmp_path, name, text, match):
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(TrackError, match=match) as ei:
        load_track(f)
    assert "\n" not in str(ei.value)


def test_unknown_name_and_from_points_errors():
    with pytest.raises(TrackError, match="not a built-in"):
        load_track("no_such_track")
    for bad in ([], [[1, 2]], [[0, 0], [math.nan, 1]], [[3, 3], [3, 3]]):
        with pytest.raises(TrackError):
            Trajectory.from_points(bad)
