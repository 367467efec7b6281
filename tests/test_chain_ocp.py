"""The OCP's store energy through the loss chain (``olap.ocp.chain_terms``): the constant chain
is the seed paper's row, a Willans engine changes the optimal strategy the way its physics
says, and budgets are given in kWh or litres."""
import dataclasses

import numpy as np
import pytest

import olap
from olap.errors import OlapError
from olap.lap.energy import KWH, energy
from olap.ocp.budget import solve_with_budget
from olap.ocp.chain_terms import lap_store_energy, segment_store_energy
from olap.problem import parse_budget
from olap.vehicle import G
from olap.vehicle.chain import RPM, WillansEngine
from olap.vehicle.powertrain import without_stages


@pytest.fixture(scope="module")
def cars():
    """The LMP3 (constant 30 % engine) and the same car with a Willans engine: 5.026 L, 30 %
    brake efficiency at the torque curve's maximum power (440 N m at 6800 rpm), Heywood's
    friction, fuel cut on overrun."""
    car = olap.load_vehicle("problems/vehicles/lmp3.toml")
    pt = without_stages(car.powertrain)  # the paper's constant chain (the file's is Willans)
    car = dataclasses.replace(car, powertrain=pt)
    engine = WillansEngine.from_brake_efficiency(5.026e-3, 0.30, 440 * 6800 * RPM, 6800)
    return car, dataclasses.replace(car, powertrain=dataclasses.replace(pt, engine_map=engine))


@pytest.fixture(scope="module")
def laps(cars):
    """{engine: (unconstrained lap, lap within 90 % of its own store energy)} at Estoril, 10 m."""
    tr = olap.Track.from_toml("tracks/estoril.toml", ds=10.0)
    out = {}
    for car in cars:
        free = olap.solve_ocp(tr, car)
        lap = solve_with_budget(tr, car, 0.9 * energy(free, car).store, warm_start=free)
        assert free.success and lap.success, lap.message
        out[car.powertrain.chain.engine.model] = (free, lap)
    return out


def test_constant_chain_is_the_paper_row(cars):
    # p dt = F vm dt = F L: drive work / (eta_d eta_e), to round-off, on numpy
    car = cars[0]
    v0, v1 = np.array([10.0, 40.0]), np.array([12.0, 39.0])
    fd, ds = np.array([3000.0, 500.0]), 5.0
    dt = 2 * ds / (v0 + v1)
    e = segment_store_energy(car.powertrain, fd, 0 * fd, v0, v1, dt)
    assert e == pytest.approx(fd * ds / car.powertrain.tank_to_wheel, rel=1e-14)


def test_ocp_energy_equals_the_post_processed_for_the_constant_chain(cars, laps):
    # the energy row's function on the lap's forces (its hub force with the cornering drag,
    # the tyres' slip) against olap.lap.energy's store energy of the lap (the tyres' losses
    # from its speeds, the chain): IPOPT's tol 1e-6 on a row of O(1) per segment over ~420
    # segments, and the row's hub force where a car brakes in a corner (fd - fbm + D, the
    # lap's max(F + D, 0)): 2e-5 relative allowed; the wheel work alone is several % short
    car = cars[0]
    free, lap = laps["constant"]
    for x in (free, lap):
        e = energy(x, car)
        assert lap_store_energy(x, car) == pytest.approx(e.store, rel=2e-5)
        assert car.powertrain.chain.store_power(e.traction) < 0.99 * e.store
    # the budget is met as olap.lap.energy counts the lap, in one solve: the row counts it
    assert energy(lap, car).store == pytest.approx(0.9 * energy(free, car).store, rel=1e-4)
    assert energy(lap, car).store <= 0.9 * energy(free, car).store
    assert lap.info["budget_rounds"] == 0


def distances(lap, car):
    """(coasting |F| < 1 % m g, lift or brake F <= -1 % m g, part throttle, full throttle
    F > 95 % of the envelope) [m] of a lap, by the net wheel force F = fd - fb."""
    v = lap.v
    vm = 0.5 * (v[:-1] + v[1:])
    length = np.diff(lap.t) * vm
    f = lap.channels["fd_N"][:-1] - lap.channels["fb_N"][:-1]
    mg = car.mass * G
    coast = np.abs(f) < 0.01 * mg
    lift = f <= -0.01 * mg
    full = f > 0.95 * car.powertrain.drive_force(vm)
    part = ~coast & ~lift & ~full
    return tuple(float(length[m].sum()) for m in (coast, lift, part, full))


def test_a_willans_engine_lifts_instead_of_coasting_under_a_budget(cars, laps):
    # A Willans engine burns its friction P_f while it fires and nothing on overrun, where it
    # is motored and brakes the car by P_f (chain_terms' docstring). Coasting at F = 0 is free
    # for the constant engine but costs the Willans engine P_f / eta_i per second; a lift with
    # the engine braking costs it nothing. Under 90 % of its own energy the constant car
    # coasts; the Willans car coasts far less and lifts (decelerates at least by its engine's
    # braking) more, and drives less at full throttle. Measured (Estoril 10 m, constant ->
    # Willans): coasting 431 -> 66 m, lift or brake 577 -> 995 m, part throttle 1188 -> 1178
    # m, full throttle 1986 -> 1943 m. (Part throttle hardly moves: on the Willans line the
    # fuel is affine in brake power at a given engine speed, so part load costs no more per
    # unit of work than full load; the friction's time is the lever, spent by lifting.)
    const, will = (distances(laps[k][1], car) for k, car in zip(("constant", "willans"), cars))
    assert will[0] < 0.5 * const[0]
    assert will[1] > const[1] * 1.3
    assert will[3] < const[3]



def test_dT_dE_of_a_willans_budget_matches_finite_differences(cars, laps):
    # planning_info's dT/dE (the budget bound's multiplier) against a central difference of
    # two re-solves at +-0.5 % of the budget: the front is smooth there; 2 % allowed (the
    # difference's own curvature error at 0.5 % steps, the multiplier's at tol 1e-6)
    # The row's multiplier is d(lap time)/d(row limit): against re-solves holding the row
    # (budget_of="row"). The lap's dT/dE (info["dT_dE"]) scales it by the row's share of the
    # lap's energy; against budgets of the lap's energy it is ~10 % low on this car
    # (measured -1.98e-7 against -2.20e-7 s/J: the tyres' losses do not shrink with the row):
    # checked within 15 %, a limit stated in docs/analyses.md.
    car = cars[1]
    free, lap = laps["willans"]
    tr, limit = lap.track, lap.solution.limit
    ocp = olap.LapOCP(tr, car, planning="budget")
    hi, lo = (ocp.solve(car, warm_start=lap, energy_budget=limit * (1 + s), budget_of="row")
              for s in (5e-3, -5e-3))
    fd = (hi.time - lo.time) / (limit * 1e-2)
    assert lap.info["dT_dE_row"] == pytest.approx(fd, rel=2e-2)
    b = lap.info["energy_budget"]
    hi, lo = (solve_with_budget(tr, car, b * (1 + s), warm_start=lap) for s in (5e-3, -5e-3))
    assert lap.info["dT_dE"] == pytest.approx((hi.time - lo.time) / (b * 1e-2), rel=0.15)


def test_a_two_track_budget_is_met_by_moving_the_row():
    # the two-track car's row takes its wheel loads at the segments' mean states, the lap's
    # energy at its nodes (a few 1e-5 apart): LapOCP._meet_budget's secant re-solves bring the
    # lap's own energy into [B (1 - BUDGET_TOL), B]; a step the wrong way leaves it outside
    from olap.ocp import LapOCP
    from olap.ocp.lap_ocp import BUDGET_TOL

    tr = olap.Track.from_toml("tracks/estoril.toml", ds=10.0)
    car = olap.load_vehicle("problems/vehicles/lmp3_two_track.toml")
    free = olap.solve_ocp(tr, car)
    budget = 0.9 * energy(free, car).store
    lap = LapOCP(tr, car, planning="budget").solve(car, warm_start=free, energy_budget=budget)
    assert lap.success, lap.message
    e = energy(lap, car).store
    assert budget * (1 - BUDGET_TOL) <= e <= budget
    assert lap.info["budget_rounds"] >= 1  # (the first solve misses the window here)


def test_budgets_in_kwh_or_litres(cars):
    car = cars[0]
    assert parse_budget("17.5", car, "--budget") == pytest.approx(17.5 * KWH)
    assert parse_budget("17.5kWh", car, "--budget") == pytest.approx(17.5 * KWH)
    litre = car.powertrain.chain.fuel.energy_density
    assert parse_budget("1.9L", car, "--budget") == pytest.approx(1.9 * litre)
    assert litre == pytest.approx(9.6111 * KWH)  # the LMP3's fuel_energy_density
    ev = olap.load_vehicle("problems/vehicles/electric_prototype.toml")
    with pytest.raises(OlapError, match="litres is of fuel.*battery"):
        parse_budget("2L", ev, "--budget")
    for bad in ("-1", "abc", "0kWh"):
        with pytest.raises(OlapError, match="must be a positive store energy"):
            parse_budget(bad, car, "--budget")



def test_gradients_energy_is_the_rows_and_its_derivative_matches_differences(cars, laps):
    # the gradients' E is the energy row's function on the lap's net force (a fuel-cut
    # engine's motoring capped by its friction): equal to lap_store_energy of the lap to
    # round-off; dE/d mass against a central difference of two re-solves at +-0.5 %: 1e-2
    # allowed (the difference's own error at the OCP's tolerance)
    car = cars[1]
    free, _ = laps["willans"]
    g = olap.gradients(free, parameters=["mass"])
    assert g.energy == pytest.approx(lap_store_energy(free, car), rel=1e-9)
    m = car.mass
    e = [lap_store_energy(olap.solve_ocp(free.track, car.with_params({"mass": m * (1 + s)})))
         for s in (5e-3, -5e-3)]
    assert g.dE["mass"] == pytest.approx((e[0] - e[1]) / (m * 1e-2), rel=1e-2)


def test_operating_point_splines_follow_the_gears(cars):
    # the engine speed and a per-gear driveline efficiency as smooth splines of v (averaged
    # over SHIFT_SMOOTH): mid-way between two shifts, where the window sees one gear, the
    # efficiency is that gear's to 1e-6 (an interpolating spline's tail from the next shift)
    # and the engine speed within 1 % of the exact one
    from olap.vehicle.operating_point import SHIFT_SMOOTH, ice_shape, speed_at

    pt = cars[0].powertrain
    etas = (0.90, 0.91, 0.92, 0.93, 0.94, 0.95)
    shape = tuple((k, etas if k == "driveline_efficiency" else v) for k, v in ice_shape(pt))
    v = np.linspace(5.0, pt.max_speed - 1.0, 4000)
    gear, rpm = pt.operating_point(v)
    edges = v[np.nonzero(np.diff(gear))[0]]
    far = np.all(np.abs(v[:, None] - edges[None, :]) > SHIFT_SMOOTH + 0.5, axis=1)
    eta = speed_at(shape, "eta", v[far])
    assert eta == pytest.approx(np.asarray(etas)[gear[far] - 1], abs=1e-6)
    n = speed_at(shape, "rpm", v)
    assert np.abs(n / rpm - 1)[far].max() < 0.01


def test_the_energy_functional_and_the_nlp_see_one_operating_point(cars):
    # olap.lap.energy evaluates the operating point's splines on numbers (scipy's not-a-knot
    # cubic), the NLP's row on CasADi symbols (CasADi's B-spline through the same points):
    # the same cubic, to round-off (3e-14 of the engine speed measured; 1e-11 allowed for
    # other platforms' arithmetic), and both 0 beyond the grid (CasADi's basis vanishes
    # there; the grid ends at 1.2 x the top speed, which no lap reaches)
    import casadi as ca

    from olap.vehicle.operating_point import ice_shape, speed_at

    pt = cars[0].powertrain
    etas = (0.90, 0.91, 0.92, 0.93, 0.94, 0.95)
    shape = tuple((k, etas if k == "driveline_efficiency" else v) for k, v in ice_shape(pt))
    v = np.concatenate([[-1.0, -1e-9], np.linspace(0.0, 1.2 * pt.max_speed, 3001),
                        [1.2 * pt.max_speed * (1 + 1e-9), 1.5 * pt.max_speed]])
    x = ca.SX.sym("v")
    for quantity, scale in (("rpm", pt.rpm_limit), ("eta", 1.0)):
        symbolic = ca.Function("f", [x], [speed_at(shape, quantity, x)])
        exact = np.asarray(symbolic.map(len(v))(v)).ravel()
        numeric = speed_at(shape, quantity, v)
        assert numeric.shape == v.shape
        assert np.max(np.abs(numeric - exact)) <= 1e-11 * scale, quantity
        assert numeric[0] == numeric[1] == numeric[-1] == numeric[-2] == 0.0


def test_a_map_table_is_a_smooth_spline_through_its_values(cars):
    # SmoothMap: a cubic B-spline through the table (to round-off at its nodes), fuel = P / eta
    # there as the table's own fuel_power; 0 without brake power; on CasADi symbols too
    import casadi as ca

    from olap.ocp.chain_terms import SmoothMap
    from olap.vehicle.chain import EngineMap

    rpm, tq = np.linspace(1000, 7000, 7), np.linspace(50, 500, 6)
    R, T = np.meshgrid(rpm, tq, indexing="ij")
    eta = 0.2 + 0.15 * np.sin(R / 7000) * T / 500
    table = EngineMap(rpm=tuple(rpm), torque=tuple(tq), efficiency=tuple(map(tuple, eta)))
    p = T * R * RPM
    smooth = SmoothMap(table)
    assert smooth.fuel_power(p, R) == pytest.approx(table.fuel_power(p, R), rel=1e-12)
    assert smooth.fuel_power(np.zeros(3), np.full(3, 3000.0)) == pytest.approx(0.0)
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [smooth.fuel_power(x, R[3, 2])])  # a node of the table
    assert float(f(p[3, 2])) == pytest.approx(
        float(np.ravel(table.fuel_power(p[3, 2], R[3, 2]))[0]), rel=1e-12)


def test_problem_budget_in_litres_or_kwh():
    from pathlib import Path

    from olap.errors import ProblemError
    from olap.problem import Problem

    root = Path(__file__).resolve().parents[1] / "problems"

    def read(name, *sets):
        return Problem.from_toml(root / name, ds=5.0,
                                 overrides=["solver.method=ocp"] + [f"solver.{x}" for x in sets])

    pb = read("lmp3_estoril.toml", "energy_budget_l=1.6")
    # litres of the car's own fuel: the LMP3 burns gasoline, 43.2 MJ/kg x 745 kg/m3 (JEC v5)
    assert pb.ocp_options()["energy_budget"] == pytest.approx(1.6 * 43.2e6 * 0.745)
    pb = read("lmp3_estoril.toml", "energy_budget_kwh=15")
    assert pb.ocp_options()["energy_budget"] == pytest.approx(15 * KWH)
    with pytest.raises(ProblemError, match="give one of them"):
        read("lmp3_estoril.toml", "energy_budget_l=1.6", "energy_budget_kwh=15")
    with pytest.raises(ProblemError, match="energy_budget_l.*litres is of fuel"):
        read("electric_estoril.toml", "energy_budget_l=1")
    with pytest.raises(ProblemError, match="energy_budget_l = -1: must be a positive number"):
        read("lmp3_estoril.toml", "energy_budget_l=-1")


def test_cli_budget_in_litres_on_an_electric_car_is_one_line(tmp_path, capsys):
    from olap.cli import main

    rc = main(["solve", "problems/electric_estoril.toml", "--budget", "1L", "--ds", "5",
               "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "litres is of fuel" in err[0], err


def test_a_machines_standing_loss_is_counted_once_per_point():
    # P_in = a P^2 + b P + c per machine [kW]: c is lost while the machine turns, once, whether
    # it drives, regenerates or idles (the OCP evaluates both paths at every segment)
    from olap.vehicle.chain import Driveline, ElectricMachine, LossChain

    chain = LossChain(driveline=Driveline(1.0), machine=ElectricMachine(loss=(0.0, 1.0, 2.0)),
                      regen_power=1e5)
    assert chain.store_power(0.0, 0.0) == pytest.approx(2e3)
    assert chain.store_power(10e3, 0.0) == pytest.approx(12e3)
    assert chain.store_power(0.0, 10e3) == pytest.approx(-8e3)
    losses = chain.loss_powers(0.0, 10e3)
    assert float(losses["machine"]) == pytest.approx(2e3)
