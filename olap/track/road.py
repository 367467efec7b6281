"""The 3D road (see ``olap.track``): a ribbon along the centre line, its orientation and the
three curvatures it implies, and its checks.

Frame and angles. The world frame is olap's: x, y in the ground plane, z up. The road frame at
arc length s is (t, l, n): t along the centre line in the driving direction, l across it to the
left, n the road's normal, up. It is the world frame turned by three Euler angles in z-y-x
order, the convention of fastest-lap (juanmanzanero/fastest-lap, ``road_curvilinear.h``) and of
Perantoni & Limebeer (2015), with olap's signs:

* heading psi [rad], counter-clockwise from +x (``Track.heading``);
* slope theta [rad] > 0 uphill: dz/ds = sin theta (``Track.grade``, the same array: on every
  track the grade is the slope);
* banking phi [rad] > 0 when the road's left edge is higher than its right (``Track.banking``):
  a right-hand bend banked the usual way has phi > 0, a left-hand one phi < 0.

In fastest-lap's frame (x east, y south, z down; yaw clockwise seen from above) the same
angles are psi = -yaw, theta = pitch, phi = roll, and its x, y, z are olap's x, -y, -z.

The curvatures. The road frame turns along s at the rate (per metre of s) Omega = (tau,
-kappa_n, kappa_g) in its own axes (t, l, n) (the road-frame angular velocity of Perantoni &
Limebeer 2015 and Lovato & Massaro 2022, and of fastest-lap's ``Road_curvilinear::curvature``,
with their angle signs turned into olap's; the signs checked against the frame itself in
tests/test_road3d.py):

* torsion, the twist of the ribbon about t:    tau     = phi' + psi' sin theta
* normal curvature, > 0 in a dip (compression), < 0 over a crest:
                                               kappa_n = theta' cos phi - psi' cos theta sin phi
* in-plane (geodesic) curvature, > 0 turning left within the road's plane:
                                               kappa_g = psi' cos theta cos phi + theta' sin phi

(' = d/ds). A car on the centre line at speed v then accelerates by v^2 kappa_g along l and
v^2 kappa_n along n, and gravity in the road frame is -g (sin theta, cos theta sin phi,
cos theta cos phi): the normal load carries the apparent vertical acceleration
g cos theta cos phi + v^2 kappa_n, the lateral balance the banking's g cos theta sin phi
(``olap.vehicle.point_mass.Vehicle.road_grip`` uses them). On a flat road (theta = phi = 0)
kappa_g = psi' is the track's curvature, kappa_n = tau = 0.

A 3D track (``Track.is_3d``) keeps kappa_g in ``Track.kappa`` (the curvature every solver turns
with), theta in ``Track.grade``, and phi, kappa_n, tau in ``Track.banking``, ``Track.kappa_n``,
``Track.torsion``; its s is the centre line's own 3D arc length. A track from a 2D source (or a
CSV / segment table with only ``z``) has None there: a flat road in the solvers, its grade
applied as a slope along the path, bit for bit as before the 3D road.

References: F. Perantoni, D. J. N. Limebeer, "Optimal control of a formula one car on a
three-dimensional track, part 1: track modelling and identification", J. Dyn. Sys., Meas.,
Control 137(5), 2015; N. Lovato, M. Massaro, "A three-dimensional free-trajectory
quasi-steady-state optimal-control method for minimum-lap-time of race vehicles", Vehicle
System Dynamics 60(5), 2022.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import TrackError
from ..util import fileio

MAX_ROAD_ANGLE = math.radians(45.0)  # rad: |slope| and |banking| beyond this are input errors


def ribbon_curvatures(dpsi, theta, dtheta, phi, dphi):
    """(kappa_g, kappa_n, tau) [1/m] of the road from its heading rate dpsi, slope theta and its
    rate dtheta, banking phi and its rate dphi (rad, rad/m; numpy): the formulas of the module
    docstring (the road frame's angular velocity, Perantoni & Limebeer 2015)."""
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(phi), np.sin(phi)
    kappa_g = dpsi * ct * cp + dtheta * sp
    kappa_n = dtheta * cp - dpsi * ct * sp
    tau = dphi + dpsi * st
    return kappa_g, kappa_n, tau


def check_angles(where, s, arrays: dict):
    """TrackError naming the array, the point and its s where a slope or banking angle [rad]
    is beyond +-MAX_ROAD_ANGLE (45 deg: no road is that steep; degrees given as radians, or
    the wrong column)."""
    for key, arr in arrays.items():
        bad = np.nonzero(~(np.abs(arr) <= MAX_ROAD_ANGLE))[0]
        if len(bad):
            k = int(bad[0])
            raise TrackError(f"{where}: {key} at point {k + 1} (s = {s[k]:.1f} m) is "
                             f"{math.degrees(arr[k]):.1f} deg; allowed: within +-"
                             f"{math.degrees(MAX_ROAD_ANGLE):.0f} deg")


def check_increasing(where, key, s):
    """TrackError naming the first point where the arc length ``s`` does not increase."""
    bad = np.nonzero(~(np.diff(s) > 0))[0]
    if len(bad):
        k = int(bad[0])
        raise TrackError(f"{where}: {key} does not increase at point {k + 2} ({s[k]:g} m, then "
                         f"{s[k + 1]:g} m); allowed: strictly increasing arc lengths")


def check_edges(where, s, kappa_g, w_left, w_right):
    """TrackError where the ribbon's edges cross: a width <= 0 (left and right edges swapped),
    or a bend tighter than its inner half width (1 - n kappa_g <= 0 at the inner edge: the
    edge's lateral lines cross there, the ribbon folds over itself), naming the point."""
    for key, w in (("left width", w_left), ("right width", w_right)):
        bad = np.nonzero(~(w > 0))[0]
        if len(bad):
            k = int(bad[0])
            raise TrackError(f"{where}: {key} at s = {s[k]:.1f} m is {w[k]:.3g} m: the edges "
                             f"cross there; allowed: widths > 0 m on each side")
    inner = np.where(kappa_g > 0, w_left * kappa_g, -w_right * kappa_g)
    bad = np.nonzero(inner >= 1.0)[0]
    if len(bad):
        k = int(bad[0])
        raise TrackError(f"{where}: the ribbon's inner edge folds over itself at s = "
                         f"{s[k]:.1f} m: the bend's radius {1.0 / abs(kappa_g[k]):.2f} m is "
                         f"less than its inner half width {inner[k] / abs(kappa_g[k]):.2f} m; "
                         f"allowed: radius > the half width on the bend's inner side")


# ---------------------------------------------------------------------- fastest-lap XML
XML_ARRAYS = ("arclength", "centerline/x", "centerline/y", "centerline/z", "yaw", "pitch",
              "roll", "yaw_dot", "pitch_dot", "roll_dot", "nl", "nr", "dnl", "dnr")


def read_fastest_lap(path: Path) -> dict:
    """The arrays of a fastest-lap track file (``<circuit format="discrete" dimensions="3">``,
    its ``<data>``: XML_ARRAYS, comma-separated numbers) by element path, with ``closed``
    (its ``type``) and ``length`` (its header's ``track_length``, the closed loop's length
    [m]). Every error names the file and the element."""
    text = fileio.read_text(path, TrackError)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise TrackError(f"{path}: not valid XML ({exc})") from None
    if root.tag != "circuit":
        raise TrackError(f"{path}: root element <{root.tag}>; allowed: <circuit> (a fastest-lap "
                         f"track)")
    fmt, dims, kind = (root.get(k) for k in ("format", "dimensions", "type"))
    if fmt != "discrete":
        raise TrackError(f"{path}: <circuit format=\"{fmt}\">; allowed: format=\"discrete\"")
    if dims not in ("2", "3"):
        raise TrackError(f"{path}: <circuit dimensions=\"{dims}\">; allowed: \"2\", \"3\"")
    if kind not in ("closed", "open"):
        raise TrackError(f"{path}: <circuit type=\"{kind}\">; allowed: \"closed\", \"open\"")
    data = root.find("data")
    if data is None:
        raise TrackError(f"{path}: no <data> element")
    out = {}
    for key in XML_ARRAYS:
        if dims == "2" and key in ("centerline/z", "pitch", "roll", "pitch_dot", "roll_dot"):
            continue
        el = data.find(key)
        if el is None or not (el.text or "").strip():
            raise TrackError(f"{path}: missing element <data>/<{key}>")
        try:
            arr = np.array([float(t) for t in el.text.replace("\n", " ").split(",")])
        except ValueError:
            raise TrackError(f"{path}: <{key}>: not a comma-separated list of numbers") from None
        if not np.all(np.isfinite(arr)):
            k = int(np.nonzero(~np.isfinite(arr))[0][0])
            raise TrackError(f"{path}: <{key}> value {k + 1} is not finite")
        out[key] = arr
    n = len(out["arclength"])
    for key, arr in out.items():
        if len(arr) != n:
            raise TrackError(f"{path}: <{key}> has {len(arr)} values, <arclength> {n}; allowed: "
                             f"one value per point")
    if n < 4:
        raise TrackError(f"{path}: {n} points; a track needs at least 4")
    if dims == "2":
        for key in ("centerline/z", "pitch", "roll", "pitch_dot", "roll_dot"):
            out[key] = np.zeros(n)
    check_increasing(path, "<arclength>", out["arclength"])
    check_angles(path, out["arclength"], {"<pitch>": out["pitch"], "<roll>": out["roll"]})
    length = root.find("header/track_length")
    out["length"] = None
    if length is not None:
        try:
            out["length"] = float(length.text)
        except (TypeError, ValueError):
            raise TrackError(f"{path}: <header>/<track_length>: not a number") from None
    out["closed"] = kind == "closed"
    out["dimensions"] = int(dims)
    return out


def fastest_lap_road(path, d: dict, ds: float) -> dict:
    """The road of a fastest-lap file's arrays ``d`` (``read_fastest_lap``) resampled at a
    uniform step close to ds [m], in olap's frame and signs (module docstring): s, x, y, z,
    heading, kappa (kappa_g), grade (theta), banking, kappa_n, torsion, w_left, w_right, and
    kappa_flat, the heading's rate dpsi/ds (the curvature of the road flattened).

    Angles and widths are cubic Hermite curves through the file's values and derivatives
    (its yaw_dot, ..., dnl: the curve it states), positions cubic Hermite curves with the road's
    tangent (from the angles) as derivative; the curvatures are those of the angles' curve.
    A closed circuit's last point joins the first at the header's track_length (its yaw turned
    by a full turn). Errors: the arc length beyond track_length, edges that cross."""
    from scipy.interpolate import CubicHermiteSpline

    s = d["arclength"]
    closed = d["closed"]
    yaw = np.unwrap(d["yaw"])
    cols = {"x": (d["centerline/x"], None), "y": (d["centerline/y"], None),
            "z": (d["centerline/z"], None), "yaw": (yaw, d["yaw_dot"]),
            "pitch": (d["pitch"], d["pitch_dot"]), "roll": (d["roll"], d["roll_dot"]),
            "nl": (d["nl"], d["dnl"]), "nr": (d["nr"], d["dnr"])}
    tx = np.cos(yaw) * np.cos(d["pitch"])  # fastest-lap's tangent (its own frame)
    ty = np.sin(yaw) * np.cos(d["pitch"])
    tz = -np.sin(d["pitch"])
    cols["x"], cols["y"], cols["z"] = ((cols[k][0], t) for k, t in zip("xyz", (tx, ty, tz)))
    if closed:
        length = d["length"] if d["length"] is not None else \
            s[-1] + math.dist([d["centerline/x"][0], d["centerline/y"][0]],
                              [d["centerline/x"][-1], d["centerline/y"][-1]])
        if not length > s[-1]:
            raise TrackError(f"{path}: <track_length> {length:g} m is not beyond the last "
                             f"<arclength> {s[-1]:g} m; allowed: the closed loop's length")
        turn = 2.0 * math.pi * round((yaw[-1] - yaw[0]) / (2.0 * math.pi))
        s = np.append(s, length)
        for key, (val, der) in cols.items():
            cols[key] = (np.append(val, val[0] + (turn if key == "yaw" else 0.0)),
                         np.append(der, der[0]))
    total = float(s[-1] - s[0])
    n = max(int(round(total / ds)), 4 if closed else 1)
    sn = s[0] + total * np.arange(n + 1) / n
    val, der = {}, {}
    for key, (v, dv) in cols.items():
        spl = CubicHermiteSpline(s, v, dv)
        val[key], der[key] = spl(sn), spl.derivative()(sn)
    psi, dpsi = -val["yaw"], -der["yaw"]
    theta, phi = val["pitch"], val["roll"]
    kg, kn, tau = ribbon_curvatures(dpsi, theta, der["pitch"], phi, der["roll"])
    out = {"s": sn - sn[0], "x": val["x"], "y": -val["y"], "z": -val["z"], "heading": psi,
           "kappa": kg, "grade": theta, "banking": phi, "kappa_n": kn, "torsion": tau,
           "w_left": val["nl"], "w_right": val["nr"], "kappa_flat": dpsi}
    if closed:  # exact periodicity of the node arrays
        for key in out:
            if key not in ("s", "heading"):
                out[key][-1] = out[key][0]
    check_angles(path, out["s"], {"pitch": theta, "roll": phi})
    check_edges(path, out["s"], out["kappa"], out["w_left"], out["w_right"])
    return out


# ---------------------------------------------------------------------- point data
def points_road(where, s, un, u, bank, closed, speed, kappa, grade, w_left, w_right) -> dict:
    """The 3D road of a point track (``Track.from_points`` with banking): kappa (kappa_g),
    banking, kappa_n, torsion at its nodes s [m] (spline parameter un; ``speed`` = ds/du
    there), from the banking [rad] at the points (parameter u; an interpolating cubic spline,
    periodic when closed), the horizontal curvature ``kappa`` = dpsi/ds and the slope
    ``grade`` (its rate by central differences on the uniform nodes). s of a point track is
    the centre line's horizontal arc length; each rate is turned into one per metre of road by
    the factor cos(theta) (d/ds_road = cos theta d/ds). Errors (naming the column): banking or slope beyond +-45 deg, edges
    that cross."""
    from scipy.interpolate import splev, splrep

    btck = splrep(u, bank, k=3, s=0, per=1 if closed else 0)
    phi = splev(un, btck)
    cos = np.cos(grade)
    dphi = splev(un, btck, der=1) / speed * cos
    h = s[1] - s[0]
    if closed:
        g = grade[:-1]
        dtheta = np.append((np.roll(g, -1) - np.roll(g, 1)) / (2 * h), 0.0)
        dtheta[-1] = dtheta[0]
    else:
        dtheta = np.gradient(grade, s)
    kg, kn, tau = ribbon_curvatures(kappa * cos, grade, dtheta * cos, phi, dphi)
    check_angles(where, s, {"column banking_deg: banking": phi,
                            "column z_m: the slope": grade})
    check_edges(where, s, kg, w_left, w_right)
    return {"kappa": kg, "banking": phi, "kappa_n": kn, "torsion": tau}


# ---------------------------------------------------------------------- segment tables
ROAD_KEYS = frozenset({"banking", "normal_curvature"})  # a segment's 3D keys (sorted: columns)


def segments_road(where, s, road, kappa, grade, width) -> dict:
    """The 3D road of a segment table (``Track.from_segments``), or {} where no segment has a
    3D key (a flat road): per node (columns of ``road``, the node's segment's ``banking``
    [deg] and ``normal_curvature`` [1/m]) kappa (kappa_g), banking [rad], kappa_n, torsion.
    Each segment has a constant banking phi, heading rate psi' = ``kappa`` (an arc's
    horizontal curvature 1 / radius) and slope ``grade``; its ``normal_curvature`` c is the
    rate of its slope the loads see, theta' = c (a crest or dip of radius 1 / |c| on an
    unbanked road: kappa_n = c; the elevation still follows ``dz``, so give a short crest
    dz = 0 at its top). Errors: banking or slope beyond +-45 deg, edges that cross."""
    if not np.any(road):
        return {}
    phi = np.radians(road[:, 0])
    check_angles(where, s, {"banking": phi, "the slope (dz / length)": grade})
    kg, kn, tau = ribbon_curvatures(kappa, grade, road[:, 1], phi, 0.0)
    check_edges(where, s, kg, width, width)
    return {"kappa": kg, "banking": phi, "kappa_n": kn, "torsion": tau}


# ---------------------------------------------------------------------- the car on the ribbon
ROAD_NODE = ("gx", "gy", "gz", "kappa_n", "torsion", "dtorsion", "dkappa")  # ``node_road``'s


def node_road(track, g: float) -> dict:
    """The road-frame terms at every node of a 3D ``track`` (numpy, one value per point of
    ``track.s``), gravity g [m/s^2] resolved in the road frame (module docstring): gx =
    g sin theta (along t), gy = g cos theta sin phi (along l), gz = g cos theta cos phi (along
    n) [m/s^2]; kappa_n, torsion tau [1/m], the torsion's rate dtorsion and the in-plane
    curvature's dkappa [1/m^2] (central differences, periodic on a closed track). Zeros of the
    3D terms on a flat road."""
    theta, phi, kn = (np.asarray(a, float) for a in track.road_arrays())
    tau = np.zeros_like(track.s) if track.torsion is None else np.asarray(track.torsion, float)
    return {"gx": g * np.sin(theta), "gy": g * np.cos(theta) * np.sin(phi),
            "gz": g * np.cos(theta) * np.cos(phi), "kappa_n": kn, "torsion": tau,
            "dtorsion": node_rate(track, tau), "dkappa": node_rate(track, track.kappa)}


def node_rate(track, a) -> np.ndarray:
    """d a / ds at the nodes of ``track`` [per m]: central differences on its (possibly
    non-uniform) steps, periodic on a closed track (the last node is the first), one-sided at
    an open track's ends."""
    a = np.asarray(a, float)
    if not (track.closed and len(a) > 3):
        return np.gradient(a, track.s)
    h = np.diff(track.s)
    t = a[:-1]
    out = np.append((np.roll(t, -1) - np.roll(t, 1)) / (np.roll(h, 1) + h), 0.0)
    out[-1] = out[0]
    return out


def path_terms(road, kappa, w, n, cos_xi, sin_xi) -> tuple:
    """(gz_app, gy_path, gx_path) [m/s^2] of a car on the ribbon at lateral offset n [m] with
    heading error xi [rad] (its cosine and sine) and speed^2 w [m^2/s^2], from the road-frame
    terms ``road`` (a mapping with ROAD_NODE's keys, ``node_road``) and the in-plane curvature
    kappa = kappa_g [1/m]. Arithmetic only: numpy arrays and CasADi expressions alike.

    The car's point is r = c(s) + n l(s) on the ribbon; the road frame turns at (tau, -kappa_n,
    kappa_g) (module docstring), so dr/ds = (1 - n kappa_g) t + n tau n_hat and the surface's
    second fundamental form is L = sig kappa_n + n tau' + n tau (n kappa_g' + n tau kappa_n) /
    sig, M = tau / sig, N = 0 (sig = 1 - n kappa_g; to first order in n tau in the surface's normal
    and metric; Perantoni & Limebeer 2015, Lovato & Massaro 2022; checked against the ribbon
    built from its angles in tests/test_road3d.py). At ds/dt = v cos xi / sig, dn/dt =
    v sin xi:

    * apparent vertical acceleration (the normal load per unit mass, without downforce)
      gz_app = gz - gx e + w (L cos^2 xi + 2 tau cos xi sin xi) / sig^2, e = n tau / sig the
      tilt of the surface's normal at the offset (about l, toward t);
    * gravity's component across the path that the tyres hold, gy_path = gy cos xi - (gx +
      gz e) sin xi (the tyres' lateral force is m (ay + gy_path), ay the path's lateral
      acceleration);
    * gravity's component along the path, gx_path = gx cos xi + gy sin xi + gz e cos xi (the
      path's slope: sin of it is gx_path / g; e cos xi the rise of a line that keeps its
      offset on a twisted ribbon).

    gx, gy, gz are gravity in the centre line's frame at s; the terms of second order in
    n tau are left out (2e-4 of the normal curvature at n tau = 0.014: tests/test_road3d.py).
    On the centre line (n = 0,
    xi = 0): gz + w kappa_n, gy, gx (``olap.qss.road``'s)."""
    sig = 1.0 - n * kappa
    kn, tau = road["kappa_n"], road["torsion"]
    second = sig * kn + n * road["dtorsion"] + n * tau * n * (road["dkappa"] + tau * kn) / sig
    curv = (second * cos_xi * cos_xi + 2.0 * tau * cos_xi * sin_xi) / (sig * sig)
    tilt = n * tau / sig  # the surface's normal and the path's tangent tilt by it about l
    gz_app = road["gz"] - road["gx"] * tilt + w * curv
    gy_path = road["gy"] * cos_xi - (road["gx"] + road["gz"] * tilt) * sin_xi
    gx_path = road["gx"] * cos_xi + road["gy"] * sin_xi + road["gz"] * tilt * cos_xi
    return gz_app, gy_path, gx_path
