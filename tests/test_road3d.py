"""The 3D road (olap.track.road): the ribbon's curvatures, fastest-lap's XML tracks, bad 3D
input."""
from __future__ import annotations

import math

import numpy as np
import pytest

from olap import Track, TrackError
from olap.track.road import MAX_ROAD_ANGLE, ribbon_curvatures

from conftest import shared_file


def _rot(psi, theta, phi):
    """The road frame (columns t, l, n) in olap's world frame: z-y-x Euler angles, theta > 0
    uphill (a rotation by -theta about the road's l axis) and phi > 0 raising the left edge."""
    cz, sz = math.cos(psi), math.sin(psi)
    cy, sy = math.cos(-theta), math.sin(-theta)
    cx, sx = math.cos(phi), math.sin(phi)
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return Rz @ Ry @ Rx


def test_curvatures_are_the_road_frames_turn_rate():
    """The formulas against the frame itself: R^T dR/ds (central differences, h = 1e-5 m:
    error O(h^2) ~ 1e-10 of the rates) is the skew matrix of (tau, -kappa_n, kappa_g) in the
    road's axes, for angles and rates far from zero; and the frame's t has dz/ds = sin theta
    (slope > 0 uphill), gravity's lateral component -g cos theta sin phi (left edge up pushes
    to the right)."""
    s0, h = 3.0, 1e-5
    a = {"psi": (0.4, 0.02), "theta": (0.15, -0.01), "phi": (-0.3, 0.004)}  # value, rate

    def frame(s):
        return _rot(*(v + r * (s - s0) for v, r in a.values()))

    R = frame(s0)
    W = R.T @ (frame(s0 + h) - frame(s0 - h)) / (2 * h)
    rates = np.array([W[2, 1], W[0, 2], W[1, 0]])
    kg, kn, tau = ribbon_curvatures(a["psi"][1], a["theta"][0], a["theta"][1], a["phi"][0],
                                    a["phi"][1])
    np.testing.assert_allclose(rates, [tau, -kn, kg], rtol=0, atol=1e-9)
    assert R[2, 0] == pytest.approx(math.sin(0.15), abs=1e-15)
    gravity = R.T @ np.array([0.0, 0.0, -9.81])
    assert gravity[1] == pytest.approx(-9.81 * math.cos(0.15) * math.sin(-0.3), abs=1e-12)
    assert gravity[2] == pytest.approx(-9.81 * math.cos(0.15) * math.cos(-0.3), abs=1e-12)


def test_flat_road_curvatures():
    """theta = phi = 0: kappa_g = psi', no normal curvature, no torsion (exactly)."""
    kg, kn, tau = ribbon_curvatures(np.array([0.01, -0.03]), 0.0, 0.0, 0.0, 0.0)
    assert kg.tolist() == [0.01, -0.03] and not kn.any() and not tau.any()


def test_flat_tracks_are_flat_roads():
    """Tracks from the 2D sources carry no 3D road: banking, kappa_n None, zeros in
    road_arrays, the grade as the slope."""
    tr = Track.straight(100.0, grade=0.05)
    assert not tr.is_3d and tr.banking is None and tr.kappa_n is None
    theta, phi, kn = tr.road_arrays()
    assert theta is tr.grade and not phi.any() and not kn.any()


def write_xml(path, n=200, radius=100.0, pitch=None, roll=None, nl=6.0, nr=6.0, arclength=None,
              drop=None, kind="closed"):
    """A fastest-lap circuit file of a circle turning left (in olap's frame) of ``radius``,
    constant banking ``roll`` [rad] (default 0), in fastest-lap's frame and signs."""
    length = 2 * math.pi * radius
    s = np.arange(n) * length / n if arclength is None else np.asarray(arclength)
    psi = s / radius
    roll = np.zeros(n) if roll is None else np.broadcast_to(roll, (n,)).astype(float)
    pitch = np.zeros(n) if pitch is None else np.broadcast_to(pitch, (n,)).astype(float)
    arrays = {"arclength": s, "yaw": -psi, "pitch": pitch, "roll": roll,
              "yaw_dot": np.full(n, -1.0 / radius), "pitch_dot": np.zeros(n),
              "roll_dot": np.zeros(n), "nl": np.broadcast_to(nl, (n,)),
              "nr": np.broadcast_to(nr, (n,)), "dnl": np.zeros(n), "dnr": np.zeros(n)}
    centre = {"x": radius * np.sin(psi), "y": -radius * (1 - np.cos(psi)), "z": np.zeros(n)}

    def el(tag, arr):
        return f"<{tag}>" + ", ".join(repr(float(v)) for v in arr) + f"</{tag}>"

    body = [el(k, v) for k, v in arrays.items() if k != drop]
    body.append("<centerline>" + "".join(el(k, v) for k, v in centre.items()) + "</centerline>")
    path.write_text(f'<circuit format="discrete" type="{kind}" dimensions="3"><header>'
                    f'<track_length units="m">{length!r}</track_length></header>'
                    f'<data number_of_points="{n}">' + "".join(body) + "</data></circuit>")
    return path


def test_xml_banked_circle(tmp_path):
    """A banked circle: curvature cos(phi) / R in the road's plane, -sin(phi) / R normal (the
    ribbon turns about the world's vertical: part of it is a pitch of the banked frame),
    torsion 0; the length is the header's, the positions on the circle to the Hermite
    curves' error (h^4 / (384 R^3) ~ 4e-7 m at 3.1 m steps, R = 100 m)."""
    phi = math.radians(-20.0)
    tr = Track.from_file(write_xml(tmp_path / "c.xml", roll=phi), ds=2.0)
    assert tr.is_3d and tr.closed and tr.length == pytest.approx(200 * math.pi, rel=1e-14)
    np.testing.assert_allclose(tr.kappa, math.cos(phi) / 100.0, rtol=1e-12)
    np.testing.assert_allclose(tr.kappa_n, -math.sin(phi) / 100.0, rtol=1e-12)
    np.testing.assert_allclose(tr.torsion, 0.0, atol=1e-15)
    np.testing.assert_allclose(tr.banking, phi, rtol=1e-12)
    np.testing.assert_allclose(np.hypot(tr.x, tr.y - 100.0), 100.0, atol=1e-6)
    assert tr.heading[-1] - tr.heading[0] == pytest.approx(2 * math.pi, abs=1e-12)
    again = tr.resampled(1.0)
    assert again.is_3d and again.n_segments == round(200 * math.pi)


@pytest.mark.parametrize("change, message", [
    (dict(roll=math.radians(50.0)), "<roll> at point 1 (s = 0.0 m) is 50.0 deg; allowed: "
                                    "within +-45 deg"),
    (dict(pitch=np.r_[np.zeros(10), -0.9, np.zeros(189)]), "<pitch> at point 11"),
    (dict(arclength=np.r_[np.arange(100.0), 98.0 + np.arange(100.0)]),
     "<arclength> does not increase at point 101"),
    (dict(nl=np.r_[np.full(50, 6.0), -7.0, np.full(149, 6.0)]), "the edges cross there"),
    (dict(nl=120.0), "inner edge folds over itself"),
    (dict(drop="roll_dot"), "missing element <data>/<roll_dot>"),
])
def test_xml_bad_input(tmp_path, change, message):
    """Bad 3D input is one TrackError naming the element (or where the ribbon folds)."""
    path = write_xml(tmp_path / "bad.xml", **change)
    with pytest.raises(TrackError) as exc:
        Track.from_file(path)
    assert message in str(exc.value) and "\n" not in str(exc.value)
    assert str(path) in str(exc.value)


def test_xml_mismatched_lengths(tmp_path):
    path = write_xml(tmp_path / "m.xml")
    text = path.read_text().replace("<roll>0.0, ", "<roll>")
    path.write_text(text)
    with pytest.raises(TrackError, match=r"<roll> has 199 values, <arclength> 200"):
        Track.from_file(path)


def test_fastest_lap_catalunya_3d():
    """fastest-lap's Catalunya: a 3D road of its header's length, banking within +-10 deg and
    slope within +-7 deg (Perantoni & Limebeer 2015 fig. 6-7: the same ranges), the slope
    the elevation's: dz/ds = sin(theta) to the file's own fit (its positions and angles are
    fitted separately, within 1e-3), periodic."""
    tr = Track.from_file(shared_file("tracks/fastest-lap/catalunya_3d.xml"), ds=2.0)
    assert tr.is_3d and tr.closed and tr.length == pytest.approx(4638.112, abs=1e-3)
    assert np.degrees(np.abs(tr.banking)).max() < 10 and np.degrees(np.abs(tr.grade)).max() < 7
    assert np.abs(np.gradient(tr.z, tr.s) - np.sin(tr.grade)).max() < 2e-3
    assert tr.kappa[-1] == tr.kappa[0] and tr.banking[-1] == tr.banking[0]
    assert np.abs(tr.banking).max() < MAX_ROAD_ANGLE
    flat = Track.from_file(shared_file("tracks/fastest-lap/catalunya.xml"), ds=2.0)
    assert not flat.is_3d and not flat.grade.any()
    assert flat.length == pytest.approx(4634.150, abs=1e-3)


def test_csv_banking_column(tmp_path):
    """A CSV with ``banking_deg`` (and z_m): a 3D road, banking in radians inside; a circle
    of radius 100 m banked at a constant 10 deg (left edge up, a right-hand circle's good
    side): kappa_g = cos(phi) kappa, kappa_n = -sin(phi) kappa (as the XML circle), to the
    interpolating spline's fit of 120 points (smoothing 0: ~2e-4 relative in kappa)."""
    ang = np.linspace(0.0, 2 * math.pi, 120, endpoint=False)
    rows = [f"{100 * math.cos(a):.6f},{-100 * math.sin(a):.6f},6,6,0,10" for a in ang]
    path = tmp_path / "bank.csv"
    path.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m,z_m,banking_deg\n" + "\n".join(rows))
    tr = Track.from_file(path, ds=2.0, smoothing=0.0)
    assert tr.is_3d
    np.testing.assert_allclose(tr.banking, math.radians(10.0), rtol=1e-9)
    phi = math.radians(10.0)
    np.testing.assert_allclose(tr.kappa, -math.cos(phi) / 100.0, rtol=1e-3)
    np.testing.assert_allclose(tr.kappa_n, math.sin(phi) / 100.0, rtol=1e-3)
    assert tr.resampled(4.0).is_3d
    path.write_text(path.read_text().replace(",10\n", ",50\n", 1))
    with pytest.raises(TrackError, match=r"column banking_deg: 50 deg; allowed: within \+-45"):
        Track.from_file(path)


def test_segment_table_road():
    """A segment table's ``banking`` [deg] and ``normal_curvature`` [1/m]: a banked arc of
    horizontal radius R turns in the road's plane at cos(phi) / R with normal curvature
    -sin(phi) / R (the banked curve's classic load m g cos phi + m v^2 sin|phi| / R); a crest
    has kappa_n = its normal_curvature; a table without them is a flat road."""
    R, phi = 100.0, math.radians(-20.0)
    arc = {"type": "arc", "length": 2 * math.pi * R, "radius": R, "direction": "left"}
    tr = Track.from_segments([{**arc, "banking": -20.0}], ds=2.0)
    assert tr.is_3d
    np.testing.assert_allclose(tr.kappa, math.cos(phi) / R, rtol=1e-15)
    np.testing.assert_allclose(tr.kappa_n, -math.sin(phi) / R, rtol=1e-15)
    np.testing.assert_allclose(tr.banking, phi, rtol=1e-15)
    crest = Track.from_segments([{"type": "straight", "length": 50.0},
                                 {"type": "straight", "length": 60.0,
                                  "normal_curvature": -1 / 400},
                                 {"type": "straight", "length": 50.0}], closed=False)
    assert crest.is_3d and crest.kappa_n.min() == -1 / 400 and not crest.kappa.any()
    assert not Track.from_segments([arc]).is_3d
    with pytest.raises(TrackError, match=r"banking at point 1 \(s = 0.0 m\) is 60.0 deg"):
        Track.from_segments([{**arc, "banking": 60.0}])
    with pytest.raises(TrackError, match="unknown key"):
        Track.from_segments([{**arc, "bank": 6.0}])


def test_xml_flatten(tmp_path):
    """``flatten=True``: the same centre line and s with elevation and banking ignored, the
    heading's rate as curvature (1 / R on the banked circle, not cos(phi) / R)."""
    path = write_xml(tmp_path / "c.xml", roll=math.radians(-20.0))
    flat = Track.from_xml(path, flatten=True)
    assert not flat.is_3d and not flat.grade.any()
    np.testing.assert_allclose(flat.kappa, 0.01, rtol=1e-12)
    assert flat.resampled(1.0).kappa[0] == pytest.approx(0.01, rel=1e-12)
    with pytest.raises(TrackError, match="flatten = 'yes': must be true or false"):
        Track.from_xml(path, flatten="yes")


@pytest.mark.parametrize("change, message", [
    ((30, 4, 80.0), "column z_m: the slope at point"),
    ((30, 2, 150.0), "inner edge folds over itself"),
    ((30, 3, -7.0), "line 32, column w_tr_left_m: track width <= 0"),
])
def test_csv_bad_3d_input(tmp_path, change, message):
    """A banked CSV's bad 3D input is one line naming the column or where the ribbon folds: an
    elevation step that makes the slope steeper than 45 deg, a width wider than the bend's
    radius on its inner side (the edges cross), a width <= 0."""
    ang = np.linspace(0.0, 2 * math.pi, 120, endpoint=False)
    rows = [[100 * math.cos(a), -100 * math.sin(a), 6.0, 6.0, 0.0, 10.0] for a in ang]
    k, col, value = change
    rows[k][col] = value
    path = tmp_path / "bad.csv"
    path.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m,z_m,banking_deg\n"
                    + "\n".join(",".join(repr(v) for v in row) for row in rows))
    with pytest.raises(TrackError) as exc:
        Track.from_file(path, ds=2.0)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_segment_table_slope_beyond_45_deg():
    """A 3D segment table's slope steeper than 45 deg (dz / length) is one line naming it."""
    with pytest.raises(TrackError, match=r"the slope \(dz / length\) at point 1 .* 56.3 deg"):
        Track.from_segments([{"type": "straight", "length": 100.0, "dz": 150.0,
                              "banking": 5.0}], closed=False)


def test_path_terms_against_the_ribbon_itself():
    """olap.track.road.path_terms (a free line's normal curvature, lateral gravity and slope on
    a banked, twisted road) against the ribbon built here from its angles: the centre line
    c(s) = integral of t (scipy quad, 1e-13), the path P(s) = c(s) + n(s) l(s) with n(s)
    linear (a heading error), its curvature vector d^2P/dsigma^2 by central differences (h =
    1e-3 m: O(h^2) ~ 1e-9 1/m), the surface normal from P_s x l. Normal curvature: to 5e-4 of
    itself (the terms left out are O((n tau)^2) = 2e-4 here, n tau = 0.014; measured 3e-4;
    without the second fundamental form's n tau (n kappa_g' + n tau kappa_n) / sig and M's
    1 / sig, 6e-3); lateral gravity (g times the z of the path's left unit vector) and slope
    (g dz/dsigma) to 2e-4 g."""
    from scipy.integrate import quad

    from olap.track.road import path_terms

    s0, n0, dn = 5.0, 3.0, 0.08  # the path crosses the road: xi ~ 4.6 deg
    ang = {"psi": (0.3, 0.012, 2e-4), "theta": (0.06, 0.003, -1e-4),
           "phi": (-0.12, 0.004, 3e-4)}  # value, rate, half second derivative at s0

    def angles(s):
        return [a + b * (s - s0) + c * (s - s0) ** 2 for a, b, c in ang.values()]

    def frame(s):
        return _rot(*angles(s))

    def centre(s):
        return np.array([quad(lambda u: frame(u)[k, 0], s0, s, epsabs=1e-13, epsrel=1e-13)[0]
                         for k in range(3)])

    def path(s):
        return centre(s) + (n0 + dn * (s - s0)) * frame(s)[:, 1]

    h = 1e-3
    p_m, p_0, p_p = path(s0 - h), path(s0), path(s0 + h)
    d1 = (p_p - p_m) / (2 * h)
    d2 = (p_p - 2 * p_0 + p_m) / (h * h)
    speed = np.linalg.norm(d1)
    e_t = d1 / speed
    curv = (d2 - (d2 @ e_t) * e_t) / speed ** 2  # d^2P / dsigma^2
    l_hat = frame(s0)[:, 1]
    p_s = d1 - dn * l_hat  # dP/ds at fixed n
    nu = np.cross(p_s, l_hat)
    nu /= np.linalg.norm(nu)
    e_left = np.cross(nu, e_t)
    # the road's terms at s0 (ribbon_curvatures; torsion's rate from the angles' own)
    psi, theta, phi = angles(s0)
    rates = {k: b for k, (a, b, c) in ang.items()}
    kg, kn, tau = ribbon_curvatures(rates["psi"], theta, rates["theta"], phi, rates["phi"])
    dtau = 2 * ang["phi"][2] + 2 * ang["psi"][2] * math.sin(theta) + \
        rates["psi"] * math.cos(theta) * rates["theta"]
    g = 9.81
    h2 = 1e-4  # the in-plane curvature's rate by central differences of the formula
    dkappa = (ribbon_curvatures(rates["psi"] + 2 * ang["psi"][2] * h2, theta + rates["theta"] * h2,
                                rates["theta"] + 2 * ang["theta"][2] * h2, phi + rates["phi"] * h2,
                                rates["phi"])[0] -
              ribbon_curvatures(rates["psi"] - 2 * ang["psi"][2] * h2, theta - rates["theta"] * h2,
                                rates["theta"] - 2 * ang["theta"][2] * h2, phi - rates["phi"] * h2,
                                rates["phi"])[0]) / (2 * h2)
    road = {"gx": g * math.sin(theta), "gy": g * math.cos(theta) * math.sin(phi),
            "gz": g * math.cos(theta) * math.cos(phi), "kappa_n": kn, "torsion": tau,
            "dtorsion": dtau, "dkappa": dkappa}
    sin_xi = dn / speed
    cos_xi = math.sqrt(1.0 - sin_xi ** 2)
    gz_app, gy_path, gx_path = path_terms(road, kg, 1.0, n0, cos_xi, sin_xi)
    gz_rest = path_terms(road, kg, 0.0, n0, cos_xi, sin_xi)[0]  # gravity's part alone
    assert abs((gz_app - gz_rest) - curv @ nu) < 5e-4 * abs(curv @ nu)
    assert gy_path == pytest.approx(g * e_left[2], abs=2e-4 * g)
    assert gx_path == pytest.approx(g * e_t[2], abs=2e-4 * g)
    assert gz_rest == pytest.approx(g * nu[2], abs=2e-4 * g)
