"""Readers of track files (see ``olap.track``): the racetrack-database CSV and a GeoJSON line
(a LineString, or a Polygon's outer ring)."""
from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from ..errors import OlapWarning, TrackError
from ..util import fileio


EARTH_RADIUS = 6371008.8  # m, mean radius (IUGG)


CSV_COLUMNS = ("x_m", "y_m", "w_tr_right_m", "w_tr_left_m")
CSV_OPTIONAL = ("z_m", "banking_deg")  # elevation [m]; banking [deg], > 0 left edge up


def read_csv(path: Path) -> dict:
    """Columns of a racetrack-database CSV by name; errors name the file and row."""
    lines = fileio.read_text(path, TrackError).splitlines()
    header = None
    rows = []
    for lineno, line in enumerate(lines, 1):
        text = line.strip()
        if not text:
            continue
        if text.startswith("#"):
            if header is None and not rows:
                header = [c.strip() for c in text.lstrip("#").split(",")]
            continue
        parts = [p.strip() for p in text.split(",")]
        if header is None and not rows and not _is_float(parts[0]):
            header = parts  # a header without '#'
            continue
        rows.append((lineno, parts))
    if header is None:
        header = list(CSV_COLUMNS) + (["z_m"] if rows and len(rows[0][1]) == 5 else [])
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise TrackError(f"{path}: missing column(s) {', '.join(missing)}; expected header "
                         f"'# x_m,y_m,w_tr_right_m,w_tr_left_m' (optional z_m, banking_deg)")
    unknown = [c for c in header if c not in CSV_COLUMNS + CSV_OPTIONAL]
    if unknown:
        raise TrackError(f"{path}: unknown column(s) {', '.join(unknown)}; allowed: "
                         f"{', '.join(CSV_COLUMNS + CSV_OPTIONAL)}")
    data = np.empty((len(rows), len(header)))
    for r, (lineno, parts) in enumerate(rows):
        if len(parts) != len(header):
            raise TrackError(f"{path}: line {lineno}: {len(parts)} values, expected "
                             f"{len(header)} ({','.join(header)})")
        for c, p in enumerate(parts):
            try:
                val = float(p)
            except ValueError:
                raise TrackError(f"{path}: line {lineno}, column {header[c]}: '{p}' is not a "
                                 f"number") from None
            if not math.isfinite(val):
                raise TrackError(f"{path}: line {lineno}, column {header[c]}: {p} is not "
                                 f"finite")
            data[r, c] = val
            if header[c] == "banking_deg" and not abs(val) <= 45.0:
                raise TrackError(f"{path}: line {lineno}, column banking_deg: {p} deg; "
                                 f"allowed: within +-45 deg")
    if len(rows) < 4:
        raise TrackError(f"{path}: {len(rows)} data rows; a track needs at least 4 points")
    for c, name in enumerate(header):
        if name.startswith("w_tr_"):
            bad = np.nonzero(data[:, c] <= 0)[0]
            if len(bad):
                raise TrackError(f"{path}: line {rows[bad[0]][0]}, column {name}: track width "
                                 f"<= 0 ({data[bad[0], c]:g} m); widths must be > 0 m")
    return {name: data[:, c] for c, name in enumerate(header)}


def _is_float(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def geojson_line(data, path):
    """The centre line of a GeoJSON document: (lon/lat coordinates (n, 2), properties).

    The first LineString (a bare geometry, a Feature, or the first such Feature of a
    FeatureCollection) is the centre line; a MultiLineString of one part counts as that part.
    Without one:

    * a MultiLineString of several parts is an error: olap cannot tell which part is the centre
      line, nor whether the parts join end to end (join them into one LineString);
    * a Polygon is taken as its outer ring with an ``OlapWarning``: closed circuit outlines are
      often saved as polygons (a closed ring), and that ring is then the centre line, so
      refusing it would only make the user convert the file; the warning says so, because a
      polygon may also be an area, and because the ring's order is the driving direction, which
      RFC 7946 writers may have turned counter-clockwise. A Polygon with holes is an error: it
      is an area (the track surface between an outer and an inner edge) whose outer ring is an
      edge, not the centre line."""
    found = {"line": [], "multi": [], "polygon": []}

    def collect(obj, props):
        t = obj.get("type") if isinstance(obj, dict) else None
        if t == "FeatureCollection":
            for f in obj.get("features") or []:
                collect(f, {})
        elif t == "Feature":
            collect(obj.get("geometry") or {}, obj.get("properties") or {})
        elif t == "LineString":
            found["line"].append((obj.get("coordinates"), props))
        elif t == "MultiLineString":
            parts = obj.get("coordinates") or []
            if isinstance(parts, list) and len(parts) == 1:
                found["line"].append((parts[0], props))
            else:
                found["multi"].append((parts, props))
        elif t == "Polygon":
            found["polygon"].append((obj.get("coordinates") or [None], props))

    collect(data, {})
    if found["line"]:
        coords, props = found["line"][0]
    elif found["multi"]:
        parts = found["multi"][0][0]
        raise TrackError(f"{path}: the centre line is a MultiLineString of "
                         f"{len(parts) if isinstance(parts, list) else 'no'} parts: which part "
                         f"is the centre line, and do they join end to end? allowed: one "
                         f"LineString (or a MultiLineString of one part); join the parts into "
                         f"one LineString")
    elif found["polygon"]:
        rings, props = found["polygon"][0]
        if isinstance(rings, list) and len(rings) > 1:
            raise TrackError(f"{path}: a Polygon with {len(rings) - 1} hole(s) is an area (the "
                             f"track surface between its outer and inner edges?), not a centre "
                             f"line; allowed: a LineString centre line, or a Polygon without "
                             f"holes whose ring is the centre line")
        coords = rings[0] if isinstance(rings, list) and rings else None
        warnings.warn(f"{path}: a Polygon, not a LineString: its outer ring is taken as the "
                      f"centre line (a closed loop, driven in the ring's order: check the "
                      f"direction, RFC 7946 writers make outer rings counter-clockwise); if it "
                      f"outlines an area (the track surface), give the centre line as a "
                      f"LineString instead", OlapWarning,
                      stacklevel=3)
    else:
        raise TrackError(f"{path}: no LineString found (need a LineString geometry, or a "
                         f"Feature/FeatureCollection with one; a Polygon's outer ring is also "
                         f"taken)")
    try:
        arr = np.asarray(coords, dtype=float)
    except (TypeError, ValueError):
        raise TrackError(f"{path}: LineString coordinates are not numbers") from None
    if arr.ndim != 2 or arr.shape[1] < 2:
        raise TrackError(f"{path}: LineString coordinates must be [lon, lat] pairs")
    if not np.all(np.isfinite(arr)):
        raise TrackError(f"{path}: LineString has non-finite coordinates")
    return arr[:, :2], props
