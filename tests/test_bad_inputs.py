"""Issue 7: a catalogue of bad inputs, each with the error type and a distinctive part of its
message (the file, row or key, and what is allowed); inputs that look bad but are handled (repeated
points, GPS noise, UTM offsets, unbounded apex speeds, bridges); and honest solver statuses.

tests/test_track.py, test_vehicle.py and test_cli.py hold the first bad-input tests; the cases
here extend them (other columns, rows and keys; the same errors reached through files and problem
files, whose messages must name the file).
"""
from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

import olap
from olap import InfeasibleError, ProblemError, Track, TrackError, Vehicle, VehicleError
from olap.cli import main
from olap.errors import OlapWarning
from olap.vehicle.powertrain import PowerLimited
from olap.problem import Problem
from olap.vehicle.tyre import Tyre
from olap.vehicle import Aero

from conftest import ROOT, requires_shared, shared_dir

HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m"
LMP3 = ROOT / "problems" / "vehicles" / "lmp3.toml"
ESTORIL = ROOT / "tracks" / "estoril.toml"


def _ring(radius=100.0, n=60):
    ang = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return radius * np.cos(ang), radius * np.sin(ang)


def _rows(x, y, wr=5.0, wl=6.0, z=None):
    if z is None:
        return [f"{a:.6f},{b:.6f},{wr},{wl}" for a, b in zip(x, y)]
    return [f"{a:.6f},{b:.6f},{wr},{wl},{c:.6f}" for a, b, c in zip(x, y, z)]


RING = _rows(*_ring())


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text if isinstance(text, str) else "\n".join(text) + "\n", encoding="utf-8")
    return path


def _figure_eight(a=300.0, b=150.0, n=120):
    """Lemniscate of Gerono: crosses itself at the origin (t = 0 and pi) at 2 atan(b / a)."""
    t = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return a * np.sin(t), b * np.sin(t) * np.cos(t), t


def _sprint_points():
    """An open sprint: 40 m straight into a right-hand 90-degree corner of radius 15 m."""
    xs = np.arange(0.0, 40.0, 2.0)
    th = np.linspace(0.0, math.pi / 2, 13)[1:]
    x = np.concatenate([xs, 40.0 + 15.0 * np.sin(th), np.full(10, 55.0)])
    y = np.concatenate([np.zeros_like(xs), -15.0 * (1 - np.cos(th)),
                        -15.0 - 2.0 * np.arange(1, 11)])
    return x, y


# ====================================================================== CSV files
CSV_CASES = [
    ("missing y column", ["# x_m,w_tr_right_m,w_tr_left_m"]
     + [",".join(r.split(",")[i] for i in (0, 2, 3)) for r in RING],
     ["missing column(s) y_m", "expected header '# x_m,y_m,w_tr_right_m,w_tr_left_m'"]),
    ("extra value in a row", [HEADER] + RING[:6] + [RING[6] + ",1.0"] + RING[7:],
     ["line 8: 5 values, expected 4 (x_m,y_m,w_tr_right_m,w_tr_left_m)"]),
    ("extra column", ["# x_m,y_m,w_tr_right_m,w_tr_left_m,camber_deg"]
     + [r + ",2.0" for r in RING],
     ["unknown column(s) camber_deg",
      "allowed: x_m, y_m, w_tr_right_m, w_tr_left_m, z_m, banking_deg"]),
    ("text in a width", [HEADER] + RING[:9] + ["95.0,30.0,5.0,wide"] + RING[10:],
     ["line 11, column w_tr_left_m: 'wide' is not a number"]),
    ("inf in x", [HEADER] + RING[:2] + ["inf,10.0,5.0,5.0"] + RING[3:],
     ["line 4, column x_m: inf is not finite"]),
    ("nan elevation", ["# x_m,y_m,w_tr_right_m,w_tr_left_m,z_m"]
     + [r + ",0.0" for r in RING[:20]] + [RING[20] + ",nan"] + [r + ",0.0" for r in RING[21:]],
     ["line 22, column z_m: nan is not finite"]),
    ("negative width", [HEADER] + RING[:4] + ["90.0,40.0,-2.0,5.0"] + RING[5:],
     ["line 6, column w_tr_right_m: track width <= 0 (-2 m)", "widths must be > 0 m"]),
    ("three rows", [HEADER] + RING[:3], ["3 data rows; a track needs at least 4 points"]),
    ("empty file", [HEADER], ["0 data rows"]),
    ("three distinct points", [HEADER] + [RING[0], RING[0], RING[10], RING[20], RING[20]],
     ["only 3 distinct points; need at least 4"]),
]


@pytest.mark.parametrize("case, lines, needles", CSV_CASES, ids=[c[0] for c in CSV_CASES])
def test_bad_csv(tmp_path, case, lines, needles):
    path = _write(tmp_path, "bad.csv", lines)
    with pytest.raises(TrackError) as err:
        Track.from_csv(path)
    msg = str(err.value)
    assert msg.startswith(str(path)), msg  # names the file first
    for needle in needles:
        assert needle in msg, msg


def test_csv_not_utf8(tmp_path):
    path = tmp_path / "latin1.csv"
    path.write_bytes((HEADER + "  # \xe9\n").encode("latin-1") + "\n".join(RING).encode())
    with pytest.raises(TrackError, match="not UTF-8 text .byte 0xe9 on line 1"):
        Track.from_csv(path)


def test_repeated_consecutive_points_are_dropped(tmp_path):
    doubled = []
    for k, row in enumerate(RING):
        doubled += [row] * (3 if k % 7 == 0 else 1)
    doubled.append(RING[0])  # the closing point repeated too
    clean = Track.from_csv(_write(tmp_path, "clean.csv", [HEADER] + RING))
    dup = Track.from_csv(_write(tmp_path, "dup.csv", [HEADER] + doubled))
    assert dup.n_segments == clean.n_segments and dup.length == pytest.approx(clean.length,
                                                                               rel=1e-12)
    # the same spline through the same points (round-off: the recentring mean differs)
    np.testing.assert_allclose(dup.kappa, clean.kappa, rtol=1e-9)
    np.testing.assert_allclose(dup.x, clean.x, rtol=0, atol=1e-9)


# ====================================================================== point arrays
X, Y = _ring()
W = np.full(len(X), 5.0)
POINT_CASES = [
    ("nan y", dict(x=X, y=np.where(np.arange(len(X)) == 4, np.nan, Y), w_left=W, w_right=W),
     "y at point 5 is nan: must be a finite number"),
    ("inf width", dict(x=X, y=Y, w_left=W, w_right=np.where(np.arange(len(X)) == 2, np.inf, W)),
     "w_right at point 3 is inf"),
    ("short column", dict(x=X, y=Y, w_left=W, w_right=W[:-1]),
     "w_right has 59 values for 60 points; every column needs one value per point"),
    ("2-D x", dict(x=np.c_[X, X], y=Y, w_left=W, w_right=W),
     "x must be a 1-D array of numbers (one per point), got shape (60, 2)"),
    ("zero width", dict(x=X, y=Y, w_left=np.where(np.arange(len(X)) == 7, 0.0, W), w_right=W),
     "track width <= 0 at point 8 (w_left = 0 m); widths must be > 0 m"),
    ("text", dict(x=X, y=Y, w_left="wide", w_right=W), "w_left must be an array of numbers"),
    ("closed not a bool", dict(x=X, y=Y, w_left=W, w_right=W, closed="yes"),
     "closed = 'yes': must be true or false"),
    ("allow_crossing not a bool", dict(x=X, y=Y, w_left=W, w_right=W, allow_crossing="yes"),
     "allow_crossing = 'yes': allowed: None (bridges only), true, false"),
]


@pytest.mark.parametrize("case, kw, needle", POINT_CASES, ids=[c[0] for c in POINT_CASES])
def test_bad_points(case, kw, needle):
    with pytest.raises(TrackError) as err:
        Track.from_points(name="ring", **kw)
    assert str(err.value).startswith("ring: ") and needle in str(err.value), str(err.value)


def test_gps_noise_is_smoothed_away_by_default():
    R = 100.0
    rng = np.random.default_rng(7)
    x, y = _ring(R, n=126)  # a point every 5 m, 0.3 m of noise
    x, y = x + rng.normal(0.0, 0.3, x.size), y + rng.normal(0.0, 0.3, y.size)
    w = np.full(x.size, 5.0)
    smooth = Track.from_points(x, y, w, w)
    assert np.abs(smooth.kappa).max() <= 2.0 / R
    assert smooth.kappa.min() > 0.5 / R
    raw = Track.from_points(x, y, w, w, smoothing=0.0)  # interpolating: the noise shows
    assert np.abs(raw.kappa).max() > 5.0 / R and raw.kappa.min() < 0.0


def test_utm_offset_gives_the_same_lap(lmp3):
    x, y = _ring(150.0, n=90)
    x = x * 1.6  # an ellipse: braking and accelerating
    w = np.full(x.size, 6.0)
    here = Track.from_points(x, y, w, w, ds=2.0)
    utm = Track.from_points(x + 4.5e5, y + 5.2e6, w, w, ds=2.0)
    np.testing.assert_allclose(utm.kappa, here.kappa, rtol=1e-6, atol=1e-9)
    t0, t1 = olap.solve_qss(here, lmp3).time, olap.solve_qss(utm, lmp3).time
    assert t1 == pytest.approx(t0, rel=1e-6)
    assert utm.x.mean() == pytest.approx(here.x.mean() + 4.5e5, abs=1e-3)


# a ds too coarse for a point track's hairpins: tests/test_mesh.py
# (test_coarse_point_track_is_an_error_by_lap_time)


# ====================================================================== crossings
def test_figure_eight_at_level_is_an_error(tmp_path):
    x, y, _ = _figure_eight()
    path = _write(tmp_path, "eight.csv", ["# x_m,y_m,w_tr_right_m,w_tr_left_m,z_m"]
                  + _rows(x, y, z=np.zeros_like(x)))
    with pytest.raises(TrackError) as err:
        Track.from_csv(path)
    msg = str(err.value)
    assert msg.startswith(str(path)) and "crosses itself at level at x = " in msg
    assert "0.0 m apart in height, no bridge" in msg
    assert "allowed: crossings over a bridge, >= 3 m apart in z" in msg


def test_figure_eight_over_a_bridge_loads(tmp_path):
    x, y, t = _figure_eight()
    z = 2.5 * (1.0 + np.cos(t))  # 5 m up at t = 0, at ground level at t = pi
    path = _write(tmp_path, "bridge.csv", ["# x_m,y_m,w_tr_right_m,w_tr_left_m,z_m"]
                  + _rows(x, y, z=z))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing to warn about: the elevation shows the bridge
        tr = Track.from_csv(path)
    (c,) = tr.info["crossings"]
    assert c["dz"] == pytest.approx(5.0, abs=0.2)
    assert c["angle"] == pytest.approx(math.degrees(2 * math.atan(0.5)), abs=2.0)


def test_figure_eight_without_elevation_warns(tmp_path):
    x, y, _ = _figure_eight()
    path = _write(tmp_path, "eight.csv", [HEADER] + _rows(x, y))
    with pytest.warns(OlapWarning, match="crosses itself .* taken as a bridge"):
        tr = Track.from_csv(path)
    assert len(tr.info["crossings"]) == 1
    with pytest.raises(TrackError, match="allow_crossing = false; allowed: no crossing"):
        Track.from_csv(path, allow_crossing=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Track.from_csv(path, allow_crossing=True)


def test_near_parallel_overlap_is_an_error():
    x, y, _ = _figure_eight(b=25.0)  # crosses at 2 atan(25 / 300) = 9.5 deg
    w = np.full(x.size, 4.0)
    with pytest.raises(TrackError) as err:
        Track.from_points(x, y, w, w, name="fold")
    msg = str(err.value)
    assert msg.startswith("fold: the centre line overlaps itself at x = ")
    assert "near-parallel crossing, not a bridge" in msg and "allowed: crossings over a bridge, " \
        "at >= 30 deg" in msg
    Track.from_points(x, y, w, w, allow_crossing=True)  # opt out


def test_small_loop_is_a_knot_not_a_bridge():
    """A curl of ~25 m on a 200 m-radius ring: crosses itself steeply, but two passes 13 m apart
    along the track cannot be a bridge."""
    t = np.linspace(0.0, 2 * math.pi, 2000, endpoint=False)
    bump = 20.0 * np.exp(-(np.angle(np.exp(1j * t)) / 0.08) ** 2)
    x = 200.0 * np.cos(t) + bump * np.cos(40 * t)
    y = 200.0 * np.sin(t) + bump * np.sin(40 * t)
    w = np.full(t.size, 5.0)
    with pytest.raises(TrackError) as err:
        Track.from_points(x, y, w, w, ds=1.0, name="curl")
    msg = str(err.value)
    assert msg.startswith("curl: the centre line loops on itself at x = ")
    assert "a knot of the spline" in msg and "allowed: crossings over a bridge, passes >= 50 m " \
        "apart" in msg


def test_out_of_order_points_make_a_cusp():
    x, y = _ring(100.0, n=126)
    x[[10, 11]], y[[10, 11]] = x[[11, 10]], y[[11, 10]]  # two points swapped
    w = np.full(x.size, 5.0)
    with pytest.raises(TrackError) as err:
        Track.from_points(x, y, w, w, smoothing=0.0, name="swapped")
    msg = str(err.value)
    assert msg.startswith("swapped: the centre line turns back on itself at s = 55 m")
    assert "out-of-order or noisy points?" in msg and "try a larger smoothing (now 0 m RMS)" \
        in msg
    Track.from_points(x, y, w, w)  # the default smoothing irons the swap out


@requires_shared
def test_suzuka_bridge_keeps_loading():
    path = shared_dir() / "tracks" / "Suzuka.csv"
    with pytest.warns(OlapWarning, match="Suzuka.csv: the centre line crosses itself"):
        tr = Track.from_csv(path, ds=5.0)
    (c,) = tr.info["crossings"]
    assert 2400 < c["s1"] < 2700 and 4800 < c["s2"] < 5100 and c["angle"] > 45
    with pytest.raises(TrackError, match=r"Suzuka.csv: the centre line crosses itself .*s = 25"):
        Track.from_csv(path, ds=5.0, allow_crossing=False)


@requires_shared
def test_no_other_circuit_crosses_itself():
    with warnings.catch_warnings():
        warnings.simplefilter("error", OlapWarning)
        for path in sorted((shared_dir() / "tracks").glob("*.csv")):
            if path.stem != "Suzuka":
                assert "crossings" not in Track.from_csv(path, ds=5.0).info, path


# ====================================================================== GeoJSON
def _lonlat_ring(n=30, r_deg=0.004):
    ang = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    pts = [[-9.39 + r_deg * math.cos(a), 38.75 + r_deg * math.sin(a)] for a in ang]
    return pts + [pts[0]]


GEOJSON_CASES = [
    ("only points", {"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [-9.39, 38.75]},
         "properties": {}}]}, "no LineString found"),
    ("null geometry", {"type": "Feature", "geometry": None, "properties": {}},
     "no LineString found"),
    ("latitude 95", {"type": "LineString", "coordinates": _lonlat_ring()[:2] + [[-9.39, 95.0]]
                     + _lonlat_ring()[3:]},
     "point 3 is [-9.39, 95]; allowed: lon in [-180, 180], lat in [-90, 90]"),
    ("longitude -200", {"type": "LineString", "coordinates": [[-200.0, 38.75]]
                        + _lonlat_ring()[1:]}, "point 1 is [-200, 38.75]"),
    ("text coordinates", {"type": "LineString", "coordinates": [["a", "b"]] * 5},
     "LineString coordinates are not numbers"),
]


@pytest.mark.parametrize("case, obj, needle", GEOJSON_CASES, ids=[c[0] for c in GEOJSON_CASES])
def test_bad_geojson(tmp_path, case, obj, needle):
    path = _write(tmp_path, "t.geojson", json.dumps(obj))
    with pytest.raises(TrackError) as err:
        Track.from_geojson(path)
    assert str(err.value).startswith(str(path)) and needle in str(err.value), str(err.value)


def test_geojson_nan_coordinates(tmp_path):
    coords = _lonlat_ring()
    coords[4] = [float("nan"), 38.75]
    path = _write(tmp_path, "nan.geojson", json.dumps({"type": "LineString",
                                                        "coordinates": coords}))
    with pytest.raises(TrackError, match="non-finite coordinates"):
        Track.from_geojson(path)


# ====================================================================== vehicle files
ICE = ('[vehicle.powertrain]\ntype = "ice"\nrpm = [1000.0, 5000.0, 7000.0]\n'
       'torque = [300.0, 500.0, 400.0]\ngear_ratios = [3.0, 2.0, 1.5]\n')
VEHICLE_CASES = [
    ("zero mass", "[vehicle]\nmass = 0.0\n", "vehicle.mass = 0.0: must be a finite number > 0"),
    ("negative mass", "[vehicle]\nmass = -800\n", "vehicle.mass = -800.0: must be a finite "
                                                   "number > 0"),
    ("mass as text", '[vehicle]\nmass = "800 kg"\n', "vehicle.mass = '800 kg': must be a number"),
    ("pdx1 zero", "[vehicle]\nmass = 900.0\n[vehicle.tyre]\npdx1 = 0.0\n",
     "vehicle.tyre.pdx1 = 0.0: must be > 0 (a friction coefficient must be positive)"),
    ("pdy1 negative", "[vehicle]\nmass = 900.0\n[vehicle.tyre]\npdy1 = -1.2\n",
     "vehicle.tyre.pdy1 = -1.2: must be > 0"),
    ("lambda_muy zero", "[vehicle]\nmass = 900.0\n[vehicle.tyre]\nlambda_muy = 0.0\n",
     "vehicle.tyre.lambda_muy = 0.0: must be > 0"),
    ("rpm not increasing", "[vehicle]\nmass = 900.0\n" + ICE.replace("5000.0, 7000.0",
                                                                     "7000.0, 5000.0"),
     "vehicle.powertrain.rpm: must be strictly increasing, got [1000.0, 7000.0, 5000.0]"),
    ("gear ratios ascending", "[vehicle]\nmass = 900.0\n" + ICE.replace("3.0, 2.0, 1.5",
                                                                        "1.5, 2.0, 3.0"),
     "gear_ratios: must be strictly descending (1st gear first), got [1.5, 2.0, 3.0]"),
    ("zero torque", "[vehicle]\nmass = 900.0\n" + ICE.replace("300.0, 500.0, 400.0",
                                                              "0.0, 0.0, 0.0"),
     "vehicle.powertrain.torque: must be >= 0 with a positive maximum"),
    ("zero power", "[vehicle]\nmass = 900.0\n[vehicle.powertrain]\nmax_power = 0.0\n",
     "vehicle.powertrain.max_power = 0.0: must be a finite number > 0"),
    ("zero electric power", '[vehicle]\nmass = 900.0\n[vehicle.powertrain]\ntype = "electric"\n'
     'max_power = 0\n', "vehicle.powertrain.max_power = 0.0: must be a finite number > 0"),
    ("rpm as text", "[vehicle]\nmass = 900.0\n" + ICE.replace("[1000.0, 5000.0, 7000.0]",
                                                              '"1000-7000"'),
     "vehicle.powertrain.rpm: must be an array of numbers"),
    ("powertrain as text", '[vehicle]\nmass = 900.0\npowertrain = "ice"\n',
     "vehicle.powertrain = 'ice': must be a table"),
    ("aero as array", "[vehicle]\nmass = 900.0\naero = [0.8, 2.4]\n",
     "vehicle.aero must be a table"),
    ("powertrain type as array", '[vehicle]\nmass = 900.0\n[vehicle.powertrain]\n'
     'type = ["ice"]\n', "vehicle.powertrain.type = ['ice']: allowed: 'power', 'ice', "
                         "'electric'"),
    ("typo in powertrain", "[vehicle]\nmass = 900.0\n[vehicle.powertrain]\nmax_powr = 2e5\n",
     "[vehicle.powertrain] (type = 'power'): unknown key 'max_powr' (did you mean 'max_power'?)"),
    ("typo in vehicle", "[vehicle]\nmas = 900.0\n",
     "[vehicle]: unknown key 'mas' (did you mean 'mass'?); allowed: aero, mass"),
    ("lift beats weight", "[vehicle]\nmass = 900.0\n[vehicle.aero]\ncla = -8.0\n",
     "vehicle.aero.cla = -8.0: the aerodynamic lift exceeds the car's weight"),
    ("syntax error", "[vehicle]\nmass = 900.0\n[vehicle.aero]\ncda = 0.8\ncla = 2..4\n",
     "TOML syntax error: Expected newline or end of document after a statement (at line 5"),
]


@pytest.mark.parametrize("case, text, needle", VEHICLE_CASES, ids=[c[0] for c in VEHICLE_CASES])
def test_bad_vehicle_file(tmp_path, case, text, needle):
    path = _write(tmp_path, "car.toml", text)
    with pytest.raises(VehicleError) as err:
        Vehicle.from_toml(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: ") and needle in msg, msg


def test_huge_downforce_is_capped_not_an_error():
    """Grip growing with load faster than the cornering demand: no apex speed, the speed cap."""
    car = Vehicle(mass=600.0, aero=Aero(cda=1.0, cla=30.0), tyre=Tyre(pdx2=0.0, pdy2=0.0),
                  powertrain=PowerLimited(400e3))
    for track in (Track.circle(100.0, ds=2.0), Track.from_toml(ESTORIL, ds=5.0)):
        lap = olap.solve_qss(track, car)
        assert lap.success and lap.status == "ok", lap.message
        assert np.all(lap.v <= car.speed_cap + 1e-9)
        assert np.all(np.isfinite(lap.channels["v_apex_mps"]))
        assert np.mean(lap.channels["v_apex_mps"] == car.speed_cap) > 0.9
    assert car.apex_speed(1 / 100.0) == car.speed_cap


# ====================================================================== problem files
def _problem(tmp_path, text, name="p.toml"):
    return _write(tmp_path, name, text)


GOOD_TRACK = f'[track]\nfile = "{ESTORIL}"\nds = 5.0\n'
GOOD_VEHICLE = f'[vehicle]\nfile = "{LMP3}"\n'
PROBLEM_CASES = [
    ("syntax error", 'name = "x"\n' + GOOD_TRACK + 'smoothing = "0.5\n' + GOOD_VEHICLE,
     ProblemError, "TOML syntax error: Illegal character '\\n' (at line 5"),
    ("typo top level", GOOD_TRACK + GOOD_VEHICLE + '[solvr]\nmethod = "qss"\n', ProblemError,
     "unknown key 'solvr' (did you mean 'solver'?); allowed: description, name, reference, "
     "solver, stint, track, vehicle"),
    ("typo in [track]", GOOD_TRACK + "smoothin = 0.5\n" + GOOD_VEHICLE, ProblemError,
     "[track]: unknown key 'smoothin' (did you mean 'smoothing'?); allowed: allow_crossing"),
    ("typo in [solver]", GOOD_TRACK + GOOD_VEHICLE + "[solver]\nmax_iters = 100\n", ProblemError,
     "[solver]: unknown key 'max_iters' (did you mean 'max_iter'?)"),
    ("typo in inline [vehicle]", GOOD_TRACK + "[vehicle]\nmass = 900.0\n[vehicle.areo]\n"
     "cda = 1.0\n", VehicleError, "[vehicle]: unknown key 'areo' (did you mean 'aero'?)"),
    ("track as a string", f'track = "{ESTORIL}"\n' + GOOD_VEHICLE, ProblemError,
     f"track = '{ESTORIL}': must be a table ([track] with file = ...)"),
    ("solver as an array", 'solver = ["qss"]\n' + GOOD_TRACK + GOOD_VEHICLE,
     ProblemError, "solver = ['qss']: must be a table ([solver])"),
    ("ds as text", GOOD_TRACK.replace("5.0", '"5"') + GOOD_VEHICLE, TrackError,
     "ds = '5': must be a step in [0.05, 50] m"),
    ("track file as a number", "[track]\nfile = 3\n" + GOOD_VEHICLE, ProblemError,
     "[track] file = 3: must be a string (a path to a .csv, .geojson or .toml)"),
    ("vehicle file as a number", GOOD_TRACK + "[vehicle]\nfile = 3\n", ProblemError,
     "[vehicle] file = 3: must be a string"),
    ("max_iter as text", GOOD_TRACK + GOOD_VEHICLE + '[solver]\nmax_iter = "many"\n',
     ProblemError, "[solver] max_iter = 'many': must be a positive integer"),
    ("negative tol", GOOD_TRACK + GOOD_VEHICLE + "[solver]\ntol = -1e-6\n", ProblemError,
     "[solver] tol = -1e-06: must be a positive number"),
    ("ipopt not a table", GOOD_TRACK + GOOD_VEHICLE + "[solver]\nipopt = 3\n", ProblemError,
     "[solver] ipopt = 3: must be a table of IPOPT options"),
    ("retry as text", GOOD_TRACK + GOOD_VEHICLE + '[solver]\nretry = "yes"\n', ProblemError,
     "[solver] retry = 'yes': must be true or false"),
    ("start speed on a closed lap", GOOD_TRACK + "start_speed = 20.0\n" + GOOD_VEHICLE,
     ProblemError, "[track] start_speed = 20.0 on a closed lap, which has no start speed; "
                   "allowed: start_speed with closed = false"),
    ("missing track file", '[track]\nfile = "nowhere/track.csv"\n' + GOOD_VEHICLE, TrackError,
     "nowhere/track.csv: file not found"),
    ("missing vehicle file", GOOD_TRACK + '[vehicle]\nfile = "cars/none.toml"\n', VehicleError,
     "[vehicle] file = 'cars/none.toml': "),
    ("vehicle file with extra keys", GOOD_TRACK + GOOD_VEHICLE + "mass = 950.0\n", ProblemError,
     "[vehicle] with 'file' takes no other keys (found mass); allowed: file alone"),
    ("inline segment width as text", '[track]\nclosed = false\nwidth = "wide"\n'
     '[[track.segment]]\ntype = "straight"\nlength = 100.0\n' + GOOD_VEHICLE, TrackError,
     "width = 'wide': must be a finite number > 0 m"),
]


@pytest.mark.parametrize("case, text, error, needle", PROBLEM_CASES,
                         ids=[c[0] for c in PROBLEM_CASES])
def test_bad_problem_file(tmp_path, case, text, error, needle):
    path = _problem(tmp_path, text)
    with pytest.raises(error) as err:
        Problem.from_toml(path)
    msg = str(err.value)
    assert type(err.value) is error
    assert msg.startswith(f"{path}: "), msg  # the problem file first
    assert needle in msg, msg
    resolved = {"missing track file": tmp_path / "nowhere" / "track.csv",
                "missing vehicle file": tmp_path / "cars" / "none.toml"}.get(case)
    if resolved:  # the missing file's resolved path
        assert f"{resolved}: file not found" in msg, msg


def test_vehicle_file_syntax_error_names_both_files(tmp_path):
    car = _write(tmp_path, "car.toml", "[vehicle]\nmass = 900.0\n\n[vehicle.tyre\npdy1 = 1.5\n")
    path = _problem(tmp_path, GOOD_TRACK + '[vehicle]\nfile = "car.toml"\n')
    with pytest.raises(VehicleError) as err:
        Problem.from_toml(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: [vehicle] file = 'car.toml': {car}: TOML syntax error")
    assert "line 4" in msg


def test_problem_path_is_a_folder(tmp_path):
    with pytest.raises(ProblemError, match=r"cannot read \(Is a directory\)"):
        Problem.from_toml(tmp_path)
    with pytest.raises(ProblemError, match="file not found"):
        Problem.from_toml(tmp_path / "problem.toml")


@requires_shared
def test_problem_allow_crossing_reaches_the_track(tmp_path):
    suzuka = shared_dir() / "tracks" / "Suzuka.csv"
    path = _problem(tmp_path, f'[track]\nfile = "{suzuka}"\nds = 5.0\nallow_crossing = false\n'
                    + GOOD_VEHICLE)
    with pytest.raises(TrackError, match=r"p.toml: .*Suzuka.csv: the centre line crosses"):
        Problem.from_toml(path)


def test_cli_output_folder_is_a_file(tmp_path, capsys):
    out = _write(tmp_path, "taken", "not a folder\n")
    assert main(["solve", "--ds", "5", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("olap: error: ")
    assert f"cannot write ({out} is a file, not a folder)" in err[0]
    assert out.read_text() == "not a folder\n"


# ====================================================================== honest statuses
@pytest.fixture(scope="module")
def sprint_csv(tmp_path_factory):
    x, y = _sprint_points()
    folder = tmp_path_factory.mktemp("sprint")
    return _write(folder, "sprint.csv", [HEADER] + _rows(x, y, 4.0, 4.0))


def test_sprint_too_fast_for_the_first_corner(sprint_csv, lmp3, tmp_path, capsys):
    tr = Track.from_csv(sprint_csv, closed=False, start_speed=60.0)
    qss = olap.solve_qss(tr, lmp3)
    assert not qss.success and qss.status == "infeasible"
    assert "start speed 60.00 m/s (216.0 km/h) is above the" in qss.message
    assert "brake for the corner at s = " in qss.message
    ocp = olap.solve_ocp(tr, lmp3, warm_start=qss)
    assert not ocp.success and "start speed 60.00 m/s" in ocp.message
    assert olap.solve_qss(tr.with_start_speed(10.0), lmp3).success  # slow enough: fine
    path = _problem(tmp_path, f'[track]\nfile = "{sprint_csv}"\nclosed = false\n'
                    f'start_speed = 60.0\n' + GOOD_VEHICLE)
    out = tmp_path / "out"
    assert main(["solve", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("olap: error: point mass, QSS, centre line: "
                                               "infeasible: start speed 60.00")
    assert not (out / "lap.csv").exists()


def test_energy_budget_of_one_percent_is_infeasible():
    pb = Problem.from_toml(ROOT / "problems" / "electric_estoril.toml", ds=5.0)
    qss = olap.solve_qss(pb.track, pb.vehicle)
    e_qss = olap.energy(qss, pb.vehicle).store
    from olap.planning import solve_with_budget

    # an early IPOPT stop (80 iterations, no retry) must not hide the infeasibility either
    with pytest.raises(InfeasibleError) as err:
        solve_with_budget(pb.track, pb.vehicle, 0.01 * e_qss, warm_start=qss,
                          ipopt={"max_iter": 80}, retry=False)
    msg = str(err.value)
    assert f"energy budget {0.01 * e_qss / 3.6e6:.3f} kWh is below the" in msg
    assert "kWh the car needs to finish the lap" in msg
