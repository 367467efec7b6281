"""The geometric checks of a track's points (see ``olap.track``): a step ``ds`` in range, the
point columns, whether a lap closes (``closure_tolerance``), cusps and self-crossings (a bridge,
or an error)."""
from __future__ import annotations

import math
import warnings

import numpy as np

from ..errors import OlapWarning, TrackError


# self-crossings of a point track (see Track.from_points)
CROSSING_MIN_ANGLE = 30.0  # deg: below, a crossing is a near-parallel overlap, never a bridge
BRIDGE_CLEARANCE = 3.0  # m: elevation difference of the two passes that makes a crossing a bridge
LOOP_MIN_SEPARATION = 50.0  # m: two passes closer than this along the track are a knot
MAX_STEP_TURN = 2.0  # rad (115 deg): the most one step may turn (a segment arc; a cusp's test)
CUSP_STEP = 0.05  # m: a step this short that still turns by MAX_STEP_TURN marks a cusp


# The gap a closed lap of point data may leave between its last point and its first: the
# larger of the track's full width at its ends (CLOSURE_WIDTHS of it: within it both ends lie
# on the same stretch of tarmac, and the periodic spline that joins them moves the centre line
# by less than a half width) and CLOSURE_SPACINGS median point spacings (a loop written
# without repeating its first point leaves one spacing: the racetrack-database's circuits 5
# m, exactly one, against widths of 10-15 m; TUM's four tracks 0.2-1.4 m). Above it the ends
# are different places: closing them would invent track (an arc of 270 deg of radius 300 m
# leaves 424 m), so an unset ``closed`` is an error that names the gap, and so is closed =
# true; an open sprint says closed = false. The step ds plays no part: the spline is fitted
# to the points before it is resampled.
CLOSURE_WIDTHS = 1.0
CLOSURE_SPACINGS = 2.0


def check_ds(ds, where):
    """A ``TrackError`` unless ``ds`` is a step in [0.05, 50] m (``where``: what gave it)."""
    if isinstance(ds, bool) or not (isinstance(ds, (int, float)) and math.isfinite(ds)
                                    and 0.05 <= ds <= 50):
        raise TrackError(f"{where}: ds = {ds!r}: must be a step in [0.05, 50] m")


def number_column(values, key, where, each="point"):
    """``values`` (the column ``key`` of a track's points or a GPS trace's fixes) as a 1-D float
    array; a TrackError at ``where`` otherwise."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise TrackError(f"{where}: {key} must be an array of numbers") from None
    if arr.ndim != 1:
        raise TrackError(f"{where}: {key} must be a 1-D array of numbers (one per {each}), "
                         f"got shape {arr.shape}")
    return arr


def point_columns(where, x, y, w_left, w_right, z):
    """The point columns as equally long 1-D float arrays of finite numbers, widths > 0."""
    cols = {}
    for key, val in (("x", x), ("y", y), ("w_left", w_left), ("w_right", w_right), ("z", z)):
        if val is None:
            continue
        cols[key] = number_column(val, key, where)
    npts = len(cols["x"])
    for key, arr in cols.items():
        if len(arr) != npts:
            raise TrackError(f"{where}: {key} has {len(arr)} values for {npts} points; every "
                             f"column needs one value per point")
        bad = np.nonzero(~np.isfinite(arr))[0]
        if len(bad):
            raise TrackError(f"{where}: {key} at point {bad[0] + 1} is {arr[bad[0]]}: must be a "
                             f"finite number")
    for key in ("w_left", "w_right"):
        bad = np.nonzero(cols[key] <= 0)[0]
        if len(bad):
            raise TrackError(f"{where}: track width <= 0 at point {bad[0] + 1} ({key} = "
                             f"{cols[key][bad[0]]:g} m); widths must be > 0 m")
    z = cols.get("z", np.zeros(npts))
    return cols["x"], cols["y"], cols["w_left"], cols["w_right"], z


def closure_tolerance(x, y, w_left, w_right) -> float:
    """The largest gap [m] between the last point and the first that a closed lap of these
    points may leave (see ``CLOSURE_WIDTHS``): the track's full width at its ends, or
    ``CLOSURE_SPACINGS`` median point spacings, whichever is larger."""
    width = 0.5 * (w_left[0] + w_right[0] + w_left[-1] + w_right[-1])
    step = np.hypot(np.diff(x), np.diff(y))
    step = step[step > 1e-6]
    spacing = float(np.median(step)) if len(step) else 0.0
    return max(CLOSURE_WIDTHS * float(width), CLOSURE_SPACINGS * spacing)


def closure(where, x, y, wl, wr, closed) -> bool:
    """Whether the points are a closed lap: ``closed`` when given, else whether the ends meet;
    an error where a closed lap's ends are further apart than ``closure_tolerance``."""
    if closed is not None and not closed:
        return False
    if len(x) < 2:
        return True if closed is None else bool(closed)
    gap = math.hypot(x[-1] - x[0], y[-1] - y[0])
    tol = closure_tolerance(x, y, wl, wr)
    if gap <= tol:
        return True
    why = (f"more than the {tol:.1f} m a closed lap may leave between its last point and its "
           f"first (the track's width at its ends, or two point spacings)")
    if closed is None:
        raise TrackError(f"{where}: the track is open: its ends are {gap:.0f} m apart, {why}; "
                         f"for a sprint from its first point to its last declare it: [track] "
                         f"closed = false (Python: closed=False), with start_speed in m/s "
                         f"(default 0); for a lap, give the points that close it")
    raise TrackError(f"{where}: closed = true, but its ends are {gap:.0f} m apart, {why}: "
                     f"closing it would invent {gap:.0f} m of track; give the points that close "
                     f"it, or declare a sprint: [track] closed = false")


def turn_per_step(h, fine, arc, psi, closed):
    """Net heading change |psi(a + h) - psi(a)| over every window [a, a + h] of the fine grid."""
    length = arc[-1]
    if closed:
        arc2 = np.concatenate([arc, arc[1:] + length])
        psi2 = np.concatenate([psi, psi[1:] + (psi[-1] - psi[0])])
        return np.abs(np.interp(arc + h, arc2, psi2) - psi)
    ok = arc + h <= length
    turn = np.zeros_like(arc)
    turn[ok] = np.abs(np.interp(arc[ok] + h, arc, psi) - psi[ok])
    return turn


def check_cusp(where, tck, fine, arc, dx, dy, closed, offset, smoothing):
    """TrackError where the spline turns back on itself (a cusp): a step of CUSP_STEP = 0.05 m
    (the smallest ds allowed) turns by more than MAX_STEP_TURN there, so no step can follow the
    centre line and no lap on it means anything. Whether a ds resolves the corners is judged by
    the lap-time error it causes (``olap.mesh.check_mesh``), not here."""
    psi = np.unwrap(np.arctan2(dy, dx))
    turn = turn_per_step(CUSP_STEP, fine, arc, psi, closed)
    k = int(np.argmax(turn))
    if turn[k] <= MAX_STEP_TURN:
        return
    from scipy.interpolate import splev

    win = (arc >= arc[k] - CUSP_STEP) & (arc <= arc[k] + 2 * CUSP_STEP)
    d1x, d1y = dx[win], dy[win]
    d2x, d2y = splev(fine[win], tck, der=2)
    kap = np.abs(d1x * d2y - d1y * d2x) / np.hypot(d1x, d1y) ** 3
    j = int(np.argmax(kap))
    s_apex = float(arc[win][j])
    px, py = splev(fine[win][j], tck)
    at = (f"at s = {s_apex:.0f} m (x = {float(px) + offset[0]:.1f}, "
          f"y = {float(py) + offset[1]:.1f})")
    raise TrackError(
        f"{where}: the centre line turns back on itself {at}: a cusp of the spline "
        f"(radius {1.0 / kap[j]:.2g} m) that no step can follow (out-of-order or noisy "
        f"points?); allowed: corners a step of >= {CUSP_STEP:g} m can follow; try a larger "
        f"smoothing (now {smoothing:g} m RMS)")


def _segment_crossings(px, py, closed):
    """Proper intersections of the non-adjacent segments of a polyline (closed: the last point
    joins the first): arrays (i, j, ti, tj), i < j, segment i from point i to i + 1 crossed at
    parameter ti in [0, 1). Candidate pairs come from a uniform grid of the segment midpoints
    (cell = the longest segment), so the cost is linear in the number of points."""
    if closed:
        px, py = np.append(px, px[0]), np.append(py, py[0])
    ax, ay, dx, dy = px[:-1], py[:-1], np.diff(px), np.diff(py)
    nseg = len(dx)
    h = float(np.max(np.hypot(dx, dy))) if nseg else 0.0
    empty = (np.zeros(0, int), np.zeros(0, int), np.zeros(0), np.zeros(0))
    if nseg < 3 or h <= 0:
        return empty
    mx, my = ax + 0.5 * dx, ay + 0.5 * dy
    cx = np.floor((mx - mx.min()) / h).astype(np.int64)
    cy = np.floor((my - my.min()) / h).astype(np.int64)
    rows = int(cy.max()) + 3
    key = (cx + 1) * rows + (cy + 1)
    order = np.argsort(key, kind="stable")
    skey = key[order]
    seg = np.arange(nseg)
    I, J = [], []
    for ox in (-1, 0, 1):
        for oy in (-1, 0, 1):
            target = key + ox * rows + oy
            lo = np.searchsorted(skey, target, "left")
            cnt = np.searchsorted(skey, target, "right") - lo
            tot = int(cnt.sum())
            if not tot:
                continue
            first = np.repeat(lo - (np.cumsum(cnt) - cnt), cnt)
            I.append(np.repeat(seg, cnt))
            J.append(order[np.arange(tot) + first])
    i, j = np.concatenate(I), np.concatenate(J)
    keep = j > i + 1
    if closed:
        keep &= ~((i == 0) & (j == nseg - 1))
    i, j = i[keep], j[keep]
    den = dx[i] * dy[j] - dy[i] * dx[j]
    ex, ey = ax[j] - ax[i], ay[j] - ay[i]
    with np.errstate(divide="ignore", invalid="ignore"):
        ti = (ex * dy[j] - ey * dx[j]) / den
        tj = (ex * dy[i] - ey * dx[i]) / den
    hit = (den != 0) & (ti >= 0) & (ti < 1) & (tj >= 0) & (tj < 1)
    i, j, ti, tj = i[hit], j[hit], ti[hit], tj[hit]
    srt = np.lexsort((j, i))
    return i[srt], j[srt], ti[srt], tj[srt]


def check_crossings(where, tck, fine, arc, closed, offset, elevation, allow):
    """Find where the centre line crosses itself and judge each crossing (module docstring).
    elevation: (u, z) of the given points, or None without elevation data. Returns the
    crossings as dicts (s1, s2 [m], x, y [m], angle [deg], dz [m] or None)."""
    from scipy.interpolate import splev

    if allow is True:
        return []
    length = float(arc[-1])
    m = max(int(math.ceil(length / 1.0)), 16)  # a polyline with ~1 m chords
    sc = np.linspace(0.0, length, m + 1)
    uc = np.interp(sc, arc, fine)
    px, py = splev(uc, tck)
    px, py = np.asarray(px), np.asarray(py)
    if closed:  # the last point is the first again
        px, py = px[:-1], py[:-1]
    i, j, ti, tj = _segment_crossings(px, py, closed)
    out = []
    npt = len(px)
    for a, b, ta, tb in zip(i, j, ti, tj):
        a1, b1 = (a + 1) % npt, (b + 1) % npt
        s1 = sc[a] + ta * (length / m)
        s2 = sc[b] + tb * (length / m)
        if out and abs(s1 - out[-1]["s1"]) < 10.0 and abs(s2 - out[-1]["s2"]) < 10.0:
            continue  # the same crossing, hit by neighbouring chords
        d1 = np.array([px[a1] - px[a], py[a1] - py[a]])
        d2 = np.array([px[b1] - px[b], py[b1] - py[b]])
        cos = abs(float(d1 @ d2)) / float(np.linalg.norm(d1) * np.linalg.norm(d2))
        angle = math.degrees(math.acos(min(cos, 1.0)))
        x = float(px[a] + ta * d1[0]) + offset[0]
        y = float(py[a] + ta * d1[1]) + offset[1]
        dz = None
        if elevation is not None:
            u, z = elevation
            za = np.interp(uc[a] + ta * (uc[a + 1] - uc[a]), u, z)
            zb = np.interp(uc[b] + tb * (uc[b + 1] - uc[b]), u, z)
            dz = float(abs(za - zb))
        out.append({"s1": float(s1), "s2": float(s2), "x": x, "y": y, "angle": angle,
                    "dz": dz})
    for c in out:
        sep = abs(c["s2"] - c["s1"])
        if closed:
            sep = min(sep, length - sep)
        at = (f"at x = {c['x']:.1f}, y = {c['y']:.1f} (s = {c['s1']:.0f} m and "
              f"{c['s2']:.0f} m, at {c['angle']:.0f} deg)")
        ok = "allowed: crossings over a bridge"
        if allow is False:
            raise TrackError(f"{where}: the centre line crosses itself {at} and "
                             f"allow_crossing = false; allowed: no crossing (or "
                             f"allow_crossing = true for a bridge)")
        if sep < LOOP_MIN_SEPARATION:
            raise TrackError(f"{where}: the centre line loops on itself {at}, only {sep:.0f} m "
                             f"apart along the track (a knot of the spline: noisy or "
                             f"out-of-order points?); {ok}, passes >= "
                             f"{LOOP_MIN_SEPARATION:g} m apart; try a larger smoothing")
        if c["angle"] < CROSSING_MIN_ANGLE:
            raise TrackError(f"{where}: the centre line overlaps itself {at}: a near-parallel "
                             f"crossing, not a bridge (check the point order); {ok}, at >= "
                             f"{CROSSING_MIN_ANGLE:g} deg (or allow_crossing = true)")
        if c["dz"] is not None and c["dz"] < BRIDGE_CLEARANCE:
            raise TrackError(f"{where}: the centre line crosses itself at level {at}: the two "
                             f"passes are {c['dz']:.1f} m apart in height, no bridge; {ok}, "
                             f">= {BRIDGE_CLEARANCE:g} m apart in z (or allow_crossing = true)")
        if c["dz"] is None:
            warnings.warn(f"{where}: the centre line crosses itself {at}; taken as a bridge "
                          f"(no elevation data to check it: give z_m, or allow_crossing = true "
                          f"to accept it silently, false to reject it)", OlapWarning,
                          stacklevel=4)
    return out
