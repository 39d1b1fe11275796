"""Track files: reading and writing, by extension.

``.csv`` (x, y in metres, optional header, ``# datum: lat lon alt`` comment), ``.geojson``/
``.json`` (LineString / MultiLineString, the longest), ``.gpx`` (track points, else route
points), ``.osm`` (OpenStreetMap XML: way ``--way ID`` or the longest way). Geodetic inputs are
converted to local ENU about a datum with pymap3d (default: the first point, altitude 0). A
path whose first and last points coincide (an OSM way whose first and last node are the same)
is closed. :func:`save_csv` writes the ``.csv`` form back.
"""

from __future__ import annotations

import json
import os

import numpy as np

from bike_model.trajectory import TrackError, Trajectory


def _ext(path) -> str:
    return os.path.splitext(str(path))[1].lower()


def _read_text(path) -> str:
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read()
    except OSError as exc:
        raise TrackError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise TrackError(f"{path}: not a text file") from None


def _read_csv(path):
    text = _read_text(path)
    datum = None
    rows = []
    header = None
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            body = line[1:].strip()
            if body.lower().startswith("datum"):
                try:
                    vals = [float(v) for v in body.split(":", 1)[1].replace(",", " ").split()]
                    datum = (vals[0], vals[1], vals[2] if len(vals) > 2 else 0.0)
                except (IndexError, ValueError):
                    raise TrackError(f"{path}:{lineno}: bad datum comment") from None
            continue
        cells = [c.strip() for c in line.replace(";", ",").split(",")]
        if header is None and not rows:
            try:
                [float(c) for c in cells[:2]]
            except ValueError:
                header = [c.lower() for c in cells]
                if "x" not in header or "y" not in header:
                    raise TrackError(f"{path}: CSV header must name columns x and y") from None
                continue
        ix, iy = (header.index("x"), header.index("y")) if header else (0, 1)
        try:
            rows.append((float(cells[ix]), float(cells[iy])))
        except (IndexError, ValueError):
            raise TrackError(f"{path}:{lineno}: expected numbers x, y, got {line[:40]!r}") from None
    if not rows:
        raise TrackError(f"{path}: no points")
    return np.array(rows), datum


def _geo_to_xy(latlon, datum, path):
    """(N, 2|3) lat, lon[, alt] -> (N, 2) ENU about ``datum`` (default first point, alt 0)."""
    from .geo import geodetic_to_enu

    ll = np.asarray(latlon, dtype=float)
    if ll.size == 0:
        raise TrackError(f"{path}: no points")
    if not np.all(np.isfinite(ll[:, :2])):
        raise TrackError(f"{path}: a coordinate is not finite (NaN or inf)")
    if np.any(np.abs(ll[:, 0]) > 90) or np.any(np.abs(ll[:, 1]) > 180):
        raise TrackError(f"{path}: latitude/longitude out of range")
    if datum is None:
        datum = (float(ll[0, 0]), float(ll[0, 1]), 0.0)
    e, n, _ = geodetic_to_enu(ll[:, 0], ll[:, 1], np.zeros(len(ll)), datum)
    return np.column_stack([e, n]), tuple(datum)


def _polyline_len_geo(ll):
    # rough metric length for choosing the longest way (equirectangular, only for ranking)
    if len(ll) < 2:
        return 0.0
    lat = np.radians(ll[:, 0])
    lon = np.radians(ll[:, 1])
    dx = np.diff(lon) * np.cos(0.5 * (lat[1:] + lat[:-1]))
    dy = np.diff(lat)
    return float(np.hypot(dx, dy).sum())


def _read_geojson(path):
    text = _read_text(path)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise TrackError(f"{path}: not valid JSON/GeoJSON: {exc.msg} (line {exc.lineno})") from None
    lines = []

    def walk(obj):
        if isinstance(obj, dict):
            typ = obj.get("type")
            if typ == "FeatureCollection":
                for f in obj.get("features") or []:
                    walk(f)
            elif typ == "Feature":
                walk(obj.get("geometry"))
            elif typ == "GeometryCollection":
                for g in obj.get("geometries") or []:
                    walk(g)
            elif typ == "LineString":
                lines.append(obj.get("coordinates") or [])
            elif typ == "MultiLineString":
                lines.extend(obj.get("coordinates") or [])

    walk(doc)
    if not lines:
        raise TrackError(f"{path}: no GeoJSON LineString found")
    parsed = []
    for coords in lines:
        try:
            arr = np.array([[float(c[1]), float(c[0])] for c in coords], dtype=float)
        except (TypeError, ValueError, IndexError):
            raise TrackError(f"{path}: bad LineString coordinates") from None
        parsed.append(arr.reshape(-1, 2))
    best = max(parsed, key=_polyline_len_geo)
    if len(best) == 0:
        raise TrackError(f"{path}: LineString has no points")
    return best


def _parse_xml(path):
    import xml.etree.ElementTree as ET

    text = _read_text(path)
    try:
        return ET.fromstring(text)
    except ET.ParseError as exc:
        raise TrackError(f"{path}: not valid XML: {exc}") from None


def _local(tag):
    return tag.rsplit("}", 1)[-1]


def _latlon(el, path):
    try:
        return float(el.attrib["lat"]), float(el.attrib["lon"])
    except (KeyError, ValueError):
        raise TrackError(f"{path}: point without numeric lat/lon") from None


def _read_gpx(path):
    root = _parse_xml(path)
    if _local(root.tag) != "gpx":
        raise TrackError(f"{path}: not a GPX file (root element <{_local(root.tag)}>)")
    pts = [_latlon(el, path) for el in root.iter() if _local(el.tag) == "trkpt"]
    if not pts:
        pts = [_latlon(el, path) for el in root.iter() if _local(el.tag) == "rtept"]
    if not pts:
        raise TrackError(f"{path}: GPX has no track or route points")
    return np.array(pts)


def _read_osm(path, way=None):
    root = _parse_xml(path)
    if _local(root.tag) != "osm":
        raise TrackError(f"{path}: not an OpenStreetMap XML file (root <{_local(root.tag)}>)")
    nodes = {}
    for el in root.iter("node"):
        if "id" in el.attrib and "lat" in el.attrib:
            nodes[el.attrib["id"]] = _latlon(el, path)
    ways = {}
    for el in root.iter("way"):
        ways[el.attrib.get("id", "")] = [nd.attrib.get("ref") for nd in el.iter("nd")]
    if not ways:
        raise TrackError(f"{path}: OSM file has no ways")

    def coords(wid):
        refs = ways[wid]
        missing = [r for r in refs if r not in nodes]
        if missing:
            raise TrackError(f"{path}: way {wid} references missing node {missing[0]}")
        return np.array([nodes[r] for r in refs]).reshape(-1, 2)

    if way is not None:
        wid = str(way)
        if wid not in ways:
            raise TrackError(f"{path}: way {wid} not found (file has {len(ways)} ways)")
        return coords(wid)
    best, best_len = None, -1.0
    for wid in ways:
        refs = ways[wid]
        if not refs or any(r not in nodes for r in refs):
            continue
        c = coords(wid)
        ln = _polyline_len_geo(c)
        if ln > best_len:
            best, best_len = c, ln
    if best is None:
        raise TrackError(f"{path}: no way with complete node coordinates")
    return best


def read_geodetic(path, way=None):
    """Raw ``(N, 2)`` lat/lon points of a GeoJSON, GPX or OSM file (no resampling)."""
    ext = _ext(path)
    if ext in (".geojson", ".json"):
        return _read_geojson(path)
    if ext == ".gpx":
        return _read_gpx(path)
    if ext == ".osm":
        return _read_osm(path, way)
    raise TrackError(f"{path}: unknown geodetic track format {ext!r}")


def load_track_file(path, way=None, datum=None, ds=0.1) -> Trajectory:
    """A track file (by extension) resampled every ``ds`` m; ``way``: OSM way id (default:
    the longest way); ``datum``: ENU origin of geodetic files (default: their first point at
    altitude 0). ``TrackError`` for a directory, an unknown extension or bad content."""
    key = str(path)
    if os.path.isdir(key):
        raise TrackError(f"{key}: is a directory, not a track file")
    ext = _ext(key)
    base = os.path.splitext(os.path.basename(key))[0]
    if way is not None and ext != ".osm":
        raise TrackError(f"{key}: --way only applies to .osm files")
    if ext == ".csv":
        xy, file_datum = _read_csv(key)
        return _from_points_checked(xy, key, base, file_datum, ds)
    if ext in (".geojson", ".json", ".gpx", ".osm"):
        ll = read_geodetic(key, way)
        xy, used = _geo_to_xy(ll, datum, key)
        return _from_points_checked(xy, key, base, used, ds)
    raise TrackError(f"{key}: unknown track format {ext or '(no extension)'!r} "
                     "(use .csv, .geojson, .json, .gpx or .osm)")


def _from_points_checked(xy, path, name, datum, ds):
    try:
        return Trajectory.from_points(xy, ds=ds, name=name, datum=datum)
    except TrackError as exc:
        raise TrackError(f"{path}: {exc}") from None


def save_csv(traj: Trajectory, path) -> None:
    """Write ``x,y`` (metres, header line). Closed paths repeat the first point at the end
    (so they load back as closed); a geodetic datum is kept as ``# datum: lat lon alt``."""
    xy = np.vstack([traj.xy, traj.xy[:1]]) if traj.closed else traj.xy
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(f"# track: {traj.name or 'unnamed'}, {'closed' if traj.closed else 'open'}, "
                 f"length {traj.length:.3f} m\n")
        if traj.datum is not None:
            fh.write("# datum: {:.9f} {:.9f} {:.3f}\n".format(*traj.datum))
        fh.write("x,y\n")
        for x, y in xy:
            fh.write(f"{x:.6f},{y:.6f}\n")
