"""A track from a pair of KML edges (``Track.from_kml``): the left and the right edge of the
road, each a KML LineString of lon,lat[,alt] points in the driving direction, as fastest-lap
(juanmanzanero/fastest-lap, ``database/tracks/*/*_left.kml``, ``*_right.kml``) ships them,
traced on aerial images (2D: altitude 0, Google Earth's ``clampToGround``) or with the
altitude of an elevation model (3D: ``*_3d.kml``).

The steps (``edge_pairs``):

1. **Reading** (``read_kml``): the file's one LineString's ``<coordinates>``: tuples
   ``lon,lat[,alt]`` separated by white space (the KML standard), or a flat list of numbers
   separated by commas and/or white space read as lon, lat, alt triples, as fastest-lap's own
   reader does (its Catalunya and Laguna Seca files are written so). An edge whose altitudes
   are all 0 (or absent) is flat.
2. **Projection** (``wgs84_to_enu``): WGS84 to the local tangent plane at the left edge's first
   point: each point at height 0 on the ellipsoid to earth-centred coordinates, then east and
   north of the tangent plane (the orthographic projection, exact in the plane; a distance r
   from the origin is shortened by (r / R)^2 / 2 < 1.2e-7 within 3 km); the altitude is the
   height z (above the ellipsoid or the geoid, as the file has it: only its differences count),
   not the tangent plane's "up", which drops by r^2 / (2R) (0.7 m at 3 km) on a level road.
3. **The edges as curves**: each edge a modified Akima spline through its points in chord
   length (periodic when closed; no overshoot between spans of unequal length), sampled every
   ``step`` m; its altitude is linear between the points.
4. **Pairing**: each sample of the left edge with its nearest point on the right edge's
   samples (a polyline of ``KML_RIGHT_REFINE`` = 8 samples a step, so that its chords' sagitta
   stays below 0.1 mm where the road bends at 60 m; searched in a window that moves along the
   right edge with the match, so two passes of a circuit close to each other are never mixed
   up). For edges that are
   parallel curves (a road of constant or slowly varying width) the segment between a pair is
   their common normal, and its midpoint is on the centre line.
5. **The road at each pair** L, R (ENU, z up), d = L - R: the centre (L + R) / 2; the
   horizontal width h = |d_xy|, the rise dz = z_L - z_R; with the centre's slope theta, the
   banking phi = atan2(dz, h cos theta) (> 0 when the left edge is higher, ``olap.track.road``)
   and the half width along the road's surface w = sqrt(h^2 + (dz / cos theta)^2) / 2 (the
   edges are c +- w l, l the road's lateral unit vector, whose rise is cos theta sin phi).
   Elevation and banking are smoothed along the edge by a Gaussian of standard deviation
   ``road_smoothing`` m (periodic when closed): edge altitudes come from elevation models in
   0.1 m steps, whose point-to-point kinks would otherwise be spikes of normal curvature
   (kappa_n ~ the slope's jump / the spline's few metres); a Gaussian leaves a quadratic
   profile's curvature exact, so crests and dips longer than ~3 ``road_smoothing`` keep theirs.
6. **The track**: the centre points, half widths, elevation and banking go to
   ``Track.from_points`` (its smoothing spline, ``smoothing`` m RMS, default ``KML_SMOOTHING``
   = 0.5 m, and checks). A known limit: where one edge turns sharply (a kart hairpin's inner
   kerb traced as one vertex) the nearest pairs fan around that vertex and their midpoints
   follow a circle of the half width's radius, so a 3D road's ribbon check
   (``olap.track.road.check_edges``) may find its inner edge folding there (fastest-lap's
   Misanino 3D and Catalunya pairs): an error naming the place; a larger ``smoothing`` rounds
   it (and shortens the lap: 1 m takes 0.8 % off Arezzo's length). fastest-lap's preprocessor
   avoids it by fitting the centre line as a curve of least curvature between the edges, with
   unequal widths. A 3D pair gives a 3D road (``Track.is_3d``); a 2D pair (or ``flatten``) a
   flat track.

Closed or open: the edges are a closed circuit when each one's ends meet within the closure
tolerance of ``olap.track.shape.closure_tolerance`` (the road's width at its ends, or two
point spacings) or within the edge's own longest span between two points (fastest-lap's files
leave up to 29 m between an edge's last point and its first, straight on along the start's
direction within 4 deg, where its preprocessor joins them; their longest spans are 27-246 m);
``closed=None`` then closes the lap, and edges whose ends do not meet are an error naming the
gap (``closed=False`` makes a sprint from the first pair to the last; ``closed=True`` with such
a gap is an error too, as on point data).

Errors name the file and the element or point: no LineString or coordinates, fewer than
``KML_MIN_POINTS`` points, a value that is not a number, a longitude or latitude out of range,
mixed tuple sizes, altitudes in one edge only, edges that cross (the right edge on the left of
the left one at some point) or that are swapped (the right edge on the left everywhere:
detected by the sign of the left edge's tangent x (R - L)), an edge that runs the other way,
edges more than ``KML_MAX_HALF_WIDTH`` apart (a pairing with the wrong part of the track).
"""
from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import TrackError
from ..util import fileio
from .gps import WGS84_A, WGS84_F, local_to_wgs84
from .shape import closure_tolerance

KML_MIN_POINTS = 4  # points an edge needs at least
KML_STEP = 2.0  # m: the edges' sampling step (step 3 of the module docstring)
KML_SMOOTHING = 0.5  # m RMS: the centre line's smoothing spline (step 6)
KML_ROAD_SMOOTHING = 10.0  # m: the Gaussian's standard deviation for elevation and banking
KML_RIGHT_REFINE = 8  # the right edge is sampled every step / this (step 4)
KML_MAX_HALF_WIDTH = 60.0  # m: a pair further apart is no road (a mismatched pairing)
_NUMBER_SPLIT = re.compile(r"[\s,]+")


# ---------------------------------------------------------------------- reading
def read_kml(path) -> tuple:
    """(lon, lat, alt) [deg, deg, m] of the first LineString of a KML file; alt None when the
    file gives no altitude or only zeros (a flat edge). Errors name the file and the element
    or the point (module docstring, step 1)."""
    path = Path(path)
    text = fileio.read_text(path, TrackError)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise TrackError(f"{path}: not valid XML ({exc})") from None
    lines = [el for el in root.iter() if _local(el.tag) == "LineString"]
    if not lines:
        raise TrackError(f"{path}: no <LineString> element; allowed: a KML file whose Placemark "
                         f"has the edge as one LineString")
    coords = next((el for el in lines[0].iter() if _local(el.tag) == "coordinates"), None)
    if coords is None or not (coords.text or "").strip():
        raise TrackError(f"{path}: <LineString> has no <coordinates>")
    return _parse_coordinates(path, coords.text)


def _local(tag) -> str:
    """An element's tag without its XML namespace."""
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def _parse_coordinates(path, text) -> tuple:
    tuples = text.split()
    standard = all("," in t and "" not in t.split(",") for t in tuples)
    if standard:
        parts = [t.split(",") for t in tuples]
        sizes = {len(p) for p in parts}
        if not sizes <= {2, 3}:
            k = next(i for i, p in enumerate(parts) if len(p) not in (2, 3))
            raise TrackError(f"{path}: <coordinates> point {k + 1} is '{tuples[k]}'; allowed: "
                             f"lon,lat or lon,lat,alt")
        if len(sizes) > 1:
            k = next(i for i, p in enumerate(parts) if len(p) != len(parts[0]))
            raise TrackError(f"{path}: <coordinates> point {k + 1} has {len(parts[k])} values, "
                             f"point 1 {len(parts[0])}; allowed: every point lon,lat or every "
                             f"point lon,lat,alt")
        width = sizes.pop()
        flat = [v for p in parts for v in p]
    else:  # fastest-lap's flat lists: lon, lat, alt triples
        flat = [v for v in _NUMBER_SPLIT.split(text.strip()) if v]
        width = 3
        if len(flat) % 3:
            raise TrackError(f"{path}: <coordinates> is a list of {len(flat)} numbers without "
                             f"lon,lat[,alt] tuples; allowed: white-space separated tuples "
                             f"lon,lat[,alt], or lon, lat, alt triples (a multiple of 3)")
    vals = np.empty(len(flat))
    for i, v in enumerate(flat):
        try:
            vals[i] = float(v)
        except ValueError:
            raise TrackError(f"{path}: <coordinates> point {i // width + 1}: '{v}' is not a "
                             f"number") from None
    vals = vals.reshape(-1, width)
    bad = np.nonzero(~np.all(np.isfinite(vals), axis=1))[0]
    if len(bad):
        raise TrackError(f"{path}: <coordinates> point {bad[0] + 1} is not finite")
    lon, lat = vals[:, 0], vals[:, 1]
    bad = np.nonzero((np.abs(lat) > 90) | (np.abs(lon) > 180))[0]
    if len(bad):
        k = int(bad[0])
        raise TrackError(f"{path}: <coordinates> point {k + 1} is lon {lon[k]:g}, lat "
                         f"{lat[k]:g}; allowed: lon in [-180, 180], lat in [-90, 90] deg, in "
                         f"KML's lon,lat order")
    if len(lon) < KML_MIN_POINTS:
        raise TrackError(f"{path}: <coordinates> has {len(lon)} points; an edge needs at least "
                         f"{KML_MIN_POINTS}")
    alt = vals[:, 2] if width == 3 and np.any(vals[:, 2] != 0.0) else None
    return lon, lat, alt


# ---------------------------------------------------------------------- projection
def wgs84_to_enu(lat, lon, origin) -> tuple:
    """East and north [m] on the tangent plane of the WGS84 ellipsoid at ``origin`` = (lat0,
    lon0) [deg] of the points lat, lon [deg] at height 0 (module docstring, step 2): the
    earth-centred coordinates (N + h) cos(lat) cos(lon), (N + h) cos(lat) sin(lon),
    (N (1 - e^2) + h) sin(lat), N = a / sqrt(1 - e^2 sin^2 lat), turned into the local
    east-north-up frame at the origin."""
    e2 = WGS84_F * (2.0 - WGS84_F)

    def ecef(la, lo):
        la, lo = np.radians(la), np.radians(lo)
        n = WGS84_A / np.sqrt(1.0 - e2 * np.sin(la) ** 2)
        return (n * np.cos(la) * np.cos(lo), n * np.cos(la) * np.sin(lo),
                n * (1.0 - e2) * np.sin(la))

    x, y, z = ecef(np.asarray(lat, float), np.asarray(lon, float))
    x0, y0, z0 = ecef(float(origin[0]), float(origin[1]))
    la0, lo0 = math.radians(origin[0]), math.radians(origin[1])
    dx, dy, dz = x - x0, y - y0, z - z0
    east = -math.sin(lo0) * dx + math.cos(lo0) * dy
    north = (-math.sin(la0) * math.cos(lo0) * dx - math.sin(la0) * math.sin(lo0) * dy
             + math.cos(la0) * dz)
    return east, north


# ---------------------------------------------------------------------- the pair
def _edge_curve(x, y, z, closed, step):
    """An edge's samples every ~``step`` m along a modified Akima spline through its points
    in chord length (periodic when closed: three points wrapped at each end; its altitude linear
    between the points): (xs, ys, zs, arc length of the samples). Akima's curve does not
    overshoot where long spans meet short ones (a cubic spline through fastest-lap's Le Mans
    karting edges, 80 m spans beside 8 m ones, swings 6 m out and makes them cross), and is
    smooth where the points are dense (the corners)."""
    from scipy.interpolate import Akima1DInterpolator

    if closed:
        x, y, z = (np.append(a, a[0]) for a in (x, y, z))
    u = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    uu, xx, yy = u, x, y
    if closed:
        pad = min(3, len(x) - 2)
        uu = np.concatenate([u[-1 - pad:-1] - u[-1], u, u[-1] + u[1:pad + 1]])
        xx, yy = (np.concatenate([a[-1 - pad:-1], a, a[1:pad + 1]]) for a in (x, y))
    fx = Akima1DInterpolator(uu, xx, method="makima")
    fy = Akima1DInterpolator(uu, yy, method="makima")
    fine = np.linspace(0.0, u[-1], max(int(u[-1] / 0.25), 8) + 1)
    dx, dy = fx(fine, 1), fy(fine, 1)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(dx[1:] + dx[:-1], dy[1:] + dy[:-1])
                                           * 0.5 * np.diff(fine))])
    n = max(int(round(arc[-1] / step)), 4)
    sa = arc[-1] * np.arange(n + (0 if closed else 1)) / n
    us = np.interp(sa, arc, fine)
    return fx(us), fy(us), np.interp(us, u, z), sa


def _nearest(px, py, qx, qy, closed, lo, hi):
    """(index of the segment, its parameter t in [0, 1], distance) of the point of the polyline
    q nearest to (px, py) among its segments lo..hi (indices modulo len(q) when closed)."""
    m = len(qx)
    idx = np.arange(lo, hi) % m if closed else np.arange(max(lo, 0), min(hi, m - 1))
    ax, ay = qx[idx], qy[idx]
    nxt = (idx + 1) % m
    bx, by = qx[nxt], qy[nxt]
    ex, ey = bx - ax, by - ay
    den = np.maximum(ex * ex + ey * ey, 1e-12)
    t = np.clip(((px - ax) * ex + (py - ay) * ey) / den, 0.0, 1.0)
    dist = np.hypot(ax + t * ex - px, ay + t * ey - py)
    k = int(np.argmin(dist))
    return int(idx[k]), float(t[k]), float(dist[k])


def _pair(lx, ly, rx, ry, closed, step):
    """For each left sample the nearest point of the right polyline, as (segment index,
    parameter): the first one searched over the whole edge, the others in a window of
    KML_MAX_HALF_WIDTH / step + a few segments either side of the last match's."""
    m = len(rx)
    win = int(KML_MAX_HALF_WIDTH / step) + 4
    seg = np.empty(len(lx), dtype=np.int64)
    par = np.empty(len(lx))
    k, t, _ = _nearest(lx[0], ly[0], rx, ry, closed, 0, m)
    for i in range(len(lx)):
        k, t, _ = _nearest(lx[i], ly[i], rx, ry, closed, k - win, k + win + 1)
        seg[i], par[i] = k, t
    return seg, par


def _gauss(values, h, sigma, closed):
    """A Gaussian smoothing of equally spaced (``h`` m) values, standard deviation ``sigma``
    m (periodic when closed, the ends' values held beyond the ends when open)."""
    if sigma <= 0 or len(values) < 3:
        return values
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(values, sigma / h, mode="wrap" if closed else "nearest")


def edge_pairs(left, right, *, step: float = KML_STEP,
               road_smoothing: float = KML_ROAD_SMOOTHING, closed=None) -> dict:
    """The centre line of a pair of KML edge files (module docstring, steps 1-5): a dict of
    the centre points x, y [m] (east, north of the left edge's first point), half width w [m]
    (along the road's surface, each side), and for a 3D pair z [m] and banking [rad] (None on
    a flat pair), with ``closed`` (whether the edges close), ``origin`` (lat, lon [deg] of the
    projection) and ``gap`` (each edge's gap between its last point and its first [m])."""
    left, right = Path(left), Path(right)
    lon_l, lat_l, alt_l = read_kml(left)
    lon_r, lat_r, alt_r = read_kml(right)
    if (alt_l is None) != (alt_r is None):
        has, lacks = (left, right) if alt_r is None else (right, left)
        raise TrackError(f"{lacks}: <coordinates> has no altitudes (or only 0), but {has} has; "
                         f"allowed: both edges with altitudes (a 3D road) or neither (a flat "
                         f"road)")
    three_d = alt_l is not None
    origin = (float(lat_l[0]), float(lon_l[0]))
    edges = []
    for path, lon, lat, alt in ((left, lon_l, lat_l, alt_l), (right, lon_r, lat_r, alt_r)):
        x, y = wgs84_to_enu(lat, lon, origin)
        z = np.zeros_like(x) if alt is None else np.asarray(alt, float)
        keep = np.concatenate([[True], np.hypot(np.diff(x), np.diff(y)) > 1e-3])
        x, y, z = x[keep], y[keep], z[keep]
        if len(x) < KML_MIN_POINTS:
            raise TrackError(f"{path}: <coordinates> has {len(x)} distinct points; an edge "
                             f"needs at least {KML_MIN_POINTS}")
        edges.append([x, y, z])
    (lx, ly, lz), (rx, ry, rz) = edges
    k0 = int(np.argmin(np.hypot(rx - lx[0], ry - ly[0])))
    k1 = int(np.argmin(np.hypot(rx - lx[-1], ry - ly[-1])))
    half = np.array([math.hypot(rx[k0] - lx[0], ry[k0] - ly[0]),
                     math.hypot(rx[k1] - lx[-1], ry[k1] - ly[-1])]) / 2.0
    gaps, tols = [], []
    for x, y, _ in edges:
        gaps.append(math.hypot(x[-1] - x[0], y[-1] - y[0]))
        span = float(np.max(np.hypot(np.diff(x), np.diff(y))))
        tols.append(max(closure_tolerance(x, y, half, half), span))
    meet = all(g <= t for g, t in zip(gaps, tols))
    if closed is None or closed:
        if not meet:
            which = left if gaps[0] > tols[0] else right
            g, t = (gaps[0], tols[0]) if which == left else (gaps[1], tols[1])
            raise TrackError(
                f"{which}: the edge is open: its ends are {g:.0f} m apart, more than the "
                f"{t:.1f} m a closed circuit may leave (the road's width at its ends, two point "
                f"spacings, or the edge's longest span between two points); for a sprint from "
                f"the first point to the last declare it: [track] closed = false (Python: "
                f"closed=False); for a circuit, give the points that close it")
        closed = True
    closed = bool(closed)
    for e in edges:  # a closed edge that repeats its first point: once is enough
        if closed and math.hypot(e[0][-1] - e[0][0], e[1][-1] - e[1][0]) < 1e-3:
            e[:] = [a[:-1] for a in e]
    lx, ly, lz, sl = _edge_curve(*edges[0], closed, step)
    fine = step / KML_RIGHT_REFINE  # the right edge finer: its chords' sagitta (c^2 / 8 r) is
    # noise in the midpoints, 8 mm at 2 m chords on a 60 m radius, 0.1 mm at 0.25 m
    rx, ry, rz, _ = _edge_curve(*edges[1], closed, fine)
    seg, par = _pair(lx, ly, rx, ry, closed, fine)
    _check_pairs(left, right, lx, ly, rx, ry, seg, par, sl, origin, closed)
    nxt = (seg + 1) % len(rx)
    px, py = rx[seg] + par * (rx[nxt] - rx[seg]), ry[seg] + par * (ry[nxt] - ry[seg])
    pz = rz[seg] + par * (rz[nxt] - rz[seg])
    cx, cy, cz = (lx + px) / 2.0, (ly + py) / 2.0, (lz + pz) / 2.0
    h = np.hypot(lx - px, ly - py)
    dz = lz - pz
    out = {"x": cx, "y": cy, "closed": closed, "origin": origin, "gap": tuple(gaps),
           "z": None, "banking": None, "w": h / 2.0}
    if three_d:
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(cx), np.diff(cy)))])
        hstep = arc[-1] / max(len(arc) - 1, 1)
        cz = _gauss(cz, hstep, road_smoothing, closed)
        dz = _gauss(dz, hstep, road_smoothing, closed)
        slope = np.gradient(cz, arc) if not closed else \
            (np.roll(cz, -1) - np.roll(cz, 1)) / (2.0 * hstep)
        cos = np.cos(np.arctan(slope))
        out.update(z=cz, banking=np.arctan2(dz, h * cos),
                   w=np.sqrt(h * h + (dz / cos) ** 2) / 2.0)
    return out


def _check_pairs(left, right, lx, ly, rx, ry, seg, par, sl, origin, closed):
    """The pairing's errors (module docstring): the right edge runs the other way, lies on the
    left of the left edge (swapped) or crosses it, or is too far away."""
    tx, ty = np.gradient(lx), np.gradient(ly)
    if closed:
        tx, ty = np.roll(lx, -1) - np.roll(lx, 1), np.roll(ly, -1) - np.roll(ly, 1)
    nxt = (seg + 1) % len(rx)
    px, py = rx[seg] + par * (rx[nxt] - rx[seg]), ry[seg] + par * (ry[nxt] - ry[seg])
    ux, uy = rx[nxt] - rx[seg], ry[nxt] - ry[seg]
    if np.mean(tx * ux + ty * uy > 0) < 0.5:
        raise TrackError(f"{right}: the right edge runs the other way round from the left edge "
                         f"{left}; allowed: both edges in the driving direction (reverse the "
                         f"order of one edge's points)")
    side = tx * (py - ly) - ty * (px - lx)  # < 0: the right edge is on the right
    h = np.hypot(px - lx, py - ly)
    wrong = (side > 0) & (h > 1e-3)
    where = lambda i: (f"{sl[i]:.0f} m along the left edge "  # noqa: E731
                       f"({_lonlat(lx[i], ly[i], origin)})")
    if np.mean(wrong) > 0.5:
        raise TrackError(f"{left}, {right}: left and right are swapped: the right edge lies on "
                         f"the left of the driving direction (the order of the left edge's "
                         f"points) at {np.mean(wrong):.0%} of the points; allowed: the left "
                         f"edge first (swap the two files)")
    if np.any(wrong):
        i = int(np.nonzero(wrong)[0][0])
        raise TrackError(f"{left}, {right}: the edges cross at {where(i)}: the right edge is "
                         f"on the left there (the width would be negative); allowed: edges "
                         f"that never cross")
    far = np.nonzero(h > 2.0 * KML_MAX_HALF_WIDTH)[0]
    if len(far):
        i = int(far[0])
        raise TrackError(f"{left}, {right}: the edges are {h[i]:.0f} m apart at {where(i)}; "
                         f"allowed: at most {2 * KML_MAX_HALF_WIDTH:.0f} m (are they edges of "
                         f"the same road?)")


def _lonlat(x, y, origin) -> str:
    """'lat ..., lon ...' [deg] of a local point (the equirectangular inverse about the
    origin: a place to look at)."""
    lat, lon = local_to_wgs84(x, y, origin)
    return f"lat {float(lat):.6f}, lon {float(lon):.6f}"
