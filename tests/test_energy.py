"""Energy estimator (seed paper eq. 1-2, 14-15) on closed-form cases and real laps."""
from __future__ import annotations

import math

import numpy as np
import pytest

from olap import Track, Vehicle, energy, solve_qss
from olap.lap.energy import KWH, TERMS
from olap.vehicle.powertrain import Electric, PowerLimited, without_stages
from olap.problem import Problem
from olap.vehicle.tyre import Tyre
from olap.vehicle import G, Aero

from conftest import ROOT, requires_shared, shared_file


def paper(lap, car):
    """The seed paper's energy of ``lap``: constant efficiencies (the car's stages removed),
    no tyre losses (eq. 14-15)."""
    from dataclasses import replace

    return energy(lap, replace(car, powertrain=without_stages(car.powertrain)),
                  tyre_losses=False)


def _segment_work(lap, car):
    """Eq. 1 times the segment length, per segment, recomputed from the lap's node arrays:
    (m + m_f)/2 (v1^2 - v0^2) + [1/2 rho cda v2m + frr (m g cos + 1/2 rho cla v2m)
    + m g sin] L, v2m = mean of the nodes' v^2, L from the node spacing (centre line)."""
    v0, v1 = lap.v[:-1], lap.v[1:]
    L = np.diff(lap.s)
    zeta = 0.5 * (lap.grade[:-1] + lap.grade[1:])
    v2m = 0.5 * (v0 ** 2 + v1 ** 2)
    a = car.aero
    inertia = 0.5 * (car.mass + car.rotating_mass) * (v1 ** 2 - v0 ** 2)
    aero = 0.5 * a.rho * a.cda * v2m * L
    rolling = car.tyre.frr * (car.mass * G * np.cos(zeta) + 0.5 * a.rho * a.cla * v2m) * L
    grade = car.mass * G * np.sin(zeta) * L
    return {"inertia": inertia, "aero": aero, "rolling": rolling, "grade": grade}


# ---------------------------------------------------------------------- 5. constant speed
def test_constant_speed_circle_energy():
    eff = 0.85
    car = Vehicle(mass=1000.0, aero=Aero(cda=1.1, cla=3.3), tyre=Tyre(),
                  powertrain=PowerLimited(310000.0, drive_efficiency=eff))
    R = 60.0
    tr = Track.circle(R, ds=1.0)
    lap = solve_qss(tr, car)
    v = float(lap.v.mean())
    assert np.ptp(lap.v) < 1e-9 * v  # steady state: the speed is constant round the circle
    e = paper(lap, car)
    a = car.aero
    aero = 0.5 * a.rho * a.cda * v * v * tr.length
    rolling = car.tyre.frr * (car.mass * G + 0.5 * a.rho * a.cla * v * v) * tr.length
    # the only difference is the lap's path length = track length, round-off (4.4e-16
    # measured): 1e-12
    assert e.traction == pytest.approx(aero + rolling, rel=1e-12)
    assert abs(e.traction_split["inertia"]) < 1e-9 * e.traction  # no speed change at all
    assert e.traction_split["aero"] == pytest.approx(aero, rel=1e-12)
    assert e.traction_split["rolling"] == pytest.approx(rolling, rel=1e-12)
    assert e.traction_split["grade"] == 0.0
    # every segment needs (positive) drive: net = traction, nothing braked or recovered
    assert e.net == pytest.approx(e.traction, rel=1e-12)
    assert e.braking == pytest.approx(0.0, abs=1e-9 * e.traction) and e.regen == 0.0
    fr = e.fractions()
    assert sum(fr.values()) == pytest.approx(1.0, rel=1e-12)
    assert fr["aero"] == pytest.approx(aero / (aero + rolling), rel=1e-12)
    assert fr["rolling"] == pytest.approx(rolling / (aero + rolling), rel=1e-12)
    assert abs(fr["inertia"]) < 1e-9
    assert e.fractions("net") == pytest.approx(fr, rel=1e-9, abs=1e-12)
    # a 'power' store reports wheel energy through the drive efficiency
    assert e.store_kind == "wheel" and e.store == pytest.approx(e.traction / eff, rel=1e-12)
    assert e.fuel_litres is None
    assert e.traction_kwh == pytest.approx(e.traction / 3.6e6, rel=1e-15)


def test_full_power_sprint_energy_is_power_times_time():
    P = 200000.0
    # grip to spare from 35 m/s (P/v = 5.7 kN << 15 kN): full power the whole way
    car = Vehicle(mass=1000.0, aero=Aero(cda=0.8, cla=0.0), powertrain=PowerLimited(P))
    lap = solve_qss(Track.straight(1500.0, ds=1.0, start_speed=35.0), car)
    e = energy(lap, car)
    # F = P / v_rms per segment, L / dt = mean v: they differ by (dv / v)^2 / 8 ~ 1e-7 a
    # segment, 7.5e-7 over the sprint (measured); 3e-6 fails the power at the segment's
    # start speed (a first-order 1e-4 off) or a 1e-5 error in the work
    assert e.traction == pytest.approx(P * lap.time, rel=3e-6)
    assert e.braking == 0.0
    # and it splits into the kinetic energy gained plus the resistance work
    gained = 0.5 * car.mass * (lap.v[-1] ** 2 - lap.v[0] ** 2)
    assert e.traction_split["inertia"] == pytest.approx(gained, rel=1e-9)


# ---------------------------------------------------------------------- 6. real laps
def _check_identities(lap, car):
    e = paper(lap, car)
    work = _segment_work(lap, car)
    total = sum(work.values())
    pos = total > 0
    # the estimator is eq. 1 summed: agreement to round-off
    assert e.traction == pytest.approx(total[pos].sum(), rel=1e-9)
    assert e.braking == pytest.approx(-total[~pos].sum(), rel=1e-9)
    assert e.net == pytest.approx(total.sum(), rel=1e-9)
    for k in TERMS:
        assert e.traction_split[k] == pytest.approx(work[k][pos].sum(), rel=1e-9,
                                                    abs=1e-6 * e.traction)
    # the splits add up to their totals
    assert sum(e.traction_split.values()) == pytest.approx(e.traction, rel=1e-12)
    assert sum(e.net_split.values()) == pytest.approx(e.net, rel=1e-12)
    assert e.net == pytest.approx(e.traction - e.braking, rel=1e-12)
    # the lap's own drive-force channel integrates to the traction energy
    assert np.sum(lap.drive[:-1] * np.diff(lap.s)) == pytest.approx(e.traction, rel=1e-9)
    assert np.sum(lap.brake[:-1] * np.diff(lap.s)) == pytest.approx(e.braking, rel=1e-9)
    return e


def test_energy_identities_lmp3_estoril(estoril_lap, lmp3, estoril):
    lap = estoril_lap
    e = _check_identities(lap, lmp3)
    # Closed lap: the net inertia term is (m + m_f)/2 (v_N^2 - v_0^2) summed as a telescoping
    # series, and v_N = v_0, so it vanishes up to round-off (the spec's 1 % is far looser; any
    # value of that size would mean the lap does not close in speed).
    assert abs(e.net_split["inertia"]) < 1e-9 * e.traction
    # likewise the grade term is m g (height gained) up to sin(arctan(dz/ds)) ~ dz/ds, so on a
    # closed lap it is ~0: below 1 % of m g sum|dz| (total climb ~ 80 m here)
    climb = np.sum(np.abs(np.diff(estoril.z)))
    assert abs(e.net_split["grade"]) < 0.01 * lmp3.mass * G * climb
    # ICE: fuel = wheel energy / (driveline x engine efficiency) (eq. 14-15); litres via kWh/L
    pt = lmp3.powertrain
    assert e.store_kind == "fuel"
    assert e.store == pytest.approx(e.traction / (0.9604 * 0.30), rel=1e-12)
    assert e.store == pytest.approx(e.traction / (pt.driveline_efficiency
                                                  * pt.engine_efficiency), rel=1e-12)
    assert e.fuel_litres == pytest.approx(e.store / KWH / 9.6111, rel=1e-12)
    assert e.regen == 0.0
    # the paper's ordering of the traction split on this lap: inertia > aero > rolling > grade
    fr = e.fractions()
    assert fr["inertia"] > fr["aero"] > fr["rolling"] > abs(fr["grade"])
    # plausible: a few kWh at the wheels, ~2 L of fuel per lap (paper: 19-23 kWh of fuel)
    assert 3.0 < e.traction_kwh < 8.0 and 1.0 < e.fuel_litres < 3.0


def _regen_ref(lap, car):
    """regen_efficiency * sum over braking segments of min(braking power, regen_power) dt."""
    work = sum(_segment_work(lap, car).values())
    dt = np.diff(lap.t)
    p = np.maximum(-work, 0.0) / dt
    pt = car.powertrain
    return pt.regen_efficiency * np.sum(np.minimum(p, pt.regen_power) * dt)


@pytest.mark.parametrize("regen_power", [None, 1e9, 50000.0])
def test_electric_battery_energy(regen_power, electric_car):
    problem = Problem.from_toml(ROOT / "problems" / "electric_estoril.toml")
    car = electric_car
    if regen_power is not None:
        car = car.with_params({"powertrain.regen_power": regen_power})
    lap = solve_qss(problem.track, car)
    assert lap.success
    e = _check_identities(lap, car)
    pt = car.powertrain
    assert isinstance(pt, Electric) and e.store_kind == "battery"
    assert e.regen == pytest.approx(_regen_ref(lap, car), rel=1e-9)
    # battery = traction / eta_drive - regen
    assert e.store == pytest.approx(e.traction / pt.drive_efficiency - e.regen, rel=1e-12)
    assert 0.0 < e.regen <= pt.regen_efficiency * e.braking * (1 + 1e-12)
    if regen_power == 1e9:  # no cap: all braking energy goes through the regen efficiency
        assert e.regen == pytest.approx(pt.regen_efficiency * e.braking, rel=1e-12)
    if regen_power == 50000.0:  # capped: at most regen_power x braking time
        t_brake = np.sum(np.diff(lap.t)[lap.brake[:-1] > 0])
        assert e.regen <= pt.regen_efficiency * 50000.0 * t_brake * (1 + 1e-9)
        assert e.regen < 0.5 * pt.regen_efficiency * e.braking


@requires_shared
def test_energy_identities_spa(lmp3):
    tr = Track.from_csv(shared_file("tracks/Spa.csv"), ds=5.0)
    lap = solve_qss(tr, lmp3)
    e = _check_identities(lap, lmp3)
    assert abs(e.net_split["inertia"]) < 1e-9 * e.traction
    # the racetrack-database file has no z_m column: a flat track, no grade work at all
    assert np.all(tr.grade == 0.0) and e.traction_split["grade"] == 0.0
    assert math.isfinite(e.fuel_litres) and e.fuel_litres > 0
