"""The differential of the quasi-static two-track car (docs/two_track.md, "Differential"):
open is today's car, the closed forms of locked and limited-slip axles (with the yaw moment of
their split balanced by the axles), a brute-force solve of the same model, the ordering
open <= limited slip <= locked, the QSS laps, the OCP's rows and laps, the NLP's structure and
parameters, the table cache, and the schema's errors."""
from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest

import olap
from olap import VehicleError
from olap.util import diskcache
from olap.problem import Problem
from olap.vehicle.tyre import N_TYRES
from olap.qss import tables as tt
from olap.qss.tables import qss_tables
from olap.vehicle.two_track import TwoTrackVehicle, build_envelope
from olap.vehicle import G, load_vehicle

from conftest import ROOT

FS = ROOT / "problems" / "vehicles" / "formula_student_two_track.toml"
SPRINT = ROOT / "problems" / "fs_autocross_two_track.toml"
TOL = 1e-9  # the model's slack on the lateral utilisation (olap.vehicle.two_track.TOL)


@pytest.fixture(scope="module")
def fs():
    return load_vehicle(FS)


def diff(car, kind, **kw):
    return dataclasses.replace(car, differential=kind, **kw)


def variants(car):
    """open, locked, a torque-sensing LSD (TBR 2) and a preloaded one (50 N m: 213 N of force
    difference at the FS car's 0.235 m wheel radius)."""
    return {"open": car, "locked": diff(car, "locked"),
            "tbr": diff(car, "limited_slip", bias_ratio=2.0),
            "lock": diff(car, "limited_slip", locking_torque=50.0)}


def _dict():
    return tomllib.loads(FS.read_text())["vehicle"]


@pytest.fixture(scope="module")
def sprint():
    return Problem.from_toml(SPRINT)


# ---------------------------------------------------------------------- an independent model
def _figures(car, v, ay, F):
    """The rear-drive car's loads, pure capacities mu Fz Fz of its wheels (right = outer for
    ay > 0, then left) and the no-moment lateral forces, from the tyre formulas directly."""
    ch = car.chassis
    L = ch.wheelbase
    fl = 0.5 * car.aero.rho * car.aero.cla * v * v
    kf = car.aero_front_fraction
    zf = ch.front_weight_fraction * car.mass * G + kf * fl - F * ch.cog_height / L
    zr = (1 - ch.front_weight_fraction) * car.mass * G + (1 - kf) * fl + F * ch.cog_height / L
    lam = ch.roll_stiffness_front_fraction
    df = car.mass * ay * ch.cog_height * lam / ch.track_front
    dr = car.mass * ay * ch.cog_height * (1 - lam) / ch.track_rear
    loads = (0.5 * zf + df, 0.5 * zf - df, 0.5 * zr + dr, 0.5 * zr - dr)
    tyres = (car.tyre_front,) * 2 + (car.tyre_rear,) * 2
    x0 = [t.mu_x(N_TYRES * fz) * fz for t, fz in zip(tyres, loads)]
    y0 = [t.mu_y(N_TYRES * fz) * fz for t, fz in zip(tyres, loads)]
    return loads, x0, y0


def _ok(car, v, ay, F, xf, xr):
    """True where the splits (right minus left drive force per axle, N) keep every wheel
    driving inside its ellipse with the lateral forces of the yaw balance a Fy_f - b Fy_r =
    -(t_f xf + t_r xr) / 2 (the same slack TOL on r as the model); numpy over F, xf, xr."""
    ch = car.chassis
    loads, x0, y0 = _figures(car, v, ay, F)
    Ff, Fr = {"rear": (0 * F, F), "front": (F, 0 * F), "all": (F / 2, F / 2)}[car.driven]
    delta = -0.5 * (ch.track_front * xf + ch.track_rear * xr)
    rf = (car.mass * ay * ch.b + delta) / ch.wheelbase / (y0[0] + y0[1])
    rr = (car.mass * ay * ch.a - delta) / ch.wheelbase / (y0[2] + y0[3])
    forces = ((Ff + xf) / 2, (Ff - xf) / 2, (Fr + xr) / 2, (Fr - xr) / 2)
    ok = (np.abs(rf) <= 1 + TOL) & (np.abs(rr) <= 1 + TOL)
    for k, (f, r) in enumerate(zip(forces, (rf, rf, rr, rr))):
        ok &= (loads[k] >= 0) & (f >= -1e-9) & (f * f <= x0[k] ** 2 * (1 - (r / (1 + TOL)) ** 2))
    return ok


def _bound(car, F):
    if car.differential == "locked":
        return F
    if car.bias_ratio is not None:
        return (car.bias_ratio - 1) / (car.bias_ratio + 1) * F
    return np.minimum(car.locking_torque / car.powertrain.wheel_radius, F)


def brute_drive_limit(car, v, ay, n=20001, n_awd=201):
    """The largest drive force reached from 0 for which some split on a grid of the allowed
    |x| <= A(F) (n points per driven axle; n_awd^2 for all-wheel drive) is feasible: a scan of
    60 steps, then 45 halvings."""
    th = np.linspace(-1.0, 1.0, n_awd if car.driven == "all" else n)
    if car.driven == "all":
        tf, tr = (a.ravel() for a in np.meshgrid(th, th))
    else:
        tf, tr = (th, 0 * th) if car.driven == "front" else (0 * th, th)
    share = 0.5 if car.driven == "all" else 1.0

    def feasible(F):
        A = _bound(car, share * F)
        return bool(np.any(_ok(car, v, ay, np.full(tf.shape, F), tf * A, tr * A)))

    fhi = 2.5 * car.normal_load(v)
    lo, hi = 0.0, fhi
    for k in range(1, 61):
        if not feasible(fhi * k / 60):
            hi = fhi * k / 60
            break
        lo = fhi * k / 60
    for _ in range(45):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    return lo


def _fixed_point(car, v, ay, capacity):
    """The F with F = capacity(F) (the drive force the wheels can take at the loads that F
    makes), by 200 halvings between 0 (capacity > 0) and 2.5 m g + downforce."""
    lo, hi = 0.0, 2.5 * car.normal_load(v)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if capacity(mid) >= mid else (lo, mid)
    return lo


def _rear_capacity(car, v, ay, F, x):
    """(c = sqrt(1 - r_rear^2), X0_outer, X0_inner) of the rear-drive car driving with F and a
    split x (outer minus inner): the rear axle's lateral force carries the split's yaw moment,
    Fy_r = (m ay a + (t_r / 2) x) / L."""
    ch = car.chassis
    _, x0, y0 = _figures(car, v, ay, F)
    fyr = (car.mass * ay * ch.a + 0.5 * ch.track_rear * x) / ch.wheelbase
    r = fyr / (y0[2] + y0[3])
    return math.sqrt(1.0 - r * r), x0[2], x0[3]


# ---------------------------------------------------------------------- open: today's car
def test_open_is_todays_car(fs, sprint):
    """``differential = "open"`` is the default: the same car (equal dataclasses, keys and
    structure), the same exact limits, tables and QSS lap to the last bit."""
    d = _dict()
    d["powertrain"]["differential"] = "open"
    car = TwoTrackVehicle.from_dict(d)
    assert car == fs and car.differential == "open" and fs.bias_ratio is None
    assert car.structure_key() == fs.structure_key()
    assert car.parameter_names() == fs.parameter_names()
    assert diskcache.key("t", car) == diskcache.key("t", fs)
    v = np.linspace(0.0, fs.speed_cap, 17)[:, None]
    fy = fs.mass * np.linspace(-1.0, 1.0, 21)[None, :] * fs.lateral_limit(v)
    assert np.array_equal(car.drive_limit(v, fy), fs.drive_limit(v, fy))
    assert np.array_equal(car.brake_limit(v, fy), fs.brake_limit(v, fy))
    a = qss_tables(car, 30.0)
    b = qss_tables(fs, 30.0)
    assert all(np.array_equal(a[k], b[k]) for k in ("AY", "XD", "XB"))
    assert olap.solve_qss(sprint.track, car).time == olap.solve_qss(sprint.track, fs).time
    # the open car's drive: n_driven x its weakest driven wheel's X0 sqrt(1 - r^2), and no
    # split variables in its OCP
    assert fs.ocp_node_variables("fixed") == ("ab", "a")
    xf, xr = fs.drive_split(10.0, 3000.0, 1000.0)
    assert xf == 0.0 and xr == 0.0


# ---------------------------------------------------------------------- closed forms
def test_straight_line_all_differentials_equal(fs):
    """At ay = 0 the wheels of an axle carry equal loads: the equal split is the best one (any
    other would yaw the car and load an axle laterally), so every differential has the open
    car's drive limit, 2 mu_x Fz Fz of the rear wheels at the squat loads. Tolerance 1e-9
    relative: the force solve's bisection resolves ~1e-11 of the force, the roots of the split
    intervals are exact to rounding."""
    v = np.linspace(0.0, fs.speed_cap, 12)
    ref = fs.drive_limit(v, 0.0)
    for name, car in variants(fs).items():
        np.testing.assert_allclose(car.drive_limit(v, 0.0), ref, rtol=1e-9, err_msg=name)
        xf, xr = car.drive_split(v, 0.0, ref)
        np.testing.assert_allclose(xr, 0.0, atol=1e-9 * fs.mass * G)
    # by hand: F = 2 X0_rear(F) (the squat load at F)
    for vi, fi in zip(v[::4], ref[::4]):
        hand = _fixed_point(fs, vi, 0.0, lambda F: 2.0 * _figures(fs, vi, 0.0, F)[1][3])
        assert fi == pytest.approx(hand, rel=1e-9)


def test_closed_forms_with_load_transfer(fs):
    """At 15 m/s and 60 % of the lateral limit (a slow-corner exit: the inner rear wheel
    carries under half the outer's load, 704 N against 1481 N) each differential's drive
    limit is its closed form, with the wheels' capacities cap = X0 sqrt(1 - r^2) at the
    lateral utilisation of the yaw balance, which carries the split's moment -(t/2) x
    (Fy_r = (m ay a + (t/2) x) / L):

    * open: F = 2 cap_in (x = 0, no moment);
    * locked: F = cap_in + cap_out, the split in proportion to the wheels' capacities
      (x = F (X0_out - X0_in) / (X0_out + X0_in)): both wheels at their limit;
    * bias ratio TBR = 1.5 (binding): F = (1 + TBR) cap_in, x = (TBR - 1) / (TBR + 1) F;
    * locking torque 30 N m (binding): F = 2 cap_in + dF, x = dF = 30 / 0.235 N.

    Each solved by hand as a fixed point F = capacity(F) (the loads depend on F) by bisection,
    independent of the model's code; to 1e-9 relative (the force solve's resolution, ~1e-11).
    The outer wheel pushing more turns the car into the corner: the rear axle takes the
    extra lateral force, so the locked car's limit is below its no-moment value."""
    v = 15.0
    ay = 0.6 * float(fs.lateral_limit(v))
    fy = fs.mass * ay
    cars = {"open": fs, "locked": diff(fs, "locked"),
            "tbr": diff(fs, "limited_slip", bias_ratio=1.5),
            "lock": diff(fs, "limited_slip", locking_torque=30.0)}
    tbr, dF = 1.5, 30.0 / fs.powertrain.wheel_radius
    u = (tbr - 1) / (tbr + 1)

    def cap_open(F):
        c, _, xi = _rear_capacity(fs, v, ay, F, 0.0)
        return 2.0 * xi * c

    def cap_locked(F):
        _, x0, _ = _figures(fs, v, ay, F)
        c, xo, xi = _rear_capacity(fs, v, ay, F, F * (x0[2] - x0[3]) / (x0[2] + x0[3]))
        return (xo + xi) * c

    def cap_tbr(F):
        c, _, xi = _rear_capacity(fs, v, ay, F, u * F)
        return (1 + tbr) * xi * c

    def cap_lock(F):
        c, _, xi = _rear_capacity(fs, v, ay, F, dF)
        return 2.0 * xi * c + dF

    hands = {"open": cap_open, "locked": cap_locked, "tbr": cap_tbr, "lock": cap_lock}
    limits = {}
    for name, car in cars.items():
        F = float(car.drive_limit(v, fy))
        limits[name] = F
        assert F == pytest.approx(_fixed_point(car, v, ay, hands[name]), rel=1e-9), name
        w = car.wheel_forces(v, ay, F)
        usage = w["usage"][2:]
        if name == "locked":  # both rear wheels at their limit
            np.testing.assert_allclose(usage, 1.0, atol=1e-6)
        else:  # the inner one (the bias or the locking force holds the outer one back)
            assert usage[1] == pytest.approx(1.0, abs=1e-6) and usage[0] < 0.99
        fo, fi = w["fx"][2], w["fx"][3]
        expect = {"open": fi, "locked": fo, "tbr": tbr * fi, "lock": fi + dF}[name]
        assert fo == pytest.approx(expect, rel=1e-6), name
        # the yaw moment of the split is balanced by the axles
        assert abs(w["yaw_moment"]) < 1e-9 * fs.mass * G * fs.chassis.wheelbase
    # the no-moment closed form (Fy_r = m ay a / L) would promise more than the yaw balance
    # leaves the locked car
    def cap_locked_no_moment(F):
        _, x0, _ = _figures(fs, v, ay, F)
        c, xo, xi = _rear_capacity(fs, v, ay, F, 0.0)
        return (xo + xi) * c
    assert limits["locked"] < _fixed_point(fs, v, ay, cap_locked_no_moment) - 1.0
    assert limits["open"] < limits["tbr"] < limits["locked"]
    assert limits["open"] < limits["lock"] < limits["locked"]


@pytest.mark.parametrize("driven", ["rear", "front", "all"])
def test_drive_limit_is_the_brute_force_solve(fs, driven):
    """The exact solve (one driven axle: the split's feasible interval in closed form; all-
    wheel drive: a golden-section search over the yaw moment) against a brute-force one of
    the same model (``_ok``: every split on a grid). The brute force can only find less:
    the model's limit is at least the grid's (to the solves' resolution, 1e-9 m g), and above
    it by at most the grid's resolution (one driven axle: 20001 splits, measured <= 5e-5 of
    the normal load; all-wheel drive 201 x 201, measured <= 2.6e-3, 9e-4 on a 601 x 601 grid:
    the grid's resolution)."""
    near = 3e-3 if driven == "all" else 2e-4
    points = [(8.0, 0.3), (15.0, 0.7), (25.0, 0.95)] if driven != "all" else \
        [(10.0, 0.5), (25.0, 0.9)]
    for name, car in variants(dataclasses.replace(fs, driven=driven)).items():
        if name == "open":
            continue
        for v, s in points:
            ay = s * float(car.lateral_limit(v))
            F = float(car.drive_limit(v, car.mass * ay))
            ref = brute_drive_limit(car, v, ay)
            fz = car.normal_load(v)
            assert ref - 1e-9 * car.mass * G <= F <= ref + near * fz, (name, v, s, F, ref)


@pytest.mark.parametrize("driven", ["rear", "all"])
def test_ordering_open_lsd_locked(fs, driven):
    """The allowed splits are nested, {0} (open) within |x| <= (TBR - 1) / (TBR + 1) F
    (bias ratio) or |x| <= min(dF, F) (locking force) within |x| <= F (locked): so are the
    drive limits, on a (v, ay) grid over both turning directions (to 1e-9 m g, the solve's
    resolution). TBR = 1 is open (to 1e-8 m g: the open car's check is on r <= 1 + TOL
    directly, the split's on r / (1 + TOL), 1e-9 apart); a very large TBR (1e6, |x| <=
    (1 - 2e-6) F) and a very large locking torque are locked (1e-6 m g)."""
    base = dataclasses.replace(fs, driven=driven)
    v = np.linspace(0.0, base.speed_cap, 7 if driven == "all" else 12)[:, None]
    s = np.linspace(-1.0, 1.0, 11 if driven == "all" else 21)[None, :]
    fy = base.mass * s * base.lateral_limit(v)
    cars = variants(base)
    lim = {k: c.drive_limit(v, fy) for k, c in cars.items()}
    mg = base.mass * G
    for lsd in ("tbr", "lock"):
        assert np.all(lim["open"] <= lim[lsd] + 1e-9 * mg)
        assert np.all(lim[lsd] <= lim["locked"] + 1e-9 * mg)
    assert np.max(lim["locked"] - lim["open"]) > 0.1 * mg  # and a real difference
    np.testing.assert_array_equal(lim["locked"][:, ::-1], lim["locked"])  # symmetric in ay
    one = diff(base, "limited_slip", bias_ratio=1.0).drive_limit(v, fy)
    np.testing.assert_allclose(one, lim["open"], rtol=0, atol=1e-8 * mg)
    big = diff(base, "limited_slip", bias_ratio=1e6).drive_limit(v, fy)
    np.testing.assert_allclose(big, lim["locked"], rtol=0, atol=1e-6 * mg)
    huge = diff(base, "limited_slip", locking_torque=1e6).drive_limit(v, fy)
    np.testing.assert_allclose(huge, lim["locked"], rtol=0, atol=1e-6 * mg)


# ---------------------------------------------------------------------- wheel forces
@pytest.mark.parametrize("name", ["locked", "tbr", "lock"])
@pytest.mark.parametrize("driven", ["rear", "all"])
def test_wheel_forces_at_the_envelope(fs, name, driven):
    """At every point of the B-spline grid's exact envelope: feasible, the drive force on the
    driven wheels only, split as the differential allows, every wheel inside its ellipse and
    one on it, the lateral forces adding up to m ay, and the yaw moment of the split balanced
    (a Fy_f - b Fy_r = sum y fx, no net moment), to rounding (1e-9 of m g L)."""
    car = variants(dataclasses.replace(fs, driven=driven))[name]
    env = build_envelope(car, 12, 14)
    V = np.broadcast_to(env.v_grid[:, None], env.ay_grid.shape)
    F = env.fx_drive_max
    w = car.wheel_forces(V, env.ay_grid, F)
    mg, wb = car.mass * G, car.chassis.wheelbase
    assert np.all(w["feasible"])
    np.testing.assert_allclose(w["fx"].sum(axis=0), F, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(w["fy"].sum(axis=0), car.mass * env.ay_grid, rtol=1e-12,
                               atol=1e-9)
    fyf, fyr = w["fy"][:2].sum(axis=0), w["fy"][2:].sum(axis=0)
    m_fx = (w["y"][:, None, None] * w["fx"]).sum(axis=0)
    np.testing.assert_allclose(fyf * car.chassis.a - fyr * car.chassis.b, m_fx,
                               atol=1e-9 * mg * wb)
    np.testing.assert_allclose(w["yaw_moment"], 0.0, atol=1e-9 * mg * wb)
    usage = np.nan_to_num(w["usage"])
    assert usage.max() <= 1.0 + 1e-6
    np.testing.assert_allclose(usage.max(axis=0), 1.0, atol=1e-5)
    axles = [(2, 3)] if driven == "rear" else [(0, 1), (2, 3)]
    if driven == "rear":
        assert np.all(w["fx"][:2] == 0.0)
    for i, j in axles:
        fo, fi = w["fx"][i], w["fx"][j]
        assert np.all(np.minimum(fo, fi) >= -1e-9 * mg)  # both wheels drive
        if name == "tbr":
            assert np.all(np.maximum(fo, fi) <= 2.0 * np.minimum(fo, fi) + 1e-9 * mg)
        elif name == "lock":
            assert np.all(np.abs(fo - fi) <= car.locking_force * (1 + 1e-12))
    # beyond the envelope (1e-6 more force, + 1 mN) the point is infeasible
    assert not np.any(car._feasible(V, env.ay_grid, F * (1 + 1e-6) + 1e-3))


# ---------------------------------------------------------------------- the OCP's rows
@pytest.mark.parametrize("name", ["locked", "tbr", "lock"])
@pytest.mark.parametrize("driven", ["rear", "all"])
def test_envelope_rows_are_the_exact_envelope(fs, name, driven):
    """At the exact drive limit with the model's split the OCP's rows hold (<= 1e-6: the
    solve stops within ~1e-9 of the limit) and one binds (> -1e-6), in both turning
    directions, with and without load rows; 0.1 % more drive breaks a row whatever the
    split (none is feasible: the canonical split is clipped into an empty interval). With
    CasADi symbols for the parameters (the bias ratio or the locking torque, the mass, the
    tyre's pdx1) the rows are the same numbers."""
    import casadi as ca

    car = variants(dataclasses.replace(fs, driven=driven))[name]
    rng = np.random.default_rng(5)
    n = 150 if driven == "all" else 600
    v = rng.uniform(0.0, car.speed_cap, n)
    ay = rng.uniform(0.0, 0.999, n) * car.lateral_limit(v) * rng.choice([-1.0, 1.0], n)
    fy = car.mass * ay
    fd, fb = car.drive_limit(v, fy), car.brake_limit(v, fy)
    split = car.drive_split(v, fy, fd)
    for lift in (True, False):
        rows = np.array(car.envelope_rows(v, ay, fd, fb, lift_rows=lift, split=split))
        assert rows.max() <= 1e-6
        drive_rows = np.array(car.envelope_rows(v, ay, fd, 0.0 * fb, lift_rows=lift,
                                                split=split))
        assert np.all(drive_rows.max(axis=0) > -1e-6)
        more = 1.001 * fd + 1.0
        bad = np.array(car.envelope_rows(v, ay, more, fb, lift_rows=lift))
        assert np.all(bad.max(axis=0) > 0)
    # symbolic parameters: the same rows
    key = "bias_ratio" if name == "tbr" else "locking_torque" if name == "lock" else None
    names = ["mass", "tyre_rear.pdx1"] + ([key] if key else [])
    syms = {k: ca.SX.sym(k.replace(".", "_")) for k in names}
    sym_car = car.with_params(syms)
    k = 7
    xs = [ca.SX.sym(f"x{i}") for i in range(2)]
    expr = ca.vertcat(*sym_car.envelope_rows(v[k], ay[k], fd[k], fb[k], lift_rows=True,
                                             split=tuple(xs)))
    f = ca.Function("rows", list(syms.values()) + xs, [expr])
    got = np.asarray(f(*[float(car.get(n)) for n in names], split[0][k], split[1][k])).ravel()
    ref = np.array(car.envelope_rows(v[k], ay[k], fd[k], fb[k], lift_rows=True,
                                     split=(split[0][k], split[1][k]))).ravel()
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-14)


def test_structure_parameters_and_file_keys(fs):
    """The differential's kind is part of the NLP's structure (a limited-slip one with which
    of its parameters), its bias ratio or locking torque an NLP parameter with its file key,
    and the OCP has one split variable per driven axle."""
    cars = variants(fs)
    keys = {k: c.structure_key() for k, c in cars.items()}
    assert len(set(keys.values())) == 4
    assert not cars["open"].serves(keys["locked"]) and not cars["tbr"].serves(keys["lock"])
    assert cars["tbr"].structure_key() == \
        diff(fs, "limited_slip", bias_ratio=3.5).structure_key()
    assert "bias_ratio" in cars["tbr"].parameter_names()
    assert "locking_torque" in cars["lock"].parameter_names()
    assert not {"bias_ratio", "locking_torque"} & set(cars["locked"].parameter_names())
    assert cars["tbr"].file_key("bias_ratio") == "vehicle.powertrain.bias_ratio"
    assert cars["lock"].file_key("locking_torque") == "vehicle.powertrain.locking_torque"
    assert cars["tbr"].with_params({"vehicle.bias_ratio": 3.0}).bias_ratio == 3.0
    assert cars["lock"].locking_force == pytest.approx(50.0 / 0.235)
    assert cars["locked"].ocp_node_variables("free") == ("ab", "a", "split_rear")
    awd = diff(dataclasses.replace(fs, driven="all", brake_front_fraction="ideal"), "locked")
    assert awd.ocp_node_variables("fixed") == ("abf", "ab", "a", "split_front", "split_rear")


def test_cache_keys_on_the_differential(fs, tmp_path, monkeypatch):
    """The QSS tables' disk cache keys on the car's dataclass fields (``olap.util.diskcache.key``):
    an open, a locked and two limited-slip cars get their own entries and tables."""
    monkeypatch.setenv(diskcache.CACHE_ENV, str(tmp_path / "cache"))
    tt.kernel_tables.cache_clear()
    try:
        cars = list(variants(fs).values()) + [diff(fs, "limited_slip", bias_ratio=2.5)]
        keys = {diskcache.key("two_track.qss_tables", c, 30.0) for c in cars}
        assert len(keys) == len(cars)
        tabs = [tt.kernel_tables(c, 30.0) for c in cars[:2]]
        assert len(list((tmp_path / "cache").iterdir())) == 2
        assert not np.array_equal(tabs[0][3], tabs[1][3])  # XD: the locked car drives more
        assert np.all(tabs[1][3] >= tabs[0][3] - 1e-9 * fs.mass * G)
        tt.kernel_tables.cache_clear()  # a new process: the locked car's tables from disk
        again = tt.kernel_tables(cars[1], 30.0)
        assert all(np.array_equal(a, b) for a, b in zip(again, tabs[1]))
    finally:
        tt.kernel_tables.cache_clear()


# ---------------------------------------------------------------------- the solvers
def test_qss_lap_times_on_the_autocross(fs, sprint):
    """The Formula Student autocross (slow corners, rear drive): the locked axle drives out of
    them hardest, the limited-slip ones in between (measured: open 47.484 s, TBR 2 47.338 s,
    50 N m 47.186 s, locked 47.145 s: 0.3 s, 0.7 %)."""
    times = {k: olap.solve_qss(sprint.track, c).time for k, c in variants(fs).items()}
    assert times["locked"] < times["tbr"] < times["open"]
    assert times["locked"] < times["lock"] < times["open"]
    assert times["open"] - times["locked"] > 0.1  # a difference worth the model
    assert times["open"] - times["locked"] < 0.05 * times["open"]  # not a different car


@pytest.fixture(scope="module")
def sprint1():
    return Problem.from_toml(SPRINT, ds=1.0).track


def _guess_violation(track, car, line):
    """(the NLP's worst row violation at the OCP's guess from the car's own QSS lap, the worst
    of the car's envelope rows there, both in units of m g or of tyre usage)."""
    import casadi as ca

    from olap.ocp import V_SCALE, LapOCP

    qss = olap.solve_qss(track, car)
    ocp = LapOCP(track, car, line=line)
    nlp, lay = ocp.nlp, ocp.nlp.layout
    lbx, ubx = ocp.bounds(car)
    x0 = np.clip(ocp.initial_guess(car, qss, ubx[lay["v"]] * V_SCALE), lbx, ubx)
    p = np.array([float(car.get(n)) for n in nlp.param_names])
    g = np.asarray(ca.Function("g", [nlp.problem["x"], nlp.problem["p"]],
                               [nlp.problem["g"]])(x0, p)).ravel()
    mg = car.mass * G
    v = x0[lay["v"]] * V_SCALE
    ay = v * v * track.kappa[:lay.M] if line == "fixed" else x0[lay["ay"]] * G
    split = tuple(x0[lay[n]] * mg if n in lay.node else 0.0 * v
                  for n in ("split_front", "split_rear"))
    rows = np.array(car.envelope_rows(v, ay, x0[lay["a"]] * mg, x0[lay["ab"]] * mg,
                                      lift_rows=True, split=split))
    return np.max(np.maximum(g - nlp.ubg, nlp.lbg - g)), rows.max()


@pytest.mark.parametrize("name", ["locked", "tbr"])
@pytest.mark.parametrize("line", ["fixed", "free"])
def test_qss_lap_is_feasible_in_the_ocp(fs, sprint1, name, line):
    """The OCP's guess from the car's own QSS lap (its grips from the QSS tables, the splits
    of the model at them) meets the car's envelope rows to the tables' accuracy, as for the
    open car (tests/test_two_track_solvers: < 3e-3 in units of m g or of tyre usage), and
    the NLP's rows about as well as the open car's guess does. Measured on this
    standing-start sprint: the open and TBR cars' worst row is a segment's net force beyond
    its nodes' grip where the QSS's forward and reverse passes meet, 0.0099 on the fixed line
    (0.05 on the free one, a dynamics row, the same for the three cars); the locked car's,
    0.0117, a lightly loaded driven wheel's row in units of that wheel's own capacity (the
    envelope above, in units of m g, 1.1e-4). A bad
    split guess leaves rows of order 0.1-1: 20 % over the open car's worst is the margin."""
    car = variants(fs)[name]
    worst, env = _guess_violation(sprint1, car, line)
    worst_open, env_open = _guess_violation(sprint1, fs, line)
    assert env < 3e-3
    assert worst <= 1.2 * worst_open + 1e-6


@pytest.mark.parametrize("name", ["locked", "tbr", "lock"])
def test_ocp_with_a_differential(fs, sprint1, name):
    """The fixed-line OCP converges with a locked and a limited-slip car, and is not slower
    than its QSS lap (the QSS lap is feasible to the tables' interpolation: SLOWER_TOL, as the
    OCP's own guard); every node's drive grip within the exact envelope (its rows at the
    node's split <= 1e-5, IPOPT's tolerance in usage) and no more than the exact limit + 5 N
    (the rows' flat direction at the lateral limit, as for the open car)."""
    from olap.ocp import SLOWER_TOL

    car = variants(fs)[name]
    q = olap.solve_qss(sprint1, car)
    lap = olap.solve_ocp(sprint1, car, line="fixed", warm_start=q)
    assert lap.success, lap.message
    assert lap.time <= q.time * (1 + SLOWER_TOL)
    nlp, x = lap.solution.nlp, lap.solution.x
    mg = car.mass * G
    a, ab = x[nlp.layout["a"]] * mg, x[nlp.layout["ab"]] * mg
    split = (0.0 * a, x[nlp.layout["split_rear"]] * mg)
    M = len(a)
    rows = np.array(car.envelope_rows(lap.v[:M], lap.ay[:M], a, ab, lift_rows=True,
                                      split=split))
    assert rows.max() < 1e-5
    assert np.all(a <= car.drive_limit(lap.v[:M], car.mass * lap.ay[:M]) + 5.0)
    if name == "locked":  # and the differential is worth its time on the OCP too
        assert lap.time < olap.solve_ocp(sprint1, fs, line="fixed").time


def test_nlp_serves_a_bias_ratio_sweep(fs, sprint1):
    """The bias ratio is an NLP parameter: one build re-solves another ratio (the same lap as
    a fresh build) and more bias is faster; another kind of differential is another NLP."""
    from olap.ocp import LapOCP

    two, three = diff(fs, "limited_slip", bias_ratio=2.0), diff(fs, "limited_slip",
                                                               bias_ratio=3.0)
    ocp = LapOCP(sprint1, two)
    a, b = ocp.solve(two), ocp.solve(three)
    fresh = olap.solve_ocp(sprint1, three)
    assert a.success and b.success and fresh.success
    assert b.time == pytest.approx(fresh.time, rel=1e-6)
    assert b.time < a.time
    with pytest.raises(olap.SolverError, match="structure"):
        ocp.solve(diff(fs, "locked"))


@pytest.mark.parametrize("key, value, h", [("bias_ratio", 2.0, 2e-4),
                                            ("locking_torque", 50.0, 1e-3)])
def test_gradient_by_the_differential(fs, sprint1, key, value, h):
    """dT/d(bias ratio) and dT/d(locking torque) by the adjoint of the OCP's KKT system
    (``olap.gradients``) between the forward and the backward difference of re-solves at the
    step h, to 1e-4 of the gradient (the solves' 1e-11 tolerance over the step; measured
    within 1e-5 of the central difference). More bias, or more locking torque, is faster."""
    from olap.ocp import LapOCP

    car = diff(fs, "limited_slip", **{key: value})
    g = olap.gradients(sprint1, car, parameters=[key]).dT[key]
    ocp = LapOCP(sprint1, car)
    t0, tp, tm = (ocp.solve(car.with_params({key: value + dv}), ipopt={"tol": 1e-11}).time
                  for dv in (0.0, h, -h))
    fwd, bwd = (tp - t0) / h, (t0 - tm) / h
    tol = 1e-4 * abs(g)
    assert min(fwd, bwd) - tol <= g <= max(fwd, bwd) + tol, (g, fwd, bwd)
    assert g < 0


# ---------------------------------------------------------------------- bad inputs
def _power_dict():
    d = _dict()
    d["powertrain"] = {"type": "power", "max_power": 80000.0, "driven": "rear"}
    return d


@pytest.mark.parametrize("edit, match", [
    (lambda d: d["powertrain"].update(differential="spool"),
     r"vehicle.powertrain.differential = 'spool': allowed: 'open', 'locked', 'limited_slip'"),
    (lambda d: d["powertrain"].update(differential=2),
     r"vehicle.powertrain.differential = 2: allowed"),
    (lambda d: d["powertrain"].update(diferential="locked"),
     r"unknown key 'diferential'.*did you mean 'differential'"),
    (lambda d: d["powertrain"].update(bias_ratio=2.0),
     r"vehicle.powertrain.bias_ratio = 2.0: needs differential = 'limited_slip' .*'open'"),
    (lambda d: d["powertrain"].update(differential="locked", locking_torque=50.0),
     r"vehicle.powertrain.locking_torque = 50.0: needs differential = 'limited_slip'"),
    (lambda d: d["powertrain"].update(differential="limited_slip"),
     r"vehicle.powertrain.differential = 'limited_slip' needs exactly one of "
     r"vehicle.powertrain.bias_ratio .* and vehicle.powertrain.locking_torque .*: missing"),
    (lambda d: d["powertrain"].update(differential="limited_slip", bias_ratio=2.0,
                                      locking_torque=50.0), r"exactly one of .* not both"),
    (lambda d: d["powertrain"].update(differential="limited_slip", bias_ratio=0.8),
     r"vehicle.powertrain.bias_ratio = 0.8: must be a finite number >= 1"),
    (lambda d: d["powertrain"].update(differential="limited_slip", bias_ratio="high"),
     r"vehicle.powertrain.bias_ratio = 'high': must be a number"),
    (lambda d: d["powertrain"].update(differential="limited_slip", locking_torque=-5.0),
     r"vehicle.powertrain.locking_torque = -5.0: must be a finite number >= 0"),
    (lambda d: d["powertrain"].update(differential="limited_slip", locking_torque=True),
     r"vehicle.powertrain.locking_torque = True: must be a number"),
])
def test_schema_errors(edit, match):
    d = _dict()
    edit(d)
    with pytest.raises(VehicleError, match=match):
        TwoTrackVehicle.from_dict(d)


def test_locking_torque_needs_a_wheel_radius(fs):
    """A 'power' powertrain has no wheel radius to turn a torque into a force: the error says
    so and names the alternatives; its bias ratio works, as does a locking torque on an ICE
    (the LMP3's wheel radius)."""
    d = _power_dict()
    d["powertrain"].update(differential="limited_slip", locking_torque=50.0)
    with pytest.raises(VehicleError, match=r"vehicle.powertrain.locking_torque: .*wheel_radius"
                                           r".*type = 'power' has none; use "
                                           r"vehicle.powertrain.bias_ratio"):
        TwoTrackVehicle.from_dict(d)
    d = _power_dict()
    d["powertrain"].update(differential="limited_slip", bias_ratio=2.0)
    assert TwoTrackVehicle.from_dict(d).bias_ratio == 2.0
    lmp3 = load_vehicle(ROOT / "problems" / "vehicles" / "lmp3_two_track.toml")
    car = diff(lmp3, "limited_slip", locking_torque=200.0)
    assert car.locking_force == pytest.approx(200.0 / lmp3.powertrain.wheel_radius)


def test_the_fields_are_checked_too(fs):
    """Built or copied directly (``dataclasses.replace``, ``with_params``), not only from a
    file; CasADi symbols pass (the OCP's parameters)."""
    import casadi as ca

    with pytest.raises(VehicleError, match=r"vehicle.powertrain.differential = 'lsd'"):
        dataclasses.replace(fs, differential="lsd")
    with pytest.raises(VehicleError, match=r"vehicle.powertrain.bias_ratio = 2.0: needs"):
        dataclasses.replace(fs, differential="locked", bias_ratio=2.0)
    tbr = diff(fs, "limited_slip", bias_ratio=2.0)
    with pytest.raises(VehicleError, match=r"vehicle.powertrain.bias_ratio = 0.5: must be"):
        tbr.with_params({"bias_ratio": 0.5})
    with pytest.raises(VehicleError, match=r"vehicle.powertrain.bias_ratio = nan: must be"):
        tbr.with_params({"bias_ratio": float("nan")})
    with pytest.raises(VehicleError, match=r"vehicle.powertrain.bias_ratio = '2': must be"):
        tbr.with_params({"bias_ratio": "2"})
    with pytest.raises(VehicleError, match=r"needs exactly one"):
        TwoTrackVehicle(differential="limited_slip")
    with pytest.raises(VehicleError, match=r"locking_torque: .*type = 'power' has none"):
        TwoTrackVehicle(differential="limited_slip", locking_torque=10.0)
    sym = tbr.with_params({"bias_ratio": ca.SX.sym("tbr")})
    assert not sym._numeric()
