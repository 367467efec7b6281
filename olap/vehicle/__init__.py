"""The point-mass vehicle and the limits the solvers ask it for.

The solvers (``olap.qss``, ``olap.ocp``) never use the point-mass formulas directly; they ask a
vehicle for:

* ``tyre_limits(v)`` -> (Fx_max, Fy_max): pure longitudinal and pure lateral tyre force at speed
  v [N] (eq. 3, 4 with the load Fz = m g + F_L of eq. 8a, 10b);
* ``friction_usage(v, fx, fy)``: the friction ellipse (Fx/Fx_max)^2 + (Fy/Fy_max)^2, <= 1 inside
  (eq. 13);
* ``drive_force(v)`` and ``drive_constraints(v, f)``: the powertrain envelope (eq. 5, 8b);
* ``resistance(v, grade)`` = kd v^2 + c(grade): drag, rolling resistance frr Fz, grade (eq. 1, 6,
  8c);
* ``apex_speed(kappa)``: the pure-lateral speed limit (eq. 9-10, solved in closed form);
* the OCP's rows, bounds, guess and NLP structure (``structure_key``, ``ocp_path_rows``, ...):
  ``olap.vehicle.point_mass_rows``, a mixin of ``Vehicle``.

Every formula uses arithmetic operators only, so it evaluates on floats, numpy arrays and CasADi
expressions; ``with_params`` swaps numbers for CasADi symbols so the OCP can re-solve (and
differentiate) without rebuilding. A two-track model implements the same methods.
"""
from __future__ import annotations

import importlib
import math
import os
from dataclasses import dataclass, field, fields, replace
from functools import cached_property

import numpy as np

from ..util import fileio
from ..util.numeric import is_number
from ..errors import VehicleError, check_keys, did_you_mean
from .point_mass_rows import PointMassRows
from .powertrain import POWERTRAINS, PowerLimited
from .tyre import Tyre

G = 9.81  # m/s^2, as in the seed paper (fz0 = 1000 kg * 9.81 / 4 = 2452.5 N)


def check_numbers(obj, where: str, rules) -> None:
    """Raise VehicleError for the first numeric field of ``obj`` that is not finite or breaks
    its rule; rules: (key, what is allowed, predicate). Symbolic (CasADi) values are skipped."""
    for key, rule, ok in rules:
        val = getattr(obj, key)
        if is_number(val) and not (math.isfinite(val) and ok(val)):
            raise VehicleError(f"{where}.{key} = {val!r}: must be {rule}")


MASS_RULES = (("mass", "a finite number > 0", lambda x: x > 0),
              ("rotating_mass", "a finite number >= 0", lambda x: x >= 0),
              ("width", "a finite number >= 0", lambda x: x >= 0))


@dataclass(frozen=True)
class Aero:
    """Constant aerodynamic coefficients (eq. 6): F_D = 1/2 rho cda v^2, F_L = 1/2 rho cla v^2.

    cda: drag area SCx [m^2]; cla: downforce area SCz [m^2], positive = downforce; rho [kg/m^3].
    """

    cda: float = 0.8
    cla: float = 2.4
    rho: float = 1.2

    def __post_init__(self):
        check_numbers(self, "vehicle.aero", (("cda", ">= 0", lambda x: x >= 0),
                                             ("cla", "finite", lambda x: True),
                                             ("rho", "> 0", lambda x: x > 0)))


@dataclass(frozen=True)
class Vehicle(PointMassRows):
    """Point-mass race car (seed paper section 2.1). SI units throughout.

    mass: total mass incl. driver [kg]; rotating_mass: fictive mass m_f of the rotating parts
    (eq. 1), added to the longitudinal inertia only [kg]; width: overall width [m], its half is
    the margin to the track edges on a free racing line.
    """

    name: str = "car"
    mass: float = 1000.0
    rotating_mass: float = 0.0
    width: float = 2.0
    aero: Aero = field(default_factory=Aero)
    tyre: Tyre = field(default_factory=Tyre)
    powertrain: object = field(default_factory=PowerLimited)
    model = "point_mass"

    def __post_init__(self):
        check_numbers(self, "vehicle", MASS_RULES)
        if all(is_number(x) for x in (self.mass, self.tyre.pdx2, self.tyre.pdy2,
                                      self.aero.cla, self.tyre.fz0)):
            self._check_grip()

    def _check_grip(self):
        """mu_x and mu_y must stay positive at every load the car can see: from the static load
        up to the load at its flat top speed (with pdx2, pdy2 < 0 they fall with load). Beyond
        it the solvers treat vanished grip as none left. The normal load must stay positive up
        to the top speed too (aerodynamic lift, cla < 0, smaller than the weight)."""
        fx0, fy0 = self.tyre_limits(0.0)
        if fy0 <= 0 or fx0 <= 0:
            raise VehicleError(
                "vehicle.tyre: the friction coefficients are <= 0 at the static load "
                f"(mu_x = {fx0 / (self.mass * G):.3g}, mu_y = {fy0 / (self.mass * G):.3g}); "
                "check pdx1/pdx2/pdy1/pdy2 and fz0")
        top = self.top_speed
        cap = self.speed_cap
        if self.normal_load(cap) <= 0:
            v0 = math.sqrt(self.mass * G / (0.5 * self.aero.rho * -self.aero.cla))
            raise VehicleError(
                f"vehicle.aero.cla = {self.aero.cla!r}: the aerodynamic lift exceeds the car's "
                f"weight from {v0:.0f} m/s, below its speed cap {cap:.0f} m/s (top speed "
                f"{top:.0f} m/s; the car would take off); allowed: cla > "
                f"{-2 * self.mass * G / (self.aero.rho * cap**2):.3g} m^2 for this car "
                f"(< 0 is lift)")
        v = np.linspace(0.0, top, 200)
        fz = self.normal_load(v)
        mux, muy = self.tyre.mu_x(fz), self.tyre.mu_y(fz)
        bad = np.nonzero((mux <= 0.05) | (muy <= 0.05))[0]
        if len(bad):
            k = bad[0]
            raise VehicleError(
                f"vehicle.tyre: the friction coefficient falls to {min(mux[k], muy[k]):.3g} at "
                f"{v[k]:.0f} m/s (load {fz[k]:.0f} N, {fz[k] / 4 / self.tyre.fz0:.1f} x fz0 per "
                f"tyre), below the car's top speed {top:.0f} m/s; pdx2/pdy2 "
                f"({self.tyre.pdx2}, {self.tyre.pdy2}) are too negative for this downforce")

    # ------------------------------------------------------------------ construction
    # Both go through ``load_vehicle``. ``Vehicle``'s read any registered model (a two-track
    # file gives a TwoTrackVehicle); another model's class borrows them (``from_toml =
    # classmethod(Vehicle.from_toml.__func__)``) and then insists on its own model.
    @classmethod
    def from_toml(cls, path):
        """The vehicle of a file with a ``[vehicle]`` table (``load_vehicle``; the README has
        the schema)."""
        return load_vehicle(path, model=_own_model(cls))

    @classmethod
    def from_dict(cls, d: dict):
        """The vehicle of a ``[vehicle]`` table of a TOML file (nested dicts; ``load_vehicle``)."""
        return load_vehicle(d, model=_own_model(cls))

    @classmethod
    def _from_table(cls, d: dict) -> "Vehicle":
        """A point mass from its ``[vehicle]`` table (the model already checked by
        ``load_vehicle``)."""
        top = {"name", "mass", "rotating_mass", "width", "model", "aero", "tyre", "powertrain"}
        check_keys(d, top, "[vehicle]", VehicleError)
        for key in ("mass",):
            if key not in d:
                raise VehicleError(f"[vehicle]: missing key '{key}' (total mass in kg)")
        scalars = {k: _number(d[k], f"vehicle.{k}") for k in ("mass", "rotating_mass", "width")
                   if k in d}
        aero = _sub(d, "aero", Aero)
        tyre = _sub(d, "tyre", Tyre)
        powertrain = parse_powertrain(d.get("powertrain", {}))
        name = d.get("name", "car")
        if not isinstance(name, str):
            raise VehicleError("vehicle.name: must be a string")
        return cls(name=name, aero=aero, tyre=tyre, powertrain=powertrain, **scalars)

    # ------------------------------------------------------------------ parameters
    def get(self, name: str):
        """Value of a dotted parameter, e.g. ``'mass'``, ``'aero.cda'``, ``'tyre.pdy1'``; an
        unknown name is a ``VehicleError`` listing the car's numeric parameters."""
        obj = self
        for part in name.split("."):
            if not hasattr(obj, part) or part.startswith("_"):
                valid = numeric_parameters(self)
                raise VehicleError(f"unknown vehicle parameter '{name}'"
                                   f"{did_you_mean(name, valid)}; allowed: {', '.join(valid)}")
            obj = getattr(obj, part)
        return obj

    def file_key(self, name: str) -> str:
        """The dotted TOML path of parameter ``name`` in a vehicle file: the point mass's
        parameters are its file's keys, 'vehicle.' + name."""
        self.get(name)
        return "vehicle." + name

    def with_params(self, values: dict) -> "Vehicle":
        """A copy with dotted parameters replaced (numbers, or CasADi symbols for the OCP)."""
        groups: dict = {}
        top = {}
        for name, val in values.items():
            name = name.removeprefix("vehicle.")
            self.get(name)  # validates the name
            head, _, rest = name.partition(".")
            if rest:
                groups.setdefault(head, {})[rest] = val
            else:
                top[name] = val
        for head, sub in groups.items():
            top[head] = replace(getattr(self, head), **sub)
        return replace(self, **top)

    # ------------------------------------------------------------------ limits
    @property
    def mass_long(self):
        """Longitudinal inertia m + m_f [kg] (eq. 1)."""
        return self.mass + self.rotating_mass

    def downforce(self, v):
        """F_L = 1/2 rho cla v^2 [N] (eq. 6b)."""
        return 0.5 * self.aero.rho * self.aero.cla * v * v

    def normal_load(self, v):
        """Fz = m g + F_L [N] (eq. 8a, 10b)."""
        return self.mass * G + self.downforce(v)

    def tyre_limits(self, v):
        """(Fx_max, Fy_max) = (mu_x Fz, mu_y Fz) [N] at speed v [m/s] (eq. 3, 4)."""
        fz = self.normal_load(v)
        return self.tyre.mu_x(fz) * fz, self.tyre.mu_y(fz) * fz

    def friction_usage(self, v, fx, fy):
        """(fx/Fx_max)^2 + (fy/Fy_max)^2: the friction ellipse of eq. 13, <= 1 is feasible."""
        fxm, fym = self.tyre_limits(v)
        return (fx / fxm) ** 2 + (fy / fym) ** 2

    def lap_channels(self, v, ay, fx) -> dict:
        """Per-node diagnostics for a lap's CSV at speed v [m/s], lateral acceleration ay
        [m/s^2] and tyre force fx [N] (drive > 0): the friction-ellipse usage of eq. 13
        (<= 1 inside the ellipse, to the discretisation: fx is the mean of the constant forces
        of the two segments that meet at the node)."""
        return {"usage": self.friction_usage(v, fx, self.mass * np.asarray(ay))}

    def longitudinal_limit(self, v, fy):
        """Tyre force left for driving or braking with a lateral force fy [N] (eq. 13), numpy."""
        fxm, fym = self.tyre_limits(v)
        r = np.minimum(np.abs(fy) / fym, 1.0)
        return fxm * np.sqrt(1.0 - r * r)

    def resistance_coeffs(self, grade=0.0):
        """(kd, c) with resistance = kd v^2 + c: kd = 1/2 rho (cda + frr cla) (drag plus the
        rolling resistance of the downforce), c = m g (frr cos(zeta) + sin(zeta)) (eq. 1, 8c)."""
        kd = 0.5 * self.aero.rho * (self.aero.cda + self.tyre.frr * self.aero.cla)
        if is_number(grade) or isinstance(grade, np.ndarray):
            cos, sin = np.cos(grade), np.sin(grade)
        else:
            import casadi

            cos, sin = casadi.cos(grade), casadi.sin(grade)
        return kd, self.mass * G * (self.tyre.frr * cos + sin)

    def resistance(self, v, grade=0.0):
        """Drag + rolling resistance + grade force [N] opposing motion at speed v (eq. 1)."""
        kd, c = self.resistance_coeffs(grade)
        return kd * v * v + c

    def drive_force(self, v):
        """Powertrain envelope at the wheels [N] (eq. 5, 8b), numpy."""
        return self.powertrain.drive_force(v)

    def drive_constraints(self, v, f):
        """Expressions <= 0 when the wheel force f [N] is within the powertrain envelope."""
        return self.powertrain.drive_constraints(v, f)

    @cached_property
    def top_speed(self) -> float:
        """Flat-road top speed [m/s]: drive force = resistance, or the rev limit."""
        vmax = min(self.powertrain.max_speed, 200.0)
        grid = np.linspace(1.0, vmax, 4000)
        excess = self.drive_force(grid) - self.resistance(grid)
        neg = np.nonzero(excess <= 0)[0]
        if len(neg) == 0:
            return float(vmax)
        k = neg[0]
        if k == 0:
            raise VehicleError("vehicle.powertrain: the drive force cannot overcome the rolling "
                               "resistance even at 1 m/s; check max_power / torque")
        # linear interpolation of the crossing
        a, b = excess[k - 1], excess[k]
        return float(grid[k - 1] + (grid[k] - grid[k - 1]) * a / (a - b))

    @property
    def speed_cap(self) -> float:
        """Upper bound on any speed [m/s]: 1.25 x the flat top speed (room for downhill runs), but
        never beyond the powertrain's own limit (rev limiter in top gear); also the apex speed
        where downforce grows grip faster than the cornering demand."""
        return min(1.25 * self.top_speed, self.powertrain.max_speed)

    def apex_speed(self, kappa):
        """Pure-lateral speed limit at curvature kappa [1/m] (eq. 9-10), in closed form.

        m v^2 |kappa| = Fy_max(Fz), Fz = m g + k v^2, Fy_max = c0 Fz + c1 Fz^2, a quadratic in
        u = v^2: c1 k^2 u^2 + (2 c1 k W + c0 k - m|kappa|) u + (c0 W + c1 W^2) = 0, W = m g.
        The smallest positive root; where there is none (downforce outgrows the demand) or it
        exceeds ``speed_cap``, the cap.
        """
        kappa = np.abs(np.asarray(kappa, dtype=float))
        c0, c1 = self.tyre.lateral_coeffs()
        k = 0.5 * self.aero.rho * self.aero.cla
        W = self.mass * G
        A = c1 * k * k
        B = 2.0 * c1 * k * W + c0 * k - self.mass * kappa
        C = c0 * W + c1 * W * W
        cap = self.speed_cap
        disc = B * B - 4.0 * A * C
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # no root: the cap
            den = -B + np.sqrt(np.maximum(disc, 0.0))
            u = np.where((disc >= 0) & (den > 0), 2.0 * C / den, np.inf)
        return np.minimum(np.sqrt(u), cap)

    def ay_max(self, v):
        """Pure lateral acceleration limit at speed v [m/s^2]."""
        return self.tyre_limits(v)[1] / self.mass

    def qss_grip(self, vmax: float, dv: float) -> tuple:
        """The QSS kernel's grip of this car: ("ellipse", (dv, FX, FY)), Fx_max(v) and
        Fy_max(v) of eq. 4 tabulated every dv [m/s] up to vmax, from below (the kernel never
        finds more grip than the car has)."""
        from ..util.numeric import table_from_below

        grid = np.arange(0.0, vmax + 2 * dv, dv)
        fx, fy = self.tyre_limits(grid)
        return "ellipse", (float(dv), table_from_below(fx), table_from_below(fy))

    def qss_apex_speed(self, kappa, grip, cap: float):
        """Apex speeds [m/s]: the pure-lateral limit, in closed form (``apex_speed``)."""
        return self.apex_speed(kappa)

    def grip_limits(self, v, fy):
        """(drive, brake) tyre force left [N] with a lateral force fy [N] at speed v [m/s]:
        the friction ellipse of eq. 13, the same both ways (numpy, vectorised)."""
        left = self.longitudinal_limit(v, fy)
        return left, left

    def simpler_model(self):
        """The next simpler model of this car, for model comparisons: none below the point
        mass."""
        return None


def numeric_parameters(obj, prefix: str = "") -> list:
    """The dotted names of an object's numeric dataclass fields, nested ('mass', 'aero.cda',
    'powertrain.max_power', ...): what ``get`` and ``with_params`` take."""
    import dataclasses

    out = []
    for f in dataclasses.fields(obj):
        if f.name.startswith("_"):
            continue
        val = getattr(obj, f.name)
        if dataclasses.is_dataclass(val):
            out += numeric_parameters(val, f"{prefix}{f.name}.")
        elif isinstance(val, (int, float)) and not isinstance(val, bool):
            out.append(f"{prefix}{f.name}")
    return out


def parse_powertrain(pt, extra_keys=()):
    """The powertrain of a [vehicle.powertrain] table: ``type`` picks the class, every other key
    is one of its fields (arrays for rpm, torque, gear_ratios); ``extra_keys`` are allowed and
    left to the caller (a two-track car's ``driven``)."""
    if not isinstance(pt, dict):
        raise VehicleError(f"vehicle.powertrain = {pt!r}: must be a table "
                           f"([vehicle.powertrain] with type = 'power', 'ice' or 'electric')")
    pt = {k: v for k, v in pt.items() if k not in extra_keys}
    kind = pt.pop("type", "power")
    if not isinstance(kind, str) or kind not in POWERTRAINS:
        raise VehicleError(f"vehicle.powertrain.type = {kind!r}: allowed: "
                           f"{', '.join(repr(k) for k in POWERTRAINS)}")
    pt_cls = POWERTRAINS[kind]
    allowed = [f.name for f in fields(pt_cls)] + ["type", *extra_keys]
    check_keys(pt, allowed, f"[vehicle.powertrain] (type = '{kind}')", VehicleError)
    vals = {}
    for k, val in pt.items():
        if k in ("rpm", "torque", "gear_ratios"):
            if not isinstance(val, list):
                raise VehicleError(f"vehicle.powertrain.{k}: must be an array of numbers")
            vals[k] = tuple(_number(x, f"vehicle.powertrain.{k}[{i}]") for i, x in enumerate(val))
        else:
            vals[k] = _number(val, f"vehicle.powertrain.{k}")
    if kind == "ice":
        for k in ("rpm", "torque", "gear_ratios"):
            if k not in vals:
                raise VehicleError(f"[vehicle.powertrain] (type = 'ice'): missing key '{k}'")
    return pt_cls(**vals)


def _number(val, where):
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise VehicleError(f"{where} = {val!r}: must be a number")
    val = float(val)
    if not math.isfinite(val):
        raise VehicleError(f"{where} = {val!r}: must be finite")
    return val


def _sub(d, key, cls):
    sub = d.get(key, {})
    if not isinstance(sub, dict):
        raise VehicleError(f"vehicle.{key} must be a table")
    check_keys(sub, [f.name for f in fields(cls)], f"[vehicle.{key}]", VehicleError)
    return cls(**{k: _number(v, f"vehicle.{key}.{k}") for k, v in sub.items()})


# ---------------------------------------------------------------------- the one loader
# Plausible ranges of the figures of a vehicle file. A value outside is no car (or a slip of
# units: tonnes for kg, kW for W, mm for m, MJ/L for kWh/L) and an error naming the key, the
# value and the range, before anything is solved (it would give a NaN lap, or a lap of no
# car). Checked by ``load_vehicle`` (every file, every [vehicle] table, every --set), on the
# car it built, for the keys its model has; the constructors keep their own hard limits (a
# mass > 0, efficiencies in (0, 1], ...: a value <= 0 is theirs to name). Python code building
# cars (sweeps, fits) is free. The table is the built-in models' (they are cars); a model
# registered with ``register_model`` brings its own as a class attribute ``PLAUSIBLE`` (the
# same columns), or is not checked.
#   key, low, high, unit, what it spans
PLAUSIBLE = (
    ("mass", 50.0, 50000.0, "kg", "a kart with its driver to a truck; tonnes for kg?"),
    ("width", 0.0, 5.0, "m", "the car's overall width; mm for m?"),
    ("rotating_mass", 0.0, 5000.0, "kg", "the fictive mass of the rotating parts, a few % "
     "of the car's"),
    ("aero.cda", 0.0, 10.0, "m^2", "drag area Cd A: a streamliner 0.1, a race car 0.5-1.5, "
     "a truck 6-8"),
    ("aero.cla", -10.0, 20.0, "m^2", "downforce area Cl A: an F1 car 4-5"),
    ("aero.rho", 0.5, 2.0, "kg/m^3", "air: 1.2 at sea level, 0.74 at 5000 m, 1.5 at -40 C"),
    ("tyre.frr", 0.0, 0.1, "", "rolling resistance coefficient: 0.01-0.02 on tarmac"),
    ("tyre.fz0", 50.0, 100000.0, "N", "nominal load per tyre: a kart 400, a car 2500-5000; "
     "kN for N?"),
    ("tyre.mu_x", 0.1, 5.0, "", "peak friction pdx1 lambda_mux at fz0: 1-2 for racing tyres"),
    ("tyre.mu_y", 0.1, 5.0, "", "peak friction pdy1 lambda_muy at fz0: 1-2 for racing tyres"),
    ("powertrain.max_power", 1000.0, 1.0e7, "W", "a kart 10 kW, an F1 car 750 kW; kW for W?"),
    ("powertrain.peak_power", 1000.0, 1.0e7, "W", "peak power at the wheels (of the torque "
     "curve, gears and driveline): a kart 10 kW, an F1 car 750 kW; N m in kN m?"),
    ("powertrain.wheel_radius", 0.1, 1.0, "m", "loaded tyre radius: 0.23-0.36 m; mm for m?"),
    ("powertrain.rpm_limit", 500.0, 30000.0, "1/min", "engine speed limit"),
    ("powertrain.max_rpm", 500.0, 50000.0, "1/min", "motor speed limit (inf: none)"),
    ("powertrain.fuel_energy_density", 1.0, 15.0, "kWh/L", "petrol 8.9-9.7, diesel 10, "
     "methanol 4.4; MJ/L for kWh/L?"),
    ("chassis.cog_height", 0.02, 2.0, "m", "centre of gravity height: a race car 0.25-0.4"),
    ("chassis.wheelbase", 0.5, 10.0, "m", "a kart 1.05, a car 2.5-3.6"),
    ("chassis.track_front", 0.3, 4.0, "m", "front track width: a car 1.2-1.7"),
    ("chassis.track_rear", 0.3, 4.0, "m", "rear track width: a car 1.2-1.7"),
)


def _plausible_value(car, key):
    """The value of a PLAUSIBLE key of ``car`` (None: its model has no such figure, or it is
    a limit that is not set, e.g. an unlimited motor speed): a dotted parameter, or one of
    the derived figures ``tyre.mu_x``/``mu_y`` (at fz0, per axle on a two-track car: the
    lower) and ``powertrain.peak_power`` (the most drive force x speed up to the car's top
    speed). A model that lacks the interface a figure needs (a plug-in's) has none."""
    if key == "powertrain.peak_power":
        if not (hasattr(car, "speed_cap") and hasattr(car, "drive_force")):
            return None
        v = np.linspace(1.0, min(float(car.speed_cap), 150.0), 300)
        with np.errstate(all="ignore"):
            return float(np.nanmax(np.asarray(car.drive_force(v), float) * v))
    if key in ("tyre.mu_x", "tyre.mu_y"):
        tyres = [t for t in (getattr(car, "tyre", None), getattr(car, "tyre_front", None),
                             getattr(car, "tyre_rear", None)) if hasattr(t, "pdx1")]
        if not tyres:
            return None
        axis = key[-1]
        return min(getattr(t, f"pd{axis}1") * getattr(t, f"lambda_mu{axis}") for t in tyres)
    try:
        val = car.get(key)
    except (VehicleError, AttributeError):
        return None
    if isinstance(val, bool) or not isinstance(val, (int, float)) or math.isinf(val):
        return None
    return float(val)


def _table_value(table, key):
    """The number at dotted ``key`` of a [vehicle] table (None where it has none)."""
    node = table
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    if isinstance(node, bool) or not isinstance(node, (int, float)) or not math.isfinite(node):
        return None  # not a number: the constructors say what is wrong with it
    return float(node)


BUILT_IN = ("point_mass", "two_track", "dynamic")  # the models PLAUSIBLE is for


def check_plausible(car=None, table=None, rules=PLAUSIBLE) -> None:
    """A ``VehicleError`` for the first figure outside its ``rules`` range (``PLAUSIBLE``),
    naming the key, the value and the range: of a built ``car`` (every figure, derived ones
    too), or of the numbers a [vehicle] ``table`` gives (before the car is built, whose
    constructors would fail on a slip of units with a less direct message; a value <= 0 of
    a key that must be positive is left to them)."""
    for key, lo, hi, unit, what in rules:
        val = _table_value(table, key) if table is not None else _plausible_value(car, key)
        if val is None or lo <= val <= hi or (table is not None and lo >= 0 and val <= 0):
            continue
        u = f" {unit}" if unit else ""
        raise VehicleError(f"vehicle.{key} = {val:.6g}{u}: implausible; allowed: {lo:g} to "
                           f"{hi:g}{u} ({what})")


DEFAULT_MODEL = "point_mass"
MODELS: dict = {}  # [vehicle] model -> its class, or "module:Class" until first asked for


def register_model(name: str, cls, *, replace: bool = False):
    """Make ``[vehicle] model = name`` load with ``cls``: a class with a ``model`` attribute and a
    ``_from_table(d)`` classmethod that builds the car from its ``[vehicle]`` table (a dict,
    its model already checked), or a ``"package.module:Class"`` string naming one, imported the
    first time a table asks for the model (the built-in two-track car is registered so, which
    keeps ``olap.vehicle`` free of an import of ``olap.vehicle.two_track``). Returns ``cls``."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"register_model: the model name must be a non-empty string, "
                         f"got {name!r}")
    if isinstance(cls, str):
        if ":" not in cls:
            raise ValueError(f"register_model({name!r}, {cls!r}): a string must name "
                             f"'package.module:Class'")
    elif not callable(getattr(cls, "_from_table", None)):
        raise TypeError(f"register_model({name!r}, {cls!r}): the class needs a "
                        f"_from_table(d) classmethod")
    if name in MODELS and MODELS[name] is not cls and not replace:
        raise ValueError(f"register_model: model {name!r} is already registered "
                         f"({MODELS[name]!r}); pass replace=True to replace it")
    MODELS[name] = cls
    return cls


def model_class(name: str):
    """The class registered for ``[vehicle] model = name`` (imported on first use)."""
    cls = MODELS[name]
    if isinstance(cls, str):
        module, _, attr = cls.partition(":")
        cls = MODELS[name] = getattr(importlib.import_module(module), attr)
    return cls


def load_vehicle(source, model: str | None = None):
    """The vehicle of ``source``: a path to a TOML file with a ``[vehicle]`` table, or that
    ``[vehicle]`` table itself (a dict). Its ``model`` key (default "point_mass") picks the
    class from ``MODELS`` ("point_mass": ``Vehicle``, "two_track": ``TwoTrackVehicle``, and any
    model added with ``register_model``). ``model``: the model the table must be, and its
    default when it names none (``TwoTrackVehicle.from_toml`` passes "two_track"). Errors are
    VehicleErrors naming the file (for a path), the key and what is allowed."""
    if isinstance(source, (str, os.PathLike)):
        data = fileio.read_toml(source, VehicleError)
        if "vehicle" not in data:
            raise VehicleError(f"{source}: no [vehicle] table")
        try:
            return load_vehicle(data["vehicle"], model)
        except VehicleError as exc:
            raise VehicleError(f"{source}: {exc}") from None
    if not isinstance(source, dict):
        raise VehicleError("[vehicle] must be a table")
    name = source.get("model", model or DEFAULT_MODEL)
    allowed = ", ".join(repr(m) for m in MODELS)
    if not isinstance(name, str) or name not in MODELS:
        hint = did_you_mean(name, MODELS) if isinstance(name, str) else ""
        raise VehicleError(f"vehicle.model = {name!r}: unknown model{hint}; allowed: {allowed}")
    if model is not None and name != model:
        raise VehicleError(f"vehicle.model = {name!r}: a {model.replace('_', '-')} vehicle "
                           f"needs model = '{model}' (allowed: {allowed})")
    cls = model_class(name)
    rules = PLAUSIBLE if name in BUILT_IN else getattr(cls, "PLAUSIBLE", ())
    check_plausible(table=source, rules=rules)
    car = cls._from_table(source)
    check_plausible(car, rules=rules)
    return car


def _own_model(cls):
    """The model ``cls.from_toml`` / ``cls.from_dict`` insist on: none for ``Vehicle`` (any
    registered model), else the class's own."""
    return None if cls is Vehicle else cls.model


register_model("point_mass", Vehicle)
register_model("two_track", "olap.vehicle.two_track:TwoTrackVehicle")
register_model("dynamic", "olap.vehicle.dynamic:DynamicVehicle")
