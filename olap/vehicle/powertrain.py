"""Powertrains: the drive-force envelope at the wheels, seed paper eq. 5 and 8b.

Three kinds, all frozen dataclasses with the same interface:

* ``drive_force(v)``: largest tractive force at the wheels at full throttle [N], numpy.
* ``drive_constraints(v, f)``: expressions that are <= 0 when a wheel force ``f`` [N] is within
  the envelope at speed ``v`` [m/s]; smooth, for the optimal-control problem (CasADi or numpy).
* ``gear(v)``, ``engine_rpm(v)``: the operating point (recovered after a solve for ICE).
* ``max_speed``: the speed beyond which no drive force exists (rev limiter in top gear) [m/s].
* ``chain``: the loss chain from the store to the hubs (``olap.vehicle.chain.LossChain``) for
  the energy post-processing (``olap.lap.energy``) and the OCP's energy row; built from the
  powertrain's own stages where it has them (an ICE's ``engine_map`` and ``fuel``, an electric
  car's ``machine`` and ``battery``), else from its constant efficiencies, which reproduce the
  seed paper's eq. 14-15 exactly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..util.numeric import is_number
from ..errors import VehicleError
from .chain import ConstantEngine, Driveline, ElectricMachine, Fuel, LossChain

RPM = 2.0 * math.pi / 60.0  # rad/s per rpm


def _positive(obj, key, where="vehicle.powertrain", allow_zero=False):
    val = getattr(obj, key)
    if is_number(val) and not (math.isfinite(val) and (val >= 0 if allow_zero else val > 0)):
        raise VehicleError(f"{where}.{key} = {val!r}: must be a finite number "
                           f"{'>= 0' if allow_zero else '> 0'}")


def _fraction(obj, key, where="vehicle.powertrain"):
    val = getattr(obj, key)
    if is_number(val) and not (0 < val <= 1):
        raise VehicleError(f"{where}.{key} = {val!r}: must be an efficiency in (0, 1]")


@dataclass(frozen=True)
class PowerLimited:
    """Constant power at the wheels, F = P / v (eq. 8b). ``drive_efficiency`` maps wheel energy
    to store energy (1.0: report wheel energy)."""

    max_power: float = 310000.0
    drive_efficiency: float = 1.0
    kind = "power"
    states = None  # no powertrain states (``Electric.states``)
    controls = ()  # no OCP controls of its own (``olap.vehicle.hybrid.Hybrid.controls``)
    qss_deploys = False  # no deployment for a QSS lap to choose (``olap.qss.deployment``)

    def split_rows(self, st, vm) -> tuple:
        """(rows, channels) of its own in an OCP segment: none (``Hybrid.split_rows``)."""
        return [], {}

    def failure_hint(self):
        """Why an OCP may have failed by the powertrain's rules (``Hybrid.failure_hint``):
        None."""
        return None

    def __post_init__(self):
        _positive(self, "max_power")
        _fraction(self, "drive_efficiency")

    @property
    def max_speed(self) -> float:
        return math.inf

    def drive_force(self, v):
        v = np.asarray(v, dtype=float)
        return self.max_power / np.maximum(v, 1e-3)

    def drive_constraints(self, v, f):
        """f v <= P, written as (f v - P)/P <= 0."""
        return [(f * v - self.max_power) / self.max_power]

    def gear(self, v):
        return np.zeros(np.shape(v), dtype=int)

    def engine_rpm(self, v):
        return np.full(np.shape(v), np.nan)

    def operating_point(self, v):
        """(gear, engine or motor rpm) at speed v."""
        return self.gear(v), self.engine_rpm(v)

    @property
    def tank_to_wheel(self):
        return self.drive_efficiency

    @property
    def chain(self) -> LossChain:
        """Wheel energy through ``drive_efficiency`` (store "wheel")."""
        return LossChain(driveline=Driveline(self.drive_efficiency))


@dataclass(frozen=True)
class Electric:
    """Electric motor with one fixed reduction: F = min(T_max G / r_w, P_max / v), no drive
    force above ``max_rpm`` (if given). Regeneration recovers up to ``regen_power`` at the wheels
    with ``regen_efficiency``; ``drive_efficiency`` is battery-to-wheel."""

    max_power: float = 250000.0
    max_torque: float = 400.0
    gear_ratio: float = 9.0
    wheel_radius: float = 0.33
    drive_efficiency: float = 0.9
    regen_power: float = 250000.0
    regen_efficiency: float = 0.8
    max_rpm: float = math.inf
    machine: ElectricMachine | None = None  # None: drive_efficiency, regen_efficiency
    battery: object | None = None  # olap.vehicle.chain.Battery; None: no battery loss
    driveline_efficiency: float = 1.0  # the reduction's, with a machine of its own
    # the battery's state of charge and the temperatures as states
    # (olap.vehicle.powertrain_states.PowertrainStates); None: none, the lap as before
    states: object | None = None
    kind = "electric"
    controls = ()
    qss_deploys = False
    split_rows = PowerLimited.split_rows
    failure_hint = PowerLimited.failure_hint

    def __post_init__(self):
        for key in ("max_power", "max_torque", "gear_ratio", "wheel_radius"):
            _positive(self, key)
        _positive(self, "regen_power", allow_zero=True)
        _fraction(self, "drive_efficiency")
        _fraction(self, "regen_efficiency")
        if is_number(self.max_rpm) and not self.max_rpm > 0:
            raise VehicleError(f"vehicle.powertrain.max_rpm = {self.max_rpm!r}: must be > 0")

    @property
    def max_force(self):
        return self.max_torque * self.gear_ratio / self.wheel_radius

    @property
    def max_speed(self) -> float:
        return self.max_rpm * RPM * self.wheel_radius / self.gear_ratio

    def drive_force(self, v):
        v = np.asarray(v, dtype=float)
        f = np.minimum(self.max_force, self.max_power / np.maximum(v, 1e-3))
        return np.where(v <= self.max_speed, f, 0.0)

    def drive_constraints(self, v, f):
        return [(f - self.max_force) / self.max_force,
                (f * v - self.max_power) / self.max_power]

    def gear(self, v):
        return np.ones(np.shape(v), dtype=int)

    def engine_rpm(self, v):
        return np.asarray(v) * self.gear_ratio / self.wheel_radius / RPM

    def operating_point(self, v):
        """(gear, motor rpm) at speed v."""
        return self.gear(v), self.engine_rpm(v)

    @property
    def tank_to_wheel(self):
        return self.drive_efficiency

    @property
    def electric_chain(self) -> LossChain:
        """The chain the battery's states see: the whole ``chain``."""
        return self.chain

    def electric_hub_power(self, p_hub, v):
        """The machine's share [W] of the hub power ``p_hub``: all of it."""
        return p_hub

    def electric_drive(self, st):
        """The machine's drive force [N] of an OCP segment ``st``: its fd."""
        return st.fd

    @property
    def chain(self) -> LossChain:
        """The reduction, the machine (``machine``, else one with ``drive_efficiency`` battery
        to wheel and ``regen_efficiency`` back) and the ``battery``."""
        machine = self.machine or ElectricMachine(efficiency=self.drive_efficiency,
                                                  regen_efficiency=self.regen_efficiency)
        return LossChain(driveline=Driveline(self.driveline_efficiency), machine=machine,
                         battery=self.battery, regen_power=self.regen_power)


@dataclass(frozen=True)
class ICE:
    """Combustion engine with a torque curve, gearbox and final drive (eq. 5).

    Engine speed in gear j: omega_j = gr_j * final_drive * v / r_w (5a); wheel force
    F_j = torque_factor * T(omega_j) * gr_j * final_drive * driveline_efficiency / r_w, i.e.
    P_j / v (5c-5d); the engaged gear is the one giving the most power at road speed v. Below the
    first rpm of the table the torque is held (clutch slip at launch); above ``rpm_limit`` a gear
    is not available. Fuel energy = wheel energy / (driveline_efficiency * engine_efficiency)
    (paper eq. 14-15); litres = kWh / fuel_energy_density.
    """

    rpm: tuple = ()
    torque: tuple = ()
    gear_ratios: tuple = ()
    final_drive: float = 3.0
    wheel_radius: float = 0.33
    rpm_limit: float = 8000.0
    driveline_efficiency: float = 0.9604
    engine_efficiency: float = 0.3
    fuel_energy_density: float = 9.6111  # kWh per litre (paper ref. [9])
    torque_factor: float = 1.0
    engine_map: object | None = None  # olap.vehicle.chain engine; None: engine_efficiency
    fuel: Fuel | None = None  # None: fuel_energy_density kWh/L at gasoline's density; given,
    #                           it sets fuel_energy_density to its own
    kind = "ice"
    states = None  # no powertrain states (``Electric.states``)
    controls = ()
    qss_deploys = False
    split_rows = PowerLimited.split_rows
    failure_hint = PowerLimited.failure_hint

    def __post_init__(self):
        w = "vehicle.powertrain"
        object.__setattr__(self, "rpm", tuple(float(x) for x in self.rpm))
        object.__setattr__(self, "torque", tuple(float(x) for x in self.torque))
        object.__setattr__(self, "gear_ratios", tuple(float(x) for x in self.gear_ratios))
        if len(self.rpm) < 2:
            raise VehicleError(f"{w}.rpm: need at least 2 points of the torque curve")
        if len(self.rpm) != len(self.torque):
            raise VehicleError(f"{w}.torque: {len(self.torque)} values for {len(self.rpm)} "
                               f"rpm points; the two arrays must have the same length")
        if any(not math.isfinite(x) for x in self.rpm + self.torque):
            raise VehicleError(f"{w}.rpm/torque: values must be finite numbers")
        if any(b <= a for a, b in zip(self.rpm, self.rpm[1:])):
            raise VehicleError(f"{w}.rpm: must be strictly increasing, got {list(self.rpm)}")
        if any(t < 0 for t in self.torque) or max(self.torque) <= 0:
            raise VehicleError(f"{w}.torque: must be >= 0 with a positive maximum")
        if not self.gear_ratios:
            raise VehicleError(f"{w}.gear_ratios: need at least one gear")
        if any(not (math.isfinite(g) and g > 0) for g in self.gear_ratios):
            raise VehicleError(f"{w}.gear_ratios: must be positive numbers")
        if any(b >= a for a, b in zip(self.gear_ratios, self.gear_ratios[1:])):
            raise VehicleError(f"{w}.gear_ratios: must be strictly descending (1st gear first), "
                               f"got {list(self.gear_ratios)}")
        for key in ("final_drive", "wheel_radius", "rpm_limit", "fuel_energy_density",
                    "torque_factor"):
            _positive(self, key)
        _fraction(self, "driveline_efficiency")
        _fraction(self, "engine_efficiency")
        if self.fuel is not None:  # one energy density: the fuel's (litres everywhere)
            object.__setattr__(self, "fuel_energy_density", self.fuel.energy_density / 3.6e6)
        if is_number(self.rpm_limit) and self.rpm_limit <= self.rpm[0]:
            raise VehicleError(f"{w}.rpm_limit = {self.rpm_limit}: must exceed the first rpm "
                               f"of the torque curve ({self.rpm[0]})")

    @property
    def max_speed(self) -> float:
        return self.rpm_limit * RPM * self.wheel_radius / (self.gear_ratios[-1] * self.final_drive)

    def _gear_forces(self, v):
        """Wheel force in every gear, shape (n_gears, *v.shape); 0 where over the rev limit."""
        v = np.asarray(v, dtype=float)
        gr = np.asarray(self.gear_ratios).reshape((-1,) + (1,) * v.ndim)
        rpm = gr * self.final_drive * v / self.wheel_radius / RPM
        tq = np.interp(rpm, self.rpm, self.torque)  # held flat below the first point
        f = (self.torque_factor * tq * gr * self.final_drive * self.driveline_efficiency
             / self.wheel_radius)
        # (1 + 1e-12: at max_speed itself the top gear's rpm may round to just over the limit)
        return np.where(rpm <= self.rpm_limit * (1 + 1e-12), f, 0.0), rpm

    def drive_force(self, v):
        """max_j P_j / v: the force of the gear with the most power at speed v (eq. 5d)."""
        return self._gear_forces(v)[0].max(axis=0)

    def gear(self, v):
        """Engaged gear (1-based) at speed v: the one with the most power (eq. 5)."""
        return self._gear_forces(v)[0].argmax(axis=0) + 1

    def engine_rpm(self, v):
        return self.operating_point(v)[1]

    def operating_point(self, v):
        """(gear, engine rpm) at speed v: the gear with the most power (eq. 5)."""
        f, rpm = self._gear_forces(v)
        best = f.argmax(axis=0)
        return best + 1, np.take_along_axis(rpm, best[None], axis=0)[0]

    def _envelope_spline(self):
        """Cubic B-spline through the nominal (torque_factor = 1) envelope, for CasADi."""
        return _ice_envelope_spline(self.rpm, self.torque, self.gear_ratios, self.final_drive,
                                    self.wheel_radius, self.rpm_limit, self.driveline_efficiency)

    def drive_constraints(self, v, f):
        """f <= torque_factor * envelope(v); the envelope is a smooth cubic B-spline through the
        max-over-gears force, lifted to bound it from above (by < 0.1 % of the peak force on the
        bundled engine); the gear is recovered after the solve."""
        spline, scale, lift = self._envelope_spline()
        return [f / scale - self.torque_factor * (spline(v) + lift)]

    @property
    def tank_to_wheel(self):
        return self.driveline_efficiency * self.engine_efficiency

    @property
    def chain(self) -> LossChain:
        """The gearbox and final drive (``driveline_efficiency``), the engine (``engine_map``,
        else ``engine_efficiency`` at every point) and the ``fuel`` (else
        ``fuel_energy_density``)."""
        engine = self.engine_map or ConstantEngine(self.engine_efficiency)
        fuel = self.fuel or Fuel.from_energy_density(self.fuel_energy_density)
        return LossChain(driveline=Driveline(self.driveline_efficiency), engine=engine,
                         fuel=fuel)


# Width [m/s] of the ramp that replaces each step of the ICE envelope (an upshift at the rev
# limiter drops the force at once) before it is fitted by a spline: a cubic B-spline through a
# step rings by a good part of its height (Gibbs), and the lift that makes it an upper bound
# would then let the OCP drive far above the engine everywhere. 3 m/s is 0.3-0.6 s of full
# acceleration: the OCP gains ~0.06 % of lap time on the LMP3 against a 1 m/s ramp and IPOPT
# needs a third fewer iterations on its free line (51 -> 33 at 5 m).
ENVELOPE_RAMP = 3.0
ENVELOPE_GRID = 601  # 0.15 m/s apart on the LMP3, 20 points a ramp (1201: +0.2 s a process)
ENVELOPE_ITERATIONS = 30
ENVELOPE_MARGIN = 1e-5


@lru_cache(maxsize=32)
def _ice_envelope_spline(rpm, torque, gear_ratios, final_drive, wheel_radius, rpm_limit, eff):
    """(spline, scale, lift): a CasADi cubic B-spline through the max-over-gears wheel force at
    torque_factor = 1, normalised by its maximum ``scale`` [N]; spline + lift >= the exact
    envelope. The envelope is first made continuous from above (``upper_ramped``: a step at a
    rev limiter becomes a ramp ``ENVELOPE_RAMP`` wide after it), and where the spline still
    dips below it (ringing at kinks) its data are raised locally and it is refitted, so it
    hugs the envelope: the OCP's drive force exceeds the engine's by a few newtons, and by more
    only on those ramps. Cached per powertrain shape."""
    import casadi

    nominal_ice = ICE(rpm=rpm, torque=torque, gear_ratios=gear_ratios, final_drive=final_drive,
                      wheel_radius=wheel_radius, rpm_limit=rpm_limit, driveline_efficiency=eff)
    vmax = nominal_ice.max_speed
    grid = np.linspace(0.0, vmax * 1.2, ENVELOPE_GRID)
    # held beyond the rev limit (the OCP bounds the speed by it): no step for the spline to ring at
    # (1 - 1e-12: at vmax itself the rpm may round to just over the limit, and the force to 0)
    nominal = upper_ramped(nominal_ice, np.minimum(grid, vmax * (1 - 1e-12)), ENVELOPE_RAMP)
    scale = float(nominal.max())
    dense = np.linspace(0.0, vmax * (1 - 1e-12), 16001)
    target = nominal_ice.drive_force(dense) / scale
    # fit, then raise the data where the spline dips below the exact envelope (it rings at the
    # kinks) by the dip nearby, and refit: a local lift, so the bound stays tight elsewhere
    data = nominal / scale
    for _ in range(ENVELOPE_ITERATIONS):
        spline = casadi.interpolant("ice_envelope", "bspline", [grid], data)
        short = target - np.asarray(spline(dense)).ravel()
        if short.max() <= 0.0:
            break
        cell = np.clip(np.searchsorted(grid, dense) - 1, 0, len(grid) - 2)
        bump = np.zeros(len(grid))
        np.maximum.at(bump, cell, np.maximum(short, 0.0))
        np.maximum.at(bump, cell + 1, np.maximum(short, 0.0))
        data = data + 1.5 * bump
    # whatever dip is left, a global lift covers: spline + lift bounds the exact envelope from
    # above, so a QSS lap (on the exact envelope) is feasible for the OCP
    # (plus ENVELOPE_MARGIN of the peak: between the check points the spline may dip a little)
    return spline, scale, float(max(short.max(), 0.0)) + ENVELOPE_MARGIN


def upper_ramped(ice, v, width):
    """The ICE's exact envelope at speeds v, made continuous from above: where a gear runs into
    the rev limiter while it is the best gear, the force drops at once to the next gear's; here
    it falls linearly over the next ``width`` m/s instead (max of the exact envelope and that
    ramp). Equal to the exact envelope everywhere else."""
    v = np.asarray(v, float)
    f = ice.drive_force(v)
    for g in ice.gear_ratios[:-1]:
        vj = ice.rpm_limit * RPM * ice.wheel_radius / (g * ice.final_drive)
        before = float(ice.drive_force(vj * (1 - 1e-12)))
        end = float(ice.drive_force(vj + width))
        if before <= float(ice.drive_force(vj * (1 + 1e-12))):
            continue  # no step: the next gear takes over before the limiter
        on = (v > vj) & (v < vj + width)
        ramp = before + (end - before) * (v[on] - vj) / width
        f[on] = np.maximum(f[on], ramp)
    return f


POWERTRAINS = {"power": PowerLimited, "ice": ICE, "electric": Electric}


# ---------------------------------------------------------------------- the OCP's view
# The powertrain part of every vehicle model's OCP interface (``parameter_names``,
# ``structure_key``): which of its numbers are NLP parameters (re-solved and differentiated
# without a rebuild); every other number is a constant of the built NLP.
OCP_PARAMETERS = {
    "power": ("max_power", "drive_efficiency"),
    "electric": ("max_power", "max_torque", "drive_efficiency", "regen_power",
                 "regen_efficiency"),
    "ice": ("torque_factor", "engine_efficiency"),
    "hybrid": ("torque_factor", "engine_efficiency"),  # olap.vehicle.hybrid
}
POWER_PARAMETER = {"power": "powertrain.max_power", "electric": "powertrain.max_power",
                   "ice": "powertrain.torque_factor", "hybrid": "powertrain.torque_factor"}  # "power" in gradients and sweeps


def parameter_names(powertrain) -> tuple:
    """The powertrain's NLP parameters as dotted vehicle parameters (``powertrain.max_power``),
    but those a stage of its chain replaces (``superseded``)."""
    gone = superseded(powertrain)
    return tuple(f"powertrain.{n}" for n in OCP_PARAMETERS[powertrain.kind] if n not in gone)


def superseded(powertrain) -> dict:
    """{field: why} of the powertrain's numbers that a stage of its own chain replaces, so that
    changing them would change nothing (``VehicleBase.with_params`` refuses them): an ICE's
    ``engine_efficiency`` where it has an ``engine_map``, its ``fuel_energy_density`` where it
    has a ``fuel`` (which sets it)."""
    out = {}
    if powertrain.kind in ("ice", "hybrid"):
        if powertrain.engine_map is not None:
            out["engine_efficiency"] = ("its engine is its [vehicle.powertrain.engine_map]: vary "
                                        "that map's own figures (e.g. powertrain.engine_map."
                                        "indicated_efficiency of a Willans line)")
        if powertrain.fuel is not None:
            out["fuel_energy_density"] = ("its fuel is its [vehicle.powertrain.fuel], whose "
                                          "heating value and density set it")
    return out


def structure_key(powertrain) -> tuple:
    """What a built NLP bakes in of the powertrain: its kind and every field that is not an NLP
    parameter (an ICE's curves and gearing, an electric motor's reduction and wheel radius)."""
    from dataclasses import fields

    params = OCP_PARAMETERS[powertrain.kind]
    return (powertrain.kind,) + tuple((f.name, getattr(powertrain, f.name))
                                      for f in fields(powertrain) if f.name not in params)


def without_stages(powertrain):
    """``powertrain`` with its chain's own stages removed (an ICE's engine_map and fuel, an
    electric car's machine and battery): its constant efficiencies at every point, the seed
    paper's eq. 14-15 (an ICE that had a fuel gets the paper's 9.6111 kWh/L back: the fuel had
    set its fuel_energy_density)."""
    from dataclasses import replace

    keys = {"ice": ("engine_map", "fuel"), "electric": ("machine", "battery", "states"),
            "hybrid": ("engine_map", "fuel")}  # (a hybrid keeps its machine: its SOC rules)
    out = {k: None for k in keys.get(powertrain.kind, ())}
    if powertrain.kind in ("ice", "hybrid") and powertrain.fuel is not None:  # its density was the fuel's
        out["fuel_energy_density"] = ICE.fuel_energy_density  # the paper's 9.6111 kWh/L
    return replace(powertrain, **out)
