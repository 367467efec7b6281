"""Track.from_kml: a track from the road's left and right edges (KML LineStrings of
lon,lat[,alt]), olap.track.kml. The fixtures (tests/data/banked_oval_*.kml) are a banked
elliptic oval whose edges are built here from a known geometry in local metres and written as
WGS84 lon,lat,alt (`python tests/test_kml.py` writes them again; a test checks that the files
are these): length, widths, banking, the curvatures, the 2D pair's flat road, against closed
forms; the errors, the loaders, and fastest-lap's KML pairs of the catalogue (from the mirror
of its repository, when it is on this machine)."""
from __future__ import annotations

import hashlib
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.special import ellipe

from olap import tracks
from olap.errors import TrackError
from olap.track import Track, local_to_wgs84
from olap.track.kml import read_kml, wgs84_to_enu

DATA = Path(__file__).resolve().parent / "data"
ORIGIN = (45.0, 9.0)  # deg: the fixture's tangent plane (near Monza)
A, B = 250.0, 120.0  # m: the centre line's semi-axes (an ellipse, driven counter-clockwise)
HALF = 6.0  # m: the half width along the road's surface
PHI0 = math.radians(10.0)  # the banking at the ends of the oval (the tightest curvature)
Z0 = 100.0  # m: the centre line's altitude (level: the slope is 0)
N = 320  # points per edge


def centre(t):
    """Centre (x, y), unit tangent, horizontal curvature and banking at parameter t."""
    x, y = A * np.cos(t), B * np.sin(t)
    dx, dy = -A * np.sin(t), B * np.cos(t)
    sp = np.hypot(dx, dy)
    kappa = A * B / sp**3  # > 0: a left-hand oval
    phi = -PHI0 * kappa / (A / B**2)  # the outer (right) edge up: phi < 0 in a left turn
    return x, y, dx / sp, dy / sp, kappa, phi


def edges():
    """(left, right) edge points in local metres (x east, y north, z up) [m]: c +- HALF l,
    l = (cos(phi) n, sin(phi)) the road's lateral unit vector (n the horizontal left normal)."""
    t = 2.0 * math.pi * np.arange(N) / N
    x, y, tx, ty, _, phi = centre(t)
    nx, ny = -ty, tx
    lx, ly, lz = HALF * np.cos(phi) * nx, HALF * np.cos(phi) * ny, HALF * np.sin(phi)
    return (x + lx, y + ly, Z0 + lz), (x - lx, y - ly, Z0 - lz)


def to_wgs84(x, y):
    """(lat, lon) [deg] of local east / north metres on the tangent plane at ORIGIN: Newton
    on ``olap.track.kml.wgs84_to_enu`` from the equirectangular guess (to 1e-9 m)."""
    lat, lon = local_to_wgs84(x, y, ORIGIN)
    for _ in range(4):
        e, n = wgs84_to_enu(lat, lon, ORIGIN)
        h = 1e-6
        e1, n1 = wgs84_to_enu(lat + h, lon, ORIGIN)
        e2, n2 = wgs84_to_enu(lat, lon + h, ORIGIN)
        j11, j12, j21, j22 = (e1 - e) / h, (e2 - e) / h, (n1 - n) / h, (n2 - n) / h
        det = j11 * j22 - j12 * j21
        rx, ry = x - e, y - n
        lat, lon = lat + (j22 * rx - j12 * ry) / det, lon + (-j21 * rx + j11 * ry) / det
    return lat, lon


def kml_text(name, x, y, z=None) -> str:
    lat, lon = to_wgs84(x, y)
    pts = " ".join(f"{lo:.10f},{la:.10f}" + ("" if z is None else f",{h:.4f}")
                   for lo, la, h in zip(lon, lat, np.zeros_like(lon) if z is None else z))
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2">'
            f"\n<Document><name>{name}</name><Placemark><name>{name}</name><LineString>"
            f"<coordinates>\n{pts}\n</coordinates></LineString></Placemark></Document></kml>\n")


def fixtures() -> dict:
    """File name -> text of the four fixtures (3D and 2D, left and right)."""
    (lx, ly, lz), (rx, ry, rz) = edges()
    return {"banked_oval_left_3d.kml": kml_text("banked_oval_left", lx, ly, lz),
            "banked_oval_right_3d.kml": kml_text("banked_oval_right", rx, ry, rz),
            "banked_oval_left.kml": kml_text("banked_oval_left", lx, ly),
            "banked_oval_right.kml": kml_text("banked_oval_right", rx, ry)}




# ---------------------------------------------------------------------------- the fixtures
LEFT3, RIGHT3 = DATA / "banked_oval_left_3d.kml", DATA / "banked_oval_right_3d.kml"
LEFT2, RIGHT2 = DATA / "banked_oval_left.kml", DATA / "banked_oval_right.kml"
PERIMETER = 4.0 * A * ellipe(1.0 - B**2 / A**2)  # the centre ellipse's length [m]


def exact_at(track):
    """(horizontal curvature, banking) of the fixture's geometry at the track's nodes (the
    ellipse's point of the same polar angle in its own axes; the reader's origin is the left
    edge's first point, the fixture's (A + HALF cos phi0 ..., 0))."""
    (lx, ly, _), _ = edges()
    t = np.arctan2((track.y + ly[0]) / B, (track.x + lx[0]) / A)
    _, _, _, _, kappa, phi = centre(t)
    return kappa, phi


def test_fixtures_are_the_generators():
    for name, text in fixtures().items():
        assert (DATA / name).read_text() == text, name


def test_projection_is_the_ellipsoid_tangent_plane():
    # along a meridian, 0.01 deg of latitude at 45 deg is M (pi / 18000) m, M = a (1 - e^2) /
    # (1 - e^2 sin^2)^1.5 the meridian's radius of curvature (to (r/R)^2 ~ 1e-8 at 1 km);
    # east-west 0.01 deg of longitude is N cos(lat) (pi / 18000), N = a / sqrt(...)
    from olap.track import WGS84_A, WGS84_F

    e2 = WGS84_F * (2.0 - WGS84_F)
    w = math.sqrt(1.0 - e2 * 0.5)
    m_rad, n_rad = WGS84_A * (1 - e2) / w**3, WGS84_A / w
    e, n = wgs84_to_enu(np.array([45.005, 45.0]), np.array([9.0, 9.005]), (45.0, 9.0))
    assert n[0] == pytest.approx(m_rad * math.radians(0.005), rel=1e-6)
    assert abs(e[0]) < 1e-6
    assert e[1] == pytest.approx(n_rad * math.cos(math.radians(45.0)) * math.radians(0.005),
                                 rel=1e-6)


def test_banked_oval_length_widths_banking_and_curvatures():
    # step 5 m and smoothing 0 (an interpolating spline through the pairs' midpoints): the
    # geometry as exact as the reader makes it. Tolerances: the length 1e-5 (measured 1e-6:
    # the edges' Akima curves through points 2.4-6 m apart on radii >= 52 m); widths 1 mm
    # (measured 0.2 mm); banking 0.05 deg (the Gaussian's road_smoothing = 0 here; measured
    # 0.02 deg); curvatures 3 % of the largest (Akima's curve is C1: its curvature jumps at
    # the fixture's points, 1.4 % measured): kappa_g = psi' cos(phi), kappa_n = -psi' sin(phi)
    # on a level banked road (olap.track.road), psi' the ellipse's curvature
    tr = Track.from_kml(LEFT3, RIGHT3, ds=2.0, step=5.0, smoothing=0.0, road_smoothing=0.0)
    assert tr.is_3d and tr.closed and tr.name == "banked_oval"
    assert tr.length == pytest.approx(PERIMETER, rel=1e-5)
    np.testing.assert_allclose(tr.w_left, HALF, atol=1e-3)
    np.testing.assert_allclose(tr.w_right, HALF, atol=1e-3)
    kappa, phi = exact_at(tr)
    assert np.degrees(np.abs(tr.banking - phi)).max() < 0.05
    top = np.argmax(kappa)
    # at the oval's end the pair's rise over its horizontal width is the banking: atan(dz / h)
    (lx, ly, lz), (rx, ry, rz) = edges()
    assert math.degrees(math.atan2(lz[0] - rz[0], math.hypot(lx[0] - rx[0], ly[0] - ry[0]))) \
        == pytest.approx(-10.0, abs=1e-9)
    assert math.degrees(tr.banking[top]) == pytest.approx(-10.0, abs=0.05)
    scale = kappa.max()
    assert np.abs(tr.kappa - kappa * np.cos(phi)).max() < 0.03 * scale
    assert np.abs(tr.kappa_n + kappa * np.sin(phi)).max() < 0.03 * scale * math.sin(PHI0)
    np.testing.assert_allclose(tr.z, Z0, atol=1e-3)  # level: altitudes from the file
    assert np.abs(tr.grade).max() < 1e-6


def test_defaults_smooth_the_banking_and_the_centre_line():
    # the defaults (step 2 m, smoothing 0.5 m RMS, road_smoothing 10 m): the Gaussian lowers
    # the banking's peak by about sigma^2 / 2 |phi''| (phi'' ~ 10 deg / 60^2 m^2 at the ends:
    # 0.2 deg); measured 0.35 deg, allowed 0.6; the smoothing spline shortens the lap by
    # 0.06 % (it cuts the ends), allowed 0.1 %
    tr = Track.from_kml(LEFT3, RIGHT3, ds=2.0)
    _, phi = exact_at(tr)
    assert 0.0 < np.degrees(tr.banking.min() - phi.min()) < 0.6
    assert tr.length == pytest.approx(PERIMETER, rel=1e-3)


def test_2d_pair_is_a_flat_road():
    # the same edges without altitudes: a flat track (no banking, z = 0), its widths the
    # horizontal half widths HALF cos(phi), its centre line the 3D pair's
    flat = Track.from_kml(LEFT2, RIGHT2, ds=2.0, step=5.0, smoothing=0.0)
    tr = Track.from_kml(LEFT3, RIGHT3, ds=2.0, step=5.0, smoothing=0.0)
    assert not flat.is_3d and flat.banking is None and flat.kappa_n is None
    np.testing.assert_array_equal(flat.z, 0.0)
    np.testing.assert_array_equal(flat.s, tr.s)
    _, phi = exact_at(flat)
    np.testing.assert_allclose(flat.w_left, HALF * np.cos(phi), atol=2e-3)
    same = Track.from_kml(LEFT3, RIGHT3, ds=2.0, step=5.0, smoothing=0.0, flatten=True)
    assert not same.is_3d
    np.testing.assert_allclose(same.kappa, flat.kappa, atol=1e-9)


def test_resampled_and_fastest_lap_number_lists(tmp_path):
    tr = Track.from_kml(LEFT3, RIGHT3, ds=4.0)
    again = tr.resampled(2.0)
    assert again.is_3d and again.length == pytest.approx(tr.length, rel=1e-4)
    # fastest-lap's Catalunya writes "lon, lat, alt, lon, ...", its Laguna Seca white space
    # only: read as triples, the same points
    lon, lat, alt = read_kml(LEFT3)
    for sep in (", ", "   "):
        text = sep.join(f"{a:.10f}{sep}{b:.10f}{sep}{c:.4f}" for a, b, c in zip(lon, lat, alt))
        f = tmp_path / "flat.kml"
        f.write_text(f"<kml><Document><Placemark><LineString><coordinates>{text}"
                     f"</coordinates></LineString></Placemark></Document></kml>")
        lo, la, al = read_kml(f)
        np.testing.assert_array_equal(lo, lon)
        np.testing.assert_array_equal(al, alt)


# ---------------------------------------------------------------------------- errors
def _kml(path, pts):
    path.write_text(f"<kml><Document><Placemark><LineString><coordinates>{pts}</coordinates>"
                    f"</LineString></Placemark></Document></kml>")
    return path


def _pts(path):
    return path.read_text().split("<coordinates>")[1].split("</coordinates>")[0].split()


@pytest.mark.parametrize("case, match", [
    ("no_line", r"left\.kml: no <LineString> element"),
    ("no_coords", r"left\.kml: <LineString> has no <coordinates>"),
    ("few", r"left\.kml: <coordinates> has 3 points; an edge needs at least 4"),
    ("bad_number", r"left\.kml: <coordinates> point 2: '9\.0x' is not a number"),
    ("range", r"left\.kml: <coordinates> point 1 is lon 200"),
    ("mixed", r"left\.kml: <coordinates> point 2 has 2 values, point 1 3"),
    ("one_alt", r"right\.kml: <coordinates> has no altitudes .* but .*left\.kml has"),
    ("swapped", r"left and right are swapped"),
    ("crossing", r"the edges cross at \d+ m along the left edge \(lat 45\.\d+, lon \d\.\d+\)"),
    ("reversed", r"right\.kml: the right edge runs the other way"),
    ("open", r"left\.kml: the edge is open: its ends are \d+ m apart"),
])
def test_bad_pairs_are_one_line_errors_naming_file_and_element(tmp_path, case, match):
    left, right = _pts(LEFT3), _pts(RIGHT3)
    lf, rf = tmp_path / "left.kml", tmp_path / "right.kml"
    if case == "no_line":
        lf.write_text("<kml><Document><Placemark><Point><coordinates>9,45</coordinates></Point>"
                      "</Placemark></Document></kml>")
    elif case == "no_coords":
        lf.write_text("<kml><Placemark><LineString></LineString></Placemark></kml>")
    elif case == "few":
        _kml(lf, " ".join(left[:3]))
    elif case == "bad_number":
        _kml(lf, " ".join([left[0], "9.0x,45.0,1"] + left[2:]))
    elif case == "range":
        _kml(lf, " ".join(["200,45,1"] + left[1:]))
    elif case == "mixed":
        _kml(lf, " ".join([left[0], ",".join(left[1].split(",")[:2])] + left[2:]))
    elif case == "one_alt":
        _kml(lf, " ".join(left))
        _kml(rf, " ".join(",".join(p.split(",")[:2]) for p in right))
    elif case == "swapped":
        _kml(lf, " ".join(right))
        _kml(rf, " ".join(left))
    elif case == "crossing":  # a stretch of the right edge moved across the left one
        (lo, la, al), (ro, ra, _) = read_kml(LEFT3), read_kml(RIGHT3)
        rl = list(right)
        for k in range(100, 112):  # the same parameter t on both edges: a pair
            rl[k] = (f"{lo[k] + 0.5 * (lo[k] - ro[k]):.10f},{la[k] + 0.5 * (la[k] - ra[k]):.10f},"
                     f"{al[k]:.4f}")
        _kml(lf, " ".join(left))
        _kml(rf, " ".join(rl))
    elif case == "reversed":
        _kml(lf, " ".join(left))
        _kml(rf, " ".join(right[::-1]))
    elif case == "open":
        _kml(lf, " ".join(left[:200]))
        _kml(rf, " ".join(right[:200]))
    if not lf.exists():
        _kml(lf, " ".join(left))
    if not rf.exists():
        _kml(rf, " ".join(right))
    with pytest.raises(TrackError, match=match) as err:
        Track.from_kml(lf, rf)
    assert "\n" not in str(err.value)


def test_open_pair_declared_is_a_sprint(tmp_path):
    lf = _kml(tmp_path / "l.kml", " ".join(_pts(LEFT3)[:200]))
    rf = _kml(tmp_path / "r.kml", " ".join(_pts(RIGHT3)[:200]))
    tr = Track.from_kml(lf, rf, closed=False, start_speed=20.0)
    assert not tr.closed and tr.start_speed == 20.0 and tr.is_3d
    with pytest.raises(TrackError, match="the edge is open"):
        Track.from_kml(lf, rf, closed=True)


def test_one_kml_file_is_an_error_pointing_at_the_pair():
    with pytest.raises(TrackError, match=r"one edge of the road; allowed: both edges"):
        Track.from_file(LEFT3)


# ---------------------------------------------------------------------------- loaders
def test_problem_file_and_track_argument_take_a_kml_pair(tmp_path):
    from olap.problem import Problem, _track_argument

    car = Path(__file__).parents[1] / "problems" / "vehicles" / "lmp3.toml"
    prob = tmp_path / "p.toml"
    prob.write_text(f'[track]\nkml = ["{LEFT3}", "{RIGHT3}"]\nds = 4.0\n'
                    f'[vehicle]\nfile = "{car}"\n')
    p = Problem.from_toml(prob)
    assert p.track.is_3d and p.track.length == pytest.approx(PERIMETER, rel=1e-3)
    assert _track_argument(f"{LEFT3},{RIGHT3}") == {"kml": [str(LEFT3), str(RIGHT3)]}
    bad = tmp_path / "b.toml"
    bad.write_text(f'[track]\nkml = ["{LEFT3}"]\n[vehicle]\nfile = "{car}"\n')
    from olap.errors import ProblemError

    with pytest.raises(ProblemError, match=r"\[track\] kml = .*must be two paths"):
        Problem.from_toml(bad)
    bad.write_text(f'[track]\nkml = ["{LEFT3}", "{RIGHT3}"]\nwidth = 10.0\n[vehicle]\n'
                   f'file = "{car}"\n')
    with pytest.raises(ProblemError, match=r"\[track\] width = 10.0: a KML pair"):
        Problem.from_toml(bad)


def test_cli_solve_takes_a_kml_pair(capsys, tmp_path):
    from olap.cli import main

    code = main(["solve", "--track", f"{LEFT3},{RIGHT3}", "--ds", "5", "--method", "qss",
                 "--line", "fixed", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0 and "banked_oval" in out


# ---------------------------------------------------------------------------- catalogue
MIRROR = Path("/work/.mirror/juanmanzanero+fastest-lap/repo")


def _git_show(commit, path) -> bytes:
    return subprocess.run(["git", "-C", str(MIRROR), "show", f"{commit}:{path}"],
                          capture_output=True, check=True).stdout


@pytest.mark.skipif(not MIRROR.exists(), reason="no mirror of juanmanzanero/fastest-lap here")
def test_catalogue_kml_pairs_are_the_mirrors_files_and_load(tmp_path, monkeypatch):
    # the registry's KML pairs: pinned to the source's commit, their digests those of the
    # mirror's blobs at it; the cache seeded from a copy of those files (no network) loads
    # every pair (2D, or 3D for the two karting tracks with altitudes)
    names = [n for n in tracks.names("fastest-lap") if tracks.entry(n).kml]
    assert len(names) == 13
    src = tmp_path / "src"
    for n in names:
        e = tracks.entry(n)
        assert e.source.licence == "MIT"
        for path, digest in ((e.path, e.sha256), (e.right_path, e.right_sha256)):
            data = _git_show(e.source.commit, path)
            assert hashlib.sha256(data).hexdigest() == digest, (n, path)
            (src / path).parent.mkdir(parents=True, exist_ok=True)
            (src / path).write_bytes(data)
    (src / "LICENSE").write_bytes(_git_show(e.source.commit, "LICENSE"))
    monkeypatch.setenv(tracks.DIR_ENV, str(tmp_path / "data"))
    assert set(names) <= set(tracks.seed(src, source="fastest-lap"))
    for n in names:
        e = tracks.entry(n)
        tr = tracks.get(n, ds=5.0)
        assert tr.closed and tr.is_3d == e.road_3d and tr.name == n, n
        assert 800.0 < tr.length < 6000.0 and tr.w_left.min() > 0.3


def test_catalogue_pair_offline_names_the_missing_edge(tmp_path, monkeypatch):
    # the left edge and the licence in the cache, the right edge not, no server: the error
    # names the right edge's URL and leaves nothing behind
    e = tracks.entry("ZolderKML")
    monkeypatch.setenv(tracks.DIR_ENV, str(tmp_path / "data"))
    monkeypatch.setenv(tracks.URL_ENV, "http://127.0.0.1:9")
    assert e.kml and not e.road_3d and e.right_path.endswith("zolder_right.kml")
    with pytest.raises(tracks.CatalogueError, match=r"cannot download http://127\.0\.0\.1:9/"
                       r".*zolder_left\.kml \(and its source's licence"):
        tracks.path("ZolderKML", retries=0, timeout=2.0)
    assert not tracks.is_cached("ZolderKML")
    assert not any(p.is_file() for p in (tmp_path / "data").rglob("*"))


# ---------------------------------------------------------------------------- the study
def test_road_study_of_the_banked_oval():
    # olap.road_study on the KML oval and its flat twin (the same centre line and s): banking
    # (up to 10 deg, the outer edge up) lets the tyres corner faster, so the 3D lap is quicker;
    # the cumulative difference ends at the lap times' difference, the stretches are the
    # largest |dt| first and sum, back to back, to it
    import olap
    from olap.road_study import compare_3d, where_time_goes

    car = olap.load_vehicle(Path(__file__).parents[1] / "problems" / "vehicles" / "lmp3.toml")
    road = Track.from_kml(LEFT3, RIGHT3, ds=10.0)
    flat = Track.from_kml(LEFT3, RIGHT3, ds=10.0, flatten=True)
    c = compare_3d(road, flat, car, print_level=0, count=10)
    assert c.dt < -0.5 and c.time3 < c.time2
    assert c.dt_s[-1] == pytest.approx(c.dt, abs=1e-9)
    assert [abs(r.dt) for r in c.stretches] == sorted((abs(r.dt) for r in c.stretches),
                                                      reverse=True)
    assert sum(r.dt for r in c.stretches) == pytest.approx(c.dt, abs=1e-9)  # 5 stretches
    assert c.row()["3D - 2D [s]"] == round(c.dt, 3)
    assert len(where_time_goes(road, c.lap3, c.lap2, count=2)) == 2


if __name__ == "__main__":
    for fname, text in fixtures().items():
        (DATA / fname).write_text(text)
