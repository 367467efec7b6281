"""The hybrid powertrain (issue 33, deliverable 3: olap.vehicle.hybrid): an ICE and an
electric machine whose split the OCP chooses at every segment under deploy and harvest
rules, the battery's SOC a state. Closed forms and bounds: a charge-sustaining lap ends at
its start SOC, every cap holds at every segment, a rule no lap can meet is an error naming
it, and the optimal deployment beats a flat one of the same energy."""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.errors import VehicleError
from olap.vehicle import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
LMDH = ROOT / "problems" / "vehicles" / "lmdh_hybrid.toml"
# IPOPT's tol 1e-6 on the scaled NLP's error (olap.ocp.ipopt; the rows are O(1): a cap over
# itself) and its bound relaxation 1e-8 of a bound: a cap holds to 1e-6 of itself
REL = 1e-6


def table():
    return tomllib.loads(LMDH.read_text())["vehicle"]


def car_of(d):
    return load_vehicle(d)


@pytest.fixture(scope="module")
def estoril():
    return olap.Track.from_file(ROOT / "tracks" / "estoril.toml", ds=5.0)


@pytest.fixture(scope="module")
def lap(estoril):
    return olap.solve_ocp(estoril, load_vehicle(LMDH), line="fixed")


def seg(ch, name, n):
    return np.asarray(ch[name], float)[:n]


# ---------------------------------------------------------------------- the file
@pytest.mark.parametrize("key, value, says", [
    ("deploy_power_max_kw", -5.0, "deploy_power_max_kw = -5.0: must be a finite number > 0"),
    ("harvest_energy_per_lap_mj", "a lot", "harvest_energy_per_lap_mj = 'a lot'"),
    ("fuel_flow_max_kg_h", 0.0, "fuel_flow_max_kg_h = 0.0: must be a finite number > 0"),
    ("soc_net_per_lap", 1.5, "soc_net_per_lap = 1.5: must be a number in [-1, 1]"),
    ("deploy_per_lap", 1.0, "unknown key 'deploy_per_lap'"),
])
def test_bad_rule_names_its_key(key, value, says):
    d = table()
    d["powertrain"]["hybrid"][key] = value
    with pytest.raises(VehicleError) as err:
        car_of(d)
    assert says in str(err.value)


def test_hybrid_needs_machine_and_soc():
    d = table()
    del d["powertrain"]["machine"]
    with pytest.raises(VehicleError, match=r"missing \[vehicle.powertrain.machine\]"):
        car_of(d)
    d = table()
    del d["powertrain"]["battery"]["soc_start"]
    with pytest.raises(VehicleError, match="soc_start"):
        car_of(d)


def test_rule_no_lap_can_meet_is_an_error_naming_it():
    """A net SOC gain of 0.3 of the 1.35 kWh pack needs at least Q V_min dSOC = 0.3 x 1.35
    x 3.6 MJ = 1.458 MJ into the cells (the chemical energy int V I dt >= Q V_min dSOC), but
    0.5 MJ of harvest a lap is allowed: refused before any solve, naming both rules."""
    d = table()
    d["powertrain"]["hybrid"].update(soc_net_per_lap=0.3, harvest_energy_per_lap_mj=0.5)
    with pytest.raises(VehicleError) as err:
        car_of(d)
    msg = str(err.value)
    assert "soc_net_per_lap = 0.3" in msg and "harvest_energy_per_lap_mj" in msg
    assert "1.46 MJ" in msg and "0.5 MJ" in msg
    # a target outside the SOC window [0.2, 0.9] from 0.55
    d = table()
    d["powertrain"]["hybrid"]["soc_net_per_lap"] = -0.4
    with pytest.raises(VehicleError, match=r"soc_net_per_lap = -0.4: the lap would end at SOC 0.15"):
        car_of(d)


# ---------------------------------------------------------------------- the OCP
def test_charge_sustaining_lap_ends_at_its_start_soc(lap):
    """soc_net_per_lap = 0: the last node's SOC is fixed at the first's (a bound: IPOPT
    makes a fixed variable a parameter, so to round-off; 1e-9 allows its bound relaxation)."""
    assert lap.success, lap.message
    soc = np.asarray(lap.channels["soc"], float)
    assert abs(soc[-1] - soc[0]) < 1e-9
    assert soc.min() >= 0.2 - 1e-8 and soc.max() <= 0.9 + 1e-8
    # the machine did work: it deployed and harvested (else the test would be empty)
    e = np.asarray(lap.channels["E_deploy_J"], float)
    assert e[-1] > 0.5e6


def test_caps_hold_at_every_segment(lap):
    """Every rule of the file at every segment (REL: IPOPT's tolerances): the deploy power
    fe v / eta_e <= 50 kW, the machine's force, the harvest fr v <= 200 kW, the system's
    fd v <= 500 kW, the ICE's share >= 0 and within its envelope, the deploy energy a lap
    <= 0.9 MJ (at every node: the counter is monotone)."""
    pt = lap.vehicle.powertrain
    n = len(lap.v) - 1
    v = np.asarray(lap.v, float)
    vm = 0.5 * (v[:-1] + v[1:])
    ch = lap.channels
    fe, f_ice, fr = seg(ch, "deploy_N", n), seg(ch, "ice_N", n), seg(ch, "regen_N", n)
    fd = seg(ch, "fd_N", n)
    assert fe.min() >= -REL * pt.electric_max_force
    assert f_ice.min() >= -REL * 1e4
    np.testing.assert_allclose(fe + f_ice, fd, atol=1e-6 * fd.max())
    assert np.all(fe * vm / pt.electric_driveline_efficiency <= 50e3 * (1 + REL))
    assert np.all(fe <= pt.electric_max_force * (1 + REL))
    assert np.all(fr * vm <= 200e3 * (1 + REL))
    assert np.all(fd * vm <= 500e3 * (1 + REL))
    e = np.asarray(ch["E_deploy_J"], float)
    assert np.all(e <= 0.9e6 * (1 + REL)) and np.all(np.diff(e) >= -1e-3)
    assert e[-1] > 0.9e6 * (1 - 1e-4)  # the allowance binds: all of it is spent
    # the deploy power reaches its cap somewhere (the cap is a rule, not a bystander)
    assert (fe * vm / pt.electric_driveline_efficiency).max() > 50e3 * (1 - 1e-3)


def test_optimal_deployment_beats_a_flat_one(estoril, lap):
    """The same deploy energy spread flat: a deploy cap P_flat = E eta / t_on at the shaft
    (E the optimal lap's deploy energy, 0.9 MJ, t_on its time on power, eta the machine's),
    the allowance E kept (then once more with the flat lap's own t_on). A lower cap is a smaller feasible set, so the flat lap cannot be
    faster. Where the engine is below full load the machine's share changes no time (the OCP
    may leave part of P_flat unused there), so the flat lap is the lap of P_flat deployed
    wherever on power, whose energy P_flat t_on' / eta is E to 1 % (t_on' its own time on
    power: it is given no less energy than the optimum). Measured (bench/bench_hybrid.py):
    97.670 s against 97.187 s, 0.48 s a lap of the 0.73 s the whole 0.9 MJ buys over no
    deployment; asserted 0.3 s."""
    d = table()
    n = len(lap.v) - 1
    eta = d["powertrain"]["machine"]["efficiency"]

    def time_on_power(x):
        return float(np.diff(np.asarray(x.t, float))[seg(x.channels, "fd_N", n) > 1.0].sum())

    e_opt = float(np.asarray(lap.channels["E_deploy_J"])[-1])
    flat = lap
    for _ in range(2):  # over the optimum's time on power, then over the flat lap's own
        p_flat = e_opt * eta / time_on_power(flat)
        d["powertrain"]["hybrid"]["deploy_power_max_kw"] = p_flat / 1e3
        flat = olap.solve_ocp(estoril, car_of(d), line="fixed", warm_start=lap)
        assert flat.success, flat.message
    assert p_flat * time_on_power(flat) / eta >= e_opt * (1 - 0.01)
    assert float(np.asarray(flat.channels["E_deploy_J"])[-1]) <= e_opt * (1 + REL)
    assert flat.time - lap.time > 0.3, (flat.time, lap.time, p_flat)


def test_five_lap_stint_keeps_soc_within_its_window(estoril, lap):
    """A 5-lap stint through olap.stint from SOC 0.3 with no net-SOC rule (a car with
    powertrain states: each lap from where the last ended, its deploy and harvest counters
    from 0 every lap): each lap spends its 0.9 MJ allowance while the pack lasts, the
    window's floor 0.2 binds (lap 3 measured) and from there the laps are charge-sustaining,
    as slow as the charge-sustaining lap of the file (the same rule, now by the window: to
    IPOPT's tolerance, 1e-3 s); every node of every lap within the window (1e-8: the bound
    relaxation), every lap's deploy counter within its cap."""
    d = table()
    d["powertrain"]["hybrid"]["soc_net_per_lap"] = "free"
    d["powertrain"]["battery"]["soc_start"] = 0.3
    st = olap.stint(estoril, car_of(d), laps=5, line="fixed")
    assert st.success and len(st.laps) == 5
    for x in st.laps:
        soc = np.asarray(x.lap.channels["soc"], float)
        assert soc.min() >= 0.2 - 1e-8 and soc.max() <= 0.9 + 1e-8
        assert x.peaks["soc"][0] >= 0.2 - 1e-8
        e = np.asarray(x.lap.channels["E_deploy_J"], float)
        assert e[0] == 0.0 and e.max() <= 0.9e6 * (1 + REL)  # reset every lap, within its cap
        assert x.states_start["E_deploy"] == 0.0
    for a, b in zip(st.laps, st.laps[1:]):  # the next lap starts where the last ended,
        # within the window (a lap may end up to IPOPT's bound relaxation, 1e-8, below its
        # floor; the next starts on it)
        assert b.states_start["soc"] == pytest.approx(a.states_end["soc"], abs=1e-8)
        assert np.asarray(b.lap.channels["soc"])[0] == pytest.approx(
            np.asarray(a.lap.channels["soc"])[-1], abs=1e-6)
    assert "soc" in st.laps[-1].binding  # the window's floor binds at the end
    assert st.laps[-1].time == pytest.approx(lap.time, abs=1e-3)
    assert st.laps[0].time < st.laps[-1].time
    head = st.csv_text().splitlines()[0].split(",")
    assert "E_deploy_cap_J" in head and "soc_window_min" in head
    assert "SOC window" in st.table()


def test_fuel_flow_and_harvest_energy_rules_hold(estoril, lap):
    """The fuel-flow limit (the engine's chain's fuel power at the segment's mean speed over
    the heating value, the row's own expression) at every segment, and the harvest allowance
    a lap, each set where it binds: 100 kg/h (the unlimited lap's peak is 118 kg/h) and
    0.5 MJ (it harvests 0.91 MJ), with no net-SOC rule: 98.902 s against 97.187 s (a
    smaller feasible set cannot be faster)."""
    pt = lap.vehicle.powertrain
    n = len(lap.v) - 1
    v = np.asarray(lap.v, float)
    free_flow = pt.fuel_flow(seg(lap.channels, "ice_N", n), v[:-1], v[1:]) * 3600.0
    assert free_flow.max() > 110.0
    d = table()
    d["powertrain"]["hybrid"].update(fuel_flow_max_kg_h=100.0, harvest_energy_per_lap_mj=0.5,
                                     soc_net_per_lap="free")
    capped = olap.solve_ocp(estoril, car_of(d), line="fixed", warm_start=lap)
    assert capped.success, capped.message
    flow = seg(capped.channels, "fuel_flow_kg_h", n)
    assert flow.max() <= 100.0 * (1 + REL) and flow.max() > 100.0 * (1 - 1e-3)
    e = np.asarray(capped.channels["E_harvest_J"], float)
    assert e.max() <= 0.5e6 * (1 + REL) and e[-1] > 0.5e6 * (1 - 1e-3)
    assert capped.time > lap.time


def test_a_failed_solve_names_the_rules(estoril):
    """A rule set that passes the checks before the solve may still admit no lap (or only a
    very slow one: 1 kW of harvest and a net SOC gain of 0.05 leave a 4:35 lap that IPOPT
    does not finish in 500 iterations): the failed lap's message names every rule set."""
    hint = load_vehicle(LMDH).ocp_failure_hint(estoril, "fixed")
    for said in ("deploy_power_max_kw = 50", "harvest_power_max_kw = 200",
                 "system_power_max_kw = 500", "deploy_energy_per_lap_mj = 0.9",
                 "soc_net_per_lap = 0", "[vehicle.powertrain.hybrid]"):
        assert said in hint


def test_energy_budget_of_a_hybrid_is_refused(estoril):
    """The planning row counts the whole drive as fuel (the machine's share is not in the
    balance yet): a budget would not mean what it says, so it is an error naming the rules
    to use instead."""
    with pytest.raises(olap.OlapError, match="deploy_energy_per_lap_mj"):
        olap.solve_ocp(estoril, load_vehicle(LMDH), line="fixed", energy_budget=20e6)


def test_the_fuel_counts_only_the_engines_share_of_the_drive(lap):
    # the machine's hub work (fe v per segment, from the battery) is no fuel: the balance reads
    # store (fuel) = wheel work + losses - engine braking - electric drive, closed to round-off;
    # the electric drive is the deployed energy at the hub, below the 0.9 MJ taken at the
    # machine's electric side (its losses, its reduction); counted as fuel instead, the lap
    # would burn that much more through the engine's chain (its indicated efficiency ~0.3)
    from olap.lap.energy import KWH, energy

    e = energy(lap)
    b = e.balance()
    assert abs(b.residual) < 1e-6 * e.store
    rows = dict(b.rows)
    assert rows["electric drive"] == pytest.approx(-e.electric)
    deployed = lap.channels["E_deploy_J"][-1]
    assert 0.7 * deployed < e.electric < deployed
    assert 0.1 < e.electric / KWH < 0.3


# ---------------------------------------------------------------------- the QSS's deployment
def test_qss_lap_deploys_within_every_rule(estoril):
    """The QSS lap's rule-based deployment (olap.qss.deployment) of the charge-sustaining
    file: every rule holds on the lap's own states (the chain and battery the OCP's rows
    hold), the lap ends at its start SOC, and its deployment pays: the lap is faster than
    the one without any and slower than the optimum's split (a lower bound of the rule
    set's laps: the OCP, 97.187 s) only by what the fixed line's QSS and OCP differ plus
    the strategy's loss (measured 97.581 s against 97.920 s without deployment)."""
    from olap.lap.states import state_summary

    car = load_vehicle(LMDH)
    qss = olap.solve_qss(estoril, car)
    assert qss.success and "rule-based deployment" in qss.message, qss.message
    assert all(held for *_, held in state_summary(qss)), state_summary(qss)
    soc = np.asarray(qss.channels["soc"], float)
    # Brent's root on the harvest fraction to 1e-6 of it: ~1e-7 of SOC at this pack's size
    assert abs(soc[-1] - soc[0]) < 1e-6
    d = table()
    d["powertrain"]["hybrid"]["deploy_power_max_kw"] = 1e-6  # (no deployment: a 1 mW cap)
    none = olap.solve_qss(estoril, car_of(d))
    assert qss.time < none.time - 0.2, (qss.time, none.time)
    fe = np.asarray(qss.channels["deploy_N"], float)
    assert fe.min() >= 0.0 and fe.max() > 0.0


def test_qss_deploy_energy_cap_binds_where_the_pack_allows(estoril):
    """No net-SOC rule and a full pack: the deploy energy allowance binds, the lap deploys it
    to the power search's resolution (1 W of flat power over ~80 s on power through the
    machine: ~1e-4 of 0.9 MJ) and never more; a 0.5 MJ allowance is slower."""
    def lap_of(mj):
        d = table()
        d["powertrain"]["hybrid"].update(soc_net_per_lap="free", deploy_energy_per_lap_mj=mj)
        d["powertrain"]["battery"]["soc_start"] = 0.9
        return olap.solve_qss(estoril, car_of(d))

    full, half = lap_of(0.9), lap_of(0.5)
    for lap, mj in ((full, 0.9), (half, 0.5)):
        e = float(np.asarray(lap.channels["E_deploy_J"], float)[-1])
        assert lap.success and mj * 1e6 * (1 - 1e-3) < e <= mj * 1e6 * (1 + 1e-9), (e, mj)
    assert half.time > full.time


def test_qss_lap_that_no_deployment_saves_is_refused(estoril):
    """A net SOC gain of 0.05 a lap (0.24 MJ into the cells) with 2 kW of harvest: the
    checks before a solve cannot tell (the harvest energy is not capped), the QSS can: its
    lap without any deployment still ends below the target, so it is unsuccessful with
    status "rules" and a message naming the rule."""
    d = table()
    d["powertrain"]["hybrid"].update(soc_net_per_lap=0.05, harvest_power_max_kw=2.0)
    lap = olap.solve_qss(estoril, car_of(d))
    assert not lap.success and lap.status == "rules"
    assert "soc_net_per_lap" in lap.message and "below its target 0.6000" in lap.message


def test_qss_charge_sustaining_lap_harvests_only_what_it_deploys(estoril):
    """Charge-sustaining with a 0.3 MJ deploy allowance: the allowance binds (the braking
    could pay for more), so the strategy harvests only a fraction of its cap and the lap ends
    at its start SOC (Brent's root on the fraction: ~1e-7 of SOC), having harvested less than
    the whole braking at the cap would give."""
    d = table()
    d["powertrain"]["hybrid"]["deploy_energy_per_lap_mj"] = 0.3
    lap = olap.solve_qss(estoril, car_of(d))
    assert lap.success, lap.message
    h = lap.info["deployment"]["harvest_fraction"]
    assert 0.0 < h < 0.99, h
    soc = np.asarray(lap.channels["soc"], float)
    assert abs(soc[-1] - soc[0]) < 1e-6
    e = float(np.asarray(lap.channels["E_deploy_J"], float)[-1])
    assert 0.3e6 * (1 - 1e-3) < e <= 0.3e6 * (1 + 1e-9)
