"""Energy at the wheels and from the store, seed paper eq. 1-2 and 14-15.

For every segment of a lap (path length L, constant acceleration a, v^2 linear in distance):

    F L = (m + m_f) a L                       inertia  (eq. 1, last term)
        + 1/2 rho cda mean(v^2) L             aero     (eq. 6a)
        + frr (m g cos(zeta) + F_L) L         rolling  (eq. 8c, Fz incl. downforce)
        + m g sin(zeta) L                     grade

*Traction* energy counts the segments with F > 0 (the paper's 73/25/2 % split is of this);
*net* energy counts all segments (on a closed lap its inertia term is ~0). Store energy:

* ``ice``: fuel = traction / (driveline_efficiency * engine_efficiency) (eq. 14-15), litres via
  ``fuel_energy_density`` [kWh/L];
* ``electric``: battery = traction / drive_efficiency - regen_efficiency * (braking energy,
  with the braking power capped at ``regen_power``);
* ``power``: traction / drive_efficiency.

All energies in J; the ``*_kwh`` properties convert at the edge.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .vehicle import G

KWH = 3.6e6  # J per kWh
TERMS = ("inertia", "aero", "rolling", "grade")


@dataclass(frozen=True)
class Energy:
    """Energy of one lap [J]; see the module docstring."""

    traction: float
    net: float
    braking: float
    regen: float
    store: float
    traction_split: dict
    net_split: dict
    store_kind: str
    fuel_litres: float | None = None

    @property
    def traction_kwh(self):
        return self.traction / KWH

    @property
    def net_kwh(self):
        return self.net / KWH

    @property
    def store_kwh(self):
        return self.store / KWH

    @property
    def regen_kwh(self):
        return self.regen / KWH

    def fractions(self, which="traction"):
        """Split as fractions of the total (traction or net)."""
        split = self.traction_split if which == "traction" else self.net_split
        total = sum(split.values())
        return {k: (v / total if total else 0.0) for k, v in split.items()}


def segment_terms(vehicle, v0, v1, length, grade):
    """Eq. 1 times the segment length for segments from speed v0 to v1 over ``length`` [m] at
    ``grade`` [rad]: a dict of the inertia, aero, rolling and grade work [J]. The resistance is
    the vehicle's own (``resistance_coeffs``: drag + rolling of weight and downforce + grade),
    so any vehicle model gives the same split; arithmetic only."""
    v2m = 0.5 * (v0 * v0 + v1 * v1)
    kd, c = vehicle.resistance_coeffs(grade)
    drag = 0.5 * vehicle.aero.rho * vehicle.aero.cda
    grade_force = vehicle.mass * G * np.sin(grade)
    return {
        "inertia": vehicle.mass_long * 0.5 * (v1 * v1 - v0 * v0),
        "aero": drag * v2m * length,
        "rolling": ((kd - drag) * v2m + (c - grade_force)) * length,
        "grade": grade_force * length,
    }


def store_energy(powertrain, traction_work, regen_work=0.0):
    """Energy drawn from the store for wheel traction work and regenerated braking work [J]:
    traction / tank_to_wheel - regen_efficiency * regen (eq. 14-15). Arithmetic only (the OCP's
    energy row uses it on CasADi expressions)."""
    out = traction_work / powertrain.tank_to_wheel
    if powertrain.kind == "electric":
        out = out - powertrain.regen_efficiency * regen_work
    return out


def lap_segments(lap):
    """(v0, v1, length, grade, dt) per segment of a lap; length from the lap's own times, so
    that it is the driven path length on a free line too."""
    v = np.asarray(lap.v, float)
    dt = np.diff(lap.t)
    length = dt * 0.5 * (v[:-1] + v[1:])
    grade = 0.5 * (lap.grade[:-1] + lap.grade[1:])
    return v[:-1], v[1:], length, grade, dt


def energy(lap, vehicle=None) -> Energy:
    """Energy of ``lap`` for ``vehicle`` (default: the lap's own vehicle); eq. 1-2, 14-15."""
    vehicle = vehicle or lap.vehicle
    v0, v1, length, grade, dt = lap_segments(lap)
    terms = segment_terms(vehicle, v0, v1, length, grade)
    work = sum(terms.values())  # F L per segment
    pos = work > 0
    traction = float(work[pos].sum())
    braking = float(-work[~pos].sum())
    t_split = {k: float(terms[k][pos].sum()) for k in TERMS}
    n_split = {k: float(terms[k].sum()) for k in TERMS}
    pt = vehicle.powertrain
    litres = None
    regen = 0.0
    regen_work = 0.0
    if pt.kind == "electric":
        with np.errstate(divide="ignore", invalid="ignore"):
            p_brake = np.where(dt > 0, np.maximum(-work, 0.0) / dt, 0.0)
        regen_work = float(np.sum(np.minimum(p_brake, pt.regen_power) * dt))
        regen = pt.regen_efficiency * regen_work
    store = float(store_energy(pt, traction, regen_work))
    kind = {"ice": "fuel", "electric": "battery"}.get(pt.kind, "wheel")
    if pt.kind == "ice":
        litres = store / KWH / pt.fuel_energy_density
    return Energy(traction=traction, net=float(work.sum()), braking=braking, regen=regen,
                  store=store, traction_split=t_split, net_split=n_split, store_kind=kind,
                  fuel_litres=litres)
