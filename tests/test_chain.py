"""The loss chain's stages (olap.vehicle.chain) against closed forms and hand-computed values.

Every reference is computed here from the stage's defining equation or from a textbook figure,
not from the code under test; tolerances are round-off unless a comment says otherwise."""
from __future__ import annotations

import math

import numpy as np
import pytest

from olap.errors import VehicleError
from olap.vehicle.chain import (Battery, ConstantEngine, Driveline, ElectricMachine, EngineMap,
                                Fuel, WillansEngine, slip_from_force, slip_loss)

RT = 1e-12  # round-off: each reference is a few floating-point operations


def test_fuel_mass_and_volume_from_heating_value_and_density():
    fuel = Fuel(lower_heating_value=43.2e6, density=745.0)
    # 1 L of it: 0.745 kg x 43.2 MJ/kg = 32.184 MJ
    assert fuel.energy_density == pytest.approx(32.184e6, rel=RT)
    assert fuel.litres(32.184e6) == pytest.approx(1.0, rel=RT)
    assert fuel.mass(43.2e6) == pytest.approx(1.0, rel=RT)
    # the seed paper's one figure, 9.6111 kWh/L, is a fuel of that energy per litre
    paper = Fuel.from_energy_density(9.6111)
    assert paper.litres(2 * 9.6111 * 3.6e6) == pytest.approx(2.0, rel=RT)
    with pytest.raises(VehicleError, match="lower_heating_value"):
        Fuel(lower_heating_value=0.0)


def test_driveline_per_gear():
    d = Driveline((0.95, 0.96, 0.97))
    p = np.array([1000.0, 1000.0, 1000.0, 1000.0])
    np.testing.assert_allclose(d.power_in(p, np.array([1, 2, 3, 9])),
                               [1000 / 0.95, 1000 / 0.96, 1000 / 0.97, 1000 / 0.97], rtol=RT)
    assert Driveline(0.9604).power_in(960.4) == pytest.approx(1000.0, rel=RT)
    with pytest.raises(VehicleError, match="driveline_efficiency"):
        Driveline((0.9, 1.2))


def test_constant_engine_is_the_papers_eq_14():
    # eq. 14: 5.62 kWh at the wheels / (0.3 x 0.9604) = 19.51 kWh
    wheel = 5.62 * 3.6e6
    fuel = ConstantEngine(0.3).fuel_power(Driveline(0.9604).power_in(wheel))
    assert fuel / 3.6e6 == pytest.approx(19.51, abs=0.005)  # the paper rounds to 0.01 kWh


def test_willans_friction_is_heywoods_correlation():
    eng = WillansEngine(displacement=2.0e-3, indicated_efficiency=0.4)
    # Heywood (1988) eq. 13.15 at 3000 rpm: 0.97 + 0.15 * 3 + 0.05 * 9 = 1.87 bar
    assert eng.friction_mep(3000.0) == pytest.approx(1.87e5, rel=RT)
    # four-stroke: W = fmep Vd per cycle, 3000 / 120 = 25 cycles/s -> 1.87e5 * 2e-3 * 25 W
    assert eng.friction_power(3000.0) == pytest.approx(9350.0, rel=RT)
    # the Willans line: fuel = (brake + friction) / eta_i while firing, nothing on fuel cut
    np.testing.assert_allclose(eng.fuel_power(np.array([0.0, 50e3]), 3000.0),
                               [0.0, (50e3 + 9350.0) / 0.4], rtol=RT)
    idle = WillansEngine(displacement=2.0e-3, indicated_efficiency=0.4, overrun="idle")
    assert idle.fuel_power(0.0, 3000.0) == pytest.approx(9350.0 / 0.4, rel=RT)


def test_willans_from_the_rated_brake_efficiency():
    # a 5.0 L engine of 313 kW at 6800 rpm with 30 % brake efficiency there
    eng = WillansEngine.from_brake_efficiency(5.026e-3, 0.30, 313.3e3, 6800.0)
    pf = (0.97 + 0.15 * 6.8 + 0.05 * 6.8 ** 2) * 1e5 * 5.026e-3 * 6800.0 / 120.0
    assert eng.indicated_efficiency == pytest.approx(0.30 * (313.3e3 + pf) / 313.3e3, rel=RT)
    # at the rated point the brake efficiency is the one given
    assert 313.3e3 / eng.fuel_power(313.3e3, 6800.0) == pytest.approx(0.30, rel=RT)
    # at part load the same speed costs the same friction: the efficiency falls (Willans)
    assert 100e3 / eng.fuel_power(100e3, 6800.0) < 0.2
    with pytest.raises(VehicleError, match="indicated efficiency"):
        WillansEngine.from_brake_efficiency(5.0e-3, 0.8, 100e3, 8000.0)


def test_engine_map_reproduces_a_plane_and_a_bsfc_table():
    rpm, torque = (1000.0, 3000.0, 7000.0), (50.0, 200.0, 400.0)
    eta = [[0.20 + 1e-5 * r + 2e-4 * t for t in torque] for r in rpm]  # a plane in (rpm, T)
    m = EngineMap(rpm=rpm, torque=torque, efficiency=tuple(map(tuple, eta)))
    r, t = 4321.0, 123.0
    brake = t * r * 2 * math.pi / 60
    assert m.fuel_power(brake, r) == pytest.approx(brake / (0.20 + 1e-5 * r + 2e-4 * t), rel=1e-12)
    assert m.fuel_power(0.0, r) == 0.0
    # 250 g/kWh of a 43.2 MJ/kg fuel: eta = 3.6e6 / (0.250 * 43.2e6) = 0.3333
    b = EngineMap.from_bsfc(rpm, torque, [[250.0] * 3] * 3, Fuel())
    assert b.brake_efficiency(2000.0, 100.0) == pytest.approx(3.6e6 / (0.25 * 43.2e6), rel=RT)
    with pytest.raises(VehicleError, match="shape"):
        EngineMap(rpm=rpm, torque=torque, efficiency=((0.3, 0.3),) * 3)


def test_electric_machine_mintimes_loss_fit():
    # per machine P_in = a P^2 + b P + c in kW; two machines share 100 kW
    a, b, c = -2.7510784764e-5, 1.046187222759, 1.001964003837
    m = ElectricMachine(loss=(a, b, c), machines=2)
    p = 50.0  # kW per machine
    assert m.power_in(100e3) == pytest.approx(2 * (a * p * p + b * p + c) * 1e3, rel=RT)
    # the generator: the same loss without the standing part c (the drive side counts it)
    assert m.power_regen(100e3) == pytest.approx(100e3 - 2 * (a * p * p + (b - 1) * p) * 1e3,
                                                  rel=RT)
    assert m.standing_loss == pytest.approx(2 * c * 1e3, rel=RT)
    # mintime's inverter fit after the machine's: P_inv = ai m^2 + bi m + ci, m the machine's
    ai, bi, ci = -7.07138661579e-4, 1.139958410466637, 1.004970807882952
    mi = ElectricMachine(loss=(a, b, c), machines=2, inverter=(ai, bi, ci))
    mk = a * p * p + b * p + c
    assert mi.power_in(100e3) == pytest.approx(2 * (ai * mk * mk + bi * mk + ci) * 1e3, rel=RT)
    e = ElectricMachine(efficiency=0.9)
    assert e.power_in(90.0) == pytest.approx(100.0, rel=RT)
    assert e.power_regen(100.0) == pytest.approx(90.0, rel=RT)


def test_battery_terminal_power_current_and_loss():
    bat = Battery(voltage=700.0, resistance=0.125)
    for current in (-300.0, 0.0, 1.0, 400.0):  # charge, rest, trickle, hard discharge
        pt = 700.0 * current - 0.125 * current ** 2  # terminal power of that current
        assert bat.current(pt) == pytest.approx(current, rel=1e-12, abs=1e-12)
        assert bat.chemical_power(pt) == pytest.approx(700.0 * current, rel=1e-12, abs=1e-9)
        assert bat.loss_power(pt) == pytest.approx(0.125 * current ** 2, rel=1e-12, abs=1e-12)
    assert bat.max_power == pytest.approx(700.0 ** 2 / 0.5, rel=RT)


def test_slip_from_force_inverts_the_magic_formula():
    b, c, e = 12.0, 1.65, 0.5
    kappa = np.linspace(0.0, 0.08, 17)  # below the peak (B kappa < ~1.3 here)
    x = b * kappa
    ratio = np.sin(c * np.arctan(x - e * (x - np.arctan(x))))
    np.testing.assert_allclose(slip_from_force(ratio, shape=(b, c, e)), kappa, rtol=1e-10,
                               atol=1e-14)
    # E = 0 has the closed form, and the linear tyre its own
    np.testing.assert_allclose(slip_from_force(np.sin(c * np.arctan(x)), shape=(b, c, 0.0)),
                               kappa, rtol=1e-12, atol=1e-15)
    assert slip_from_force(0.5, stiffness=20.0) == pytest.approx(0.025, rel=RT)
    assert slip_loss(3000.0, 50.0, 0.02) == pytest.approx(3000.0, rel=RT)


def test_chain_stages_evaluate_on_casadi():
    ca = pytest.importorskip("casadi")
    x = ca.SX.sym("x")
    bat = Battery(voltage=700.0, resistance=0.125)
    shape = (12.0, 1.65, 0.5)
    f = ca.Function("f", [x], [bat.current(10e3 * x), slip_from_force(x, shape=shape)])
    i, k = f(0.5)
    assert float(i) == pytest.approx(float(bat.current(5e3)), rel=RT)
    assert float(k) == pytest.approx(float(slip_from_force(0.5, shape=shape)), rel=RT)
