"""A hybrid's stint deploy allowance (issue 33: ``deploy_energy_per_stint_mj``), split over a
carried stint's laps by ``olap.planning.stint.allowance``: per-lap deploy caps E_k, sum E_k
<= the allowance, each within the per-lap cap, the marginals dT_k/dE_k equalised (the KKT
condition of min sum T_k(E_k)). The LMDh file at Estoril, ds 9 m (the coarsest the mesh
check allows), fixed line, 3 laps, no net-SOC rule, an allowance of 1.8 MJ below 3 x 0.9."""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.errors import VehicleError
from olap.planning.carried import carried_stint
from olap.planning.stint.allowance import SPREAD_TOL, lap_marginal, plan_allowance
from olap.planning.stint.states import grip_params
from olap.vehicle import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
LMDH = ROOT / "problems" / "vehicles" / "lmdh_hybrid.toml"
# IPOPT's bound relaxation: a counter's bound holds to 1e-8 of its scale (the 0.9 MJ cap), a
# lap's time to IPOPT's tolerance ~1e-3 s (tests/test_hybrid.py)
REL = 1e-6
ALLOWANCE = 1.8e6


def car(**rules):
    d = tomllib.loads(LMDH.read_text())["vehicle"]
    d["powertrain"]["hybrid"].update({"soc_net_per_lap": "free",
                                      "deploy_energy_per_stint_mj": ALLOWANCE / 1e6, **rules})
    return load_vehicle(d)


@pytest.fixture(scope="module")
def estoril():
    return olap.Track.from_file(ROOT / "tracks" / "estoril.toml", ds=9.0)


@pytest.fixture(scope="module")
def even(estoril):
    """Identical laps: SOC 0.55 of the file, far from the window [0.2, 0.9] (no lap's SOC
    bound binds: each lap the same from wherever its SOC starts)."""
    return olap.stint(estoril, car(), laps=3, line="fixed")


@pytest.mark.parametrize("value", [-0.1, math.inf, "a lot", True])
def test_bad_stint_allowance_names_its_key(value):
    with pytest.raises(VehicleError, match="deploy_energy_per_stint_mj.*finite number >= 0"):
        car(deploy_energy_per_stint_mj=value)


def test_failure_hint_lists_the_stint_allowance():
    assert "deploy_energy_per_stint_mj = 1.8" in car().powertrain.failure_hint()


def test_one_lap_deploys_at_most_the_stint_allowance(estoril):
    """olap solve with only the stint's rule: the lap's cap is min(per-lap cap, allowance)."""
    d = tomllib.loads(LMDH.read_text())["vehicle"]
    del d["powertrain"]["hybrid"]["deploy_energy_per_lap_mj"]
    d["powertrain"]["hybrid"]["deploy_energy_per_stint_mj"] = 0.5
    lap = olap.solve_ocp(estoril, load_vehicle(d), line="fixed")
    assert lap.success
    assert np.asarray(lap.channels["E_deploy_J"])[-1] <= 0.5e6 * (1 + REL)


def test_multiplier_is_the_secant_of_the_lap_time(estoril):
    """g = -dT/dE from the E_deploy bound's multiplier against the central secant of two
    laps at E +- 0.02 MJ: 2 % (the multiplier is the derivative at E, the secant's curvature
    term O(dE^2) and IPOPT's tolerance on the times, 1e-3 s / 0.04 MJ ~ 4 % of 0.69 s/MJ at
    worst; measured 1 %)."""
    c = car()
    laps = [carried_stint(estoril, c, laps=1, line="fixed", deploy_caps=[e]).laps[0]
            for e in (0.58e6, 0.6e6, 0.62e6)]
    secant = -(laps[2].time - laps[0].time) / 0.04e6
    assert lap_marginal(laps[1], estoril) == pytest.approx(secant, rel=0.04)


def test_identical_laps_get_an_even_split(estoril, even):
    """Every lap deploys its even share A / 3 = 0.6 MJ (its cap binds), the total within the
    allowance to the bound relaxation, the marginals equal to SPREAD_TOL, every lap within the
    per-lap cap and the SOC window, and the stint is the even split's (the optimum of a
    smaller problem: the plan is never slower)."""
    assert even.success
    caps = [x.budget for x in even.laps]
    assert caps == pytest.approx([ALLOWANCE / 3] * 3, rel=1e-9)
    used = [x.states_end["E_deploy"] for x in even.laps]
    assert sum(used) <= ALLOWANCE * (1 + REL)
    assert used == pytest.approx(caps, rel=1e-4)
    g = np.array([x.marginal for x in even.laps])
    assert np.all(g > 0) and (g.max() - g.min()) / g.mean() <= SPREAD_TOL
    for x in even.laps:
        soc = np.asarray(x.lap.channels["soc"], float)
        assert soc.min() >= 0.2 - 1e-8 and soc.max() <= 0.9 + 1e-8
        assert np.asarray(x.lap.channels["E_deploy_J"]).max() <= 0.9e6 * (1 + REL)
    flat = carried_stint(estoril, car(), laps=3, line="fixed", deploy_caps=[0.6e6] * 3)
    assert even.total_time <= flat.times.sum() + 1e-3
    assert "deployed 1.800 MJ of the stint's allowance 1.800 MJ" in even.message
    assert "cap MJ" in even.table() and "s/MJ" in even.table()
    head = even.csv_text().splitlines()[0].split(",")
    row = even.csv_text().splitlines()[1].split(",")
    assert float(row[head.index("E_deploy_cap_J")]) == pytest.approx(0.6e6)


def test_laps_that_differ_move_energy_the_way_the_marginals_say(estoril):
    """A grip decay of 5 %/lap: the later, slower laps value their deployment less (the even
    round's g falls lap by lap), so round 2 gives lap 1 more and lap 3 less, the total still
    the allowance; the plan is the fastest of its rounds (never slower than the even split,
    round 1), every lap within its caps."""
    c = car()
    params = grip_params(c, 0.05)

    def run(caps):
        return carried_stint(estoril, c, laps=3, line="fixed", deploy_caps=caps,
                             params=params)

    split = plan_allowance(run, estoril, 3, ALLOWANCE, 0.9e6)
    first = run([ALLOWANCE / 3] * 3)
    g = [lap_marginal(x, estoril) for x in first.laps]
    assert g[0] > g[1] > g[2] > 0
    assert split.rounds >= 2
    moved = np.array(split.history[1][0])
    assert moved[0] > ALLOWANCE / 3 > moved[2]  # toward the lap with the larger marginal
    assert moved.sum() == pytest.approx(ALLOWANCE, rel=1e-9)
    assert np.all(moved <= 0.9e6 * (1 + REL))
    assert split.stint.times.sum() <= min(t for _, t in split.history) + 1e-9
    assert split.stint.times.sum() <= first.times.sum() + 1e-3
    used = np.array(split.deployed)
    assert used.sum() <= ALLOWANCE * (1 + REL)
    assert np.all(used <= np.array(split.caps) * (1 + REL))


def test_an_allowance_the_laps_cannot_reach_does_not_bind(estoril):
    """3.0 MJ against 3 x 0.9: each lap its per-lap cap, one round, said so."""
    st = olap.stint(estoril, car(deploy_energy_per_stint_mj=3.0), laps=3, line="fixed")
    assert [x.budget for x in st.laps] == pytest.approx([0.9e6] * 3)
    assert "it does not bind" in st.message


def test_a_failed_lap_is_an_error_naming_the_rules(estoril, monkeypatch):
    """A lap no round can solve (here: carried_stint raising as for an infeasible lap) is an
    InfeasibleError naming the lap and every rule set, never a plan."""
    from olap.errors import InfeasibleError, SolverError
    from olap.planning.stint import states

    def failing(*a, **kw):
        err = SolverError("lap 2 of the stint failed (Infeasible_Problem_Detected); it starts "
                          "at soc 0.2000, 0.0000 from its window's floor 0.2")
        err.partial = None
        raise err

    monkeypatch.setattr(states, "carried_stint", failing)
    with pytest.raises(InfeasibleError, match="lap 2 .*deploy allowance 1.8 MJ.*"
                       "deploy_energy_per_stint_mj = 1.8"):
        olap.stint(estoril, car(), laps=3, line="fixed")


def test_a_rule_no_lap_can_meet_is_an_error_before_any_solve():
    with pytest.raises(VehicleError, match="soc_net_per_lap = 0.3"):
        car(soc_net_per_lap=0.3, harvest_energy_per_lap_mj=0.5)


def test_a_zero_allowance_deploys_nothing(estoril):
    """deploy_energy_per_stint_mj = 0: the counter's cap 0 (its scale then 1 MJ), the lap
    deploys nothing to the bound relaxation (1e-8 of 1 MJ) and is slower than the 0.9 MJ
    lap of the file."""
    lap = olap.solve_ocp(estoril, car(deploy_energy_per_stint_mj=0.0), line="fixed")
    full = olap.solve_ocp(estoril, car(deploy_energy_per_stint_mj=0.9), line="fixed")
    assert lap.success and full.success
    assert np.asarray(lap.channels["E_deploy_J"]).max() <= 1e-2
    assert lap.time > full.time
