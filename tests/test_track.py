"""Tracks: geometry of the three sources, the bundled Estoril, real circuits, bad input."""
from __future__ import annotations

import json
import warnings
import math

import numpy as np
import pytest

import olap
from olap import Track, TrackError
from olap.errors import OlapWarning

from conftest import ROOT, requires_shared, shared_file

HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m"


def _circle_rows(radius=100.0, n=40, w_right=5.0, w_left=6.0):
    ang = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return [f"{radius * math.cos(a):.6f},{radius * math.sin(a):.6f},{w_right},{w_left}"
            for a in ang]


def _write(tmp_path, name, lines):
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# ---------------------------------------------------------------------- segment tables
def test_circle_geometry_is_exact():
    R = 50.0
    tr = Track.circle(R, ds=1.0)
    assert tr.closed and tr.start_speed is None
    assert len(tr.s) == tr.n_segments + 1
    # length and step: 2 pi R split into round(2 pi R / ds) equal segments
    assert tr.length == pytest.approx(2 * math.pi * R, rel=1e-12)
    assert tr.n_segments == round(2 * math.pi * R)
    np.testing.assert_allclose(np.diff(tr.s), tr.ds, rtol=1e-9)
    # curvature exactly 1/R, positions on the circle (round-off only), heading +2 pi
    np.testing.assert_allclose(tr.kappa, 1.0 / R, rtol=1e-9)
    cx, cy = tr.x[:-1].mean(), tr.y[:-1].mean()
    np.testing.assert_allclose(np.hypot(tr.x - cx, tr.y - cy), R, rtol=1e-9)
    assert tr.heading[-1] - tr.heading[0] == pytest.approx(2 * math.pi, abs=1e-9)
    assert tr.closure_gap < 1e-9
    assert (tr.x[-1], tr.y[-1]) == (tr.x[0], tr.y[0])
    np.testing.assert_allclose(tr.w_left, 5.0)
    right = Track.circle(R, ds=1.0, direction="right")
    np.testing.assert_allclose(right.kappa, -1.0 / R, rtol=1e-9)


def test_straight_with_grade():
    grade = 0.05
    tr = Track.straight(300.0, ds=2.0, start_speed=12.0, grade=grade)
    assert not tr.closed and tr.start_speed == 12.0
    assert len(tr.s) == 151 and tr.length == pytest.approx(300.0)
    np.testing.assert_allclose(tr.kappa, 0.0, atol=1e-15)
    np.testing.assert_allclose(tr.grade, grade, rtol=1e-12)
    assert tr.z[-1] - tr.z[0] == pytest.approx(300.0 * math.tan(grade), rel=1e-12)
    np.testing.assert_allclose(tr.x, tr.s, atol=1e-9)


def test_segment_table_has_nodes_at_the_joints():
    """Straight 100 m, then a left arc R = 20 m of a quarter turn, ds = 1 m: a node at the
    joint carries the arc (the tighter side: the speed there must respect it), a node
    ds^2 / 40 m = 0.025 m before it is the last of the straight, and every node inside a
    segment carries that segment's curvature exactly (no cell averages across a joint)."""
    R = 20.0
    segs = [{"type": "straight", "length": 100.0},
            {"type": "arc", "length": 0.5 * math.pi * R, "radius": R, "direction": "left"}]
    tr = Track.from_segments(segs, ds=1.0, closed=False)
    j = int(np.nonzero(tr.s == 100.0)[0][0])  # the joint is a node, exactly
    assert tr.kappa[j] == 1.0 / R
    assert tr.s[j] - tr.s[j - 1] == pytest.approx(tr.ds ** 2 / 40.0, rel=1e-9)  # ds ~ 1.003
    assert tr.kappa[j - 1] == 0.0
    np.testing.assert_array_equal(tr.kappa[:j], 0.0)
    np.testing.assert_array_equal(tr.kappa[j:], 1.0 / R)
    # the rest of each segment in equal steps; round(length / ds) segments in all
    steps = np.diff(tr.s)
    np.testing.assert_allclose(steps[: j - 1], steps[0], rtol=1e-9)
    np.testing.assert_allclose(steps[j:], steps[j], rtol=1e-9)
    assert tr.n_segments == round(tr.length / 1.0)
    assert tr.ds == pytest.approx(tr.length / tr.n_segments, rel=1e-15)  # the nominal step
    # heading integrates exactly: a quarter turn at the end, and the end point of the arc
    assert tr.heading[-1] == pytest.approx(math.pi / 2, abs=1e-12)
    assert tr.heading[j] == pytest.approx(0.0, abs=1e-15)
    assert tr.x[-1] == pytest.approx(100.0 + R, abs=1e-9)
    assert tr.y[-1] == pytest.approx(R, abs=1e-9)
    np.testing.assert_allclose(np.hypot(tr.x[j:] - 100.0, tr.y[j:] - R), R, rtol=1e-12)


def test_segment_joint_node_takes_the_tighter_side_and_grade():
    """Arc R = 30 m (right) into a straight with a grade: the joint node is the arc's, with its
    grade; the short cell is on the straight; a joint whose sides agree has no short cell."""
    segs = [{"type": "straight", "length": 50.0}, {"type": "straight", "length": 50.0},
            {"type": "arc", "length": 40.0, "radius": 30.0, "direction": "right", "dz": 0.4},
            {"type": "straight", "length": 60.0, "dz": -3.0}]
    tr = Track.from_segments(segs, ds=2.0, closed=False)
    j = int(np.nonzero(tr.s == 140.0)[0][0])
    assert tr.kappa[j] == -1.0 / 30.0 and tr.grade[j] == pytest.approx(math.atan(0.01))
    assert tr.s[j + 1] - tr.s[j] == pytest.approx(tr.ds ** 2 / 40.0)  # into the straight
    assert tr.kappa[j + 1] == 0.0 and tr.grade[j + 1] == pytest.approx(math.atan(-0.05))
    assert tr.z[-1] == pytest.approx(-2.6, abs=1e-12)
    # the two level straights agree: their joint at 50 m is a node, without a short cell
    k = int(np.nonzero(tr.s == 50.0)[0][0])
    assert min(tr.s[k + 1] - tr.s[k], tr.s[k] - tr.s[k - 1]) > 1.9


def test_segment_arc_too_coarse_names_the_arc():
    segs = [{"type": "straight", "length": 200.0},
            {"type": "arc", "length": 15.0 * math.pi, "radius": 15.0, "direction": "left"},
            {"type": "straight", "length": 100.0}]
    with pytest.raises(TrackError) as err:
        Track.from_segments(segs, ds=50.0, closed=False, name="hook")
    msg = str(err.value)
    # a 180 deg arc of 47 m in one step: 180 deg > 115 deg
    assert msg.startswith("hook: ds = 50 m is too coarse for segment 2 (an arc of radius 15.0 m, "
                          "47.1 m long): one 47.12 m step")
    assert "step turns by 180 deg there; allowed: a step that turns by at most 115 deg, here " \
        "ds <= " in msg
    ok = float(msg.rsplit("ds <= ", 1)[1].split(" m")[0])
    assert 20.0 < ok < 50.0
    Track.from_segments(segs, ds=ok, closed=False)  # the suggested step builds
    with pytest.raises(TrackError, match="too coarse for segment 2"):
        Track.from_segments(segs, ds=ok + 0.5, closed=False)


def test_closed_track_node_arrays_are_periodic(estoril):
    for arr in (estoril.x, estoril.y, estoril.z, estoril.w_left, estoril.w_right):
        assert arr[-1] == arr[0]
    # node N is node 0 again: the same table segment's curvature and grade, exactly
    for arr in (estoril.kappa, estoril.grade):
        assert arr[-1] == arr[0]
    assert len(estoril.s) == estoril.n_segments + 1


# ---------------------------------------------------------------------- bundled Estoril
def test_estoril_segment_table(estoril):
    assert estoril.closed
    # the authored table is fitted to 4182.0 m (the current layout)
    assert estoril.length == pytest.approx(4182.0, abs=1.0)
    # clockwise: -2 pi of heading (segment tables integrate the heading exactly)
    assert estoril.heading[-1] - estoril.heading[0] == pytest.approx(-2 * math.pi, abs=1e-6)
    corners = estoril.corners()
    assert len(corners) == 13
    assert [c[0] for c in corners] == list(range(1, 14))
    dirs = [c[4] for c in corners]
    assert dirs.count("left") == 4 and dirs.count("right") == 9  # as the table's header says
    for _, a, apex, b, _ in corners:
        assert 0.0 <= a <= apex <= b <= estoril.length
    # ~40 m of authored elevation range, closing on itself
    assert np.ptp(estoril.z) == pytest.approx(40.0, abs=0.5)
    assert estoril.closure_gap < 0.05


# ---------------------------------------------------------------------- CSV (racetrack-db)
def test_csv_circle_round_trip(tmp_path):
    R = 100.0
    path = _write(tmp_path, "ring.csv", [HEADER] + _circle_rows(R))
    tr = Track.from_csv(path, ds=2.0)
    assert tr.closed and tr.name == "ring"
    # a 40-point polygon through a circle, smoothing 0.5 m RMS: within 0.05 % of 2 pi R
    assert tr.length == pytest.approx(2 * math.pi * R, rel=5e-4)
    # interpolating (smoothing 0) through points of a circle: the cubic spline's curvature
    # is 1/R within 0.5 % (0.2 % measured; ripple between the 16 m spaced points)
    exact = Track.from_csv(path, ds=2.0, smoothing=0.0)
    np.testing.assert_allclose(exact.kappa, 1.0 / R, rtol=5e-3)
    assert tr.heading[-1] - tr.heading[0] == pytest.approx(2 * math.pi, abs=1e-9)
    # the columns are right/left in the file, left/right in the track
    np.testing.assert_allclose(tr.w_right, 5.0)
    np.testing.assert_allclose(tr.w_left, 6.0)
    # a header without '#' and no header at all (4 columns) read the same
    for name, lines in (("plain.csv", [HEADER.lstrip("# ")] + _circle_rows(R)),
                        ("bare.csv", _circle_rows(R))):
        other = Track.from_csv(_write(tmp_path, name, lines), ds=2.0)
        np.testing.assert_allclose(other.kappa, tr.kappa, rtol=1e-12)


@requires_shared
def test_spa_csv_loads_closed(spa5):
    tr = spa5
    assert tr.closed and tr.name == "Spa"
    assert 6900.0 < tr.length < 7100.0  # 7.004 km circuit
    assert tr.ds == pytest.approx(5.0, rel=2e-3)
    assert tr.heading[-1] - tr.heading[0] == pytest.approx(-2 * math.pi, abs=1e-6)
    assert np.all(tr.w_left > 0) and np.all(tr.w_right > 0)
    assert 10 <= len(tr.corners()) <= 25


@pytest.mark.parametrize("case, lines, needle", [
    ("missing column", ["# x_m,y_m,w_tr_right_m"] + [",".join(r.split(",")[:3])
                                                    for r in _circle_rows()],
     "missing column(s) w_tr_left_m"),
    ("text in a number", [HEADER] + _circle_rows()[:5] + ["1.0,abc,5,5"] + _circle_rows()[6:],
     "'abc' is not a number"),
    ("NaN", [HEADER] + _circle_rows()[:5] + ["1.0,nan,5,5"] + _circle_rows()[6:],
     "not finite"),
    ("too few points", [HEADER] + _circle_rows()[:3], "at least 4"),
    ("zero width", [HEADER] + _circle_rows()[:5] + ["90.0,40.0,0.0,5.0"] + _circle_rows()[6:],
     "width <= 0"),
    ("wrong value count", [HEADER] + _circle_rows()[:5] + ["1,2,3"] + _circle_rows()[6:],
     "3 values, expected 4"),
    ("unknown column", ["# x_m,y_m,w_tr_right_m,w_tr_left_m,speed"]
     + [r + ",1" for r in _circle_rows()], "unknown column(s) speed"),
    ("one repeated point", [HEADER] + [_circle_rows()[0]] * 10, "distinct points"),
])
def test_csv_bad_input(tmp_path, case, lines, needle):
    path = _write(tmp_path, "bad.csv", lines)
    with pytest.raises(TrackError) as err:
        Track.from_csv(path)
    msg = str(err.value)
    assert needle in msg
    assert str(path) in msg  # names the file
    if case in ("text in a number", "NaN", "wrong value count"):
        assert "line 7" in msg  # and the line (header is line 1)


def test_csv_missing_file(tmp_path):
    with pytest.raises(TrackError, match="file not found"):
        Track.from_csv(tmp_path / "nope.csv")


# ---------------------------------------------------------------------- GeoJSON
@requires_shared
def test_geojson_estoril_outline():
    path = shared_file("tracks/geojson/pt-1972.geojson")
    tr = Track.from_geojson(path, width=12.0, ds=2.0)
    assert tr.closed
    assert 4100.0 <= tr.length <= 4250.0
    # clockwise circuit: the heading turns by -2 pi over the lap (exactly, by periodicity)
    assert tr.heading[-1] - tr.heading[0] == pytest.approx(-2 * math.pi, abs=1e-6)
    np.testing.assert_allclose(tr.w_left + tr.w_right, 12.0)
    assert tr.name == "Autódromo do Estoril"  # the feature's Name property


def _geojson(tmp_path, obj, name="t.geojson"):
    path = tmp_path / name
    path.write_text(json.dumps(obj) if not isinstance(obj, str) else obj, encoding="utf-8")
    return path


def _lonlat_ring(n=30, r_deg=0.004):
    ang = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    pts = [[-9.39 + r_deg * math.cos(a), 38.75 + r_deg * math.sin(a)] for a in ang]
    return pts + [pts[0]]


def test_geojson_synthetic_ring_counter_clockwise(tmp_path):
    path = _geojson(tmp_path, {"type": "LineString", "coordinates": _lonlat_ring()})
    tr = Track.from_geojson(path, width=10.0)
    assert tr.closed  # first == last point
    assert tr.heading[-1] - tr.heading[0] == pytest.approx(2 * math.pi, abs=1e-9)
    open_tr = Track.from_geojson(path, closed=False, start_speed=5.0)
    assert not open_tr.closed and open_tr.start_speed == 5.0


@pytest.mark.parametrize("obj, kw, needle", [
    ("{not json", {}, "not valid JSON"),
    ({"type": "FeatureCollection", "features": []}, {}, "no LineString"),
    ({"type": "LineString", "coordinates": [1.0, 2.0, 3.0, 4.0]}, {}, "[lon, lat] pairs"),
    ({"type": "LineString", "coordinates": [[500.0, 38.0], [501.0, 38.0], [502.0, 38.1],
                                            [500.0, 38.2]]}, {}, "lon/lat in degrees"),
    ({"type": "LineString", "coordinates": _lonlat_ring()}, {"width": 0.0}, "width = 0.0"),
])
def test_geojson_bad_input(tmp_path, obj, kw, needle):
    path = _geojson(tmp_path, obj)
    with pytest.raises(TrackError) as err:
        Track.from_geojson(path, **kw)
    assert needle in str(err.value)


# ---------------------------------------------------------------------- bad segment tables
QUARTER = {"type": "arc", "length": 0.5 * math.pi * 30.0, "radius": 30.0, "direction": "left"}


@pytest.mark.parametrize("segs, kw, needle", [
    ([{"type": "straight", "length": 100.0}, QUARTER, QUARTER], {}, "must turn by +-360 deg"),
    ([QUARTER] * 4 + [{"type": "straight", "length": 50.0, "dz": 2.0}], {},
     "return to its start height"),
    ([{"type": "straight", "lenght": 100.0}], {"closed": False},
     "did you mean 'length'"),
    ([{"type": "bend", "length": 100.0}], {"closed": False}, "allowed: 'straight', 'arc'"),
    ([dict(QUARTER, direction="up")], {"closed": False}, "direction = 'up'"),
    ([dict(QUARTER, radius=0.0)], {"closed": False}, "radius = 0.0: must be > 0"),
    ([{"type": "straight", "length": -5.0}], {"closed": False}, "length = -5.0"),
    ([{"type": "straight", "length": "long"}], {"closed": False}, "must be a finite number"),
    ([{"type": "straight", "length": 100.0, "width": 0.0}], {"closed": False},
     "width = 0.0: must be > 0"),
    ([], {}, "non-empty"),
    ([{"type": "straight", "length": 100.0}], {"closed": False, "start_speed": -1.0},
     "start_speed = -1.0"),
])
def test_segments_bad_input(segs, kw, needle):
    with pytest.raises(TrackError) as err:
        Track.from_segments(segs, **kw)
    assert needle in str(err.value)


@pytest.mark.parametrize("ds", [0.0, 0.01, 60.0, float("nan"), -2.0, "2"])
def test_ds_out_of_range(ds, tmp_path):
    with pytest.raises(TrackError, match=r"must be a step in \[0.05, 50\] m"):
        Track.circle(30.0, ds=ds)
    path = _write(tmp_path, "ring.csv", [HEADER] + _circle_rows())
    with pytest.raises(TrackError, match=r"must be a step in \[0.05, 50\] m"):
        Track.from_csv(path, ds=ds)


def test_ds_bool_is_rejected():
    with pytest.raises(TrackError):
        Track.circle(30.0, ds=True)


def test_track_toml_errors(tmp_path):
    syntax = tmp_path / "syntax.toml"
    syntax.write_text('name = "x"\n[[segment]]\ntype = "straight"\nlength = = 3\n')
    with pytest.raises(TrackError) as err:
        Track.from_toml(syntax)
    assert "line 4" in str(err.value) and str(syntax) in str(err.value)
    typo = tmp_path / "typo.toml"
    typo.write_text('nmae = "x"\n[[segment]]\ntype = "straight"\nlength = 3.0\n')
    with pytest.raises(TrackError, match="did you mean 'name'"):
        Track.from_toml(typo)
    empty = tmp_path / "empty.toml"
    empty.write_text('name = "x"\n')
    with pytest.raises(TrackError, match=r"no \[\[segment\]\] tables"):
        Track.from_toml(empty)
    # an error inside a segment names the file once
    open_ = tmp_path / "notclosed.toml"
    open_.write_text('[[segment]]\ntype = "straight"\nlength = 100.0\n')
    with pytest.raises(TrackError) as err:
        Track.from_toml(open_)
    assert str(err.value).startswith(str(open_)) and str(err.value).count(str(open_)) == 1
    assert "360" in str(err.value)


def test_unknown_track_extension(tmp_path):
    with pytest.raises(TrackError, match="unknown track file type '.txt'"):
        Track.from_file(tmp_path / "track.txt")


def test_bundled_tracks_load():
    for path in sorted((ROOT / "tracks").glob("*.toml")):
        tr = Track.from_file(path)
        assert tr.length > 100.0 and np.all(np.isfinite(tr.kappa)), path
        assert isinstance(tr, olap.Track)


# ---------------------------------------------------------------------- resampling
def _same_track(a, b):
    for key in ("s", "x", "y", "heading", "kappa", "z", "grade", "w_left", "w_right"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert (a.name, a.closed, a.start_speed, a.smoothing, a.source) == \
        (b.name, b.closed, b.start_speed, b.smoothing, b.source)


def test_resampled_rebuilds_from_the_source_geometry(tmp_path):
    """Every constructor keeps its recipe: resampling gives the track built at that step."""
    path = ROOT / "tracks" / "estoril.toml"
    _same_track(Track.from_toml(path, ds=5.0).resampled(2.0), Track.from_toml(path, ds=2.0))
    _same_track(Track.circle(40.0, ds=3.0).resampled(1.0), Track.circle(40.0, ds=1.0))
    _same_track(Track.straight(300.0, ds=2.0, start_speed=5.0, grade=0.02).resampled(0.5),
                Track.straight(300.0, ds=0.5, start_speed=5.0, grade=0.02))
    csv = _write(tmp_path, "ring.csv", [HEADER] + _circle_rows())
    _same_track(Track.from_csv(csv, ds=4.0, smoothing=0.2).resampled(1.5),
                Track.from_csv(csv, ds=1.5, smoothing=0.2))
    gj = _geojson(tmp_path, {"type": "LineString", "coordinates": _lonlat_ring()})
    _same_track(Track.from_geojson(gj, width=9.0, ds=3.0).resampled(1.0),
                Track.from_geojson(gj, width=9.0, ds=1.0))
    ang = np.linspace(0.0, 2 * math.pi, 60, endpoint=False)
    pts = (80 * np.cos(ang), 50 * np.sin(ang), np.full(60, 4.0), np.full(60, 5.0),
           3.0 * np.sin(ang))
    _same_track(Track.from_points(*pts, ds=5.0, name="ellipse").resampled(2.0),
                Track.from_points(*pts, ds=2.0, name="ellipse"))
    # a sprint made from a closed lap stays that sprint
    sprint = Track.from_toml(path, ds=5.0).with_start_speed(20.0).resampled(2.0)
    assert not sprint.closed and sprint.start_speed == 20.0
    np.testing.assert_array_equal(sprint.kappa, Track.from_toml(path, ds=2.0).kappa)
    assert sprint.resampled(5.0).start_speed == 20.0


def test_resampled_refuses_replaced_arrays():
    from dataclasses import replace

    tr = Track.circle(40.0, ds=2.0)
    moved = replace(tr, s=tr.s * 1.0)
    with pytest.raises(TrackError, match="cannot resample this track"):
        moved.resampled(1.0)


# ---------------------------------------------------------------------- GeoJSON geometries
def test_geojson_polygon_is_its_outer_ring_with_a_warning(tmp_path):
    ring = _lonlat_ring()
    line = Track.from_geojson(_geojson(tmp_path, {"type": "LineString", "coordinates": ring},
                                       "line.geojson"))
    path = _geojson(tmp_path, {"type": "Feature", "properties": {"Name": "ring"},
                               "geometry": {"type": "Polygon", "coordinates": [ring]}})
    with pytest.warns(OlapWarning, match="a Polygon, not a LineString: its outer ring is "
                                         "taken as the centre line"):
        poly = Track.from_geojson(path)
    assert poly.closed and poly.name == "ring"
    np.testing.assert_array_equal(poly.kappa, line.kappa)
    # with a hole it is an area (the track surface), not a centre line
    hole = [[-9.39 + 0.5 * (p[0] + 9.39), 38.75 + 0.5 * (p[1] - 38.75)] for p in ring]
    path = _geojson(tmp_path, {"type": "Polygon", "coordinates": [ring, hole]}, "area.geojson")
    with pytest.raises(TrackError) as err:
        Track.from_geojson(path)
    assert "a Polygon with 1 hole(s) is an area" in str(err.value)
    assert "allowed: a LineString centre line" in str(err.value)
    # a LineString beside a Polygon (a paddock outline?) is the centre line, silently
    coll = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [hole]}},
        {"type": "Feature", "geometry": {"type": "LineString", "coordinates": ring}}]}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        both = Track.from_geojson(_geojson(tmp_path, coll, "both.geojson"))
    np.testing.assert_array_equal(both.kappa, line.kappa)


def test_geojson_multilinestring(tmp_path):
    ring = _lonlat_ring()
    one = _geojson(tmp_path, {"type": "MultiLineString", "coordinates": [ring]}, "one.geojson")
    line = _geojson(tmp_path, {"type": "LineString", "coordinates": ring}, "line.geojson")
    np.testing.assert_array_equal(Track.from_geojson(one).kappa, Track.from_geojson(line).kappa)
    # several parts: which is the centre line? (before: the first part, silently)
    two = _geojson(tmp_path, {"type": "MultiLineString", "coordinates": [ring[:16], ring[15:]]},
                   "two.geojson")
    with pytest.raises(TrackError) as err:
        Track.from_geojson(two)
    msg = str(err.value)
    assert msg.startswith(f"{two}: the centre line is a MultiLineString of 2 parts")
    assert "allowed: one LineString (or a MultiLineString of one part)" in msg
