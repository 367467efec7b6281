"""Powertrain states (issue 33): the battery's state of charge and the lumped temperatures,
against closed forms, in the OCP (limits held at every node), in the file (bad input names
its key), and a car without them unchanged bit for bit."""
from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.errors import VehicleError
from olap.lap.states import integrate_lap, state_channels, state_summary
from olap.vehicle import load_vehicle
from olap.vehicle.battery_state import CELSIUS, BatteryState
from olap.vehicle.powertrain_states import PowertrainStates, segment_function
from olap.vehicle.thermal import CoolantLoop, Thermal, ThermalMass

ROOT = Path(__file__).resolve().parents[1]
PROTO = ROOT / "problems" / "vehicles" / "electric_prototype.toml"
MINTIME = ROOT / "problems" / "vehicles" / "mintime_car_powertrain.toml"


def proto_table(**battery):
    """The electric prototype's [vehicle] table with a battery state and a thermal network
    (a small pack: a lap at full power would empty it; a machine that would overheat)."""
    d = tomllib.loads(PROTO.read_text())["vehicle"]
    d["powertrain"]["battery"] = dict(voltage=800.0, resistance=0.1, capacity_kwh=4.0,
                                      soc_start=0.9, soc_min=0.2, soc_max=0.95, **battery)
    d["powertrain"]["thermal"] = dict(
        ambient_c=30.0, machine=dict(heat_capacity=8000.0, conductance=50.0, t_max_c=170.0,
                                     coolant="drive"),
        battery=dict(heat_capacity=4e5, conductance=500.0, t_max_c=50.0),
        loops=dict(drive=dict(mass=5.0, radiator_conductance=250.0, flow=0.2, t_max_c=90.0)))
    return d


@pytest.fixture(scope="module")
def estoril():
    return olap.Track.from_file(ROOT / "tracks" / "estoril.toml", ds=5.0)


# ---------------------------------------------------------------------- closed forms
def test_constant_current_discharge():
    """A constant terminal power at a constant V_oc and R draws a constant current I with
    P = V I - R I^2; the SOC falls linearly, soc(t) = soc0 - I t / Q, and the cells lose
    R I^2. The implicit midpoint rule is exact for a linear solution: round-off (1e-12)."""
    v, r, q, p = 700.0, 0.125, 58.0 * 3600.0, 150e3
    b = BatteryState(capacity=q, soc_start=0.9, voltage=v, resistance=r)
    states = PowertrainStates(battery=b)
    i_exact = (v - math.sqrt(v * v - 4 * r * p)) / (2 * r)
    assert abs(v * i_exact - r * i_exact ** 2 - p) < 1e-6
    dt = np.full(400, 0.25)
    u = {"terminal": np.full(400, p), "machine": np.zeros(400), "inverter": np.zeros(400)}
    nodes, outs = states.integrate(u, dt)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    np.testing.assert_allclose(nodes["soc"], 0.9 - i_exact * t / q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(outs["current"], i_exact, rtol=1e-12)
    np.testing.assert_allclose(outs["battery_heat"], r * i_exact ** 2, rtol=1e-12)
    np.testing.assert_allclose(outs["voltage"], v - r * i_exact, rtol=1e-12)
    # the loss chain's battery loss is the same R I^2 (olap.vehicle.chain.Battery)
    from olap.vehicle.chain import Battery

    assert Battery(v, r).loss_power(p) == pytest.approx(r * i_exact ** 2, rel=1e-12)


def test_thermal_step_response():
    """One mass heated by a constant Q, cooled to the ambient by hA: T(t) = T_inf + (T0 -
    T_inf) exp(-t / tau), tau = C / hA, T_inf = T_amb + Q / hA. The implicit midpoint's decay
    factor per step (1 - a/2) / (1 + a/2) differs from exp(-a) by a^3 / 12 (a = dt / tau):
    the global error is at most (a^2 / 12) (Q / hA) max(x e^-x) = 3.8e-5 K at a = 0.005,
    Q / hA = 50 K: tolerance 1e-4 K."""
    c, ha, q, amb = 5000.0, 50.0, 2500.0, CELSIUS + 30.0
    th = Thermal(ambient=amb, masses=(ThermalMass("machine", c, ha, amb, amb + 200.0),))
    states = PowertrainStates(thermal=th)
    n, dt = 1200, 0.5  # tau = 100 s, a = 0.005, 6 tau
    u = {"terminal": np.zeros(n), "machine": np.full(n, q), "inverter": np.zeros(n)}
    nodes, _ = states.integrate(u, np.full(n, dt))
    t = np.arange(n + 1) * dt
    t_inf = amb + q / ha
    exact = t_inf + (amb - t_inf) * np.exp(-t / (c / ha))
    np.testing.assert_allclose(nodes["T_machine"], exact, rtol=0, atol=1e-4)


def test_coolant_loop_steady_state():
    """A mass cooled by a loop whose radiator meets the ambient air: in steady state the
    loop sits Q / G_rad above the ambient (G_rad = eps mdot c_p, eps = 1 - exp(-UA / (mdot
    c_p))) and the mass Q / (count hA) above the loop. After 40 of the slowest time constant
    (~350 s) the transient is e^-40 of its start: tolerance 1e-6 K."""
    amb = CELSIUS + 25.0
    loop = CoolantLoop("drive", heat_capacity=5 * 4181.0, radiator_conductance=250.0,
                       t_start=amb, t_max=amb + 100, flow=0.2)
    mass = ThermalMass("inverter", 2000.0, 400.0, amb, amb + 200, sink="drive", count=2)
    states = PowertrainStates(thermal=Thermal(ambient=amb, masses=(mass,), loops=(loop,)))
    q, n = 3000.0, 14000
    u = {"terminal": np.zeros(n), "machine": np.zeros(n), "inverter": np.full(n, q)}
    nodes, _ = states.integrate(u, np.full(n, 1.0))
    g = 0.2 * 4181.0 * (1 - math.exp(-250.0 / (0.2 * 4181.0)))
    assert loop.radiator == pytest.approx(g, rel=1e-14)
    assert nodes["T_coolant_drive"][-1] == pytest.approx(amb + q / g, abs=1e-6)
    assert nodes["T_inverter"][-1] == pytest.approx(amb + q / g + q / 2 / 400.0, abs=1e-6)


def test_casadi_step_is_the_numpy_step():
    """The OCP's rows (the CasADi Function) and the forward integration share one step."""
    car = load_vehicle(MINTIME)
    states = car.powertrain_states()
    f = segment_function(states)
    rng = np.random.default_rng(3)
    x0 = {k: v for k, v in states.start().items()}
    x1 = {k: v * (1 + 0.01 * rng.standard_normal()) for k, v in x0.items()}
    u = {"terminal": 2e5, "machine": 8e3, "inverter": 4e3}
    res, out = states.step(x0, x1, u, 0.07)
    sc = [states.scale(k) for k in states.names]
    r_ca, o_ca = f([x0[k] / s for k, s in zip(states.names, sc)],
                   [x1[k] / s for k, s in zip(states.names, sc)], list(u.values()), 0.07)
    np.testing.assert_allclose(np.asarray(r_ca).ravel(), [res[k] for k in states.names],
                               rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.asarray(o_ca).ravel(),
                               [out[k] for k in ("current", "voltage", "battery_heat")],
                               rtol=1e-12)


# ---------------------------------------------------------------------- the OCP
def test_ocp_holds_soc_window_and_temperature_limit(estoril):
    """The minimum-time lap of the car without states empties the small pack below its window
    and overheats the machine (integrated forward); with the states the OCP keeps every node
    within both (IPOPT relaxes a variable's bound by 1e-8 of it, bound_relax_factor, in the
    scaled variables: 1e-8 in SOC, 1e-8 x 443 K = 4.4e-6 K: tolerances 1e-6 and 1e-5 K) and
    is slower for it."""
    car = load_vehicle(proto_table())
    free = load_vehicle(PROTO)
    base = olap.solve_ocp(estoril, free, line="fixed")
    nodes, _ = integrate_lap(base, car)
    assert nodes["soc"].min() < 0.2 - 0.05
    assert nodes["T_machine"].max() > CELSIUS + 170.0 + 10.0
    lap = olap.solve_ocp(estoril, car, line="fixed")
    assert lap.success, lap.message
    soc = lap.channels["soc"]
    assert soc[0] == pytest.approx(0.9, abs=1e-12)
    assert np.all(soc >= 0.2 - 1e-6) and np.all(soc <= 0.95 + 1e-6)
    assert np.all(lap.channels["T_machine_degC"] <= 170.0 + 1e-5)
    assert soc[-1] == pytest.approx(0.2, abs=1e-4)  # the window binds: the pack is emptied
    assert lap.time > base.time + 1.0
    assert all(held for *_, held in state_summary(lap))
    assert {"battery_current_A", "machine_heat_W", "T_battery_degC"} <= set(lap.channels)


def test_unchanged_without_states(estoril):
    """A car without the state keys: no state channels, and its laps bit for bit those of
    main before the states (commit 08a1828: the lap times' repr, QSS and fixed-line OCP)."""
    car = load_vehicle(PROTO)
    assert car.powertrain_states() is None
    q = olap.solve_qss(estoril, car)
    assert state_channels(q) == {} and state_summary(q) == []
    assert repr(q.time) == "98.93517101857024"
    lap = olap.solve_ocp(estoril, car, line="fixed")
    assert repr(lap.time) == "98.93375311119448"
    assert not lap.solution.nlp.layout.states


def test_qss_lap_has_state_channels(estoril):
    """A QSS lap of a car with states carries them in its CSV columns, integrated forward."""
    car = load_vehicle(proto_table())
    q = olap.solve_qss(estoril, car)
    names, _ = q.csv_columns()
    assert {"soc", "T_machine_degC", "battery_current_A", "terminal_power_W"} <= set(names)


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize("edit, key, allowed", [
    (lambda d: d["powertrain"]["battery"].update(soc_min=-0.1), "soc_min", "[0, 1]"),
    (lambda d: d["powertrain"]["battery"].update(soc_max=1.2), "soc_max", "[0, 1]"),
    (lambda d: d["powertrain"]["battery"].update(soc_start=0.1), "soc_start", "window"),
    (lambda d: d["powertrain"]["battery"].update(cells_series=0), "cells_series", ">= 1"),
    (lambda d: d["powertrain"]["battery"].update(cells_parallel=2.5), "cells_parallel", ">= 1"),
    (lambda d: d["powertrain"]["thermal"]["machine"].update(heat_capacity=0.0),
     "machine.heat_capacity", "> 0"),
    (lambda d: d["powertrain"]["thermal"]["battery"].update(heat_capacity=-5.0),
     "battery.heat_capacity", "> 0"),
    (lambda d: d["powertrain"]["thermal"]["machine"].update(t_start_c=180.0),
     "machine.t_start_c", "t_max_c = 170"),
    (lambda d: d["powertrain"]["thermal"]["loops"]["drive"].update(t_start_c=95.0),
     "loops.drive.t_start_c", "t_max_c = 90"),
    (lambda d: d["powertrain"]["thermal"]["machine"].update(coolant="oil"),
     "machine.coolant", "'drive'"),
    (lambda d: d["powertrain"]["battery"].update(max_current=0.0), "max_current", "> 0"),
])
def test_bad_input_names_key(edit, key, allowed):
    d = copy.deepcopy(proto_table())
    edit(d)
    with pytest.raises(VehicleError) as err:
        load_vehicle(d)
    assert key in str(err.value) and allowed in str(err.value), str(err.value)


def test_state_keys_need_soc_start():
    d = proto_table()
    del d["powertrain"]["battery"]["soc_start"]
    with pytest.raises(VehicleError, match="need soc_start"):
        load_vehicle(d)


def test_mintime_car_file():
    """The shipped car: mintime's published figures (reference table) as SI states."""
    st = load_vehicle(MINTIME).powertrain_states()
    assert st.names == ("soc", "T_machine", "T_inverter", "T_battery", "T_coolant_drive",
                        "T_coolant_battery")
    assert st.battery.capacity == pytest.approx(41.0 * 3.6e6 / 700.0)
    assert st.battery.soc_start == 0.4
    limits = {k: hi - CELSIUS for k, (lo, hi) in st.bounds().items() if k != "soc"}
    assert limits["T_machine"] == pytest.approx(170.0)
    assert limits["T_battery"] == pytest.approx(50.0)
    assert limits["T_inverter"] == pytest.approx(100.0)
    assert st.thermal.mass("battery").heat_capacity == pytest.approx(824.0 * 176 * 3)
    assert st.thermal.mass("machine").count == 2


# ---------------------------------------------------------------------- a carried stint
def stint_car():
    """A big pack and a heavy machine cooled to the air: its steady state under racing
    (~20 kW of loss over 120 W/K, ~200 degC) is above its 150 degC limit, its time constant
    (1.8e5 / 120 = 1500 s) long beside a lap (~100 s): a cold start stays far below the limit
    for three laps, a start at 145 degC reaches it."""
    d = tomllib.loads(PROTO.read_text())["vehicle"]
    d["powertrain"]["battery"] = dict(voltage=800.0, resistance=0.05, capacity_kwh=40.0,
                                      soc_start=0.9)
    d["powertrain"]["thermal"] = dict(ambient_c=30.0, machine=dict(
        heat_capacity=1.8e5, conductance=120.0, t_max_c=150.0))
    return load_vehicle(d)


def test_hot_stint_derates_where_cold_does_not():
    """Three laps, each OCP from where the last ended: from cold every lap is the same (no
    limit binds: its times within IPOPT's tolerance, 1e-3 s) and the machine warms up; from
    hot the machine's limit binds, it is held at every node of every lap (1e-5 K, the bound
    relaxation) and the later laps are slower (derated: > 0.5 s)."""
    from olap.planning.carried import carried_stint

    track = olap.Track.from_file(ROOT / "tracks" / "estoril.toml", ds=10.0)
    car = stint_car()
    cold = carried_stint(track, car, laps=3, line="fixed")
    hot = carried_stint(track, car, laps=3, line="fixed", start={"T_machine": CELSIUS + 145})
    assert np.ptp(cold.times) < 1e-3
    assert all(not row[4] for row in cold.rows)
    ends = [row[3]["T_machine"] for row in cold.rows]
    assert ends[0] < ends[1] < ends[2] < CELSIUS + 100
    for a, b in zip(cold.rows[:-1], cold.rows[1:]):  # each lap starts where the last ended
        assert b[2]["T_machine"] == pytest.approx(a[3]["T_machine"], abs=1e-9)
        assert b[2]["soc"] == pytest.approx(a[3]["soc"], abs=1e-12)
    assert all("T_machine" in row[4] for row in hot.rows)
    for lap in hot.laps:
        assert np.all(lap.channels["T_machine_degC"] <= 150.0 + 1e-5)
    assert np.all(hot.times[1:] > cold.times[1:] + 0.5)
    assert "machine max" in hot.table()


def test_start_beyond_a_limit_is_an_error():
    with pytest.raises(VehicleError, match="T_machine .* within"):
        stint_car().with_state_start({"T_machine": CELSIUS + 160})
    with pytest.raises(VehicleError, match="allowed: soc, T_machine"):
        stint_car().with_state_start({"T_inverter": CELSIUS + 40})


def test_end_limit_holds_at_the_last_node(estoril):
    """``with_state_start(..., end=)``: an upper bound at the lap's last node only (a carried
    stint's loop reserve), on the same NLP; the lap's coolant ends at it (bound relaxation:
    1e-5 K) where it ends ~4.7 K higher without (42.7 degC, the lap of the first test)."""
    car = load_vehicle(proto_table())
    limited = car.with_state_start({}, end={"T_coolant_drive": CELSIUS + 38.0})
    assert limited.structure_key() == car.structure_key()
    lap = olap.solve_ocp(estoril, limited, line="fixed")
    assert lap.success, lap.message
    t = lap.channels["T_coolant_drive_degC"]
    assert t[-1] <= 38.0 + 1e-5 and t[-1] > 38.0 - 1e-4  # it binds there
    assert t[0] == pytest.approx(30.0)
