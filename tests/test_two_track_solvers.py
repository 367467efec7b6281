"""The two-track car on the solvers: the QSS through its envelope tables."""
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.ocp.lap_ocp import BUDGET_TOL
from olap.problem import Problem
from olap.vehicle.two_track import TwoTrackVehicle

from test_two_track import symmetric_car

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def estoril():
    return Problem.from_toml(ROOT / "problems" / "lmp3_estoril.toml", ds=2.0).track


def test_symmetric_two_track_laps_like_the_point_mass(estoril):
    """Zero CoG height, 50/50, all-wheel drive, identical tyres: the envelope is the point-mass
    ellipse (to its tables' interpolation, < 1e-4 of Fx_max), so the QSS laps agree: the time
    to 1.8e-6, the speeds to 2.4e-6 of the top speed (measured); 1e-5 allowed."""
    car = symmetric_car()
    a = olap.solve_qss(estoril, car)
    b = olap.solve_qss(estoril, car.to_point_mass())
    assert a.success and b.success
    assert a.time == pytest.approx(b.time, rel=1e-5)
    assert np.max(np.abs(a.v - b.v)) < 1e-5 * b.v.max()


def test_lmp3_two_track_is_slower_than_its_point_mass(estoril):
    tt = TwoTrackVehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3_two_track.toml")
    a = olap.solve_qss(estoril, tt)
    b = olap.solve_qss(estoril, tt.to_point_mass())
    assert a.success
    # load transfer on load-sensitive tyres (pdy2 < 0) and rear drive cost grip: slower,
    # by a few per cent, not by a factor
    assert b.time < a.time < 1.1 * b.time
    e = olap.energy(a, tt)
    assert e.traction > 0 and e.store_kwh > 0


def test_two_track_kernel_matches_python(estoril):
    tt = TwoTrackVehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3_two_track.toml")
    a = olap.solve_qss(estoril, tt)
    b = olap.solve_qss(estoril, tt, use_numba=False)
    assert np.max(np.abs(a.v - b.v)) < 1e-9


def test_cli_compare_models(tmp_path, capsys):
    from olap.cli import main

    problem = ROOT / "problems" / "lmp3_estoril_two_track.toml"
    assert main(["solve", str(problem), "--ds", "5", "--compare-models", "--out",
                 str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "two-track vs point mass (QSS, centre line): +" in out and "T1 (right)" in out
    # a point-mass problem has nothing to compare with: one-line error, exit 2
    assert main(["solve", str(ROOT / "problems" / "lmp3_estoril.toml"), "--compare-models",
                 "--out", str(tmp_path)]) == 2
    assert "needs a two-track or dynamic vehicle" in capsys.readouterr().err


def test_gg_envelope_of_a_two_track_car():
    from olap.plots import gg_diagram, gg_envelope

    tt = TwoTrackVehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3_two_track.toml")
    ay, drive, brake = gg_envelope(tt, 40.0)
    pm_ay, pm_drive, pm_brake = gg_envelope(tt.to_point_mass(), 40.0)
    assert ay.max() < pm_ay.max()  # load transfer costs lateral grip
    assert np.all(brake <= 0) and np.max(drive) > 0
    fig = gg_diagram(tt, 40.0)
    assert fig.axes and fig.axes[0].lines


# ---------------------------------------------------------------------- the OCP
@pytest.fixture(scope="module")
def estoril5():
    return Problem.from_toml(ROOT / "problems" / "lmp3_estoril.toml", ds=5.0).track


@pytest.fixture(scope="module")
def lmp3():
    return TwoTrackVehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3_two_track.toml")


@pytest.mark.parametrize("line", ["fixed", "free"])
def test_two_track_warm_start_is_consistent_with_the_rows(estoril5, lmp3, line):
    """The OCP's guess from the car's own QSS lap meets the NLP's rows to the QSS tables'
    accuracy: the QSS holds some corners a hair beyond the exact lateral limit, where exact
    grips would be 0 and the guess ~0.1 m g infeasible (it cost 20 % more iterations)."""
    import casadi as ca

    from olap.ocp import V_SCALE, LapOCP

    qss = olap.solve_qss(estoril5, lmp3)
    ocp = LapOCP(estoril5, lmp3, line=line)
    nlp = ocp.nlp
    lbx, ubx = ocp.bounds(lmp3)
    x0 = np.clip(ocp.initial_guess(lmp3, qss, ubx[nlp.layout["v"]] * V_SCALE), lbx, ubx)
    p = np.array([float(lmp3.get(n)) for n in nlp.param_names])
    g = np.asarray(ca.Function("g", [nlp.problem["x"], nlp.problem["p"]],
                               [nlp.problem["g"]])(x0, p)).ravel()
    # rows in units of m g or of tyre usage: the tables' lookup error is <= 2.5e-3 of the
    # normal load (test_qss_tables_and_the_kernel_lookup), the QSS's own speeds ~1e-4 off
    assert np.max(np.maximum(g - nlp.ubg, nlp.lbg - g)) < 3e-3


@pytest.mark.parametrize("line", ["fixed", "free"])
def test_symmetric_two_track_ocp_is_the_point_mass_ocp(estoril5, line):
    """The point-mass limit of the two-track car (zero CoG height, 50/50, all-wheel drive,
    identical tyres, ideal brakes) on the OCP: its rows describe exactly the point mass's
    ellipse, so the optimal laps agree to the solver tolerance (measured: the time to 2e-7 /
    3e-7 on the fixed / free line, the speeds to 1.6e-6 / 1.7e-5 of the top speed); 2e-6 and
    1e-4 allowed."""
    car = symmetric_car()
    a = olap.solve_ocp(estoril5, car, line=line)
    b = olap.solve_ocp(estoril5, car.to_point_mass(), line=line)
    assert a.success and b.success, (a.message, b.message)
    assert a.time == pytest.approx(b.time, rel=2e-6)
    assert np.max(np.abs(a.v - b.v)) < 1e-4 * b.v.max()


@pytest.mark.parametrize("line", ["fixed", "free"])
def test_lmp3_two_track_ocp(estoril5, lmp3, line):
    """The two-track LMP3 on the OCP: converged, no slower than its QSS warm start (the QSS
    lap is feasible to the tables' interpolation), slower than the point-mass OCP, and every
    node inside the exact envelope."""
    q = olap.solve_qss(estoril5, lmp3)
    lap = olap.solve_ocp(estoril5, lmp3, line=line, warm_start=q)
    pm = olap.solve_ocp(estoril5, lmp3.to_point_mass(), line=line)
    assert lap.success, lap.message
    assert lap.time <= q.time * (1 + 1e-4)
    assert pm.time < lap.time < 1.1 * pm.time
    if line == "fixed":  # the centre line: the OCP improves the QSS lap only a little
        assert lap.time > 0.995 * q.time
    # every node's grip variables inside the exact envelope (its rows, to IPOPT's tolerance:
    # in force that tolerance can be several N where a row is flat, at the lateral limit),
    # every segment's force within the trapezoidal mean of its nodes' grip, and the nodes'
    # grip above the exact solve's by no more than the inner wheel's smoothed |d| gives the
    # fixed line (INNER_SMOOTH m g ~ 1 N of load: ~3 N of force on two wheels)
    nlp, x = lap.solution.nlp, lap.solution.x
    mg = lmp3.mass * 9.81
    a, ab = x[nlp.layout["a"]] * mg, x[nlp.layout["ab"]] * mg
    M = len(a)
    rows = np.array(lmp3.envelope_rows(lap.v[:M], lap.ay[:M], a, ab, lift_rows=True))
    assert rows.max() < 1e-5
    fd, fb = lap.channels["fd_N"][:-1], lap.channels["fb_N"][:-1]
    nxt = np.roll(np.arange(M), -1)
    assert np.all(fd <= 0.5 * (a + a[nxt]) + 1e-6 * mg)
    assert np.all(fb <= 0.5 * (ab + ab[nxt]) + 1e-6 * mg)
    assert np.all(a <= lmp3.drive_limit(lap.v[:M], lmp3.mass * lap.ay[:M] * (1 - 1e-5)) + 5.0)


def test_two_track_ocp_reuses_its_nlp_across_chassis(estoril5, lmp3):
    """Chassis and tyre figures are NLP parameters: one build serves a chassis sweep, and the
    re-solve equals a fresh build. A higher CoG costs time. At 0.50 m the LMP3's inner wheel
    can lift before the axle slides (from ~0.42 m with its fitted grip, tests/test_two_track):
    its NLP carries the load rows, and serves the 0.30 m car too (there they never bind); the
    0.30 m car's NLP has none and refuses it.
    With a fixed balance and equal force left and right, a lifting inner wheel leaves the car
    no braking there: the wheel rows of such a car divide by no load (olap.vehicle.two_track)."""
    from olap.ocp import LapOCP

    low = lmp3
    tall = low.with_params({"chassis.cog_height": 0.50})
    assert low.slides_before_lift and not tall.slides_before_lift
    ocp = LapOCP(estoril5, tall)
    high = ocp.solve(tall)
    again = ocp.solve(low)
    fresh = olap.solve_ocp(estoril5, low)
    assert high.success and again.success and fresh.success
    assert again.time == pytest.approx(fresh.time, rel=1e-6)
    assert high.time > again.time
    with pytest.raises(olap.SolverError, match="structure"):
        LapOCP(estoril5, low).solve(tall)


def test_two_track_ideal_brakes_and_front_drive_ocp(estoril5, lmp3):
    """Ideal brakes (the OCP chooses the front/rear split per node) and front drive."""
    for car in (lmp3.with_params({"brake_front_fraction": "ideal"}),
                lmp3.with_params({"driven": "front"})):
        q = olap.solve_qss(estoril5, car)
        lap = olap.solve_ocp(estoril5, car, warm_start=q)
        assert lap.success, lap.message
        assert 0.995 * q.time < lap.time <= q.time * (1 + 1e-4)
    ideal = olap.solve_qss(estoril5, lmp3.with_params({"brake_front_fraction": "ideal"}))
    assert ideal.time < olap.solve_qss(estoril5, lmp3).time  # fixed balance costs time


def test_two_track_energy_budget(estoril5, lmp3):
    """Energy-budget planning on a two-track car: the budget binds and costs time."""
    from olap.planning import solve_with_budget

    free = olap.solve_ocp(estoril5, lmp3)
    need = olap.energy(free, lmp3).store
    lap = solve_with_budget(estoril5, lmp3, 0.9 * need)
    assert lap.success, lap.message
    # the budget is a bound of the NLP, met to IPOPT's tolerance (1.6e-6 measured)
    # met as the lap's energy counts it: never above, at most BUDGET_TOL below
    assert 0.9 * need * (1 - BUDGET_TOL) <= olap.energy(lap, lmp3).store <= 0.9 * need * (1 + 1e-9)
    assert lap.time > free.time


def test_two_track_sprint_ocp():
    """The Formula Student two-track car on its standing-start sprint."""
    problem = Problem.from_toml(ROOT / "problems" / "fs_autocross_two_track.toml", ds=1.0)
    q = olap.solve_qss(problem.track, problem.vehicle)
    lap = olap.solve_ocp(problem.track, problem.vehicle, warm_start=q)
    assert q.success and lap.success, lap.message
    assert lap.v[0] == pytest.approx(0.0, abs=1e-9)
    assert lap.time <= q.time * (1 + 1e-4)
    pm = olap.solve_qss(problem.track, problem.vehicle.to_point_mass())
    assert q.time > pm.time


def test_two_track_gradients_match_finite_differences():
    """dT/dp by the adjoint of the two-track OCP's KKT system (chassis and tyre figures are
    NLP parameters) against differences of re-solves at a 1e-6 relative step. The lap time
    has kinks where a node's limiting row changes (tyre_rear.pdy1 has one within 1e-6 of the
    bundled value: its one-sided differences there are -13.785 and -13.800, and at 1e-7 the
    central difference meets the adjoint's -13.8001 to 2e-8), so the adjoint must lie between
    the forward and the backward difference, to 1e-4 (the solves' 1e-11 tolerance over the
    step)."""
    from olap.ocp import LapOCP

    problem = Problem.from_toml(ROOT / "problems" / "lmp3_estoril_two_track.toml", ds=5.0)
    names = ("mass", "chassis.cog_height", "chassis.roll_stiffness_front_fraction",
             "tyre_rear.pdy1")
    g = problem.gradients(parameters=names, line="fixed")  # its [solver] line is free
    car = problem.vehicle
    ocp = LapOCP(problem.track, car)
    t0 = ocp.solve(car, ipopt={"tol": 1e-11}).time
    for n in names:
        p0 = float(car.get(n))
        h = 1e-6 * abs(p0)
        tp = ocp.solve(car.with_params({n: p0 + h}), ipopt={"tol": 1e-11}).time
        tm = ocp.solve(car.with_params({n: p0 - h}), ipopt={"tol": 1e-11}).time
        fwd, bwd = (tp - t0) / h, (t0 - tm) / h
        tol = 1e-4 * abs(g.dT[n])
        assert min(fwd, bwd) - tol <= g.dT[n] <= max(fwd, bwd) + tol, (n, g.dT[n], fwd, bwd)
    assert g.dT["chassis.cog_height"] > 0  # a higher CoG is slower
