"""Minimum-time OCP: against the QSS, closed forms, track limits and honest failure."""
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.ocp import LapOCP, solve_ocp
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
    # 1e-9 residual of the QSS fixed-point steps): the optimum can only be faster. The two
    # agree within 0.5 % because on a fixed line the QSS is (near-)optimal for a point mass.
    assert fixed.time <= qss.time * (1 + 1e-6)
    assert fixed.time >= qss.time * (1 - 0.005)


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
    # the lateral limit is a constraint of the NLP, met to IPOPT's tolerance (1e-6): 0.1 %
    assert np.allclose(lap.v, v, rtol=1e-3)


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
    assert qss.time * (1 - 0.005) <= lap.time <= qss.time * (1 + 1e-6)


def test_free_line_is_consistent_with_qss_on_its_own_path(laps5, estoril5):
    """Re-simulating the racing line (its own curvature ay/v^2 on its own path length) with the
    QSS gives the OCP's lap time: the curvilinear transcription does not cheat."""
    from dataclasses import replace

    _, _, free = laps5
    tr = estoril5.track
    kp = free.ay / free.v**2
    sp = np.concatenate([[0.0], np.cumsum(np.diff(free.t) * 0.5 * (free.v[:-1] + free.v[1:]))])
    n = int(round(sp[-1] / 2.0))
    su = np.linspace(0.0, sp[-1], n + 1)
    line = replace(tr, s=su, x=np.interp(su, sp, free.x), y=np.interp(su, sp, free.y),
                   heading=np.interp(su, sp, tr.heading), kappa=np.interp(su, sp, kp),
                   z=np.interp(su, sp, tr.z), grade=np.interp(su, sp, tr.grade),
                   w_left=np.ones(n + 1), w_right=np.ones(n + 1))
    again = olap.solve_qss(line, estoril5.vehicle)
    # same dynamics on a resampled grid (5 m -> 2 m, linear interpolation of kappa): 0.3 %
    assert again.time == pytest.approx(free.time, rel=3e-3)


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
    assert np.allclose(lap.n, w / 2 - car.width / 2, atol=1e-4)
    assert np.allclose(lap.v, np.sqrt(1.5 * G * inner), rtol=1e-3)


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
