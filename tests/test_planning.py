"""Energy-constrained planning: budgets, the Pareto front, the heuristic, infeasibility."""
from pathlib import Path

import pytest

import olap
from olap.lap.energy import KWH, energy
from olap.errors import InfeasibleError
from olap.ocp.lap_ocp import BUDGET_TOL
from olap.planning import capped_power_lap, minimum_energy, pareto, solve_with_budget
from olap.problem import Problem

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def electric():
    pb = Problem.from_toml(ROOT / "problems" / "electric_estoril.toml", ds=5.0)
    return pb.track, pb.vehicle


@pytest.fixture(scope="module")
def front(electric):
    tr, car = electric
    return pareto(tr, car, fractions=(1.0, 0.95, 0.9, 0.85))


def test_energy_of_solved_laps_meets_the_budget(front, electric):
    _, car = electric
    for pt in front.points[1:]:
        assert pt.lap.success, pt.lap.message
        # the binding budget is met as olap.lap.energy counts the lap (the NLP's row is moved
        # by the tyres' losses it does not count: LapOCP._meet_budget): never above, at most
        # BUDGET_TOL below (a 1e-3 error in the energy's efficiency fails)
        e = energy(pt.lap, car).store
        assert e <= pt.budget * (1 + 1e-9)
        assert e >= pt.budget * (1 - BUDGET_TOL)


def test_regeneration_is_a_share_of_the_braking_force_within_its_power(front, electric):
    # the NLP's braking force is two shares, fb = fbm + fr, both >= 0 (olap.ocp.layout's
    # BRAKE_SHARES): 0 <= regen <= brake per segment, and regen (v0 + v1) / 2 <= regen_power.
    # IPOPT relaxes bounds by 1e-8 of their size: 1e-6 N and 1e-6 of the power allowed
    _, car = electric
    cap = car.powertrain.regen_power
    for pt in front.points[1:]:
        lap = pt.lap
        regen, brake = lap.channels["regen_N"][:-1], lap.channels["fb_N"][:-1]
        vm = 0.5 * (lap.v[:-1] + lap.v[1:])
        assert regen.min() >= -1e-6 and (brake - regen).min() >= -1e-6
        assert (regen * vm).max() <= cap * (1 + 1e-6)
        assert regen.max() > 0.1 * brake.max()  # it does regenerate under braking


def test_lap_time_monotone_in_budget_and_marginal_value(front):
    times = [pt.time for pt in front.points]  # budgets descending
    assert all(b >= a - 1e-6 for a, b in zip(times, times[1:]))
    assert times[-1] > times[0] + 0.05  # 85 % of the energy costs real time
    # the multiplier's marginal value grows as the budget tightens (convex front)
    spk = [pt.seconds_per_kwh for pt in front.points[1:]]
    assert all(b > a for a, b in zip(spk, spk[1:]))
    # and agrees in size with the finite difference of the front (secant between points)
    p1, p2 = front.points[1], front.points[2]
    secant = (p2.time - p1.time) / ((p1.budget - p2.budget) / KWH)
    assert min(p1.seconds_per_kwh, p2.seconds_per_kwh) * 0.8 <= secant <= \
        max(p1.seconds_per_kwh, p2.seconds_per_kwh) * 1.2


def test_slack_budget_gives_the_unconstrained_lap(electric, front):
    tr, car = electric
    lap = solve_with_budget(tr, car, 1.2 * front.energy_unconstrained)
    assert lap.success
    assert lap.time == pytest.approx(front.unconstrained.time, rel=1e-5)


def test_optimal_plan_beats_capped_power_heuristic(front, electric):
    tr, car = electric
    for pt in front.points[1:]:
        h = capped_power_lap(tr, car, pt.budget)
        assert h.success and energy(h, car).store <= pt.budget * (1 + 1e-9)
        assert pt.time <= h.time


def test_infeasible_budget_states_the_minimum(electric, front):
    tr, car = electric
    with pytest.raises(InfeasibleError, match=r"below the .* kWh the car needs"):
        # below the rolling-resistance work of the lap even at walking pace: no lap at all
        solve_with_budget(tr, car, 0.01 * front.energy_unconstrained)


def test_minimum_energy_lap_respects_the_time_cap(electric, front):
    tr, car = electric
    cap = 1.2 * front.unconstrained.time
    low = minimum_energy(tr, car, cap, warm_start=front.unconstrained)
    assert low.success, low.message
    assert low.time <= cap * (1 + 1e-6)
    assert energy(low, car).store < 0.8 * front.energy_unconstrained


def test_fuel_budget_for_an_ice_car():
    pb = Problem.from_toml(ROOT / "problems" / "lmp3_estoril.toml", ds=5.0)
    free = olap.solve_ocp(pb.track, pb.vehicle)
    e0 = energy(free, pb.vehicle).store
    lap = olap.solve_ocp(pb.track, pb.vehicle, energy_budget=0.9 * e0)
    assert lap.success, lap.message
    e = energy(lap, pb.vehicle)
    # a binding budget, met as olap.lap.energy counts the lap (LapOCP._meet_budget)
    assert 0.9 * e0 * (1 - BUDGET_TOL) <= e.store <= 0.9 * e0 * (1 + 1e-9)
    assert e.fuel_litres == pytest.approx(e.store / KWH / pb.vehicle.powertrain.fuel_energy_density,
                                          rel=1e-9)
    assert lap.time > free.time


def test_a_budget_round_restarts_from_its_own_primal_dual_point():
    """The two-track car's wheel loads, which its energy row takes at the segments' mean states
    and the lap's energy at its nodes, put a budgeted lap's energy outside the budget's window
    after the first solve: LapOCP._meet_budget moves the row's limit by ~1e-5 of the budget
    and solves again from the last solution's primal-dual point (lap_ocp.ROUND_IPOPT), a few
    iterations a round (4-6 measured; a re-solve from the primal point alone, pushed off its
    bounds, took 25-27 again: 52 and 77 in all against 25 and 24 for the row alone)."""
    from olap.ocp import LapOCP

    pb = Problem.from_toml(ROOT / "problems" / "lmp3_estoril_two_track.toml", ds=5.0)
    tr, car = pb.track, pb.vehicle
    free = LapOCP(tr, car).solve(car)
    budget = 0.9 * energy(free, car).store
    ocp = LapOCP(tr, car, planning="budget")
    row = ocp.solve(car, warm_start=free, energy_budget=budget, budget_of="row")
    lap = ocp.solve(car, warm_start=free, energy_budget=budget)
    assert row.success and lap.success, (row.message, lap.message)
    rounds = lap.info["budget_rounds"]
    assert rounds >= 1  # the case this is about: the lap's energy and the row differ
    assert budget * (1 - BUDGET_TOL) <= energy(lap, car).store <= budget
    # the first solve as the row's alone (+-3: its limit is the guess, not the budget), then
    # at most 10 a round
    assert lap.iterations <= row.iterations + 3 + 10 * rounds, (lap.iterations, row.iterations)


def test_cli_pareto_writes_front(tmp_path):
    from olap.cli import main

    rc = main(["pareto", str(ROOT / "problems" / "electric_estoril_limited.toml"),
               "--points", "3", "--lowest", "90", "--out", str(tmp_path)])
    assert rc == 0
    rows = (tmp_path / "pareto.csv").read_text().splitlines()
    # three budgets and the problem's own (4 kWh, [solver] energy_budget_kwh)
    assert len(rows) == 5 and rows[0].startswith("budget_pct")
    assert any(r.split(",")[1].startswith("4.0000") for r in rows[1:])
    assert (tmp_path / "pareto.png").stat().st_size > 10000
    lap_csv = sorted(tmp_path.glob("lap_*.csv"))
    head = lap_csv[-1].read_text().splitlines()[:2]  # the label comment, the header
    assert len(lap_csv) == 4 and head[0].startswith("# olap lap: ") and "regen_N" in head[1]
