"""Sweeps (process pool, dask) and exact gradients of the optimal lap."""
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from olap.ocp.chain_terms import lap_store_energy
from olap.errors import OlapWarning, ProblemError
from olap.ocp import LapOCP
from olap.problem import Problem
from olap.sweeps import design

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def electric():
    return Problem.from_toml(ROOT / "problems" / "electric_estoril.toml", ds=5.0)


@pytest.fixture(scope="module")
def grads(electric):
    return electric.gradients(parameters=["mass", "aero.cda", "aero.cla", "tyre.pdy1",
                                           "powertrain.max_power"])


@pytest.mark.parametrize("name", ["mass", "aero.cda", "aero.cla", "tyre.pdy1",
                                  "powertrain.max_power"])
def test_gradients_match_central_differences(electric, grads, name):
    """Against re-solved OCPs: central differences with a 0.1 % step, solved to 1e-10 (the
    lap energy is only piecewise smooth in p, so a 1 % step already errs by up to 10 % on
    pdy1); the sensitivity is exact up to the solve's tolerance: 1 % allowed (spec)."""
    car = electric.vehicle
    ocp = LapOCP(electric.track, car)
    base = grads.lap
    v = car.get(name)
    h = 1e-3 * v
    up = ocp.solve(car.with_params({name: v + h}), warm_start=base, ipopt={"tol": 1e-10})
    dn = ocp.solve(car.with_params({name: v - h}), warm_start=base, ipopt={"tol": 1e-10})
    assert up.success and dn.success
    dT = (up.time - dn.time) / (2 * h)
    # the gradients' E is the lap's energy as the row's function counts it (lap_store_energy)
    dE = (lap_store_energy(up, up.vehicle) - lap_store_energy(dn, dn.vehicle)) / (2 * h)
    assert grads.dT[name] == pytest.approx(dT, rel=0.01)
    assert grads.dE[name] == pytest.approx(dE, rel=0.01)


def test_gradients_take_one_solve_at_the_default_tolerance(electric, grads):
    """problem.gradients() solves the OCP once, as LapOCP.solve does by default (no tighter
    second solve): the active set is told by slack and multiplier (_classify), so a lap
    solved to IPOPT's 1e-6 gives the gradients of one solved to 1e-10."""
    from olap.ocp.gradients import GRADIENT_TOL, lap_gradients

    assert GRADIENT_TOL is None
    car = electric.vehicle
    ocp = LapOCP(electric.track, car)
    lap = ocp.solve(car)
    assert grads.lap.iterations == lap.iterations and grads.lap.info["attempts"] == 1
    np.testing.assert_array_equal(grads.lap.solution.x, lap.solution.x)
    tight = lap_gradients(ocp.solve(car, warm_start=lap, ipopt={"tol": 1e-10}),
                          grads.parameters)
    for n in grads.parameters:
        assert grads.dT[n] == pytest.approx(tight.dT[n], rel=1e-4), n
        assert grads.dE[n] == pytest.approx(tight.dE[n], rel=1e-4), n


def test_active_set_reads_multipliers_beyond_the_slack():
    """A bound whose slack exceeds ACTIVE_TOL but whose multiplier exceeds the slack is held
    (IPOPT's slack x multiplier ~ mu); one with a smaller multiplier is free; the sign says
    which side; infinite bounds are never held."""
    from olap.ocp.gradients import _held

    x = np.array([1.0 - 1e-4, 1.0 - 1e-4, 1e-4, 0.5, 2.0])
    lo = np.array([0.0, 0.0, 0.0, 0.0, -np.inf])
    hi = np.array([1.0, 1.0, 1.0, 1.0, np.inf])
    lam = np.array([1e-3, 1e-5, -1e-3, 1e-3, 5.0])  # > 0: pushes against the upper bound
    np.testing.assert_array_equal(_held(x, lo, hi, lam), [True, False, True, False, False])
    # the sign must match the side: a multiplier towards the far bound holds nothing
    np.testing.assert_array_equal(_held(x[:1], lo[:1], hi[:1], -lam[:1]), [False])


@pytest.fixture(scope="module")
def lmp3_free():
    problem = Problem.from_toml(ROOT / "problems" / "lmp3_estoril.toml", ds=5.0)
    names = ["mass", "aero.cda", "tyre.pdy1", "tyre.pdy2"]
    return problem, problem.gradients(parameters=names, line="free")


@pytest.mark.parametrize("name", ["mass", "aero.cda", "tyre.pdy1", "tyre.pdy2"])
def test_free_line_gradients_match_central_differences(lmp3_free, name):
    """The free line's dT/dp and dE/dp against central differences of re-solves to 1e-11 at
    a 1e-5 relative step (measured: the differences at 1e-5 and 1e-4 agree to 1e-3 in dE, 1e-6
    in dT). The active set read off IPOPT's end point at its 1e-6 is contradicted here, and
    the gradients taken there had dE/d pdy2 -7.92e5 against -5.77e4 J (pdy1 -4.11e6 against
    -1.007e6); the refined solve's are within 1e-3 (dE) and 1e-5 (dT)."""
    problem, g = lmp3_free
    car = problem.vehicle
    ocp = LapOCP(problem.track, car, line="free")
    v = car.get(name)
    h = 1e-5 * abs(v)
    tight = {"tol": 1e-11}
    up = ocp.solve(car.with_params({name: v + h}), warm_start=g.lap, ipopt=tight)
    dn = ocp.solve(car.with_params({name: v - h}), warm_start=g.lap, ipopt=tight)
    assert up.success and dn.success
    dT = (up.time - dn.time) / (2 * h)
    # the gradients' E is the lap's energy as the row's function counts it (lap_store_energy)
    dE = (lap_store_energy(up, up.vehicle) - lap_store_energy(dn, dn.vehicle)) / (2 * h)
    assert g.dT[name] == pytest.approx(dT, rel=1e-5)
    assert g.dE[name] == pytest.approx(dE, rel=1e-3)
    assert g.one_sided == ()


def test_a_solve_whose_active_set_is_contradicted_is_refined(monkeypatch):
    """A lap solved with bound pushes of 1e-3 (two-track LMP3, Estoril 5 m, fixed line) ends
    with constraints whose slack and multiplier both sit near sqrt(mu): read off as they are,
    dT/d cog_height was 0.343 against 0.486 s/m. The Newton step onto that active set
    contradicts it, the solve is refined, and the gradients are the default solve's."""
    import olap.ocp.gradients as sens

    problem = Problem.from_toml(ROOT / "problems" / "lmp3_estoril_two_track.toml", ds=5.0)
    car = problem.vehicle
    names = ("chassis.cog_height", "chassis.roll_stiffness_front_fraction", "tyre_rear.pdy1")
    ocp = LapOCP(problem.track, car)
    ref = sens.lap_gradients(ocp.solve(car), names)  # dE/d roll split -797741 J: the central
    # difference of 1e-11 re-solves at 1e-6 (-797741), 1e-5 and 1e-4 (-797741)
    refined = []
    real = sens._refined
    monkeypatch.setattr(sens, "_refined", lambda *a: refined.append(1) or real(*a))
    loose = ocp.solve(car, ipopt={"bound_push": 1e-3, "bound_frac": 1e-3})
    g = sens.lap_gradients(loose, names)
    assert refined and g.refined
    for n in names:
        assert g.dT[n] == pytest.approx(ref.dT[n], rel=1e-4), n
        assert g.dE[n] == pytest.approx(ref.dE[n], rel=1e-3), n


def test_a_one_sided_derivative_is_named_and_warned(electric, grads, monkeypatch):
    """Where a derivative still depends on the side of a constraint after refining, the
    parameter is in ``one_sided``, a warning names it and the table marks it."""
    import olap.ocp.gradients as sens

    real = sens._settled

    def kinked(*args):
        dT, dE, terms, differ, refined = real(*args)
        return dT, dE, terms, np.arange(len(differ)) == 1, refined

    monkeypatch.setattr(sens, "_settled", kinked)
    with pytest.warns(OlapWarning, match="aero.cda: the derivative is one-sided"):
        g = sens.lap_gradients(grads.lap, ["mass", "aero.cda"])
    assert g.one_sided == ("aero.cda",)
    assert g.dT["aero.cda"] == grads.dT["aero.cda"]
    rows = g.table().splitlines()
    assert rows[2].endswith("one-sided") and not rows[1].endswith("one-sided")


def test_gradient_signs_and_elasticities(grads):
    # heavier and draggier: slower; more grip, downforce or power: faster
    assert grads.dT["mass"] > 0 and grads.dT["aero.cda"] > 0
    assert grads.dT["tyre.pdy1"] < 0 and grads.dT["aero.cla"] < 0
    assert grads.dT["powertrain.max_power"] < 0
    # elasticity = dT/dp * p / T, dimensionless
    e = grads.elasticity("mass")
    assert e == pytest.approx(grads.dT["mass"] * grads.values["mass"] / grads.time)
    assert 0.05 < e < 0.5


def test_designs():
    assert len(design({"a": [1, 2, 3], "b": [4, 5]}, "grid")) == 6
    oat = design({"a": [1, 2, 3], "b": [4, 5]}, "oat", base={"a": 2.5, "b": 4.5})
    assert len(oat) == 5
    # every variant holds every parameter: the one it varies, the others at their base
    assert oat[0] == {"a": 1.0, "b": 4.5, "varies": "a"}
    assert oat[3] == {"a": 2.5, "b": 4.0, "varies": "b"}
    with pytest.raises(ProblemError, match="needs the base values"):
        design({"a": [1]}, "oat")


def test_qss_sweep_rows_and_failures(electric):
    table = electric.sweep({"aero.cda": [0.7, 0.8, 0.9], "mass": [1000.0, -5.0]},
                  executor=ThreadPoolExecutor(2))
    assert len(table) == 6
    bad = [r for r in table.rows if r["mass"] == -5.0]
    assert all(r["status"] == "error" and "mass" in r["message"] for r in bad)
    good = [r for r in table.rows if r["mass"] == 1000.0]
    times = [r["lap_time_s"] for r in sorted(good, key=lambda r: r["aero.cda"])]
    assert all(b > a for a, b in zip(times, times[1:]))  # more drag, slower
    text = table.to_csv()
    assert text.splitlines()[0].startswith("aero.cda,mass,status")


def test_process_pool_and_dask_give_the_same_table(electric):
    distributed = pytest.importorskip("distributed")
    params = {"aero.cla": [2.0, 2.4, 2.8], "tyre.pdy1": [1.6, 1.7]}
    local = electric.sweep(params)  # the default: a local process pool
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = electric.sweep(params, executor=client)
    a, b = local.column("lap_time_s"), remote.column("lap_time_s")
    assert np.all(np.isfinite(a)) and np.array_equal(a, b)


def test_ocp_sweep_reuses_one_nlp(electric):
    table = electric.sweep({"mass": [1040.0, 1080.0, 1120.0]}, method="ocp",
                  executor=ThreadPoolExecutor(1), chunks=1)
    assert all(r["success"] for r in table.rows)
    times = table.column("lap_time_s")
    assert np.all(np.diff(times) > 0)


def test_cli_sweep_and_gradients(tmp_path, capsys):
    from olap.cli import main

    out = tmp_path / "s.csv"
    assert main(["sweep", str(ROOT / "problems" / "electric_estoril.toml"), "--ds", "5",
                 "--param", "vehicle.aero.cda=0.7:0.9:3", "--out", str(out)]) == 0
    assert len(out.read_text().splitlines()) == 4
    assert main(["sweep", "--param", "aero.cda=a:b:c"]) == 2
    assert "values must be numbers" in capsys.readouterr().err
    png = tmp_path / "t.png"
    assert main(["gradients", str(ROOT / "problems" / "electric_estoril.toml"), "--ds", "5",
                 "--param", "mass", "--param", "aero.cda", "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "aero.cda" in text and png.stat().st_size > 5000
    # what E is: the lap's store energy, through the tyres' losses and the chain
    assert "E and dE/dp: the lap's store energy through the tyres' losses and the loss chain" \
        in text and "(olap.energy: " in text


# ---------------------------------------------------------------------- the states' figures
FIGURES = ["powertrain.thermal.machine.t_max_c", "powertrain.thermal.machine.t_start_c",
           "powertrain.thermal.machine.heat_capacity", "powertrain.thermal.loops.drive.flow",
           "powertrain.battery.soc_start", "powertrain.battery.soc_min"]


@pytest.fixture(scope="module")
def states_lap():
    """The electric prototype with a small pack and a machine that would overheat (the
    powertrain states' tests' car) at Estoril, 10 m: its SOC window and its machine's limit
    bind."""
    import olap
    from olap.vehicle import load_vehicle
    from test_powertrain_states import proto_table

    track = olap.Track.from_file(ROOT / "tracks" / "estoril.toml", ds=10.0)
    return olap.solve_ocp(track, load_vehicle(proto_table()), line="fixed")


def _central(lap, name, rel=1e-3):
    """(dT/dθ, h) of re-solved OCPs at θ ± h (h = ``rel`` of the figure, at least ``rel``),
    solved to 1e-10 from the lap."""
    import olap
    from olap.vehicle.state_figures import figure_value, with_figures

    car = lap.vehicle
    v = figure_value(car, name)
    h = rel * max(abs(v), 1.0)
    t = [olap.solve_ocp(lap.track, with_figures(car, {name: v + d}), line="fixed",
                        warm_start=lap, ipopt={"tol": 1e-10}).time for d in (h, -h)]
    return (t[0] - t[1]) / (2 * h)


def test_state_figure_gradients_match_central_differences(states_lap):
    """d(lap time)/d(figure) of the powertrain states' figures (limits and start values, bounds
    of the NLP; a heat capacity and a coolant flow, in its rows), the exact sensitivity of the
    family of NLPs (olap.ocp.gradients.figure_gradients), against central differences of
    re-solves (0.1 % steps, 1e-10): within 1e-4 relative (measured: 2e-5 for the flow, 1e-6
    for the rest; the solve's own tolerance, 1e-6, bounds what the adjoint can give)."""
    from olap.ocp.gradients import gradients

    assert states_lap.success
    g = gradients(states_lap, parameters=FIGURES + ["mass"])
    assert g.dT["powertrain.thermal.machine.t_max_c"] < 0  # the limit binds: more is faster
    assert g.dT["powertrain.battery.soc_start"] < 0  # the window binds: more charge
    for name in FIGURES:
        assert g.dT[name] == pytest.approx(_central(states_lap, name), rel=1e-4, abs=1e-7), name
    # an NLP parameter beside them is as without them
    assert g.dT["mass"] == pytest.approx(gradients(states_lap, parameters=["mass"]).dT["mass"],
                                         rel=1e-9)


def test_hybrid_deploy_cap_gradients_match_central_differences():
    """The LMDh at Estoril (10 m): d(lap time)/d(deploy power cap) and d/d(deploy energy per
    lap) against re-solves (1e-4 relative: measured 7e-4 of the smaller, ~1e-5 s/kW, see
    tolerance)."""
    from olap.ocp.gradients import gradients

    pb = Problem.from_toml(ROOT / "problems" / "lmdh_estoril.toml", ds=10.0,
                           overrides=["track.check_mesh=false"])
    import olap

    lap = olap.solve_ocp(pb.track, pb.vehicle, line="fixed")
    names = ["powertrain.hybrid.deploy_power_max_kw",
             "powertrain.hybrid.deploy_energy_per_lap_mj"]
    g = gradients(lap, parameters=names)
    # the power cap's derivative is small (1.7e-3 s/kW): the solve's tolerance is 1e-6 s of it
    assert g.dT[names[0]] == pytest.approx(_central(lap, names[0]), rel=2e-3)
    assert g.dT[names[1]] == pytest.approx(_central(lap, names[1]), rel=1e-4)
    assert g.dT[names[1]] < 0


@pytest.mark.parametrize("name, match", [
    ("powertrain.battery.cells_series", "integer .* sweep it"),
    ("powertrain.battery.max_current", "infinite.*sweep it"),
    ("powertrain.thermal.pump.flow", "allowed: powertrain.battery.soc_start")])
def test_a_figure_without_a_derivative_is_refused_pointing_to_the_sweep(name, match):
    from olap.ocp.parameters import resolve_parameters
    from olap.vehicle import load_vehicle

    car = load_vehicle(ROOT / "problems" / "vehicles" / "mintime_car_powertrain.toml")
    with pytest.raises(ProblemError, match=match):
        resolve_parameters(car, [name], figures=True)


def test_state_figures_go_by_their_file_keys_and_only_where_taken():
    """The states' objects by attribute path are refused (their file key keeps them
    consistent); a fit (no ``figures``) refuses a figure: it is no NLP parameter."""
    from olap.ocp.parameters import check_parameter_names, resolve_parameters
    from olap.vehicle import load_vehicle

    car = load_vehicle(ROOT / "problems" / "vehicles" / "mintime_car_powertrain.toml")
    with pytest.raises(ProblemError, match="file's key .* powertrain.battery.cells_series"):
        check_parameter_names(car, ["powertrain.states.battery.cells_series"])
    with pytest.raises(ProblemError, match="not an NLP parameter"):
        resolve_parameters(car, ["powertrain.thermal.machine.t_max_c"])
    assert resolve_parameters(car, ["powertrain.thermal.machine.t_max_c", "mass"],
                              figures=True) == ("powertrain.thermal.machine.t_max_c", "mass")
