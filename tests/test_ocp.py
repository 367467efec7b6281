"""Minimum-time OCP: against the QSS, closed forms, a hand-computed non-uniform mesh, the free
line's own geometry, track limits and honest failure."""
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.ocp import V_SCALE, LapOCP, solve_ocp
from olap.ocp.layout import Layout, segment_data
from olap.vehicle.powertrain import PowerLimited
from olap.problem import Problem
from olap.vehicle.tyre import Tyre
from olap.vehicle import Aero, G, Vehicle

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "tracks"


@pytest.fixture(scope="module")
def estoril5():
    return Problem.from_toml(ROOT / "problems" / "lmp3_estoril.toml", ds=5.0)


@pytest.fixture(scope="module")
def laps5(estoril5):
    tr, car = estoril5.track, estoril5.vehicle
    qss = olap.solve_qss(tr, car)
    fixed = solve_ocp(tr, car, line="fixed", warm_start=qss)
    free = solve_ocp(tr, car, line="free", warm_start=qss)
    return qss, fixed, free


def test_fixed_line_not_slower_than_qss_and_close(laps5):
    qss, fixed, _ = laps5
    assert fixed.success, fixed.message
    assert fixed.iterations > 0 and fixed.status == "Solve_Succeeded"
    # The OCP uses the QSS's own discretisation, so the QSS lap is feasible for it (up to the
    # 1e-9 residual of the QSS fixed-point steps): the optimum can only be faster. On this ICE
    # car it is 0.14 % faster (110.19 against 110.34 s): the OCP's engine envelope is a spline
    # lifted above the engine's (olap.vehicle.powertrain, ENVELOPE_RAMP at the shifts: 0.26-0.32 % on a
    # straight sprint); with an exact envelope the two agree to second order in ds
    # (test_qss_and_ocp_agree_on_a_fixed_line_to_second_order). 0.25 % fails a node's curvature
    # taken from its neighbour (110.19 -> 109.90 s).
    assert fixed.time <= qss.time * (1 + 1e-6)
    assert fixed.time >= qss.time * (1 - 0.0025)


def test_fixed_line_meets_the_grip_at_each_nodes_own_curvature(laps5, estoril5):
    """Every segment of the fixed-line lap within the car's grip, each node's lateral force
    m v^2 kappa taken at its own curvature (conftest's ``segment_usage``, written from the
    conventions): the rows are met to IPOPT's tolerance (1e-6 on rows in units of m g; -2.8e-7
    measured). A segment that reads its neighbour's curvature (an off-by-one in the segment's
    data) drives through corner entries beyond the grip: usage 1.75."""
    from conftest import segment_usage

    _, fixed, _ = laps5
    usage, _ = segment_usage(fixed, estoril5.track, estoril5.vehicle)
    assert usage.max() <= 1 + 1e-6


def test_free_line_faster_and_inside_track(laps5, estoril5):
    qss, fixed, free = laps5
    assert free.success, free.message
    # a 12-14 m wide circuit gives a racing line several % faster than the centre line
    assert free.time < fixed.time * 0.99
    tr, car = estoril5.track, estoril5.vehicle
    hw = car.width / 2
    assert np.all(free.n <= tr.w_left - hw + 1e-6)
    assert np.all(free.n >= -(tr.w_right - hw) - 1e-6)
    assert np.ptp(free.n) > 5.0  # it does use the width
    assert len(free.x) == len(tr.s)


def test_objective_is_the_lap_time_on_a_non_uniform_mesh(laps5, estoril5):
    """Estoril's segment table has steps from 0.625 m (the joints' short cells) to 5.4 m: the
    OCP's objective, its segments' time terms (each in units of ds_ref / V_SCALE and weighted
    by its own length ds / ds_ref), summed, is the lap's time (olap.lap.make_lap's, from the
    speeds and the segment lengths) on both lines, to round-off (1e-12). Weighting the short
    cells like full steps would optimise another lap."""
    steps = np.diff(estoril5.track.s)
    assert steps.min() < 0.2 * steps.max()
    _, fixed, free = laps5
    for lap in (fixed, free):
        t = _ocp_segment_values(lap, lambda seg: seg.time * seg.state.ds_ref / V_SCALE)
        assert t.sum() == pytest.approx(lap.time, rel=1e-12)


def _pure_grip_car(mu=1.5, cla=0.0):
    tyre = Tyre(frr=0.0, pdx1=mu, pdx2=0.0, pdy1=mu, pdy2=0.0)
    return Vehicle(mass=800.0, aero=Aero(cda=0.0, cla=cla), tyre=tyre,
                   powertrain=PowerLimited(400000.0))


@pytest.mark.parametrize("cla", [0.0, 2.0])
def test_circle_speed_is_skidpad_closed_form(cla):
    R = 60.0
    car = _pure_grip_car(cla=cla)
    lap = solve_ocp(olap.Track.circle(R, ds=2.0), car)
    assert lap.success, lap.message
    k = 0.5 * 1.2 * cla
    # m v^2 / R = mu (m g + k v^2)  =>  v^2 = mu m g R / (m - mu k R)
    v = np.sqrt(1.5 * car.mass * G * R / (car.mass - 1.5 * k * R))
    # the lateral limit is an active constraint of the NLP, met to IPOPT's tolerance: the
    # speeds are right to 2.5e-9 (measured, both cla); 1e-8 fails a 1e-8 error in the grip
    np.testing.assert_allclose(lap.v, v, rtol=1e-8)


def test_infeasible_sprint_is_reported_not_returned():
    car = _pure_grip_car()
    segs = [{"type": "straight", "length": 30.0},
            {"type": "arc", "length": 40.0, "radius": 15.0, "direction": "left"}]
    tr = olap.Track.from_segments(segs, ds=1.0, closed=False, start_speed=40.0)
    lap = solve_ocp(tr, car)
    assert not lap.success
    assert "start speed" in lap.message or "nfeasible" in lap.message


def test_parameter_change_resolves_without_rebuild(estoril5):
    tr, car = estoril5.track, estoril5.vehicle
    ocp = LapOCP(tr, car)
    heavy = car.with_params({"mass": car.mass * 1.1})
    again = LapOCP(tr, heavy)
    assert again.nlp is ocp.nlp  # same structure: the built NLP is reused
    base = ocp.solve()
    slow = ocp.solve(vehicle=heavy, warm_start=base)
    assert base.success and slow.success
    assert slow.time > base.time


@pytest.mark.skipif(not (SHARED / "Spa.csv").exists(), reason="../shared/tracks not present")
def test_spa_fixed_line_matches_qss():
    car = Vehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3.toml")
    tr = olap.Track.from_csv(SHARED / "Spa.csv", ds=5.0)
    qss = olap.solve_qss(tr, car)
    lap = solve_ocp(tr, car, warm_start=qss)
    assert lap.success, lap.message
    # 0.19 % faster than the QSS (measured, 154.63 against 154.93 s): the ICE envelope's lift,
    # as at Estoril (test_fixed_line_not_slower_than_qss_and_close); 0.4 % allowed
    assert qss.time * (1 - 0.004) <= lap.time <= qss.time * (1 + 1e-6)


def test_free_line_on_a_circle_takes_the_inside():
    """On a constant-radius circle lap time ~ sqrt(R): the optimum hugs the inner edge and its
    speed is the skidpad speed of that radius."""
    car = _pure_grip_car()
    car = Vehicle(mass=car.mass, width=2.0, aero=car.aero, tyre=car.tyre,
                  powertrain=car.powertrain)
    R, w = 50.0, 10.0
    lap = solve_ocp(olap.Track.circle(R, ds=1.0, width=w), car, line="free")
    assert lap.success, lap.message
    inner = R - (w / 2 - car.width / 2)
    # the offset is a bound of the NLP, held to IPOPT's bound push: within 9.2e-6 m of the
    # edge (measured); the speed the skidpad speed of that radius to 2e-7 (the trapezoidal
    # xi' = sigma ay / v^2 - kappa is exact on a circle, the rest is IPOPT's tolerance).
    # 5e-5 m and 1e-6: a line 0.1 mm off the edge, or a 1e-6 error in the grip, fails
    np.testing.assert_allclose(lap.n, w / 2 - car.width / 2, atol=5e-5)
    np.testing.assert_allclose(lap.v, np.sqrt(1.5 * G * inner), rtol=1e-6)


def test_converged_ocp_slower_than_its_qss_is_a_failure(estoril5):
    """The QSS lap is feasible for the OCP: an OCP lap slower than it is reported, not
    returned. Simulated with a QSS lap whose clock runs 10 % fast."""
    from dataclasses import replace

    tr, car = estoril5.track, estoril5.vehicle
    qss = olap.solve_qss(tr, car)
    fake = replace(qss, t=qss.t * 0.9)
    lap = solve_ocp(tr, car, warm_start=fake)
    assert not lap.success and lap.status == "slower_than_qss"
    assert "slower than the QSS" in lap.message


def test_unknown_ipopt_option_is_a_clear_error(estoril5):
    from olap.errors import SolverError

    with pytest.raises(SolverError, match="No such IPOPT option: max_itr"):
        solve_ocp(estoril5.track, estoril5.vehicle, ipopt={"max_itr": 5})


# ---------------------------------------------------------------------- a non-uniform mesh by hand
# 20 m straight, a 15 m arc of R = 100 m to the left, 10 m straight, ds = 5 m: 9 segments
# (round(45 / 5)). A joint of two different segments is a node carrying the tighter side's
# curvature, with a short cell of ds^2 / 40 = 0.625 m on the other side (olap.track,
# _segment_nodes); the 9 - 2 = 7 regular steps are shared by the rest lengths 19.375, 15,
# 9.375 m in proportion (quotas 3.1, 2.4, 1.5: floors 3, 2, 1, the largest remainder's gets the
# seventh): 3 steps of 19.375 / 3, 2 of 7.5, 2 of 9.375 / 2 m.
HAND_SEGMENTS = [{"type": "straight", "length": 20.0},
                 {"type": "arc", "length": 15.0, "radius": 100.0, "direction": "left"},
                 {"type": "straight", "length": 10.0}]
HAND_S = [0.0, 19.375 / 3, 2 * 19.375 / 3, 19.375, 20.0, 27.5, 35.0, 35.625, 35.625 + 4.6875,
          45.0]
HAND_KAPPA = [0.0, 0.0, 0.0, 0.0, 0.01, 0.01, 0.01, 0.0, 0.0, 0.0]  # the joints: the arc's


def test_segment_bookkeeping_on_a_non_uniform_mesh_by_hand():
    """The nodes, each node's curvature, every segment's data (its two nodes' curvatures in
    order, its own length) and where each segment's variables live, against the hand count
    above: segment k runs from node k to node k + 1 (on a closed lap the last ends at node 0)."""
    tr = olap.Track.from_segments(HAND_SEGMENTS, ds=5.0, closed=False, start_speed=10.0)
    np.testing.assert_allclose(tr.s, HAND_S, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(tr.kappa, HAND_KAPPA)
    d = segment_data(tr)
    np.testing.assert_array_equal(d[0], HAND_KAPPA[:-1])  # kappa0: the segment's start node
    np.testing.assert_array_equal(d[1], HAND_KAPPA[1:])  # kappa1: its end node
    np.testing.assert_allclose(d[3], np.diff(HAND_S), rtol=0, atol=1e-12)  # ds: its own length
    assert np.all(d[4] == 9) and np.all(d[5] == 5.0)  # nseg; ds_ref = 45 m / 9
    car = _pure_grip_car()
    for closed, nodes in ((False, 10), (True, 9)):
        lay = Layout.of(car, "fixed", None, False, 9, closed)
        assert lay.M == nodes
        v = lay["v"]
        # the local vector y = (z0, z1, u): z0 of segment k at node k, z1 at node k + 1
        np.testing.assert_array_equal(lay.local[:, 0], v[:9])
        np.testing.assert_array_equal(lay.local[:, lay.nz], v[(np.arange(9) + 1) % nodes])


def _hand_sprint_speeds(car, s, kappa, v0):
    """The hand computation of the sprint above for a pure-grip car (constant mu, no aero or
    resistance, power to spare): flat out, every segment at the trapezoidal mean of its nodes'
    grip, M (w1 - w0) / (2 ds) = (a0 + a1) / 2 with a = mu m g sqrt(1 - (w kappa / (mu g))^2)
    (the friction ellipse at the node's own curvature, eq. 13), w1 found segment by segment
    (brentq). Below the lateral limit (w kappa / (mu g) <= 0.71 here) each node's speed
    rises with the one before, so this is the fastest lap, the OCP's optimum."""
    from scipy.optimize import brentq

    mu, m = car.tyre.pdx1, car.mass

    def grip(w, k):
        return mu * m * G * math.sqrt(1.0 - (w * k / (mu * G)) ** 2)

    w = [v0 * v0]
    for k in range(len(s) - 1):
        h = s[k + 1] - s[k]
        a0 = grip(w[-1], kappa[k])

        def balance(w1, w0=w[-1], h=h, a0=a0, k1=kappa[k + 1]):
            return car.mass_long * (w1 - w0) / (2.0 * h) - 0.5 * (a0 + grip(w1, k1))

        w.append(brentq(balance, w[-1], w[-1] + 2 * mu * G * h, xtol=1e-13, rtol=1e-15))
    return np.sqrt(w)


def test_non_uniform_sprint_is_the_hand_computed_lap():
    """The fixed-line OCP on the hand-counted mesh drives the hand-computed lap: its node
    speeds and its time sum 2 ds_k / (v_k + v_k+1) over the hand's segment lengths. Met to
    IPOPT's tolerance (1e-9 measured on the speeds; 1e-7 allowed): a node taking its
    neighbour's curvature (an off-by-one in the segment's two node curvatures) enters the arc
    with the straight's grip, a segment of another length accelerates for longer; either
    moves the speeds by > 1e-4."""
    car = _pure_grip_car(mu=1.5)
    car = replace(car, powertrain=PowerLimited(4.0e6))  # the grip alone limits: 4 MW
    tr = olap.Track.from_segments(HAND_SEGMENTS, ds=5.0, closed=False, start_speed=10.0)
    v = _hand_sprint_speeds(car, HAND_S, HAND_KAPPA, 10.0)
    assert np.max(v * v * np.asarray(HAND_KAPPA)) < 0.75 * 1.5 * G  # below the lateral limit
    lap = solve_ocp(tr, car)
    assert lap.success, lap.message
    np.testing.assert_allclose(lap.v, v, rtol=1e-7)
    t = np.sum(2.0 * np.diff(HAND_S) / (v[:-1] + v[1:]))
    assert lap.time == pytest.approx(t, rel=1e-7)


# ---------------------------------------------------------------------- the free line's geometry
# The free line checked from the path it draws: x, y rebuilt from the centre line, its heading
# and the lap's offset n; the chords between those points, their headings and turning angles
# against what the OCP integrated (its own sigma = (1 - n kappa) / cos xi, its n and xi), and a
# QSS lap on a track made of those points alone. The OCP's trapezoidal rule and the chords are
# both second order in ds: each discrepancy shrinks ~4x from 5 to 2.5 m (measured 3.7-4.3x;
# 2.5x, ratio 0.4, allowed) and sits within 2x its measured size at 2.5 m. A wrong path-length
# factor (sigma without 1 / cos xi: the car's heading and its path disagree) does not converge:
# the headings' RMS error stays at 4e-3 rad and the lengths 4e-4 apart.
#
# Estoril's centre line as point data (the bundled segment table sampled every 2 m, refitted by
# Track.from_points): a uniform mesh. On the segment table itself the joints' short cells carry
# the tighter side's curvature at their joint node, so a free line's trapezoidal n zigzags by
# ~1 mm inside them at every ds; a QSS on the rebuilt points reads each zigzag as a curvature
# spike (1.9 % slower at 5 m, 4.2 % at 2.5 m), which says nothing about the free line.
FREE_MESHES = (5.0, 2.5)


@pytest.fixture(scope="module")
def free_meshes():
    """{ds: (point track, car, qss, fixed, free)} on Estoril's points, for a car with the LMP3's
    chassis and an exact powertrain envelope (constant power: the ICE's OCP envelope is a spline
    lifted above the engine's, olap.vehicle.powertrain)."""
    est = olap.Track.from_toml(ROOT / "tracks" / "estoril.toml", ds=2.0)
    lmp3 = Vehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3.toml")
    car = replace(lmp3, powertrain=PowerLimited(310000.0))
    out = {}
    for ds in FREE_MESHES:
        tr = olap.Track.from_points(est.x[:-1], est.y[:-1], est.w_left[:-1], est.w_right[:-1],
                                    ds=ds, name="estoril points")
        qss = olap.solve_qss(tr, car)
        fixed = solve_ocp(tr, car, warm_start=qss)
        free = solve_ocp(tr, car, line="free", warm_start=qss)
        assert fixed.success and free.success, (fixed.message, free.message)
        out[ds] = (tr, car, qss, fixed, free)
    return out


def _rebuilt_path(track, n):
    """The points (x, y) [m] of a line at lateral offset n [m] (> 0 to the left of the
    heading) from the centre line; a closed lap's last point is its first."""
    x = track.x - n * np.sin(track.heading)
    y = track.y + n * np.cos(track.heading)
    if track.closed:
        x[-1], y[-1] = x[0], y[0]
    return x, y


def _wrap(angle):
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def _chords(x, y):
    """(lengths [m], headings [rad]) of the chords between consecutive points."""
    dx, dy = np.diff(x), np.diff(y)
    return np.hypot(dx, dy), np.arctan2(dy, dx)


def _ocp_segment_values(lap, expr):
    """``expr(segment)`` (a CasADi expression of the OCP's symbolic segment,
    ``olap.ocp.transcription.Segment``) at the lap's solution, one value per segment: what the
    NLP itself computed."""
    import casadi as ca

    nlp, sol = lap.solution.nlp, lap.solution
    seg = nlp.segment
    fn = ca.Function("probe", [seg.y, seg.d, seg.p], [expr(seg)]).map(nlp.layout.nseg)
    return np.asarray(fn(sol.x[nlp.layout.local].T, nlp.data, sol.p)).ravel()


def _converges(err, bound):
    """err {ds: discrepancy}: within ``bound`` at the finer mesh and shrinking at second order
    (to at most 0.4 of the coarser mesh's; the order's 0.25 measured 0.23-0.27)."""
    fine, coarse = abs(err[FREE_MESHES[1]]), abs(err[FREE_MESHES[0]])
    return fine <= bound and fine <= 0.4 * coarse


def test_free_line_is_the_path_its_offset_draws(free_meshes):
    heading, length, time, clock = {}, {}, {}, {}
    for ds, (tr, car, _, _, free) in free_meshes.items():
        x, y = _rebuilt_path(tr, free.n)
        np.testing.assert_allclose(free.x[:-1], x[:-1], rtol=0, atol=1e-9)
        np.testing.assert_allclose(free.y[:-1], y[:-1], rtol=0, atol=1e-9)
        chord, theta = _chords(x, y)
        xi = free.channels["xi_rad"]
        # each chord's heading against the centre line's plus the OCP's heading error xi, both
        # at the chord's middle (the means of its end nodes)
        mid = 0.5 * (tr.heading[:-1] + tr.heading[1:] + xi[:-1] + xi[1:])
        heading[ds] = float(np.sqrt(np.mean(_wrap(theta - mid) ** 2)))
        # the path length and the lap time the OCP integrated (its segments' ds sigma and its
        # objective's time terms) against the chords' length and the time to drive them at the
        # lap's speeds (v^2 linear over each: 2 L / (v0 + v1))
        ocp_len = _ocp_segment_values(free, lambda seg: seg.state.ds * seg.state.sigma)
        ocp_time = _ocp_segment_values(free, lambda seg: seg.time * seg.state.ds_ref / V_SCALE)
        length[ds] = ocp_len.sum() / chord.sum() - 1
        time[ds] = ocp_time.sum() / np.sum(2.0 * chord / (free.v[:-1] + free.v[1:])) - 1
        clock[ds] = (ocp_time.sum() / free.time - 1, free.distance / ocp_len.sum() - 1)
    # measured at 5 / 2.5 m: headings 1.13e-3 / 2.97e-4 rad RMS, lengths 1.49e-4 / 3.86e-5,
    # times 2.35e-4 / 6.40e-5
    assert _converges(heading, 6e-4), heading
    assert _converges(length, 8e-5), length
    assert _converges(time, 1.3e-4), time
    # and the lap's clock and distance (olap.lap.make_lap) are the OCP's own integrals
    assert np.max(np.abs(list(clock.values()))) < 1e-12, clock


def test_qss_on_the_rebuilt_path_drives_the_free_lap(free_meshes):
    """A track made of the rebuilt points alone (arc length the chords', heading the chords',
    curvature each node's turning angle over the mean of its two chords: nothing of the OCP's
    own sigma, ay or xi) lapped by the QSS in the free lap's time, to second order in ds
    (measured: 0.36 % slower at 5 m, 0.085 % at 2.5 m; the QSS against the OCP on one fixed
    line: 1.1e-4 at 5 m). A wrong sigma is not consistent: its QSS lap goes from 0.12 % slower
    to 0.13 % faster."""
    err = {}
    for ds, (tr, car, _, _, free) in free_meshes.items():
        x, y = _rebuilt_path(tr, free.n)
        chord, theta = _chords(x, y)
        turn = _wrap(np.diff(np.concatenate([theta, theta[:1]])))  # at nodes 1 .. N (N = 0)
        kappa = turn / (0.5 * (chord + np.roll(chord, -1)))
        kappa = np.concatenate([kappa[-1:], kappa])
        s = np.concatenate([[0.0], np.cumsum(chord)])
        ones = np.ones_like(s)
        path = replace(tr, s=s, x=x, y=y, heading=np.concatenate([theta, theta[:1]]),
                       kappa=kappa, w_left=ones, w_right=ones, _recipe=None)
        err[ds] = olap.solve_qss(path, car).time / free.time - 1
    assert _converges(err, 1.7e-3), err


def test_qss_and_ocp_agree_on_a_fixed_line_to_second_order(free_meshes):
    """On one fixed line with an exact engine envelope the QSS lap is feasible for the OCP and
    near-optimal: the OCP is faster by an O(ds^2) margin (measured 4.4e-4 at 5 m, 1.06e-4 at
    2.5 m)."""
    gap = {}
    for ds, (_, _, qss, fixed, _) in free_meshes.items():
        gap[ds] = fixed.time / qss.time - 1
        assert gap[ds] <= 1e-9
    assert _converges(gap, 2.5e-4), gap
