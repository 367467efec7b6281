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
    """Three laps through olap.stint, each OCP from where the last ended: from cold every lap
    is the same (no limit binds: its times within IPOPT's tolerance, 1e-3 s) and the machine
    warms up; from hot the machine's limit binds, it is held at every node of every lap
    (1e-5 K, the bound relaxation) and the later laps are slower (derated: > 0.5 s)."""
    track = olap.Track.from_file(ROOT / "tracks" / "estoril.toml", ds=10.0)
    car = stint_car()
    cold = olap.stint(track, car, laps=3, line="fixed")
    hot = olap.stint(track, car, laps=3, line="fixed", start={"T_machine": CELSIUS + 145})
    assert cold.success and hot.success and cold.baselines == {}
    times = {k: np.array([x.time for x in st.laps]) for k, st in (("cold", cold), ("hot", hot))}
    assert np.ptp(times["cold"]) < 1e-3
    assert all(not x.binding for x in cold.laps)
    ends = [x.states_end["T_machine"] for x in cold.laps]
    assert ends[0] < ends[1] < ends[2] < CELSIUS + 100
    for a, b in zip(cold.laps[:-1], cold.laps[1:]):  # each lap starts where the last ended
        assert b.states_start["T_machine"] == pytest.approx(a.states_end["T_machine"], abs=1e-9)
        assert b.states_start["soc"] == pytest.approx(a.states_end["soc"], abs=1e-12)
    assert all("T_machine" in x.binding for x in hot.laps)
    for x in hot.laps:
        assert np.all(x.lap.channels["T_machine_degC"] <= 150.0 + 1e-5)
        assert x.peaks["T_machine"][1] <= CELSIUS + 150.0 + 1e-5
    assert np.all(times["hot"][1:] > times["cold"][1:] + 0.5)
    assert "machine max" in hot.table() and "derated from lap 2" in hot.totals()
    csv = hot.csv_text().splitlines()
    head = csv[0].split(",")
    for col in ("soc_start", "soc_end", "T_machine_peak_degC", "T_machine_limit_degC",
                "binding"):
        assert col in head
    row = dict(zip(head, csv[2].split(",")))
    assert float(row["T_machine_limit_degC"]) == pytest.approx(150.0)
    assert row["binding"] == "T_machine"
    df = hot.to_dataframe()
    assert df["T_machine_peak_degC"].max() <= 150.0 + 1e-5 and math.isnan(df.attrs["allowance_kWh"])
    assert list(df["soc_start"])[1:] == pytest.approx(list(df["soc_end"])[:-1])


@pytest.fixture(scope="module")
def mintime_stints(tmp_path_factory):
    """mintime's car with its powertrain on Berlin (problems/mintime_berlin_powertrain.toml),
    free line, 10 laps from SOC 0.9 through olap.stint: cold (the file's 30 degC) and hot
    (HOT_START), on one built NLP (the second stint's LapOCP is the first's, by its cache).

    The mesh is 12 m instead of the file's 3 m: the ten laps of both stints take ~45 s of
    wall on this machine (beside other work) instead of ~320 s. Measured against 3 m
    (docs/stint.md, `python bench/bench_powertrain_states.py --ds 12`): the lap is 82.990 s
    against 86.092 s (the coarse mesh cuts the corners: -3.6 %), the hot stint derates from
    lap 3 at both meshes, the cold one from lap 6 against lap 7. Both stints' laps 1-5 are
    therefore on either side of the derating, which is what the test needs."""
    import os
    import time

    from olap import tracks
    from olap.problem import Problem

    from conftest import shared_dir

    src = shared_dir() / "tracks"
    if not src.is_dir():
        pytest.skip("../shared/tracks not present")
    cache = tmp_path_factory.getbasetemp() / "olap_catalogue"
    old = os.environ.get(tracks.DIR_ENV)
    os.environ[tracks.DIR_ENV] = str(cache)
    try:
        if not (cache / "tracks").is_dir():
            tracks.seed(src)
        pb = Problem.from_toml(ROOT / "problems" / "mintime_berlin_powertrain.toml", ds=12.0,
                               overrides=["track.check_mesh=false"])
    finally:
        if old is None:
            os.environ.pop(tracks.DIR_ENV, None)
        else:
            os.environ[tracks.DIR_ENV] = old
    t0, c0 = time.perf_counter(), time.process_time()
    cold = pb.stint(laps=10, start={"soc": 0.9})
    hot = pb.stint(laps=10, start={"soc": 0.9, **HOT_START})
    print(f"\nmintime's car, 2 x 10 laps at Berlin, 12 m: {time.perf_counter() - t0:.1f} s wall, "
          f"{time.process_time() - c0:.1f} s CPU")  # measured, never asserted
    return cold, hot


# the hot start of bench/bench_powertrain_states.py (degC): the machines and their loop near
# their working temperatures, the cells warm
HOT_START = {"T_machine": CELSIUS + 100.0, "T_inverter": CELSIUS + 80.0,
             "T_coolant_drive": CELSIUS + 80.0, "T_battery": CELSIUS + 45.0,
             "T_coolant_battery": CELSIUS + 40.0}


def test_ten_lap_mintime_stint_derates_hot_where_cold_does_not(mintime_stints):
    """Issue 33's done-when: a 10-lap stint of mintime's car starting hot shows derating
    where a cold start does not, every temperature limit held at every node.

    - Laps 1-5: the cold car is at the flat-out pace on every lap (no limit binds; the
      times within 1e-3 s, IPOPT's tolerance on a ~83 s lap); the hot car is as fast on lap
      1, then its machine-and-inverter loop reaches the end reserve (87 degC) and laps 3-5
      are more than 1 s slower than the cold car's (measured 2.5-5.3 s).
    - Every temperature at every node of every lap of both stints is at most its limit plus
      1e-5 K: the limits are bounds of the NLP's variables T / 100 K, which IPOPT relaxes by
      1e-8 of the bound (~4.4e-8 x 100 K = 4.4e-6 K at 170 degC); the SOC within its window
      to 1e-8 (the same relaxation of a bound of order 1).
    - Each lap starts where the last ended (the states carried)."""
    cold, hot = mintime_stints
    assert cold.success and hot.success, (cold.message, hot.message)
    assert len(cold.laps) == len(hot.laps) == 10
    tc = np.array([x.time for x in cold.laps])
    th = np.array([x.time for x in hot.laps])
    assert np.ptp(tc[:5]) < 1e-3 and all(not x.binding for x in cold.laps[:5])
    assert abs(th[0] - tc[0]) < 1e-3
    assert np.all(th[2:5] > tc[2:5] + 1.0), (th, tc)
    assert all("T_coolant_drive (reserve)" in x.binding for x in hot.laps[2:5])
    limits = {n: (lo, hi) for n, lo, hi in hot.limits}
    for st in (cold, hot):
        for x in st.laps:
            for name, (lo, hi) in limits.items():
                ch = np.asarray(x.lap.channels[name if name == "soc" else f"{name}_degC"],
                                float)
                if name == "soc":
                    assert ch.min() >= lo - 1e-8 and ch.max() <= hi + 1e-8
                else:
                    assert ch.max() <= hi - CELSIUS + 1e-5, (st.spec.start, x.number, name)
        for a, b in zip(st.laps[:-1], st.laps[1:]):
            for name in limits:
                assert b.states_start[name] == pytest.approx(a.states_end[name], abs=1e-9)
    assert "derated from lap 3" in hot.totals()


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
