"""The QSS kernel: numba vs pure Python, the invariants of every QSS lap, infeasible sprints,
and property-based checks on random tracks and cars."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import olap
import olap.qss
from olap import Track, Vehicle, solve_qss
from olap.lap import segment_grade
from olap.vehicle.powertrain import ICE, Electric, PowerLimited
from olap.vehicle.tyre import Tyre
from olap.vehicle import G, Aero

from conftest import (LIMIT_TOL, LMP3_ICE, ROOT, requires_shared, segment_usage,
                      shared_file)

needs_numba = pytest.mark.skipif(not olap.qss.numba_available(),
                                 reason="numba not available (or OLAP_NO_NUMBA set)")

SEGMENT_TRACK = [
    {"type": "straight", "length": 400.0, "dz": -4.0},
    {"type": "arc", "length": 0.5 * math.pi * 25.0, "radius": 25.0, "direction": "right"},
    {"type": "straight", "length": 150.0, "dz": 3.0},
    {"type": "arc", "length": math.pi * 60.0, "radius": 60.0, "direction": "left",
     "dz": 2.0, "width": 14.0},
    {"type": "arc", "length": 0.25 * math.pi * 15.0, "radius": 15.0, "direction": "right"},
    {"type": "straight", "length": 220.0, "dz": -1.0},
    {"type": "arc", "length": 1.25 * math.pi * 40.0, "radius": 40.0, "direction": "left"},
]  # arcs turn -90 + 180 - 45 + 225 = +270 deg; _closed_table adds the last 90


def _closed_table():
    """SEGMENT_TRACK closed by one arc: total turn +360 deg, dz back to 0."""
    turn = sum((1 if s["direction"] == "left" else -1) * s["length"] / s["radius"]
               for s in SEGMENT_TRACK if s["type"] == "arc")
    rest = 2 * math.pi - turn
    dz = -sum(s.get("dz", 0.0) for s in SEGMENT_TRACK)
    closing = {"type": "arc", "radius": 50.0, "length": 50.0 * abs(rest), "dz": dz,
               "direction": "left" if rest > 0 else "right"}
    return SEGMENT_TRACK + [closing]


@pytest.fixture(scope="module")
def segment_track():
    return Track.from_segments(_closed_table(), ds=2.0, closed=True, name="kernel test")


def _check_invariants(lap, track, vehicle):
    """What every QSS lap must satisfy. Returns, per segment, the usage and drive of
    ``conftest.segment_usage`` (the force the speeds imply against the trapezoidal grip of the
    two nodes and the powertrain envelope at the mean v^2: the scheme's, and the OCP's, rows),
    for the caller to bound."""
    v = lap.v
    assert v.shape == track.s.shape
    assert np.all(np.isfinite(v)) and np.all(v >= 0.0)
    vapex = lap.channels["v_apex_mps"]
    np.testing.assert_allclose(vapex, vehicle.apex_speed(track.kappa))
    assert np.all(v <= vapex + 1e-9)  # pure lateral limit at every node
    if track.closed:
        assert v[-1] == v[0]
    else:
        # a sprint starts at its start speed unless that start is infeasible
        assert lap.success == (track.start_speed <= v[0] + 1e-6) or lap.status == "stalled"
    if lap.success:
        assert np.all(v[1:] > 0.0) and (track.closed is False or np.all(v > 0.0))
        # lap time = sum of 2 ds / (v_i + v_i+1): v^2 linear over each segment
        dt = 2.0 * np.diff(track.s) / (v[:-1] + v[1:])
        assert lap.time == pytest.approx(dt.sum(), rel=1e-12)
        np.testing.assert_allclose(lap.t, np.concatenate([[0.0], np.cumsum(dt)]), rtol=1e-12)
        # ax is the segment's constant acceleration
        a = (v[1:] ** 2 - v[:-1] ** 2) / (2.0 * np.diff(track.s))
        np.testing.assert_allclose(lap.ax[:-1], a, rtol=1e-9, atol=1e-9)
    return segment_usage(lap, track, vehicle)


# Bounds on usage and drive: 1 + LIMIT_TOL (conftest: 1e-9 m g), round-off. The kernel reads
# the limits from tables whose linear interpolation lies below the vehicle's functions
# (olap.util.numeric.table_from_below: Fx_max, Fy_max ~1e-7 below, all by TABLE_MARGIN = 1e-9 at least),
# every step returns a speed on the feasible side of its segment equation, and a closed lap's
# seam is periodic to SEAM_FORCE = 1e-10 m g; what is left is the round-off of
# F = M (v1^2 - v0^2) / (2 ds) on the shortest segments (< 1e-10 m g seen). Tables
# interpolated through the limits, as before, left up to ~sqrt(2e-7) Fx_max of grip at the
# pure lateral limit: 4.2e-4 m g too much on Estoril, ~1e-3 of Fx_max in random examples.
# How far below its envelope the drive table may lie: the chord bound at the gear-change
# kinks of the LMP3's (1.9e-3 there, < 1e-5 elsewhere)
TABLE_GAP = 2e-3


# ---------------------------------------------------------------------- numba == Python
@needs_numba
def test_numba_and_python_kernels_agree_on_segment_track(segment_track, lmp3):
    fast = solve_qss(segment_track, lmp3, use_numba=True)
    slow = solve_qss(segment_track, lmp3, use_numba=False)
    # the same arithmetic in the same order: identical up to libm differences
    assert np.max(np.abs(fast.v - slow.v)) < 1e-9
    assert fast.time == pytest.approx(slow.time, rel=1e-12)


@needs_numba
@requires_shared
def test_numba_and_python_kernels_agree_on_spa(lmp3, electric_car):
    tr = Track.from_csv(shared_file("tracks/Spa.csv"), ds=5.0)
    for car in (lmp3, electric_car):
        fast = solve_qss(tr, car, use_numba=True)
        slow = solve_qss(tr, car, use_numba=False)
        assert np.max(np.abs(fast.v - slow.v)) < 1e-9


@needs_numba
def test_numba_and_python_kernels_agree_on_sprint(lmp3):
    tr = Track.from_segments(SEGMENT_TRACK, ds=1.0, closed=False, start_speed=20.0)
    fast = solve_qss(tr, lmp3, use_numba=True)
    slow = solve_qss(tr, lmp3, use_numba=False)
    assert np.max(np.abs(fast.v - slow.v)) < 1e-9 and fast.v[0] == 20.0


# ---------------------------------------------------------------------- non-uniform meshes
def _patchwork_sprint(start_speed=0.0):
    """A sprint on a strongly non-uniform mesh: 600 m of level straight pieces of 0.7, 3.0, 5.3
    and 1.1 m (each one step or a few: steps from 0.7 to 3 m), a 15 m hairpin, 200 m more."""
    pieces = [{"type": "straight", "length": L} for L in (0.7, 3.0, 5.3, 1.1) * 60]
    pieces += [{"type": "arc", "length": 15.0 * math.pi, "radius": 15.0, "direction": "left"},
               {"type": "straight", "length": 200.0}]
    return Track.from_segments(pieces, ds=2.0, closed=False, start_speed=start_speed,
                               name="patchwork")


def _envelope_steps(car):
    """The speeds [m/s] where the car's drive envelope steps down by more than 0.5 % (a gear's
    rev limit), on a 1 mm/s grid."""
    v = np.arange(0.5, car.speed_cap, 1e-3)
    fd = car.drive_force(v)
    return v[1:][np.diff(fd) < -5e-3 * fd[1:]]


def test_kernel_steps_each_segment_by_its_own_length(lmp3, electric_car):
    tr = _patchwork_sprint()
    steps = np.diff(tr.s)
    assert steps.min() < 0.8 and steps.max() > 2.5  # the premise: far from uniform
    for car in (lmp3, electric_car):
        lap = solve_qss(tr, car)
        assert lap.success
        usage, drive = _check_invariants(lap, tr, car)  # the segment equations, own lengths
        assert usage.max() <= 1 + LIMIT_TOL and drive.max() <= 1 + LIMIT_TOL
        # flat out on the straight: the drive force is at the envelope on the segments of
        # every length (a kernel stepping every segment by the first one's 0.7 m misses it:
        # the force its speeds imply is 26 % to 100 % of the envelope here)
        accel = (lap.ax[:-1] > 0.5) & (tr.s[:-1] > 50.0) & (tr.s[1:] < 550.0)
        assert accel.sum() > 100
        # where the envelope steps down (an engine at its rev limit before the next gear pulls
        # as much) the table lies below it by up to the step over the step's cell, and its two
        # nodes lower their other cells too (``table_from_below``): those segments (their mean
        # speed within three table cells of a step) aside
        vbar = np.sqrt(0.5 * (lap.v[:-1] ** 2 + lap.v[1:] ** 2))
        near = np.abs(vbar[:, None] - _envelope_steps(car)[None, :]).min(axis=1, initial=np.inf)
        ok = accel & (near > 3 * olap.qss.TABLE_DV)
        assert ok.sum() > 0.9 * accel.sum()
        assert np.all(drive[ok] >= 1.0 - TABLE_GAP)


@needs_numba
def test_numba_and_python_kernels_agree_on_a_non_uniform_mesh(lmp3):
    tr = _patchwork_sprint(start_speed=15.0)
    M = tr.n_segments + 1
    kappa = np.ascontiguousarray(tr.kappa[:M])
    model, grip, FD = olap.qss.vehicle_tables(lmp3, lmp3.speed_cap)
    vapex = np.ascontiguousarray(lmp3.apex_speed(kappa), dtype=float)
    kd, cseg = lmp3.resistance_coeffs(segment_grade(tr))
    args = (kappa, np.ascontiguousarray(cseg, dtype=float), vapex, np.diff(tr.s), float(kd),
            float(lmp3.mass_long), float(lmp3.mass), olap.qss.TABLE_DV, grip, FD, False, 15.0,
            olap.qss.MAX_LAPS)
    fw1, rv1, _ = olap.qss._kernel(True)(*args)
    fw2, rv2, _ = olap.qss._kernel(False)(*args)
    # the same arithmetic in the same order: identical up to libm differences
    assert np.max(np.abs(fw1 - fw2)) < 1e-9 and np.max(np.abs(rv1 - rv2)) < 1e-9
    np.testing.assert_array_equal(np.minimum(fw1, rv1), solve_qss(tr, lmp3, use_numba=True).v)
    np.testing.assert_array_equal(np.minimum(fw2, rv2), solve_qss(tr, lmp3, use_numba=False).v)


# ---------------------------------------------------------------------- invariants
def test_invariants_on_estoril(estoril_lap, estoril, lmp3):
    assert estoril_lap.success and estoril_lap.status == "ok"
    usage, drive = _check_invariants(estoril_lap, estoril, lmp3)
    assert usage.max() <= 1 + LIMIT_TOL and drive.max() <= 1 + LIMIT_TOL


def test_invariants_on_segment_track_and_sprint(segment_track, lmp3, electric_car):
    for car in (lmp3, electric_car):
        lap = solve_qss(segment_track, car)
        assert lap.success
        usage, drive = _check_invariants(lap, segment_track, car)
        assert usage.max() <= 1 + LIMIT_TOL and drive.max() <= 1 + LIMIT_TOL
    sprint = Track.from_segments(SEGMENT_TRACK, ds=1.0, closed=False, start_speed=0.0)
    lap = solve_qss(sprint, lmp3)
    assert lap.success and lap.v[0] == 0.0 and lap.v[1] > 0.0
    usage, drive = _check_invariants(lap, sprint, lmp3)
    assert usage.max() <= 1 + LIMIT_TOL and drive.max() <= 1 + LIMIT_TOL


@requires_shared
def test_invariants_on_spa(spa5, lmp3):
    lap = solve_qss(spa5, lmp3)
    assert lap.success
    usage, drive = _check_invariants(lap, spa5, lmp3)
    assert usage.max() <= 1 + LIMIT_TOL and drive.max() <= 1 + LIMIT_TOL


def test_friction_ellipse_holds_at_the_lateral_limit(estoril_lap, estoril, lmp3):
    """At the apexes, where the grip left falls to 0 like sqrt(1 - r^2): limit tables
    interpolated through Fy_max (a chord ~1e-7 above it) left the QSS ~sqrt(2e-7) Fx_max of
    grip at the pure lateral limit, 4.2e-4 m g beyond the car's own on the segments out of and
    into the apexes of this lap (the OCP's rows)."""
    usage, _ = _check_invariants(estoril_lap, estoril, lmp3)
    apex = estoril_lap.v >= estoril_lap.channels["v_apex_mps"] * (1 - 1e-12)
    near = apex[:-1] | apex[1:]
    assert near.sum() > 20  # the premise: many segments touch an apex
    assert usage[near].max() <= 1 + LIMIT_TOL and usage[near].max() > 1 - 1e-3


def test_closed_lap_converges_when_no_corner_limits():
    P, m, cda = 30000.0, 2000.0, 0.2
    car = Vehicle(mass=m, aero=Aero(cda=cda, cla=0.0), tyre=Tyre(),
                  powertrain=PowerLimited(P))
    R = 400.0
    lap = solve_qss(Track.circle(R, ds=2.0), car)
    # flat-out on a circle it cannot corner-limit: the steady state is the top speed,
    # P / v = 1/2 rho cda v^2 + frr m g (apex speed 65.9 m/s is far above)
    v_top = brentq(lambda v: P / v - 0.5 * 1.2 * cda * v * v - car.tyre.frr * m * G, 1.0, 200.0)
    assert car.apex_speed(1.0 / R) > 1.2 * v_top  # the premise
    assert lap.success
    # constant circle: no discretisation error; what is left is the drive-force table's
    # interpolation from below (3.1e-7 measured): 1e-6
    np.testing.assert_allclose(lap.v, v_top, rtol=1e-6)
    # the seam: the passes repeat from the start node until the segment into it is feasible
    # (a relative 1e-9 between start and arrival, the criterion before, left the drive force
    # 4.1e-6 above the envelope there)
    usage, drive = _check_invariants(lap, Track.circle(R, ds=2.0), car)
    assert usage.max() <= 1 + LIMIT_TOL and drive.max() <= 1 + LIMIT_TOL


# ---------------------------------------------------------------------- within the car's limits
# a light, draggy car on a wide, slow-tyred budget: the resistance is 15 % of its grip, so the
# lap spends long stretches at the lateral limit with the drag to hold (the random case of the
# issue; 2.7e-4 m g beyond its grip here before)
LIGHT_DRAGGY = dict(mass=220.0, rotating_mass=5.0, aero=Aero(cda=1.5, cla=1.0),
                    tyre=Tyre(frr=0.03, fz0=220.0 * G / 4, pdx1=0.95, pdx2=-0.05, pdy1=1.9,
                              pdy2=-0.05))


def _ice_with_a_step():
    """An engine whose second gear pulls half the first's at the first's rev limit (flat torque,
    ratios 3 : 1.5): its envelope steps down there, 23 m/s, below the speed cap."""
    return ICE(rpm=(1000.0, 7000.0), torque=(500.0, 500.0), gear_ratios=(3.0, 1.5),
               final_drive=3.0, wheel_radius=0.33, rpm_limit=7000.0)


@pytest.mark.parametrize("which", ["lmp3", "electric", "power", "ice_step", "light"])
def test_tables_lie_below_the_vehicle_limits(which, lmp3, electric_car):
    """The kernel's tables, as it interpolates them, never exceed the vehicle's Fx_max, Fy_max
    and drive envelope (olap.util.numeric.table_from_below): at gear-change kinks and at a gear's rev limit
    too, and by little (Fx_max, Fy_max within 1e-6; the envelope within TABLE_GAP at kinks)."""
    car = {"lmp3": lmp3, "electric": electric_car,
           "power": Vehicle(powertrain=PowerLimited(300e3)),
           "ice_step": Vehicle(powertrain=_ice_with_a_step()),
           "light": Vehicle(**LIGHT_DRAGGY, powertrain=PowerLimited(80e3))}[which]
    model, (dv, FX, FY), FD = olap.qss.vehicle_tables(car, car.speed_cap)
    v = np.linspace(0.5, car.speed_cap, 400001)
    grid = np.arange(FD.size) * dv
    fx, fy = car.tyre_limits(v)
    fd = car.drive_force(v)
    for tab, exact in ((FX, fx), (FY, fy), (FD, fd)):
        ratio = np.interp(v, grid, tab) / exact
        assert ratio.max() <= 1.0 - 0.5 * olap.util.numeric.TABLE_MARGIN
    assert np.interp(v, grid, FX).min() / fx.max() > 0  # and not absurdly low
    for tab, exact in ((FX, fx), (FY, fy)):
        assert (np.interp(v, grid, tab) / exact).min() > 1 - 1e-6
    assert np.median(np.interp(v, grid, FD) / fd) > 1 - 1e-5
    if which == "ice_step":  # the premise: a step of half the force within the speed range
        assert np.min(np.diff(fd)) < -0.4 * fd.max()


def test_light_draggy_car_keeps_within_its_limits(segment_track):
    """The light high-drag car of the issue, on the segment track closed and as a sprint, with
    an engine whose envelope steps and a power-limited one: every segment within the grip and
    the envelope to round-off."""
    sprint = Track.from_segments(SEGMENT_TRACK, ds=3.5, closed=False, start_speed=5.0)
    for pt in (PowerLimited(80e3), _ice_with_a_step()):
        car = Vehicle(**LIGHT_DRAGGY, powertrain=pt)
        for tr in (segment_track, sprint):
            lap = solve_qss(tr, car)
            assert lap.success
            usage, drive = _check_invariants(lap, tr, car)
            assert usage.max() <= 1 + LIMIT_TOL and drive.max() <= 1 + LIMIT_TOL
            assert usage.max() > 1 - 1e-3  # the premise: the car is at its grip somewhere


def test_every_step_ends_on_the_feasible_side(lmp3):
    """``_step`` returns x with rhs(x) >= x: the force the segment needs is within what its
    nodes give (its docstring). Near the lateral limit, where the fixed point is steep, an
    iterate within 1e-10 of the root but on the other side was returned before (1e-7 Fx_max
    too much braking seen)."""
    model, grip, FD = olap.qss.vehicle_tables(lmp3, lmp3.speed_cap)
    me, m, kd = float(lmp3.mass_long), float(lmp3.mass), lmp3.resistance_coeffs(0.0)[0]
    rng = np.random.default_rng(3)
    worst = np.inf
    for _ in range(3000):
        ka, kb = rng.uniform(-1 / 15.0, 1 / 15.0, 2) * rng.choice([1.0, 1e-2])
        ds = rng.choice([0.05, 1.0, 5.0])
        c = rng.uniform(-0.08, 0.08) * m * G
        forward = bool(rng.integers(2))
        known, unknown = (ka, kb) if forward else (kb, ka)
        cap = float(lmp3.apex_speed(unknown)) ** 2
        w = float(lmp3.apex_speed(known)) ** 2 * rng.uniform(0.9, 1.0)
        args = (unknown, c, forward, ds * kd / me, ds, me, m, olap.qss.TABLE_DV, grip, FD)
        guess = w if rng.integers(2) else rng.uniform(0.0, 1.2) * cap  # any first iterate
        g_known = olap.qss.kernel._node_grip(w, known, m, grip, forward)[0]
        x, g_x = olap.qss.kernel._step(w, g_known, guess, cap, *args)
        # the step hands the next one its end node's grip: the same lookup, bit for bit
        assert g_x == olap.qss.kernel._node_grip(x, unknown, m, grip, forward)[0]
        if x <= 0.0:
            continue
        def h_of(y):
            return olap.qss.kernel._rhs(y, w, g_known, *args)[0] - y

        h = h_of(x)
        worst = min(worst, h / (1.0 + x))
        assert x <= cap
        if x < cap and h_of(cap) < 0.0:  # converged: at the root (brentq to round-off) to
            # 1e-11 of x (the accepted band is 1e-13 in h, and h' <= -1 here)
            root = brentq(h_of, 0.0, cap, xtol=1e-14, rtol=1e-15)
            assert abs(x - root) <= 1e-11 * (1.0 + x)
    assert worst >= 0.0


def test_node_grip_derivatives_match_finite_differences(lmp3):
    """The Newton steps use d grip / d w of both grip models (``_grip_ellipse``,
    ``table_grip_d``): within a table cell it is the exact derivative of the lookup, so a central
    difference with a step far inside the cell agrees to its truncation and round-off (1e-5
    relative; a wrong term, e.g. the slope of Fx_max(v) left out, is off by > 1e-3 here)."""
    from olap.vehicle.two_track import TwoTrackVehicle

    two = TwoTrackVehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3_two_track.toml")
    rng = np.random.default_rng(5)
    for car in (lmp3, two):
        model, grip, FD = olap.qss.vehicle_tables(car, car.speed_cap)
        kernel = olap.qss.kernel
        fn = kernel._grip_ellipse if model == "ellipse" else kernel._grip_envelope
        checked = 0
        for _ in range(400):
            v = rng.uniform(5.0, 0.95 * car.speed_cap)
            kappa = rng.uniform(0.0, 0.9) * float(car.ay_max(v)) / (v * v) * rng.choice([-1, 1])
            forward = bool(rng.integers(2))
            w, dw = v * v, 1e-6 * v * v
            g, dg = fn(w, kappa, car.mass, grip, forward)
            gp, gm = fn(w + dw, kappa, car.mass, grip, forward)[0], \
                fn(w - dw, kappa, car.mass, grip, forward)[0]
            fd = (gp - gm) / (2 * dw)
            if g <= 0.0 or abs(fd - (fn(w + 2 * dw, kappa, car.mass, grip, forward)[0] - g)
                               / (2 * dw)) > 1e-3 * abs(fd) + 1e-6:
                continue  # a table cell's edge within the stencil: the lookup has a kink there
            assert dg == pytest.approx(fd, rel=1e-5, abs=1e-9)
            checked += 1
        assert checked > 200  # the premise: most points lie inside their cells


def test_where_the_passes_meet_the_segments_are_feasible(estoril, lmp3):
    """The lap is the node-wise minimum of the two passes: at each braking point a segment
    starts on the forward pass and ends on the reverse one. Those segments are within the
    limits too (``_passes``: h decreases), and the other mix does not occur."""
    lap = solve_qss(estoril, lmp3, use_numba=True)
    M = estoril.n_segments
    model, grip, FD = olap.qss.vehicle_tables(lmp3, lmp3.speed_cap)
    kd, cseg = lmp3.resistance_coeffs(segment_grade(estoril))
    kappa = np.ascontiguousarray(estoril.kappa[:M])
    fw, rv, _ = olap.qss._kernel(True)(
        kappa, np.ascontiguousarray(cseg, dtype=float), np.ascontiguousarray(
            lmp3.apex_speed(kappa)), np.diff(estoril.s), float(kd), float(lmp3.mass_long),
        float(lmp3.mass), olap.qss.TABLE_DV, grip, FD, True, 0.0, olap.qss.MAX_LAPS)
    fw, rv = np.append(fw, fw[0]), np.append(rv, rv[0])
    np.testing.assert_array_equal(np.minimum(fw, rv), lap.v)
    braking_point = (fw[:-1] < rv[:-1]) & (rv[1:] < fw[1:])
    other = (rv[:-1] < fw[:-1]) & (fw[1:] < rv[1:])
    assert braking_point.sum() >= 10 and not other.any()
    usage, drive = _check_invariants(lap, estoril, lmp3)
    assert usage[braking_point].max() <= 1 + LIMIT_TOL
    assert drive[braking_point].max() <= 1 + LIMIT_TOL


def test_two_track_laps_meet_their_envelope_tables():
    """A two-track car drives the QSS on its envelope tables (``_grip_envelope``): its lap
    meets them the same way, the drive and braking grip of its nodes (the tables' bilinear
    lookup, the OCP's warm start) and its drive envelope, to round-off."""
    from olap.qss.tables import table_grips

    p = olap.Problem.from_toml(ROOT / "problems" / "lmp3_estoril_two_track.toml", ds=5.0)
    tr, car = p.track, p.vehicle
    lap = solve_qss(tr, car)
    assert lap.success
    tables = olap.qss.vehicle_tables(car, car.speed_cap)[1]  # the tables the kernel drives on
    ay = lap.v ** 2 * tr.kappa
    usage, drive = segment_usage(lap, tr, car, table_grips(tables, lap.v, ay, "XD"),
                                 table_grips(tables, lap.v, ay, "XB"))
    assert usage.max() <= 1 + LIMIT_TOL and drive.max() <= 1 + LIMIT_TOL
    assert usage.max() > 1 - 1e-3 and drive.max() > 1 - TABLE_GAP  # at both, somewhere


@pytest.mark.parametrize("problem", ["lmp3_estoril.toml", "electric_estoril.toml"])
def test_qss_lap_is_a_feasible_warm_start_of_the_ocp(problem):
    """The design's promise: the fixed-line OCP has the QSS's discretisation, so its guess from
    the QSS lap (speeds, drive and brake forces, the nodes' exact grip) meets every NLP row
    to round-off. (Before, the grip rows were 4.2e-4 m g beyond their bound on Estoril, the
    electric car's power row 1.1e-6 of its power.)"""
    import casadi as ca

    from olap.ocp import V_SCALE, LapOCP

    p = olap.Problem.from_toml(ROOT / "problems" / problem, ds=5.0)
    tr, car = p.track, p.vehicle
    qss = solve_qss(tr, car)
    ocp = LapOCP(tr, car, line="fixed")
    nlp = ocp.nlp
    lbx, ubx = ocp.bounds(car)
    x0 = ocp.initial_guess(car, qss, ubx[nlp.layout["v"]] * V_SCALE)
    assert np.all(x0 >= lbx) and np.all(x0 <= ubx)  # within the bounds as it is
    par = np.array([float(car.get(n)) for n in nlp.param_names])
    g = np.asarray(ca.Function("g", [nlp.problem["x"], nlp.problem["p"]],
                               [nlp.problem["g"]])(x0, par)).ravel()
    # rows in units of m g, of tyre usage or of the envelope: round-off
    assert np.max(np.maximum(g - nlp.ubg, nlp.lbg - g)) <= LIMIT_TOL


def test_infeasible_sprint_start(lmp3):
    segs = [{"type": "straight", "length": 30.0},
            {"type": "arc", "length": 40.0, "radius": 15.0, "direction": "left"},
            {"type": "straight", "length": 100.0}]
    tr = Track.from_segments(segs, ds=1.0, closed=False, start_speed=60.0)
    lap = solve_qss(tr, lmp3)
    assert lap.success is False and lap.status == "infeasible"
    assert "start speed 60.00 m/s" in lap.message
    assert lap.v[0] < 60.0  # the returned profile is the brakeable one
    # from a speed it can brake from, the same sprint is fine
    ok = solve_qss(tr.with_start_speed(10.0), lmp3)
    assert ok.success and ok.status == "ok" and ok.v[0] == 10.0


def test_lap_basics(estoril_lap, estoril):
    lap = estoril_lap
    assert lap.closed and lap.method == "qss"
    assert lap.length == pytest.approx(estoril.length)
    assert lap.avg_speed == pytest.approx(estoril.length / lap.time)
    assert lap.sector_times().sum() == pytest.approx(lap.time, rel=1e-12)
    assert lap.time_at(0.0) == 0.0 and lap.time_at(estoril.length) == pytest.approx(lap.time)
    assert olap.format_time(97.825377) == "1:37.825"


# ---------------------------------------------------------------------- hypothesis
def _segments(draw, closed):
    n = draw(st.integers(1, 5))
    segs = []
    for _ in range(n):
        length = draw(st.floats(10.0, 400.0))
        dz = draw(st.floats(-0.08, 0.08)) * length
        if draw(st.booleans()):
            segs.append({"type": "straight", "length": length, "dz": dz})
        else:
            segs.append({"type": "arc", "length": length, "dz": dz,
                         "radius": draw(st.floats(8.0, 400.0)),
                         "direction": draw(st.sampled_from(["left", "right"]))})
    if closed:
        turn = sum((1 if s["direction"] == "left" else -1) * s["length"] / s["radius"]
                   for s in segs if s["type"] == "arc")
        target = draw(st.sampled_from([2 * math.pi, -2 * math.pi]))
        rest = target - turn
        assume(abs(rest) > 0.05)
        radius = draw(st.floats(15.0, 150.0))
        segs.append({"type": "arc", "radius": radius, "length": radius * abs(rest),
                     "direction": "left" if rest > 0 else "right"})
        dz = -sum(s["dz"] for s in segs if "dz" in s)
        segs.append({"type": "straight", "length": max(20.0, abs(dz) / 0.08), "dz": dz})
    return segs


@st.composite
def tracks(draw):
    closed = draw(st.booleans())
    segs = _segments(draw, closed)
    ds = draw(st.sampled_from([1.0, 2.0, 3.5, 5.0]))
    start = draw(st.floats(0.0, 70.0)) if not closed else None
    assume(sum(s["length"] for s in segs) < 6000.0)
    return Track.from_segments(segs, ds=ds, closed=closed, start_speed=start,
                               width=draw(st.floats(5.0, 20.0)))


@st.composite
def vehicles(draw):
    mass = draw(st.floats(200.0, 2000.0))
    kind = draw(st.sampled_from(["power", "electric", "ice"]))
    if kind == "power":
        pt = PowerLimited(draw(st.floats(30e3, 600e3)))
    elif kind == "electric":
        pt = Electric(max_power=draw(st.floats(30e3, 500e3)),
                      max_torque=draw(st.floats(150.0, 1000.0)),
                      gear_ratio=draw(st.floats(5.0, 12.0)), wheel_radius=0.33,
                      max_rpm=draw(st.sampled_from([math.inf, 12000.0, 20000.0])),
                      regen_power=draw(st.floats(0.0, 400e3)))
    else:
        pt = ICE(**LMP3_ICE, torque_factor=draw(st.floats(0.4, 1.5)))
    tyre = Tyre(frr=draw(st.floats(0.0, 0.03)), fz0=mass * G / 4 * draw(st.floats(0.7, 1.4)),
                pdx1=draw(st.floats(0.9, 2.0)), pdx2=draw(st.floats(-0.2, 0.05)),
                pdy1=draw(st.floats(0.9, 2.0)), pdy2=draw(st.floats(-0.2, 0.05)))
    try:
        return Vehicle(mass=mass, rotating_mass=draw(st.floats(0.0, 50.0)),
                       aero=Aero(cda=draw(st.floats(0.2, 1.5)), cla=draw(st.floats(0.0, 4.0))),
                       tyre=tyre, powertrain=pt)
    except olap.VehicleError:  # e.g. grip that vanishes below the top speed: refused, fine
        assume(False)


def _grip_stays_positive(car):
    """The model's domain: friction coefficients > 0 up to the speed cap, with a margin for
    the limit tables, which run 2 x 0.05 m/s beyond it (outside it: test_vehicle.py,
    test_grip_that_vanishes_below_the_speed_cap_is_rejected_or_handled)."""
    fz = car.normal_load(1.05 * car.speed_cap)
    return car.tyre.mu_x(fz) > 0 and car.tyre.mu_y(fz) > 0


@settings(max_examples=30, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(track=tracks(), car=vehicles())
def test_random_tracks_and_cars(track, car):
    try:
        assume(_grip_stays_positive(car))
    except olap.OlapError:
        return  # e.g. a car too weak for its own rolling resistance: a proper error
    try:
        lap = solve_qss(track, car, use_numba=True)  # Python where numba is not available
    except olap.OlapError:
        return
    assert lap.status in ("ok", "infeasible", "stalled")
    assert lap.success == (lap.status == "ok")
    usage, drive = _check_invariants(lap, track, car)
    if lap.success:
        # every segment, the closed lap's seam and the passes' meeting points included, within
        # the car's limits to round-off (before: up to 1e-3 m g beyond the grip near the
        # apexes, from the tables, and 4e-5 beyond the envelope at the seam)
        assert usage.max() <= 1 + LIMIT_TOL and drive.max() <= 1 + LIMIT_TOL
    if olap.qss.numba_available():
        slow = solve_qss(track, car, use_numba=False)
        assert np.max(np.abs(slow.v - lap.v)) < 1e-9


# ---------------------------------------------------------------------- which kernel runs
def test_automatic_kernel_choice_runs_python_until_its_budget(monkeypatch, segment_track, lmp3):
    """``use_numba=None``: a process's first laps run in Python until they have cost
    PYTHON_BUDGET (the next lap counted by its nodes), then the compiled kernel; True and False
    are obeyed; without numba it is always Python."""
    q = olap.qss
    monkeypatch.setattr(q._Tier, "python_s", 0.0)
    monkeypatch.setattr(q._Tier, "compiled", False)
    monkeypatch.setattr(q, "kernel_cached", lambda model: True)  # numba's cache holds it
    small = int(0.5 * q.PYTHON_BUDGET / q.PY_NODE_TIME["ellipse"])
    available = q.numba_available()
    assert q._auto_compiled(None, "ellipse", small) is False
    assert q._auto_compiled(None, "ellipse", 3 * small) is available  # over the budget
    assert q._auto_compiled(False, "ellipse", 10 * small) is False
    assert q._auto_compiled(True, "ellipse", 1) is available
    class Clock:  # the kernel's clock: every reading 0.01 s after the one before
        t = 0.0

        def perf_counter(self):
            self.t += 0.01
            return self.t

    monkeypatch.setattr(q, "_time", Clock())  # no test reads the machine's clock
    solve_qss(segment_track, lmp3)  # ~2000 nodes: Python, and its kernel's time counted
    assert q._Tier.python_s == pytest.approx(0.01) and not q._Tier.compiled
    monkeypatch.setattr(q._Tier, "python_s", q.PYTHON_BUDGET)
    solve_qss(segment_track, lmp3)  # the budget spent: compiled from now on
    assert q._Tier.compiled is available
    assert q._auto_compiled(None, "envelope", 1) is available


def test_a_cold_numba_cache_raises_the_python_budget(monkeypatch, tmp_path):
    """numba's cache without the kernel (``kernel_cached`` False: no mark in olap's cache
    folder): Python until COLD_PYTHON_BUDGET, the compile's cost, not PYTHON_BUDGET, the
    load's; a compiled lap marks the kernel cached for the next process."""
    q = olap.qss
    monkeypatch.setenv("OLAP_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(q._Tier, "python_s", 0.0)
    monkeypatch.setattr(q._Tier, "compiled", False)
    q.kernel_cached.cache_clear()
    try:
        assert q.COLD_PYTHON_BUDGET > 5 * q.PYTHON_BUDGET
        assert not q.kernel_cached("ellipse")
        nodes = int(2 * q.PYTHON_BUDGET / q.PY_NODE_TIME["ellipse"])  # over the warm budget
        assert q._auto_compiled(None, "ellipse", nodes) is False
        big = int(1.1 * q.COLD_PYTHON_BUDGET / q.PY_NODE_TIME["ellipse"])
        assert q._auto_compiled(None, "ellipse", big) is q.numba_available()
        q._mark_cached("ellipse")
        assert q.kernel_cached("ellipse") and not q.kernel_cached("envelope")
        assert q._auto_compiled(None, "ellipse", nodes) is q.numba_available()
    finally:
        q.kernel_cached.cache_clear()
