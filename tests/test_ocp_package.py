"""The OCP package (olap/ocp/): one built NLP per problem shape, the typed solver state of a lap
(``Lap.solution``), gradients of a solved lap, and the OCP asking the car, never its model."""
import copy
import pickle
import re
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.ocp.chain_terms import lap_store_energy
from olap.ocp.lap_ocp import BUDGET_TOL
from olap.lap.energy import energy
from olap.lap import segment_grade
from olap.ocp import LapOCP, energy_scale, solve_ocp
from olap.ocp.lap_ocp import warm_start_point
from olap.planning import solve_with_budget
from olap.problem import Problem
from olap.ocp.gradients import gradients

ROOT = Path(__file__).resolve().parents[1]
ESTORIL = ROOT / "tracks" / "estoril.toml"


@pytest.fixture(scope="module")
def electric():
    return Problem.from_toml(ROOT / "problems" / "electric_estoril.toml", ds=5.0)


# ---------------------------------------------------------------------- the NLP cache
def test_one_nlp_across_parameters_and_a_reloaded_track(electric):
    """The cache key holds the structure only (what the expressions bake in) and the track's
    geometry: a power change (an NLP parameter) and the same track loaded again share the
    built NLP (before, the key held the whole powertrain and the track's identity)."""
    car = electric.vehicle
    track = olap.Track.from_toml(ESTORIL, ds=5.0)
    again = olap.Track.from_toml(ESTORIL, ds=5.0)
    assert again is not track
    a = LapOCP(track, car)
    b = LapOCP(again, car.with_params({"powertrain.max_power": 0.8 * car.powertrain.max_power}))
    assert b.nlp is a.nlp
    other = olap.Track.from_toml(ESTORIL, ds=4.0)
    assert LapOCP(other, car).nlp is not a.nlp


def test_two_track_chassis_change_shares_the_nlp(electric):
    tt = olap.TwoTrackVehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3_two_track.toml")
    taller = tt.with_params({"chassis.cog_height": 0.31})
    assert taller.structure_key() == tt.structure_key()
    assert LapOCP(electric.track, taller).nlp is LapOCP(electric.track, tt).nlp


def test_powertrain_constants_are_structure(electric):
    """An electric motor's reduction is a constant of the NLP (its drive-force row), not a
    parameter: another gear ratio builds another NLP, and a sweep over it solves each variant
    with its own (before, the sweep reused the first NLP: the same lap for every ratio)."""
    tr, car = electric.track, electric.vehicle
    low = car.with_params({"powertrain.gear_ratio": 0.5 * car.powertrain.gear_ratio})
    assert low.structure_key() != car.structure_key()
    ocp = LapOCP(tr, car)
    assert LapOCP(tr, low).nlp is not ocp.nlp
    with pytest.raises(olap.SolverError, match="structure"):
        ocp.solve(low)
    ratios = [car.powertrain.gear_ratio, low.powertrain.gear_ratio]
    table = electric.sweep({"powertrain.gear_ratio": ratios}, method="ocp",
                  executor=ThreadPoolExecutor(1), chunks=1)
    direct = solve_ocp(tr, low).time
    assert table.rows[1]["lap_time_s"] == pytest.approx(direct, rel=1e-6)
    assert table.rows[1]["lap_time_s"] > table.rows[0]["lap_time_s"] * (1 + 1e-3)


# ---------------------------------------------------------------------- the solver state
def test_lap_solution_is_typed_and_stays_in_its_process(electric):
    tr, car = electric.track, electric.vehicle
    ocp = LapOCP(tr, car)
    lap = ocp.solve(car)
    sol = lap.solution
    assert sol.nlp is ocp.nlp and len(sol.x) == ocp.nlp.layout.nx
    assert sol.lam_g.shape == ocp.nlp.lbg.shape and sol.limit is None
    assert "_solution" not in lap.info
    assert copy.deepcopy(lap).solution is sol  # copies share it
    sent = pickle.loads(pickle.dumps(lap))  # a process pool's round trip: without it
    assert sent.solution is None and sent.time == lap.time
    assert olap.solve_qss(tr, car).solution is None
    # a solution of the same NLP is the warm start as it is (its primal variables)
    heavy = car.with_params({"mass": car.mass * 1.01})
    lbx, ubx = ocp.bounds(heavy)
    assert np.array_equal(warm_start_point(ocp, heavy, lap, lbx, ubx), np.clip(sol.x, lbx, ubx))
    assert ocp.solve(heavy, warm_start=lap).success


# ---------------------------------------------------------------------- gradients of a lap
def test_gradients_of_a_solved_lap(electric):
    """``gradients(lap)`` takes a lap LapOCP solved; its energy is olap.lap.energy's of the lap
    (the net wheel force's traction and regen), as ``problem.gradients()``'s."""
    ref = electric.gradients(parameters=["mass", "aero.cda"])
    g = gradients(ref.lap, parameters=["mass", "aero.cda"])
    assert g.dT == ref.dT and g.dE == ref.dE
    # the lap's energy as the row's function counts it (lap_store_energy: tyres, chain)
    assert g.energy == pytest.approx(lap_store_energy(ref.lap), rel=1e-9)
    assert g.time == pytest.approx(ref.lap.time, rel=1e-12)
    assert gradients(ref.lap).parameters == ref.lap.vehicle.default_gradient_parameters()
    with pytest.raises(olap.SolverError, match="Lap.solution"):
        gradients(olap.solve_qss(electric.track, electric.vehicle))


def test_gradients_of_a_budget_lap_hold_the_budget(electric):
    """At a binding energy budget the lap's energy is the budget whatever the car: dE/dp = 0
    (the NLP's energy row and the sensitivities' energy are one definition, equal at the
    optimum, and the budget is held as the bound it is; before, the bound was dropped and dE/dp
    was that of the unconstrained lap). dT/dp is the cost of a parameter at that budget,
    against differences of budgeted re-solves (0.1 % steps, solved to 1e-10)."""
    tr, car = electric.track, electric.vehicle
    budget = 0.9 * energy(solve_ocp(tr, car)).store
    tight = {"tol": 1e-8}
    lap = solve_with_budget(tr, car, budget, ipopt=tight)
    assert lap.success and lap.info["energy_budget"] == budget
    names = ("mass", "aero.cda", "tyre.pdy1")
    g = gradients(lap, parameters=names)
    free = electric.gradients(parameters=names)
    # the sensitivities' energy is the row's, at its (moved) limit; the lap's own energy, which
    # also counts the tyres' losses, meets the budget (LapOCP._meet_budget: BUDGET_TOL)
    assert g.energy == pytest.approx(lap.solution.limit, rel=1e-6)
    assert budget * (1 - BUDGET_TOL) <= energy(lap).store <= budget * (1 + 1e-9)
    q = lap.solution.x[lap.solution.nlp.layout["q"][-1]]  # the NLP's own energy row
    assert q * energy_scale(car, tr) * tr.n_segments == pytest.approx(g.energy, rel=1e-6)
    ocp = LapOCP(tr, car, planning="budget")
    for n in names:
        assert abs(g.dE[n]) < 1e-4 * abs(free.dE[n])
        v = car.get(n)
        h = 1e-3 * v
        # the sensitivities hold the NLP row's limit (budget_of="row"): re-solves holding it
        up, dn = (ocp.solve(car.with_params({n: v + s * h}), warm_start=lap,
                            energy_budget=lap.solution.limit, budget_of="row",
                            ipopt={"tol": 1e-10}) for s in (1, -1))
        assert up.success and dn.success
        assert g.dT[n] == pytest.approx((up.time - dn.time) / (2 * h), rel=0.01)
    assert g.dT["mass"] > free.dT["mass"]  # mass costs more when the energy is fixed


# ---------------------------------------------------------------------- the car decides
@pytest.mark.parametrize("vehicle", ["lmp3.toml", "lmp3_two_track.toml"])
def test_a_minimum_time_nlp_carries_the_net_force_alone(vehicle):
    """A quasi-static car's fixed-line minimum-time NLP has no force variables (olap.ocp.layout
    Layout.net): its net force is the one the dynamics ask. The free line's (whose net force
    couples both nodes' n and xi) and the planning NLP keep fd and fb;
    with no budget it is the same problem, and both give the same lap (IPOPT's tol 1e-6 on
    the scaled objective: measured 2e-7 apart). The lap's force channels are the net force's
    parts: never both, and fd - fb = M (v1^2 - v0^2) / (2 ds) + kd vbar^2 + c on every
    segment (eq. 1, with its grade; to 1e-9 of m g, round-off)."""
    car = olap.load_vehicle(ROOT / "problems" / "vehicles" / vehicle)
    track = olap.Track.from_toml(ESTORIL, ds=5.0)
    net = LapOCP(track, car)
    split = LapOCP(track, car, planning="budget")
    assert net.nlp.layout.net and not {"fd", "fb"} & set(net.nlp.layout.control)
    control = set(split.nlp.layout.control)  # fb, or its shares (a motored fuel-cut engine)
    assert not split.nlp.layout.net and "fd" in control and ("fb" in control
                                                             or {"fbm", "fr"} <= control)
    assert not LapOCP(track, car, line="free").nlp.layout.net
    lap, ref = net.solve(car), split.solve(car)
    assert lap.success and ref.success, (lap.message, ref.message)
    assert lap.time == pytest.approx(ref.time, rel=1e-6)
    fd, fb = lap.channels["fd_N"][:-1], lap.channels["fb_N"][:-1]
    assert fd.min() >= 0 and fb.min() >= 0 and np.minimum(fd, fb).max() == 0
    assert fd.max() > 0.3 * car.mass * 9.81 and fb.max() > 0.3 * car.mass * 9.81
    w = lap.v ** 2
    kd, c = car.resistance_coeffs(segment_grade(track))
    asked = car.mass_long * np.diff(w) / (2 * np.diff(track.s)) + kd * 0.5 * (w[1:] + w[:-1]) + c
    assert np.abs(fd - fb - asked).max() < 1e-9 * car.mass * 9.81


def test_the_ocp_never_asks_for_the_model():
    """No model checks, no private names from other modules, no import of olap.planning in
    olap/ocp/ (planning depends on the OCP, one way)."""
    for path in sorted((ROOT / "olap" / "ocp").glob("*.py")):
        text = path.read_text()
        asks = re.sub(r"from \.\.model import", "", text)  # the protocol, typed against
        assert not re.search(r'"two_track"|_is_two_track|"model"|\.model\b|"ab" in|'
                             r'isinstance\([^)]*Vehicle', asks), path
        assert "planning" not in re.findall(r"from \.\.(\w+)", text), path
        for mod, names in re.findall(r"from (\.[\w.]*) import \(?([^)\n]*)", text):
            private = [n.strip() for n in names.split(",") if n.strip().startswith("_")
                       and " as " not in n]
            assert not private, (path, mod, private)


# ---------------------------------------------------------------------- the assembly
@pytest.mark.parametrize("line", ["fixed", "free"])
def test_chunked_segment_calls_give_the_nlp_of_one_call_a_segment(line, monkeypatch):
    """The mapped segment functions evaluate CHUNK segments a call (olap.ocp.assembly), the
    last nseg % CHUNK one by one. At a solved lap's x, p and multipliers the NLP's f, g, grad
    f, Jacobian and Hessian are bit for bit those of one call a segment (CHUNK = 1) and of
    the remainder alone (CHUNK > nseg): the same arithmetic, each segment in its own column."""
    from olap.ocp import assembly

    car = olap.load_vehicle(ROOT / "problems" / "vehicles" / "lmp3_two_track.toml")
    track = olap.Track.from_toml(ESTORIL, ds=8.0)
    lap = LapOCP(track, car, line=line).solve(car)
    assert lap.success, lap.message
    sol, nlp = lap.solution, lap.solution.nlp
    nseg = nlp.layout.nseg
    assert nseg % assembly.CHUNK not in (0, nseg)  # both parts are exercised

    def values(chunk):
        monkeypatch.setattr(assembly, "CHUNK", chunk)
        asm = assembly.assemble(nlp.segment, nlp.layout.local, nlp.data, nlp.layout.nx)
        d = asm.derivatives
        out = [*d["grad_f"](sol.x, sol.p), *d["jac_g"](sol.x, sol.p),
               d["hess_lag"](sol.x, sol.p, 1.0, sol.lam_g)]
        return [m.sparse() for m in out]  # scipy CSC, the NLP's sparsity

    chunked = values(assembly.CHUNK)
    for reference in (values(1), values(nseg + 1)):
        for a, b in zip(chunked, reference):
            assert a.shape == b.shape and (a != b).nnz == 0
            np.testing.assert_array_equal(a.indices, b.indices)
