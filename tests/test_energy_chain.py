"""The lap's energy through the tyres and the loss chain (``olap.lap.energy``): the constant
chain reproduces the seed paper's eq. 14-15 exactly, the balance closes on every shipped
problem, and the tyre losses and the engine agree with closed forms."""
from __future__ import annotations

import glob
import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

import olap
from olap import Vehicle, energy, solve_qss
from olap.errors import ProblemError, VehicleError
from olap.lap.energy import KWH, store_energy
from olap.problem import Problem
from olap.vehicle import Aero, load_vehicle
from olap.vehicle.chain import slip_from_force
from olap.vehicle.powertrain import PowerLimited, without_stages
from olap.vehicle.tyre import LATERAL_SHAPE, LONGITUDINAL_SHAPE, Tyre

from conftest import ROOT, shared_dir

PROBLEMS = sorted(glob.glob(str(ROOT / "problems" / "*.toml")))


def constant(car):
    return replace(car, powertrain=without_stages(car.powertrain))


def _today(lap, car):
    """Today's store (before the chain): traction / tank_to_wheel - regen_efficiency x the
    braking energy at a power capped by regen_power (eq. 14-15), from the Energy's own
    traction and the lap's braking powers; a hybrid's traction less its machine's hub work
    (``Energy.electric``: its QSS lap's deployment, olap.qss.deployment), the engine's
    share."""
    e = energy(lap, car, tyre_losses=False)
    regen_work = 0.0
    if car.powertrain.kind == "electric":
        p = e.powers["brake"]
        regen_work = float(np.sum(np.minimum(p, car.powertrain.regen_power) * np.diff(lap.t)))
    return e, float(store_energy(car.powertrain, e.traction - e.electric, regen_work))


@pytest.fixture(scope="module", params=PROBLEMS, ids=lambda p: p.rsplit("/", 1)[-1])
def qss(request, tmp_path_factory):
    """The problem and its QSS lap; a catalogue track from ../shared/tracks (conftest's
    catalogue_from_shared, for the module)."""
    from olap import tracks

    with pytest.MonkeyPatch.context() as mp:
        if "berlin" in request.param:
            src = shared_dir() / "tracks"
            if not src.is_dir():
                pytest.skip("../shared/tracks not present")
            cache = tmp_path_factory.getbasetemp() / "olap_catalogue"
            mp.setenv(tracks.DIR_ENV, str(cache))
            if not (cache / "tracks").is_dir():
                tracks.seed(src)
        pb = Problem.from_toml(request.param)
    return pb, solve_qss(pb.track, pb.vehicle)


def test_constant_efficiencies_reproduce_the_papers_store_on_every_problem(qss):
    pb, lap = qss
    car = constant(pb.vehicle)
    e, today = _today(lap, car)
    # per-segment sums against the one quotient of the sum: round-off, 1e-12
    assert e.store == pytest.approx(today, rel=1e-12)
    if car.powertrain.kind == "ice":
        assert e.fuel_litres == pytest.approx(today / KWH / car.powertrain.fuel_energy_density,
                                              rel=1e-12)
    assert sum(e.losses.values()) + e.traction - e.recovered - e.electric == \
        pytest.approx(e.store, rel=1e-12)


def test_the_balance_closes_on_every_problem(qss):
    pb, lap = qss
    e = energy(lap)
    b = e.balance()
    # the rows are the segments' own powers summed: round-off (the brief's 0.1 % is loose)
    assert abs(b.residual) <= 1e-3 * abs(e.store)
    assert abs(b.residual) <= 1e-9 * abs(e.store)
    assert b.rows[0] == ("wheel work", e.traction)
    assert all(v >= 0 for k, v in b.rows
               if k not in ("regenerated", "engine braking", "electric drive"))
    tab = b.table()
    assert tab[-1][0] == "store" and tab[-1][1] == pytest.approx(e.store_kwh, rel=1e-12)


def test_constant_ocp_lap_reproduces_the_papers_store():
    pb = Problem.from_toml(ROOT / "problems" / "lmp3_estoril.toml", ds=10.0)
    lap = olap.solve_ocp(pb.track, pb.vehicle)
    assert lap.success
    e, today = _today(lap, constant(pb.vehicle))
    assert e.store == pytest.approx(today, rel=1e-12)
    full = energy(lap)
    assert abs(full.balance().residual) <= 1e-9 * full.store


def test_dynamic_ocp_balance_closes_and_keeps_its_own_drag():
    pb = Problem.from_toml(ROOT / "problems" / "fs_autocross_dynamic.toml", ds=4.0)
    lap = olap.solve_ocp(pb.track, pb.vehicle)
    assert lap.success, lap.message
    e = energy(lap)
    b = e.balance()
    assert abs(b.residual) <= 1e-3 * abs(e.store)
    # its cornering drag is its OCP's tyre term, counted once: the wheel work without it
    assert e.losses["cornering drag"] == pytest.approx(e.traction_split["tyre"], rel=1e-12)
    assert e.wheel + e.losses["cornering drag"] == pytest.approx(e.traction, rel=1e-12)


# ---------------------------------------------------------------------- closed forms
def _profile(v, length, ay, n=41):
    """A lap-like profile at constant speed v over ``length`` [m] with lateral acceleration
    ay (no channels: the point mass's equal loads)."""
    t = np.linspace(0.0, length / v, n)
    return SimpleNamespace(v=np.full(n, v), t=t, grade=np.zeros(n), ay=np.full(n, ay),
                           channels={})


def _car(**pt):
    return Vehicle(mass=1000.0, aero=Aero(cda=0.8, cla=2.0), tyre=Tyre(frr=0.012),
                   powertrain=PowerLimited(300e3, **pt))


def test_slip_loss_on_a_straight_is_force_speed_slip():
    car = _car()
    v, length = 40.0, 1000.0
    e = energy(_profile(v, length, 0.0), car)
    force = float(car.resistance(v))
    fz = float(car.normal_load(v))
    ratio = force / (car.tyre.mu_x(fz) * fz)  # all four tyres drive the point mass
    b, c, _ = LONGITUDINAL_SHAPE
    # the linear tyre: kappa = ratio / (B C) (the Magic Formula's slope at 0); its cubic term
    # changes kappa by (C^2 / 6 + 1/3) (B kappa)^2 relative, ~4e-4 at this 2.7 % usage
    kappa = ratio / (b * c)
    assert e.losses["tyre slip"] == pytest.approx(force * length * kappa, rel=2e-3)
    # and exactly the inverse Magic Formula's kappa
    exact = float(slip_from_force(ratio, LONGITUDINAL_SHAPE))
    assert e.losses["tyre slip"] == pytest.approx(force * length * exact, rel=1e-12)
    assert e.losses["cornering drag"] == 0.0
    assert e.store == pytest.approx(e.traction + e.losses["tyre slip"], rel=1e-12)


def test_cornering_drag_on_a_skidpad_is_lateral_force_times_slip_angle():
    car = _car()
    v, radius = 20.0, 200.0
    ay = v * v / radius  # 2 m/s2, 13 % of the grip: the tyre's linear range
    e = energy(_profile(v, 2 * math.pi * radius, ay), car)
    fz = float(car.normal_load(v))
    fy = car.mass * ay
    b, c, _ = LATERAL_SHAPE
    c_alpha = b * c * car.tyre.mu_y(fz) * fz  # the four tyres' cornering stiffness
    alpha = fy / c_alpha
    drag_force = fy * alpha
    length = 2 * math.pi * radius
    # the linear tyre's F_y alpha; the cubic term: (C^2 / 6 + 1/3) (B alpha)^2 ~ 1.3e-2
    assert e.losses["cornering drag"] == pytest.approx(drag_force * length, rel=2e-2)
    usage = fy / (car.tyre.mu_y(fz) * fz)
    exact = fy * float(slip_from_force(usage, LATERAL_SHAPE)) * length
    assert e.losses["cornering drag"] == pytest.approx(exact, rel=1e-12)
    # the drive force holds the speed against resistance and drag: the slip of that force
    force = float(car.resistance(v)) + fy * float(slip_from_force(usage, LATERAL_SHAPE))
    kappa = float(slip_from_force(force / (car.tyre.mu_x(fz) * fz), LONGITUDINAL_SHAPE))
    assert e.losses["tyre slip"] == pytest.approx(force * length * kappa, rel=1e-9)


def test_willans_store_at_a_point_by_hand():
    car = load_vehicle(ROOT / "problems" / "vehicles" / "lmp3.toml")
    pt = car.powertrain
    eng = pt.chain.engine
    v = 50.0
    gear, rpm = pt.operating_point(np.array([v]))
    p_hub = 100e3
    fmep = (0.97 + 0.15 * rpm / 1e3 + 0.05 * (rpm / 1e3) ** 2) * 1e5  # Heywood eq. 13.15
    pf = fmep * 5.026e-3 * rpm / 120.0
    by_hand = (p_hub / 0.9604 + pf) / eng.indicated_efficiency
    np.testing.assert_allclose(pt.chain.store_power(p_hub, 0.0, rpm, gear), by_hand, rtol=1e-12)
    # eta_i from 30 % at the rated point, the torque curve's maximum power
    from olap.vehicle.stages import rated_point

    pr, nr = rated_point(pt)
    pfr = (0.97 + 0.15 * nr / 1e3 + 0.05 * (nr / 1e3) ** 2) * 1e5 * 5.026e-3 * nr / 120.0
    assert eng.indicated_efficiency == pytest.approx(0.30 * (pr + pfr) / pr, rel=1e-12)
    assert pr == pytest.approx(313.4e3, rel=1e-3) and nr == 6700.0
    # the litre: 43.2 MJ/kg x 0.745 kg/L (JEC v5 gasoline)
    assert pt.fuel_energy_density == pytest.approx(43.2e6 * 0.745 / 3.6e6, rel=1e-12)


# ---------------------------------------------------------------------- the files' tables
LMP3 = ROOT / "problems" / "vehicles" / "lmp3.toml"


def _table(**powertrain):
    from olap.vehicle.loader import read_vehicle_table

    d = read_vehicle_table(LMP3)
    d = {**d, "powertrain": {**d["powertrain"], **powertrain}}
    return {k: v for k, v in d.items()}


@pytest.mark.parametrize("extra, match", [
    (dict(engine_efficiency=0.3), "engine_efficiency and \\[vehicle.powertrain.engine_map\\]"),
    (dict(fuel_energy_density=9.0), "fuel_energy_density and \\[vehicle.powertrain.fuel\\]"),
    (dict(fuel="kerosene"), "fuel.name = 'kerosene': allowed: 'gasoline'"),
    (dict(fuel={"lower_heating_value": 43.2e6, "density": 745.0}), "J/kg for MJ/kg"),
    (dict(engine_map={"model": "willans", "brake_efficiency": 0.3}), "displacement_l"),
    (dict(engine_map={"model": "willans", "displacement_l": 5.0, "brake_efficiency": 0.3,
                      "indicated_efficiency": 0.4}), "one of them"),
    (dict(engine_map={"model": "willans", "displacement_l": 5.0, "brake_efficiency": 0.3,
                      "overrun": "coast"}), "overrun = 'coast'"),
    (dict(engine_map={"model": "willans", "displacement_l": 5.0, "brake_efficiency": 0.3,
                      "fmep": [1.0, 2.0]}), "fmep"),
    (dict(engine_map={"model": "bsfc"}), "model = 'bsfc': allowed: 'willans'"),
    (dict(machine={"efficiency": 0.9}), "not a stage of a type = 'ice'"),
])
def test_stage_tables_errors_name_the_key(extra, match):
    with pytest.raises(VehicleError, match=match):
        load_vehicle(_table(**extra))


def test_electric_stage_tables():
    d = {"mass": 1200.0, "powertrain": {"type": "electric", "machine": {
        "loss": [0.0, 1.05, 1.0], "machines": 2}, "battery": {"voltage": 700.0,
                                                              "resistance": 0.125}}}
    car = load_vehicle(d)
    ch = car.powertrain.chain
    assert ch.machine.machines == 2 and ch.battery.voltage == 700.0
    # 100 kW per machine at the wheels: 2 x (1.05 x 100 + 1) kW at the battery's terminals
    p_t = 2 * (1.05 * 100 + 1.0) * 1e3
    i = (700.0 - math.sqrt(700.0 ** 2 - 4 * 0.125 * p_t)) / (2 * 0.125)
    assert float(ch.store_power(200e3)) == pytest.approx(700.0 * i, rel=1e-12)
    with pytest.raises(VehicleError, match="drive_efficiency and"):
        load_vehicle({**d, "powertrain": {**d["powertrain"], "drive_efficiency": 0.9}})
    with pytest.raises(VehicleError, match="missing key 'resistance'"):
        load_vehicle({**d, "powertrain": {**d["powertrain"], "battery": {"voltage": 1.0}}})


def test_set_reaches_the_stage_tables_and_with_params_the_stages():
    path = ROOT / "problems" / "lmp3_estoril.toml"
    pb = Problem.from_toml(path, overrides=[
        "vehicle.powertrain.engine_map.brake_efficiency=0.33",
        "vehicle.powertrain.fuel.name='diesel'"])
    pt = pb.vehicle.powertrain
    assert pt.fuel.density == 832.0
    base = Problem.from_toml(path).vehicle.powertrain
    assert pt.engine_map.indicated_efficiency == pytest.approx(
        base.engine_map.indicated_efficiency * 1.1, rel=1e-12)
    with pytest.raises((ProblemError, VehicleError), match="one of them"):
        Problem.from_toml(path, overrides=[
            "vehicle.powertrain.engine_map.indicated_efficiency=0.4"])
    car = pb.vehicle.with_params({"powertrain.engine_map.indicated_efficiency": 0.5})
    assert car.powertrain.engine_map.indicated_efficiency == 0.5
    assert "powertrain.engine_map.indicated_efficiency" in olap.vehicle.numeric_parameters(car)


# ---------------------------------------------------------------------- the fuel fit
def test_fit_fuel_per_lap_fits_one_chain_figure_labelled_as_a_fit(tmp_path, capsys):
    import json

    from olap.cli import main

    pb = ROOT / "problems" / "lmp3_estoril.toml"
    out = tmp_path / "fit"
    assert main(["fit", str(pb), "--method", "qss", "--ds", "5", "--fuel-per-lap", "2.1",
                 "--param", "powertrain.engine_map.indicated_efficiency",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "FIT of one chain figure" in text and "(fitted)" in text
    rec = json.loads((out / "fuel_fit.json").read_text())
    # the store is (P_in + P_f) / eta_i on the firing segments: exactly inverse in eta_i, so
    # the fitted eta_i is the initial one times predicted / measured (Brent's 1e-12 tolerance)
    measured = 2.1 * 43.2e6 * 0.745  # J: litres x kg/L x J/kg
    assert rec["measured_kwh"] * 3.6e6 == pytest.approx(measured, rel=1e-12)
    assert rec["litres"] == pytest.approx(2.1, rel=1e-9)
    assert rec["value"] == pytest.approx(rec["initial"] * rec["predicted_kwh"]
                                         / rec["measured_kwh"], rel=1e-9)
    # kWh, and an error naming what is allowed for a figure that moves the lap
    assert main(["fit", str(pb), "--method", "qss", "--ds", "5", "--fuel-per-lap", "19kWh",
                 "--param", "powertrain.engine_map.indicated_efficiency",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["fit", str(pb), "--method", "qss", "--ds", "5", "--fuel-per-lap", "2.0",
                 "--param", "mass", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a figure of this car's loss chain; allowed:" in err[0]


def test_a_number_the_chain_replaces_cannot_be_varied(tmp_path):
    # the LMP3's engine is its Willans map and its fuel its gasoline: its engine_efficiency
    # and fuel_energy_density would change nothing, so with_params (every sweep, fit and
    # gradient goes through it) refuses them naming what replaces them; the map's own
    # figures vary, and the NLP's parameters leave them out
    from olap.errors import VehicleError

    car = olap.load_vehicle(ROOT / "problems" / "vehicles" / "lmp3.toml")
    for name, why in (("powertrain.engine_efficiency", "engine_map"),
                      ("powertrain.fuel_energy_density", "vehicle.powertrain.fuel")):
        with pytest.raises(VehicleError, match=why):
            car.with_params({name: 0.5})
        assert name not in car.parameter_names()
    assert car.with_params({"powertrain.engine_map.indicated_efficiency": 0.4}) \
        .powertrain.engine_map.indicated_efficiency == 0.4
    plain = olap.load_vehicle(ROOT / "problems" / "vehicles" / "electric_prototype.toml")
    assert plain.with_params({"powertrain.drive_efficiency": 0.8}).powertrain \
        .drive_efficiency == 0.8
    out = tmp_path / "s.csv"
    with pytest.raises(VehicleError, match="has no effect"):
        olap.sweep(olap.Track.from_toml(ROOT / "tracks" / "estoril.toml", ds=20.0), car,
                   {"vehicle.powertrain.engine_efficiency": [0.25, 0.35]}, out=out)
    assert not out.exists()


# ---------------------------------------------------------------------- one battery model
MINTIME_PT = ROOT / "problems" / "mintime_berlin_powertrain.toml"
# mintime's cell resistance over temperature (r0 [ohm], r1 [ohm/K]) and a V_oc table over SOC:
# the chain's constant 700 V / 0.125 ohm stage and the state's model then differ
STATE_MODEL = ("vehicle.powertrain.battery.cell_resistance=[0.0013871, 7.5133e-6]",
               "vehicle.powertrain.battery.voltage_table={soc = [0.0, 0.5, 1.0], "
               "voltage = [600.0, 700.0, 760.0]}")


def test_battery_stage_of_a_constant_power_discharge_is_the_closed_form():
    """A constant terminal power P at a constant V_oc and R draws I = (V - sqrt(V^2 - 4 R P))
    / (2 R): the stage loses R I^2 and the store gives V I, and over t the SOC falls by I t / Q,
    so the energy drawn is V Q dSOC (round-off: the midpoint step is exact for a linear SOC,
    its fixed point converged to 1e-12)."""
    from olap.vehicle.battery_state import BatteryState
    from olap.vehicle.powertrain_states import PowertrainStates

    v, r, q, p, n = 700.0, 0.125, 58.0 * 3600.0, 150e3, 200
    states = PowertrainStates(battery=BatteryState(capacity=q, soc_start=0.9, voltage=v,
                                                   resistance=r))
    i = (v - math.sqrt(v * v - 4 * r * p)) / (2 * r)
    dt = np.full(n, 0.5)
    flows = {"terminal": np.full(n, p), "machine": np.zeros(n), "inverter": np.zeros(n)}
    loss, chemical = states.battery_stage(flows, dt)
    np.testing.assert_allclose(loss, r * i * i, rtol=1e-12)
    np.testing.assert_allclose(chemical, v * i, rtol=1e-12)
    soc = states.integrate(flows, dt)[0]["soc"]
    assert float(np.sum(chemical * dt)) == pytest.approx(v * q * (soc[0] - soc[-1]), rel=1e-12)


@pytest.mark.parametrize("overrides", [(), STATE_MODEL], ids=["file", "cells R(T), V_oc(SOC)"])
def test_the_balance_battery_is_the_soc_states_on_mintimes_car(catalogue_from_shared,
                                                               overrides):
    """mintime's car at Berlin (10 m: the balance's claim holds at any ds): the balance's
    battery loss is the SOC state's sum of R I^2 dt over the lap's own state channels, and the
    store energy is Q times the integral of V_oc over the SOC drawn (the midpoint rule is exact
    on each linear piece of the table; a segment across a knot errs by O(dSOC^2): 1e-9), with
    the file's constant battery and with per-cell R(T) and a V_oc table, where the chain's
    700 V / 0.125 ohm stage alone would differ."""
    from olap.lap.states import state_channels

    pb = Problem.from_toml(MINTIME_PT, ds=10.0,
                           overrides=("track.check_mesh=false",) + tuple(overrides))
    lap = solve_qss(pb.track, pb.vehicle)
    states = pb.vehicle.powertrain_states()
    e = energy(lap)
    ch = state_channels(lap)
    dt = np.diff(lap.t)
    heat = float(np.sum(np.asarray(ch["battery_heat_W"])[:-1] * dt))
    assert e.losses["battery"] == pytest.approx(heat, rel=1e-12)
    soc = np.asarray(ch["soc"])
    b = states.battery
    grid = np.linspace(soc[-1], soc[0], 20001)
    drawn = b.capacity * np.trapezoid(b.open_circuit(grid), grid)
    assert e.store == pytest.approx(drawn, rel=1e-9)
    assert abs(e.balance().residual) <= 1e-9 * e.store
    chain_loss = float(np.sum(pb.vehicle.powertrain.chain.loss_powers(
        e.powers["hub"], e.powers["brake"])["battery"] * dt))
    if overrides:  # the chain's simple stage is another model here: 20 % off
        assert abs(chain_loss - heat) > 0.1 * heat
    else:  # the file's constant V_oc and R: the same model
        assert chain_loss == pytest.approx(heat, rel=1e-9)


def test_a_battery_without_states_keeps_its_figures():
    """Cars without a battery state keep the chain's stage: their store energies bit for bit
    main's before the states' battery stage (commit 67c6830, QSS at Estoril 5 m). The LMP3's
    to 1e-15: its engine speed is since evaluated on numbers by scipy's cubic through the same
    points as CasADi's B-spline (olap.vehicle.operating_point.speed_spline_numeric), equal to
    round-off (the store 1 unit in the last place apart)."""
    tr = olap.Track.from_file(ROOT / "tracks" / "estoril.toml", ds=5.0)
    for name, store, rel in (("electric_prototype.toml", "18957782.109491296", 0.0),
                             ("lmp3.toml", "67110504.15111698", 1e-15),
                             ("mintime_car.toml", "18425457.564975046", 0.0)):  # 700 V, 0.125 ohm
        car = load_vehicle(ROOT / "problems" / "vehicles" / name)
        got = energy(solve_qss(tr, car), car).store
        if rel == 0.0:
            assert repr(got) == store, name
        else:
            assert got == pytest.approx(float(store), rel=rel, abs=0.0), name
