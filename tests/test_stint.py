"""Stint and race energy planning (olap.stint): the allocation against a brute-force search,
equal budgets where every lap is the same car, the fuel mass and the allowance, capped laps,
grip decay, the marginal value of the allowance, bad input and the command line."""
import importlib
import itertools
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.ocp.lap_ocp import BUDGET_TOL
from olap.vehicle.powertrain import without_stages
from olap.cli import main
from olap.lap.energy import KWH, energy
from olap.errors import InfeasibleError, ProblemError
from olap.ocp import LapOCP
from olap.planning.stint import CappedLap, coast_distance, parse_grip_decay, parse_laps
from olap.vehicle import G



ROOT = Path(__file__).resolve().parents[1]
STINT = importlib.import_module("olap.planning.stint")
PLANNER = importlib.import_module("olap.planning.stint.planner")
# IPOPT's tolerance (1e-6 on the scaled NLP) leaves a lap time uncertain by ~1e-5 s: the same lap
# solved from two warm starts agrees to that. 1e-4 s a lap is ten times it.
LAP_TIME_TOL = 1e-4


@pytest.fixture(scope="module")
def estoril():
    """Estoril at a coarse 10 m: quick solves (the physics here is the allocation, not the
    lap)."""
    return olap.Track.from_toml(ROOT / "tracks" / "estoril.toml", ds=10.0)


@pytest.fixture(scope="module")
def electric():
    return olap.Vehicle.from_toml(ROOT / "problems" / "vehicles" / "electric_prototype.toml")


@pytest.fixture(scope="module")
def lmp3():
    # the LMP3 is being re-authored: nothing here depends on its figures, only on its being an
    # ICE car; every allowance is a fraction of its own flat-out lap. The paper's constant
    # chain (the file's Willans engine and fuel stage removed): the stint's couplings by value
    car = olap.Vehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3.toml")
    return dataclasses.replace(car, powertrain=without_stages(car.powertrain))


def flat_out(track, car):
    """(time [s], store energy [J]) of the car's flat-out lap."""
    lap = LapOCP(track, car, planning="budget").solve(car)
    assert lap.success, lap.message
    return lap.time, energy(lap, car).store


def litres(car, joules):
    return joules / KWH / car.powertrain.fuel_energy_density


# ---------------------------------------------------------------------- the allocation
@pytest.fixture(scope="module")
def three_laps(estoril, lmp3):
    """3 laps of the LMP3 burning fuel off, with a strong grip decay (5 %/lap) so that the
    optimum is not the equal split, on 90 % of the flat-out energy."""
    _, e0 = flat_out(estoril, lmp3)
    A = 3 * 0.9 * e0
    plan = olap.stint(estoril, lmp3, laps=3, fuel_litres=litres(lmp3, A), grip_decay=0.05)
    return plan, A


def test_plan_matches_a_brute_force_search_over_the_budgets(estoril, lmp3, three_laps):
    plan, A = three_laps
    assert plan.success, plan.message
    rho = STINT.DEFAULT_FUEL_DENSITY  # kg/L
    kg_per_j = rho / (lmp3.powertrain.fuel_energy_density * KWH)
    ocp = LapOCP(estoril, lmp3, planning="budget")
    cache = {}

    def lap_time(k, mass, budget):  # the model of the issue, written out independently
        key = (k, round(mass, 9), round(budget, 3))
        if key not in cache:
            grip = (1 - 0.05) ** k
            car = lmp3.with_params({"mass": mass, "tyre.lambda_mux": lmp3.tyre.lambda_mux * grip,
                                    "tyre.lambda_muy": lmp3.tyre.lambda_muy * grip})
            lap = ocp.solve(car, warm_start=plan.laps[k].lap, energy_budget=budget)
            assert lap.success, lap.message
            cache[key] = (lap.time, energy(lap, car).store)
        return cache[key]

    share = A / 3
    best = math.inf
    for d0, d1 in itertools.product((-0.04, -0.02, 0.0, 0.02, 0.04), repeat=2):
        budgets = [share * (1 + d0), share * (1 + d1)]
        budgets.append(A - sum(budgets))
        mass, total = lmp3.mass, 0.0
        for k, b in enumerate(budgets):
            t, e = lap_time(k, mass, b)
            total += t
            mass -= kg_per_j * e  # the fuel this lap burnt
        best = min(best, total)
    # the plan is at least as good as every point of the grid (to the solves' tolerance) ...
    assert plan.total_time <= best + 3 * LAP_TIME_TOL
    # ... and within the 0.05 % of the grid's best total time
    assert abs(plan.total_time - best) <= 5e-4 * best
    # the optimum is not the equal split: the grippier early laps get more energy
    used = [x.energy for x in plan.laps]
    assert used[0] > used[1] > used[2]


def test_equal_energy_per_lap_is_never_better_than_the_plan(three_laps):
    plan, _ = three_laps
    equal = plan.baselines["equal"]
    assert equal.success, equal.message
    assert plan.total_time <= equal.total_time + 3 * LAP_TIME_TOL
    assert [x.budget for x in equal.laps] == pytest.approx([equal.laps[0].budget] * 3, rel=1e-9)


@pytest.fixture(scope="module")
def electric_plan(estoril, electric):
    _, e0 = flat_out(estoril, electric)
    return olap.stint(estoril, electric, laps=4, energy=4 * 0.9 * e0), e0


def test_the_same_car_on_every_lap_gets_equal_budgets(electric_plan):
    """No fuel burn-off (a battery), no grip decay, no capped laps: the plan is the equal split
    (every lap the same curve; the exact laps re-share only their solves' round-off)."""
    plan, e0 = electric_plan
    assert plan.success and plan.binding
    budgets = [x.budget for x in plan.laps]
    # each lap meets its budget within BUDGET_TOL below it, and the plan re-shares what a lap
    # leaves to the laps after it: equal within twice that
    assert budgets == pytest.approx([budgets[0]] * 4, rel=2 * BUDGET_TOL)
    assert [x.time for x in plan.laps] == pytest.approx([plan.laps[0].time] * 4,
                                                        abs=LAP_TIME_TOL)
    assert [x.mass for x in plan.laps] == [plan.laps[0].mass] * 4  # a battery does not lighten
    eq = plan.baselines["equal"]
    assert plan.total_time <= eq.total_time + 4 * LAP_TIME_TOL


def test_ice_without_burn_off_gets_equal_budgets(estoril, lmp3):
    _, e0 = flat_out(estoril, lmp3)
    plan = olap.stint(estoril, lmp3, laps=3, energy=3 * 0.92 * e0, fuel_density=0.0,
                      compare=False)
    assert plan.success
    assert [x.budget for x in plan.laps] == pytest.approx([plan.laps[0].budget] * 3,
                                                          rel=2 * BUDGET_TOL)  # (as above)
    assert all(x.credit == 0 for x in plan.laps)


def test_the_allowance_multiplier_is_the_marginal_value_of_the_allowance(estoril, electric,
                                                                         electric_plan):
    """nu = -d(total time)/d(allowance) (the envelope theorem), against a secant of two plans:
    the secant of a convex front lies between the end points' slopes; 25 % allows for the
    multipliers' scatter on a 10 m mesh (a piecewise smooth front)."""
    plan, e0 = electric_plan
    more = olap.stint(estoril, electric, laps=4, energy=plan.spec.allowance * 1.02,
                      compare=False)
    secant = (plan.total_time - more.total_time) / (0.02 * plan.spec.allowance)
    assert 0 < more.nu < plan.nu * 1.25
    assert secant == pytest.approx(0.5 * (plan.nu + more.nu), rel=0.25)


# ---------------------------------------------------------------------- fuel, caps, grip
@pytest.fixture(scope="module")
def safety_car(estoril, lmp3):
    t0, e0 = flat_out(estoril, lmp3)
    A = 5 * 0.75 * e0
    capped = (CappedLap(laps=(3,), time=1.3 * t0),
              CappedLap(laps=(5,), speed_cap=100 / 3.6, start=0.0, end=600.0))
    plan = olap.stint(estoril, lmp3, laps=5, fuel_litres=litres(lmp3, A), capped=capped,
                      grip_decay="1%/lap")
    return plan, A, t0, e0


def test_fuel_mass_and_energy_are_consistent(safety_car, lmp3):
    plan, A, _, _ = safety_car
    assert plan.success, plan.message
    rho = STINT.DEFAULT_FUEL_DENSITY
    burnt = 0.0
    for x in plan.laps:  # lap k's car: the start mass minus the fuel of the laps before it
        assert x.mass == pytest.approx(lmp3.mass - rho * burnt, rel=1e-12)
        assert x.lap.vehicle.mass == pytest.approx(x.mass, rel=1e-12)
        assert x.fuel_litres == pytest.approx(litres(lmp3, x.energy), rel=1e-12)
        burnt += x.fuel_litres
        if x.budget is not None:  # a binding budget is met (never above, BUDGET_TOL below)
            assert x.budget * (1 - BUDGET_TOL) <= x.energy <= x.budget * (1 + 1e-9)
    # the allowance binds and is used to 0.1 % (the criterion)
    assert plan.binding
    assert plan.total_energy == pytest.approx(A, rel=1e-3)
    assert plan.plan.total_fuel == pytest.approx(litres(lmp3, A), rel=1e-3)


def test_capped_laps_consume_what_they_need(safety_car):
    plan, A, t0, e0 = safety_car
    sc, pit = plan.laps[2], plan.laps[4]
    assert sc.kind == "time" and pit.kind == "speed_cap"
    # the safety-car lap takes its fixed time: the minimum-energy lap uses all of it
    assert sc.time <= 1.3 * t0 * (1 + 1e-6)
    assert sc.time == pytest.approx(1.3 * t0, rel=1e-4)
    assert sc.energy < 0.7 * e0 and sc.marginal is None and sc.budget is None
    lap = pit.lap  # the speed cap holds over its stretch, not beyond it
    inside = lap.s <= 600.0
    assert lap.v[inside].max() <= 100 / 3.6 * (1 + 1e-6)
    assert lap.v[~inside].max() > 150 / 3.6
    # the capped laps are not free: the free laps share what they leave (the equal baseline
    # shares it equally); the safety car's saving goes to them
    free = [x for x in plan.laps if x.kind == "free"]
    assert sum(x.energy for x in free) == pytest.approx(A - sc.energy - pit.energy, rel=1e-3)
    share = plan.baselines["equal"].laps[0].budget
    assert share == pytest.approx((A - sc.energy - pit.energy) / 3, rel=1e-3)
    assert share > A / 5 > sc.energy
    assert plan.total_time <= plan.baselines["equal"].total_time + 5 * LAP_TIME_TOL


def test_grip_decays_per_lap(safety_car, lmp3):
    """(The mass credit, by value: test_heavy_fuel_stint_meets_the_marginal_condition_by_value
    and the allocation's own test, test_allocation_is_the_optimum_of_its_lap_models.)"""
    plan, _, _, _ = safety_car
    for k, x in enumerate(plan.laps):
        assert x.grip == pytest.approx(0.99 ** k, rel=1e-12)
        assert x.lap.vehicle.tyre.lambda_muy == pytest.approx(lmp3.tyre.lambda_muy * 0.99 ** k)
    # c p_(k+1): no lap after the last, so no credit
    assert plan.laps[-1].credit == 0.0


def test_flat_out_until_empty_is_feasible_and_slower(safety_car):
    plan, A, t0, _ = safety_car
    fo = plan.baselines["flat_out"]
    assert fo.success, fo.message
    assert fo.total_energy <= A * (1 + 1e-3)
    # its first lap is flat out: faster and hungrier than the plan's
    assert fo.laps[0].budget is None
    assert fo.laps[0].time < plan.laps[0].time and fo.laps[0].energy > plan.laps[0].energy
    assert fo.total_time > plan.total_time
    assert any(x.budget is not None for x in fo.laps if x.kind == "free")


def test_an_allowance_that_does_not_bind_runs_every_lap_flat_out(estoril, electric):
    t0, e0 = flat_out(estoril, electric)
    plan = olap.stint(estoril, electric, laps=2, energy=2 * 1.2 * e0, compare=False)
    assert plan.success and not plan.binding and plan.nu == 0.0
    for x in plan.laps:
        assert x.budget is None and x.marginal == 0.0
        assert x.time == pytest.approx(t0, abs=LAP_TIME_TOL)
    assert plan.total_energy < plan.spec.allowance


def test_an_allowance_below_the_minimum_energy_is_infeasible(estoril, electric):
    _, e0 = flat_out(estoril, electric)
    with pytest.raises(InfeasibleError, match="too small"):
        olap.stint(estoril, electric, laps=3, energy=3 * 0.02 * e0, compare=False)


def test_coast_distance_counts_segments_with_neither_force(electric_plan):
    plan, _ = electric_plan
    lap = plan.laps[0].lap
    assert 0 < plan.laps[0].coast < lap.length
    flat = olap.planning.stint.coast_distance(plan.baselines["flat_out"].laps[0].lap)
    assert plan.laps[0].coast > flat  # saving energy is lift-and-coast
    # from the definition: the path length (the lap's own times and speeds) of the segments
    # whose drive and brake force (the OCP's force variables) are both below 0.5 % of m g
    fd, fb = lap.channels["fd_N"][:-1], lap.channels["fb_N"][:-1]
    length = np.diff(lap.t) * 0.5 * (lap.v[:-1] + lap.v[1:])
    idle = (fd < 0.005 * lap.vehicle.mass * G) & (fb < 0.005 * lap.vehicle.mass * G)
    assert np.any(idle) and not np.all(idle)
    assert plan.laps[0].coast == pytest.approx(float(length[idle].sum()), rel=1e-12)
    assert coast_distance(lap) == plan.laps[0].coast


# ---------------------------------------------------------------------- the mass credit
# A stint where burning fuel off matters: 6 laps of the LMP3 with a fuel that is heavy and holds
# little energy (1.9 kg/L at 2.5 kWh/L, ~11 kg a lap, 55 kg over the stint; petrol is 0.745 kg/L
# at 9.6 kWh/L), on 90 % of the flat-out energy. Lap 1's mass credit is then 18 % of the
# marginal value (0.071 of 0.388 s/kWh): the plan's laps are equal in g + credit, not in g.
HEAVY_DENSITY = 1.9  # kg/L
HEAVY_KWH_PER_LITRE = 2.5


@pytest.fixture(scope="module")
def heavy(estoril, lmp3):
    car = lmp3.with_params({"powertrain.fuel_energy_density": HEAVY_KWH_PER_LITRE})
    _, e0 = flat_out(estoril, car)
    plan = olap.stint(estoril, car, laps=6, energy=6 * 0.9 * e0, fuel_density=HEAVY_DENSITY,
                      compare=False)
    assert plan.success and plan.binding, plan.message
    assert all(x.budget is not None for x in plan.laps)  # every lap on a budget
    return plan, car, HEAVY_DENSITY / (HEAVY_KWH_PER_LITRE * KWH)  # c [kg/J]


def _drive_stint(track, car, budgets, c):
    """The stint's model written out again (the issue's, not olap.stint's code): lap k on its
    budget [J], at the mass the fuel of the laps before it leaves, m_k+1 = m_k - c E_k with
    E_k the store energy lap k used. Returns (total time [s], laps)."""
    ocp = LapOCP(track, car, planning="budget")
    mass, total, laps, warm = car.mass, 0.0, [], None
    for b in budgets:
        c_k = car.with_params({"mass": mass})
        lap = ocp.solve(c_k, warm_start=warm, energy_budget=b)
        assert lap.success, lap.message
        total += lap.time
        mass -= c * energy(lap, c_k).store
        laps.append(lap)
        warm = lap
    return total, laps


def test_heavy_fuel_stint_meets_the_marginal_condition_by_value(estoril, heavy):
    """The optimality condition g_k + c p_(k+1) = nu on every lap, by value: each lap's mass
    credit c p_(k+1) against c times the sum of dT_j/dm of the laps after it (every lap on a
    budget: b_j = 0, a_j = dT_j/dm), each a central difference (+-0.5 % of the mass, the
    budget held) of the exact lap: agree within 5 % of lap 1's credit (0.7 % measured; the
    plan's derivatives are its anchors' forward differences, interpolated in the lap). And
    g_k + credit_k within 6 % of each other (2.1 % measured: the multipliers of a 10 m mesh's
    piecewise-smooth front scatter, docs/stint.md) while g_k alone spreads by 14 %, and every
    lap's mass is the start mass less the fuel of the laps before it."""
    plan, car, c = heavy
    burnt = 0.0
    for x in plan.laps:
        assert x.mass == pytest.approx(car.mass - c * burnt, rel=1e-12)
        burnt += x.energy
    ocp = LapOCP(estoril, car, planning="budget")
    dtdm = []
    for x in plan.laps:
        h = 0.005 * x.mass
        up, down = (ocp.solve(x.lap.vehicle.with_params({"mass": x.mass + s}),
                              warm_start=x.lap, energy_budget=x.budget) for s in (h, -h))
        assert up.success and down.success
        dtdm.append((up.time - down.time) / (2 * h))
    p_next = np.concatenate([np.cumsum(dtdm[::-1])[::-1][1:], [0.0]])  # p_(k+1) [s/kg]
    credit = np.array([x.credit for x in plan.laps])
    assert credit[0] > 0.15 * plan.nu  # the credit matters here
    np.testing.assert_allclose(credit, c * p_next, rtol=0, atol=0.05 * credit[0])
    g = np.array([x.marginal for x in plan.laps])
    spread = float(np.ptp(g + credit) / np.mean(g + credit))
    assert spread <= 0.06, (g + credit) * KWH
    # the credit, not g, evens the laps out (g spreads by 14 % since the energy counts the
    # tyres' losses, 19 % before)
    assert np.ptp(g) / np.mean(g) >= 0.10, g * KWH
    assert np.mean(g + credit) == pytest.approx(plan.nu, rel=0.06)


def test_heavy_fuel_plan_beats_moving_energy_between_its_first_and_last_lap(estoril, heavy):
    """A brute-force check in the direction the credit acts: the same stint driven again by
    the test's own model at the plan's budgets reproduces its total, and moving 0.1 kWh from
    the last lap to the first (the credit says: spend early) or back is never faster, and one
    way is slower by more than the laps' tolerance. Without the credit the plan spends too
    little early: moving the energy forward saves ~4e-3 s."""
    plan, car, c = heavy
    budgets = np.array([x.budget for x in plan.laps])
    total, _ = _drive_stint(estoril, car, budgets, c)
    assert total == pytest.approx(plan.total_time, abs=6 * LAP_TIME_TOL)
    move = np.zeros(len(budgets))
    move[0], move[-1] = 0.1 * KWH, -0.1 * KWH
    worse = []
    for sign in (1, -1):
        moved, _ = _drive_stint(estoril, car, budgets + sign * move, c)
        assert moved > total - 6 * LAP_TIME_TOL, (sign, moved - total)  # never better
        worse.append(moved - total)
    # and the optimum shows: one way is slower by more than the laps' tolerance (measured:
    # forward -4e-5 s, within the budget rounds' 1e-4 of energy; back +1e-3 s)
    assert max(worse) > 6 * LAP_TIME_TOL, worse


def test_allocation_is_the_optimum_of_its_lap_models():
    """The allocation (olap.stint's backward recursion of the mass adjoint, the bisection on
    nu and the fixed point on the masses) on lap models known in closed form, against a direct
    minimisation of the total time (scipy SLSQP): 8 laps, g(E) = gamma (1 - E / E_free) below
    flat out (a quadratic front, which the planner's piecewise-linear curves hold exactly),
    dT/dm = tau on every lap and no mass dependence of the front, so that the stint's total is
    sum_k [G(E_k) - c tau (N - 1 - k) E_k] + const and its optimum is exact. A strong coupling
    (c tau (N - 1) is 80 % of nu): the budgets agree to 1e-7, the credits are c tau (N - 1 - k)
    and g_k + credit_k = nu to the bisection's 1e-12, the masses m0 - c sum_(j<k) E_j."""
    from scipy.optimize import minimize

    N, m0, e_free = 8, 1000.0, 15.0 * KWH
    gamma, tau, c = 4.0 / KWH, 0.06, 0.76 / KWH  # s/J at E = 0, s/kg, kg/J
    A = N * 0.9 * e_free
    P = object.__new__(PLANNER._Planner)  # the planner's arithmetic, without its OCPs
    P.N, P.c, P.m0, P.free, P.capped = N, c, m0, list(range(N)), {}
    P.spec = STINT.StintSpec(laps=N, allowance=A)
    fractions = (0.7, 0.8, 0.9, 0.95)
    anchors = [PLANNER._Anchor(k=k, mass=m0, car=None, free=None, e_free=e_free, t_free=100.0,
                             samples={f: (f * e_free, 0.0, gamma * (1 - f), None)
                                      for f in fractions},
                             dtdm_free=tau, dtdm_budget=tau) for k in (0, N - 1)]
    nu, budgets, E, credit, masses, _, _ = P.fixed_point(anchors, {}, np.full(N, A / N))

    def total(x):  # [s], x = E / E_free: sum_k G(E_k) - c tau (N - 1 - k) E_k with
        #            G(E) = the integral of g from E to E_free = gamma E_free (1 - x)^2 / 2
        return float(np.sum(0.5 * gamma * e_free * (1 - x) ** 2
                            - c * tau * (N - 1 - np.arange(N)) * x * e_free))

    ref = minimize(total, np.full(N, 0.9), method="SLSQP", bounds=[(0.5, 1.0)] * N,
                   constraints=[{"type": "eq", "fun": lambda x: x.sum() - A / e_free}],
                   options={"ftol": 1e-15, "maxiter": 500})
    assert ref.success, ref.message
    assert all(budgets[k] is not None for k in range(N))
    np.testing.assert_allclose(E / e_free, ref.x, rtol=0, atol=1e-7)
    assert np.ptp(ref.x) > 0.05  # the credit matters: the first lap gets 6 % more than the last
    np.testing.assert_allclose(credit, c * tau * (N - 1 - np.arange(N)), rtol=1e-12, atol=0)
    g = gamma * (1 - E / e_free)
    np.testing.assert_allclose(g + credit, nu, rtol=1e-9)
    burnt = np.concatenate([[0.0], np.cumsum(E)[:-1]])
    np.testing.assert_allclose(masses, m0 - c * burnt, rtol=1e-12)


# ---------------------------------------------------------------------- input
def test_bad_settings_are_clear_errors(estoril, electric, lmp3):
    with pytest.raises(ProblemError, match="fuel allowance .* needs an ICE car"):
        olap.stint(estoril, electric, laps=3, fuel_litres=10.0)
    with pytest.raises(ProblemError, match="give the allowance once"):
        olap.stint(estoril, lmp3, laps=3, energy=1e8, fuel_litres=10.0)
    with pytest.raises(ProblemError, match="laps = 0"):
        olap.stint(estoril, lmp3, laps=0, fuel_litres=10.0)
    with pytest.raises(ProblemError, match="lap 7 is not a lap of the stint"):
        olap.stint(estoril, lmp3, laps=3, fuel_litres=10.0,
                   capped=[CappedLap(laps=(7,), time=200.0)])
    with pytest.raises(ProblemError, match="capped twice"):
        olap.stint(estoril, lmp3, laps=3, fuel_litres=10.0,
                   capped=[CappedLap(laps=(2,), time=200.0), {"lap": 2, "speed_cap_kmh": 80}])
    with pytest.raises(ProblemError, match="open sprint"):
        sprint = olap.Track.from_toml(ROOT / "tracks" / "fs_autocross.toml", ds=2.0)
        olap.stint(sprint, electric, laps=2, energy=1e6)
    with pytest.raises(ProblemError, match="fixed time 10 s is faster"):
        olap.stint(estoril, lmp3, laps=3, fuel_litres=10.0,
                   capped=[CappedLap(laps=(2,), time=10.0)])


def test_grip_decay_and_lap_texts():
    assert parse_grip_decay("0.2%/lap") == pytest.approx(0.002)
    assert parse_grip_decay("0.5 %") == pytest.approx(0.005)
    assert parse_grip_decay(0.01) == 0.01
    for bad in ("fast", "-1%", "100%", True, "1.5"):
        with pytest.raises(ProblemError, match="grip loss per lap"):
            parse_grip_decay(bad)
    assert parse_laps("8-10,12", 20, "x") == (8, 9, 10, 12)
    assert parse_laps([3, 4], 20, "x") == (3, 4)
    with pytest.raises(ProblemError, match="runs backwards"):
        parse_laps("10-8", 20, "x")


# ---------------------------------------------------------------------- the command line
def test_cli_plans_the_lmp3_stint_problem_and_writes_its_files(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["stint", str(ROOT / "problems" / "lmp3_estoril_stint.toml"), "--ds", "10",
               "--laps", "4", "--set", "stint.capped=[]", "--fixed-time", "2=140",
               "--no-compare", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "marginal value" in text and "fixed time 140 s" in text
    rows = (out / "stint.csv").read_text().splitlines()
    assert len(rows) == 5 and rows[0].startswith("lap,kind,mass_kg")
    assert rows[2].split(",")[1] == "time"
    assert sorted(p.name for p in out.glob("lap_*.csv")) == [f"lap_{k:02d}.csv"
                                                             for k in range(1, 5)]
    assert (out / "stint.png").stat().st_size > 10_000


def test_cli_formula_e_at_berlin(tmp_path, capsys, catalogue_from_shared):
    out = tmp_path / "fe"
    rc = main(["stint", str(ROOT / "problems" / "formula_e_berlin.toml"), "--laps", "3",
               "--energy", "3.9", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert (out / "stint.csv").is_file()
    regen = [float(r.split(",")[11]) for r in (out / "stint.csv").read_text().splitlines()[1:]]
    assert all(r > 0 for r in regen)  # the electric car regenerates under braking


@pytest.mark.parametrize("args, message", [
    (["--laps", "0", "--energy", "10"], "laps = 0"),
    (["--laps", "3", "--fuel", "10"], "needs an ICE car"),
    (["--laps", "3"], "the allowance"),
    (["--laps", "3", "--energy", "5", "--grip-decay", "lots"], "--grip-decay"),
    (["--laps", "3", "--energy", "5", "--fixed-time", "9=130"], "lap 9 is not a lap"),
    (["--laps", "3", "--energy", "5", "--speed-cap", "1=fast"], "must be numbers"),
    (["--laps", "3", "--energy", "5", "--set", "stint.lapz=3"], "did you mean 'laps'"),
])
def test_cli_bad_input_is_one_line(tmp_path, capsys, args, message):
    rc = main(["stint", str(ROOT / "problems" / "electric_estoril.toml"), "--ds", "10",
               "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


def test_cli_energy_and_fuel_together_is_an_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["stint", "--laps", "3", "--energy", "5", "--fuel", "3"])
    assert exc.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_cli_ctrl_c_exits_130_and_writes_no_stint_csv(tmp_path, monkeypatch, capsys):
    calls = []
    real = LapOCP.solve

    def interrupted(self, *a, **kw):  # the user's Ctrl-C during the third solve
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(self, *a, **kw)

    monkeypatch.setattr(LapOCP, "solve", interrupted)
    out = tmp_path / "o"
    rc = main(["stint", str(ROOT / "problems" / "electric_estoril.toml"), "--ds", "10",
               "--laps", "3", "--energy", "10", "--out", str(out)])
    assert rc == 130
    assert "interrupted" in capsys.readouterr().err
    assert not (out / "stint.csv").exists() and not list(tmp_path.rglob("*.csv"))


def test_writing_is_all_or_nothing(tmp_path, monkeypatch, electric_plan):
    plan, _ = electric_plan
    import olap.plots
    import olap.plots.stint

    real = olap.plots.stint.stint_figure

    def interrupted(result):  # a Ctrl-C while the figure is drawn, after the lap CSVs
        raise KeyboardInterrupt

    monkeypatch.setattr(olap.plots.stint, "stint_figure", interrupted)
    out = tmp_path / "new"
    with pytest.raises(KeyboardInterrupt):
        olap.plots.write_stint(plan, out)
    assert not out.exists()  # the folder it created is gone again
    old = tmp_path / "old"
    old.mkdir()
    (old / "stint.csv").write_text("earlier results\n")
    with pytest.raises(KeyboardInterrupt):
        olap.plots.write_stint(plan, old)
    assert [p.name for p in old.iterdir()] == ["stint.csv"]
    assert (old / "stint.csv").read_text() == "earlier results\n"
    monkeypatch.setattr(olap.plots.stint, "stint_figure", real)
    paths = olap.plots.write_stint(plan, old)
    assert [p.name for p in paths] == [f"lap_0{k}.csv" for k in range(1, 5)] + \
        ["stint.png", "stint.csv"]
    assert sorted(p.name for p in old.iterdir()) == sorted(p.name for p in paths)
    assert (old / "stint.csv").read_text() == plan.csv_text()


def test_olap_stint_is_the_function_and_olap_planning_stint_its_module():
    # (it was the module and the function at once, by a module-class trick: issue 30 took it out)
    assert callable(olap.stint) and olap.stint is olap.planning.stint.stint
    assert olap.planning.stint.CappedLap is CappedLap
    assert np.isfinite(olap.planning.stint.DEFAULT_FUEL_DENSITY)


# ---------------------------------------------------------------------- a car with states
# mintime's car with its powertrain on Berlin (a car with powertrain states: its stint
# carries them from lap to lap, olap.planning.stint.states) at 12 m for speed (the lap
# 82.990 s against 86.092 s at the file's 3 m; docs/stint.md)
MINTIME = ["stint", str(ROOT / "problems" / "mintime_berlin_powertrain.toml"), "--ds", "12",
           "--set", "track.check_mesh=false"]


def test_cli_carries_the_states_and_writes_their_columns(tmp_path, capsys,
                                                         catalogue_from_shared):
    out = tmp_path / "o"
    rc = main([*MINTIME, "--laps", "2", "--start", "soc=0.9,T_machine=100",
               "--start", "T_coolant_drive=86", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "carrying soc, T_machine" in text and "coolant_drive 90" in text
    assert "start: T_coolant_drive 86 degC, T_machine 100 degC, soc 0.9" in text
    rows = (out / "stint.csv").read_text().splitlines()
    head = rows[0].split(",")
    lap1 = dict(zip(head, rows[1].split(",")))
    lap2 = dict(zip(head, rows[2].split(",")))
    assert float(lap1["soc_start"]) == pytest.approx(0.9)
    assert float(lap1["T_machine_start_degC"]) == pytest.approx(100.0)
    assert float(lap1["T_coolant_drive_start_degC"]) == pytest.approx(86.0)
    assert float(lap2["soc_start"]) == pytest.approx(float(lap1["soc_end"]), abs=1e-6)
    assert float(lap2["T_machine_start_degC"]) == pytest.approx(
        float(lap1["T_machine_end_degC"]), abs=1e-3)
    assert float(lap1["T_coolant_drive_limit_degC"]) == pytest.approx(90.0)
    assert float(lap2["T_coolant_drive_peak_degC"]) <= 90.0 + 1e-3
    assert sorted(p.name for p in out.glob("lap_*.csv")) == ["lap_01.csv", "lap_02.csv"]
    assert (out / "stint.png").stat().st_size > 10_000


@pytest.mark.parametrize("args, message", [
    (["--laps", "2", "--energy", "10"], "is not planned: the planner's per-lap budgets"),
    (["--laps", "2", "--fixed-time", "1=100"], "what works: the stint without capped laps"),
    (["--laps", "2", "--start", "T_foo=3"],
     "'T_foo' is not a state of TUM mintime car, powertrain states; allowed: soc, T_machine"),
    (["--laps", "2", "--start", "T_machine=200"],
     "T_machine = 200 degC (473.15 K) is above its limit 170 degC"),
    (["--laps", "2", "--start", "soc=1.5"], "soc = 1.5 is outside its window [0, 1]"),
    (["--laps", "2", "--start", "soc"], "expected STATE=VALUE"),
])
def test_cli_states_bad_input_is_one_line(tmp_path, capsys, catalogue_from_shared, args,
                                          message):
    rc = main([*MINTIME, "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


def test_cli_start_on_a_car_without_states_is_an_error(tmp_path, capsys):
    rc = main(["stint", str(ROOT / "problems" / "electric_estoril.toml"), "--ds", "10",
               "--laps", "2", "--energy", "10", "--start", "soc=0.5",
               "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "has no powertrain states" in err and len(err.strip().splitlines()) == 1


def test_stint_table_start_is_degc_and_checked():
    from olap.planning.stint import table_settings
    from olap.planning.stint.settings import start_from_edge

    kw = table_settings({"laps": 3, "start": {"soc": 0.8, "T_machine": 60.0},
                         "loop_reserve_k": 2.0}, "p.toml")
    assert kw["start"] == {"soc": 0.8, "T_machine": pytest.approx(333.15)}
    assert kw["loop_reserve"] == 2.0
    with pytest.raises(ProblemError, match=r"\[stint.start\] T_machine = 'hot'"):
        start_from_edge({"T_machine": "hot"}, "p.toml: [stint.start]")


def _failing_after(n, monkeypatch, interrupt=False):
    """LapOCP.solve from its (n+1)-th call on: an unconverged lap (or a Ctrl-C)."""
    calls = []
    real = LapOCP.solve

    def solve(self, *a, **kw):
        calls.append(1)
        lap = real(self, *a, **kw)
        if len(calls) > n:
            if interrupt:
                raise KeyboardInterrupt
            return dataclasses.replace(lap, success=False, status="Infeasible_Problem_Detected")
        return lap

    monkeypatch.setattr(LapOCP, "solve", solve)


def test_cli_a_failed_lap_names_it_and_writes_nothing(tmp_path, monkeypatch, capsys,
                                                      catalogue_from_shared):
    """The warm start's own OCP (the quasi-static twin's lap) and lap 1 converge; lap 2 (and
    its retry from the car's default warm start) does not: exit 2, one line naming lap 2
    and the limit its start is nearest to, lap 1 in the table, no file written."""
    _failing_after(2, monkeypatch)
    out = tmp_path / "o"
    rc = main([*MINTIME, "--laps", "3", "--out", str(out)])
    cap = capsys.readouterr()
    assert rc == 2
    assert len(cap.err.strip().splitlines()) == 1, cap.err
    assert "lap 2 of the stint failed (Infeasible_Problem_Detected)" in cap.err
    assert "below its limit" in cap.err or "window" in cap.err
    assert "   1   82.9" in cap.out  # the lap before it, reported
    assert not out.exists()


def test_cli_states_ctrl_c_exits_130_and_writes_nothing(tmp_path, monkeypatch, capsys,
                                                        catalogue_from_shared):
    _failing_after(2, monkeypatch, interrupt=True)
    out = tmp_path / "o"
    rc = main([*MINTIME, "--laps", "3", "--out", str(out)])
    assert rc == 130 and "interrupted" in capsys.readouterr().err
    assert not out.exists()
