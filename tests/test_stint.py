"""Stint and race energy planning (olap.stint): the allocation against a brute-force search,
equal budgets where every lap is the same car, the fuel mass and the allowance, capped laps,
grip decay, the marginal value of the allowance, bad input and the command line."""
import importlib
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.cli import main
from olap.lap.energy import KWH, energy
from olap.errors import InfeasibleError, ProblemError
from olap.ocp import LapOCP
from olap.stint import CappedLap, coast_distance, parse_grip_decay, parse_laps



ROOT = Path(__file__).resolve().parents[1]
STINT = importlib.import_module("olap.stint")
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
    # ICE car; every allowance is a fraction of its own flat-out lap
    return olap.Vehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3.toml")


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
    assert budgets == pytest.approx([budgets[0]] * 4, rel=1e-5)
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
    assert [x.budget for x in plan.laps] == pytest.approx([plan.laps[0].budget] * 3, rel=1e-5)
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
        if x.budget is not None:  # a binding budget is met (IPOPT's tolerance: 0.1 %)
            assert x.energy == pytest.approx(x.budget, rel=1e-3)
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


def test_grip_decays_per_lap_and_the_mass_credit_is_an_adjoint(safety_car, lmp3):
    plan, _, _, _ = safety_car
    for k, x in enumerate(plan.laps):
        assert x.grip == pytest.approx(0.99 ** k, rel=1e-12)
        assert x.lap.vehicle.tyre.lambda_muy == pytest.approx(lmp3.tyre.lambda_muy * 0.99 ** k)
    credits = [x.credit for x in plan.laps]
    # c p_(k+1): what a kg less saves on the laps after k, so it falls to 0 on the last lap
    assert credits[-1] == 0.0
    assert all(a >= b for a, b in zip(credits, credits[1:]))
    assert credits[0] > 0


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
    flat = olap.stint.coast_distance(plan.baselines["flat_out"].laps[0].lap)
    assert plan.laps[0].coast > flat  # saving energy is lift-and-coast
    assert coast_distance(lap) == plan.laps[0].coast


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

    real = olap.plots.stint_figure

    def interrupted(result):  # a Ctrl-C while the figure is drawn, after the lap CSVs
        raise KeyboardInterrupt

    monkeypatch.setattr(olap.plots, "stint_figure", interrupted)
    out = tmp_path / "new"
    with pytest.raises(KeyboardInterrupt):
        STINT.write(plan, out)
    assert not out.exists()  # the folder it created is gone again
    old = tmp_path / "old"
    old.mkdir()
    (old / "stint.csv").write_text("earlier results\n")
    with pytest.raises(KeyboardInterrupt):
        STINT.write(plan, old)
    assert [p.name for p in old.iterdir()] == ["stint.csv"]
    assert (old / "stint.csv").read_text() == "earlier results\n"
    monkeypatch.setattr(olap.plots, "stint_figure", real)
    paths = STINT.write(plan, old)
    assert [p.name for p in paths] == [f"lap_0{k}.csv" for k in range(1, 5)] + \
        ["stint.png", "stint.csv"]
    assert sorted(p.name for p in old.iterdir()) == sorted(p.name for p in paths)
    assert (old / "stint.csv").read_text() == plan.csv_text()


def test_olap_stint_is_the_module_and_the_function():
    assert callable(olap.stint) and olap.stint.CappedLap is CappedLap
    assert np.isfinite(olap.stint.DEFAULT_FUEL_DENSITY)
