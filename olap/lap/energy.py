"""Energy at the wheels and from the store, seed paper eq. 1-2 and 14-15.

For every segment of a lap (path length L, constant acceleration a, v^2 linear in distance):

    F L = (m + m_f) a L                       inertia  (eq. 1, last term)
        + 1/2 rho cda mean(v^2) L             aero     (eq. 6a)
        + frr (m g cos(zeta) + F_L) L         rolling  (eq. 8c, Fz incl. downforce)
        + m g sin(zeta) L                     grade
        + F_tyre L                            tyre     (a dynamic car's cornering drag)

The tyre term is the drag of the tyres' slip in corners (the lateral forces' component
against the path, the steered wheels' turned drive): only a lap of the dynamic car has it
(its channel ``tyre_drag_N``, from its OCP); the quasi-static models drive without it. A
dynamic car may also brake while it drives (yaw control): its traction and braking energy are
then its own drive and brake forces' work (fd L, fb L), and its traction split adds
``brakes``, the brakes' work on the segments where it drives.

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

from ..model import VehicleModel
from ..vehicle import G

KWH = 3.6e6  # J per kWh
TERMS = ("inertia", "aero", "rolling", "grade")  # every lap's; a dynamic car's adds "tyre"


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


def _dynamic_terms(lap, terms, drag, length):
    """A dynamic car's segments: eq. 1's terms plus ``tyre`` (its tyres' cornering drag times
    L), and its drive and brake work from its own forces fd L, fb L (channels fd_N, fb_N): it
    may brake while it drives (its yaw control), which a net force cannot show. A segment with
    fd > fb is a traction segment; the traction split adds ``brakes``, the drive work the
    brakes take, min(fd, fb) L over all segments, so that it sums to the drive work. Returns
    (terms, traction split, drive work, brake work), the work per segment [J]."""
    fd = np.asarray(lap.channels["fd_N"], float)[:-1]
    fb = np.asarray(lap.channels["fb_N"], float)[:-1]
    terms = dict(terms, tyre=np.asarray(drag, float)[:-1] * length)
    pos = fd > fb
    t_split = {k: float(terms[k][pos].sum()) for k in terms}
    t_split["brakes"] = float(np.sum(np.minimum(fd, fb) * length))
    return terms, t_split, fd * length, fb * length


def energy(lap, vehicle: VehicleModel | None = None) -> Energy:
    """Energy of ``lap`` for ``vehicle`` (default: the lap's own vehicle); eq. 1-2, 14-15."""
    vehicle = vehicle or lap.vehicle
    v0, v1, length, grade, dt = lap_segments(lap)
    terms = segment_terms(vehicle, v0, v1, length, grade)
    drag = (getattr(lap, "channels", None) or {}).get("tyre_drag_N")
    if drag is None:
        work = sum(terms.values())  # F L per segment
        pos = work > 0
        drive, brake = np.maximum(work, 0.0), np.maximum(-work, 0.0)
        t_split = {k: float(terms[k][pos].sum()) for k in TERMS}
    else:  # a dynamic car's lap: its tyres' drag, and its own drive and brake forces
        terms, t_split, drive, brake = _dynamic_terms(lap, terms, drag, length)
        work = sum(terms.values())
    traction = float(drive.sum())
    braking = float(brake.sum())
    n_split = {k: float(terms[k].sum()) for k in terms}
    pt = vehicle.powertrain
    litres = None
    regen = 0.0
    regen_work = 0.0
    if pt.kind == "electric":
        with np.errstate(divide="ignore", invalid="ignore"):
            p_brake = np.where(dt > 0, brake / dt, 0.0)
        regen_work = float(np.sum(np.minimum(p_brake, pt.regen_power) * dt))
        regen = pt.regen_efficiency * regen_work
    store = float(store_energy(pt, traction, regen_work))
    kind = {"ice": "fuel", "electric": "battery"}.get(pt.kind, "wheel")
    if pt.kind == "ice":
        litres = store / KWH / pt.fuel_energy_density
    return Energy(traction=traction, net=float(work.sum()), braking=braking, regen=regen,
                  store=store, traction_split=t_split, net_split=n_split, store_kind=kind,
                  fuel_litres=litres)
