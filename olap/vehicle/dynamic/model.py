"""The dynamic two-track car: its data, its file and its tyre (docs/dynamic.md).

``DynamicVehicle`` is the quasi-static two-track car (``olap.vehicle.two_track.TwoTrackVehicle``: mass,
aero with its balance, chassis, reduced-Pacejka peak friction per axle, powertrain, driven
wheels, differential, brakes) plus what a car with sideslip and yaw needs: the yaw inertia, a
Magic-Formula shape per axle and the steering's limits. Its OCP rows are in ``rows`` (a mixin);
its steady state (a QSS) is its quasi-static twin's (``quasi_static``), whose envelope holds the
same peak friction.

SI units: m, kg, kg m^2, N, rad, rad/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from functools import cached_property

import numpy as np

from ...util.numeric import is_number, is_symbolic
from ...errors import VehicleError, check_keys
from ..base import G
from ..pacejka_simple import MODEL as PACEJKA_SIMPLE, PacejkaSimple, tyres_of
from ..parse import check_numbers, number
from ..two_track.model import Chassis, TwoTrackVehicle, table_fields
from .rows import DynamicRows

SHAPE_KEYS = ("b", "c", "e")
TYRE_MODELS = ("reduced_pacejka", PACEJKA_SIMPLE)  # [vehicle.tyre] model (the first: default)


def _ops(*xs):
    """The elementary functions for the arguments: CasADi's for symbols, else numpy's."""
    if any(is_symbolic(x) for x in xs):
        import casadi

        return casadi
    return np


@dataclass(frozen=True)
class MagicFormula:
    """The shape of the pure-slip lateral Magic Formula of one axle's tyres (Pacejka, "Tyre and
    Vehicle Dynamics", eq. 4.49): Fy = D sin(C atan(B alpha - E (B alpha - atan(B alpha)))),
    alpha the slip angle [rad]; the peak D = mu_y(Fz) Fz is the reduced Pacejka peak of the
    car's tyre at the wheel's load (``olap.vehicle.tyre``, seed paper eq. 4b), so the dynamic car's
    tyres peak where the quasi-static car's ellipses end.

    b: stiffness factor [1/rad] (> 0); c: shape factor (> 1, with a peak: C atan of the
    argument's limit must reach pi/2); e: curvature factor (<= 1). The cornering stiffness is
    B C D [N/rad]."""

    b: float = 10.0
    c: float = 1.3
    e: float = 0.0

    def __post_init__(self):
        where = "vehicle.tyre"  # _checked names the axle
        if is_number(self.b) and not (math.isfinite(self.b) and self.b > 0):
            raise VehicleError(f"{where}.b = {self.b!r}: must be > 0 (stiffness factor, 1/rad)")
        if is_number(self.e) and not (math.isfinite(self.e) and self.e <= 1):
            raise VehicleError(f"{where}.e = {self.e!r}: must be <= 1 (curvature factor)")
        if is_number(self.c) and not (math.isfinite(self.c) and self.c > 1):
            raise VehicleError(f"{where}.c = {self.c!r}: must be > 1 (shape factor; the "
                               f"force must have a peak)")
        if all(is_number(x) for x in (self.b, self.c, self.e)):
            top = math.pi / 2 if self.e < 1 else math.atan(math.pi / 2)  # argument's limit
            if self.c * top < math.pi / 2 * (1 + 1e-9):
                raise VehicleError(f"{where}.c = {self.c!r}: with e = {self.e!r} the force "
                                   f"has no peak (needs c > {math.pi / 2 / top:.4g})")

    def argument(self, alpha):
        """phi = B alpha - E (B alpha - atan(B alpha)), increasing in alpha for E <= 1 (numpy
        or CasADi)."""
        m = _ops(alpha, self.b, self.c, self.e)
        x = self.b * alpha
        return x - self.e * (x - (m.arctan(x) if m is np else m.atan(x)))

    @property
    def peak_argument(self):
        """phi at the peak, tan(pi / (2 C)) (numpy or CasADi)."""
        m = _ops(self.c)
        return m.tan(math.pi / (2.0 * self.c))

    def shape(self, alpha):
        """sin(C atan(B alpha - E (B alpha - atan(B alpha)))): Fy / D, in [-1, 1] (numpy or
        CasADi)."""
        m = _ops(alpha, self.b, self.c, self.e)
        phi = self.argument(alpha)
        return m.sin(self.c * (m.arctan(phi) if m is np else m.atan(phi)))

    @property
    def peak_slip(self) -> float:
        """The slip angle of the peak [rad]: C atan(phi) = pi/2, phi = B a - E (B a - atan(B
        a)), solved by bisection (phi grows monotonically in a for E <= 1)."""
        target = math.tan(math.pi / (2 * self.c))
        lo, hi = 0.0, 1.0
        while self._phi(hi) < target:
            hi *= 2.0
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self._phi(mid) < target else (lo, mid)
        return 0.5 * (lo + hi)

    def _phi(self, alpha):
        x = self.b * alpha
        return x - self.e * (x - math.atan(x))

    def slip_of(self, s):
        """The slip angle [rad] on the rising branch with shape(alpha) = s, |s| < 1, clipped to
        the peak (numpy; the warm start's inverse)."""
        s = np.clip(np.asarray(s, float), -1.0, 1.0)
        ap = self.peak_slip
        grid = np.linspace(0.0, ap, 400)
        val = self.shape(grid)
        return np.sign(s) * np.interp(np.abs(s), val, grid)


@dataclass(frozen=True)
class Steering:
    """The steering's limits at the front wheels: |delta| <= max_angle [rad], |d delta / dt| <=
    max_rate [rad/s] (parallel steer: both front wheels at delta)."""

    max_angle: float = 0.35
    max_rate: float = 1.0

    def __post_init__(self):
        for key in ("max_angle", "max_rate"):
            val = getattr(self, key)
            if is_number(val) and not (math.isfinite(val) and val > 0):
                raise VehicleError(f"vehicle.steering.{key} = {val!r}: must be a finite number "
                                   f"> 0 ({'rad' if key == 'max_angle' else 'rad/s'})")
        if is_number(self.max_angle) and self.max_angle >= 1.2:
            raise VehicleError(f"vehicle.steering.max_angle = {self.max_angle!r}: must be < 1.2 "
                               f"rad (a road wheel's lock)")


@dataclass(frozen=True)
class DynamicChassis(Chassis):
    """The two-track chassis (``olap.vehicle.two_track.Chassis``) and the yaw moment of inertia about
    the CoG, yaw_inertia [kg m^2]."""

    yaw_inertia: float = 1200.0

    def __post_init__(self):
        super().__post_init__()
        check_numbers(self, "vehicle.chassis",
                      (("yaw_inertia", "a finite number > 0 (kg m^2)", lambda x: x > 0),))


@dataclass(frozen=True)
class DynamicVehicle(DynamicRows, TwoTrackVehicle):
    """The dynamic two-track car: a ``TwoTrackVehicle`` whose chassis also has its yaw inertia
    (``DynamicChassis``), plus the lateral Magic-Formula shapes of its front and rear tyres
    (``MagicFormula``) and its steering limits (``Steering``). Model, file and assumptions:
    docs/dynamic.md."""

    chassis: DynamicChassis = field(default_factory=DynamicChassis)
    mf_front: MagicFormula = field(default_factory=MagicFormula)
    mf_rear: MagicFormula = field(default_factory=MagicFormula)
    steering: Steering = field(default_factory=Steering)
    # [vehicle.tyre] model = "pacejka_simple": each axle's combined-slip tyre (its wheels then
    # have a longitudinal slip each, docs/dynamic.md); None: the Magic Formula and the ellipse
    slip_front: PacejkaSimple | None = None
    slip_rear: PacejkaSimple | None = None
    # [vehicle.brakes] max_force: the brakes' largest total force [N] (their torque over the
    # wheel radius); None: the tyres alone limit braking
    brake_max_force: float | None = None
    model = "dynamic"
    cornering_drag_in_dynamics = True  # its lateral forces' component along the path (rows.py)

    def __post_init__(self):
        super().__post_init__()
        f = self.brake_max_force
        if is_number(f) and not (math.isfinite(f) and f > 0):
            raise VehicleError(f"vehicle.brakes.max_force = {f!r}: must be a finite number > 0 "
                               f"(N, the brakes' largest total force)")

    @property
    def tyre_slip_in_dynamics(self) -> bool:
        """A combined-slip tyre's wheels have slip ratios of their own (``slip_front``): the
        OCP's drive force pays for their slip; else the energy adds it."""
        return self.slip_front is not None

    @property
    def yaw_inertia(self):
        """The yaw moment of inertia about the CoG [kg m^2] (``chassis.yaw_inertia``)."""
        return self.chassis.yaw_inertia

    @classmethod
    def _from_table(cls, d: dict) -> "DynamicVehicle":
        """Build from the ``[vehicle]`` table: a two-track table (docs/two_track.md) plus
        ``[vehicle.chassis] yaw_inertia`` (required), ``[vehicle.tyre]`` b, c, e (the Magic
        Formula's shape, shared, or per axle in ``[vehicle.tyre.front|rear]``; defaults
        ``MagicFormula``'s) and ``[vehicle.steering] max_angle, max_rate``."""
        d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in d.items()}
        steer = d.pop("steering", {})
        if not isinstance(steer, dict):
            raise VehicleError("vehicle.steering must be a table (max_angle [rad], max_rate "
                               "[rad/s])")
        check_keys(steer, [f.name for f in fields(Steering)], "[vehicle.steering]",
                   VehicleError)
        steering = Steering(**{k: number(v, f"vehicle.steering.{k}") for k, v in steer.items()})
        chassis = d.get("chassis")
        if not isinstance(chassis, dict) or "yaw_inertia" not in chassis:
            raise VehicleError("[vehicle.chassis]: missing key 'yaw_inertia' (the dynamic car's "
                               "yaw moment of inertia, kg m^2)")
        yaw = number(chassis.pop("yaw_inertia"), "vehicle.chassis.yaw_inertia")
        brake_max = _brake_max_force(d)
        slip = _slip_tyres(d)
        shapes = _shapes(d.get("tyre", {}))
        base = TwoTrackVehicle(**table_fields(d))
        chassis = DynamicChassis(**{f.name: getattr(base.chassis, f.name)
                                    for f in fields(Chassis)}, yaw_inertia=yaw)
        shared = {f.name: getattr(base, f.name) for f in fields(TwoTrackVehicle)}
        if slip is not None:  # the pure lateral curve at the static load, for the warm start
            share = chassis.front_weight_fraction
            loads = (0.5 * base.mass * G * share, 0.5 * base.mass * G * (1.0 - share))
            shapes = tuple(MagicFormula(b=float(t.pure_lateral_b(fz)), c=t.qy, e=0.0)
                           for t, fz in zip(slip, loads))
        slip = slip or (None, None)
        return cls(**dict(shared, chassis=chassis), mf_front=shapes[0], mf_rear=shapes[1],
                   steering=steering, slip_front=slip[0], slip_rear=slip[1],
                   brake_max_force=brake_max)

    # ------------------------------------------------------------------ the quasi-static twin
    @cached_property
    def quasi_static(self) -> TwoTrackVehicle:
        """The same car without its dynamics: the quasi-static two-track car (its envelope is
        the dynamic car's steady state, the tyres' Magic Formula peaking at the ellipse)."""
        shared = {f.name: getattr(self, f.name) for f in fields(TwoTrackVehicle)}
        shared["chassis"] = Chassis(**{f.name: getattr(self.chassis, f.name)
                                       for f in fields(Chassis)})
        return TwoTrackVehicle(**shared)

    def simpler_model(self):
        """The next simpler model of this car, for model comparisons: its quasi-static
        two-track twin (``quasi_static``)."""
        return self.quasi_static

    def qss_grip(self) -> tuple:
        """The QSS's grip: the steady state, the quasi-static twin's exact envelope (a
        quasi-steady-state lap has no transients to drive)."""
        return self.quasi_static.qss_grip()

    def qss_road_grip(self) -> tuple:
        """The QSS's grip on a 3D road: the quasi-static twin's (its envelope at each node's
        load, ``TwoTrackVehicle.qss_road_grip``)."""
        return self.quasi_static.qss_road_grip()

    def file_key(self, name: str) -> str:
        """The dotted TOML path of parameter ``name`` in a dynamic vehicle file: the two-track
        car's (chassis.yaw_inertia is [vehicle.chassis] yaw_inertia), mf_front.X / mf_rear.X
        in [vehicle.tyre.front|rear], steering.X in [vehicle.steering]."""
        self.get(name)
        head, dot, tail = name.partition(".")
        if head in ("mf_front", "mf_rear") and dot:
            return f"vehicle.tyre.{head.removeprefix('mf_')}.{tail}"
        if head == "steering":
            return f"vehicle.steering.{tail}"
        if head in ("slip_front", "slip_rear") and dot:
            return f"vehicle.tyre.{head.removeprefix('slip_')}.{tail}"
        if head == "brake_max_force":
            return "vehicle.brakes.max_force"
        return super().file_key(name)


def _brake_max_force(d):
    """[vehicle.brakes] max_force [N] taken out of the table (the two-track parser reads the
    rest), or None."""
    br = d.get("brakes")
    if not isinstance(br, dict) or "max_force" not in br:
        return None
    br = dict(br)
    val = number(br.pop("max_force"), "vehicle.brakes.max_force")
    d["brakes"] = br
    return val


def _slip_tyres(d):
    """(front, rear) ``PacejkaSimple`` tyres when [vehicle.tyre] model = "pacejka_simple",
    the table then replaced in ``d`` by their reduced-Pacejka twins (the same peak friction,
    ``PacejkaSimple.reduced``) for the two-track parser; None for the default model."""
    t = d.get("tyre")
    if not isinstance(t, dict) or "model" not in t:
        return None
    kind = t["model"]
    if kind not in TYRE_MODELS:
        raise VehicleError(f"vehicle.tyre.model = {kind!r}: allowed: "
                           f"{', '.join(repr(x) for x in TYRE_MODELS)}")
    if kind != PACEJKA_SIMPLE:
        d["tyre"] = {k: v for k, v in t.items() if k != "model"}
        return None
    out = tyres_of(t)
    keep = ("frr", "fz0", "pdx1", "pdx2", "pdy1", "pdy2")
    d["tyre"] = {axle: {k: getattr(tyre.reduced(), k) for k in keep}
                 for axle, tyre in zip(("front", "rear"), out)}
    return out


def _shapes(t):
    """(front, rear) Magic-Formula shapes from [vehicle.tyre] (shared b, c, e) with per-axle
    overrides in [vehicle.tyre.front|rear]; the keys are taken out of the tables (the
    two-track parser reads the rest)."""
    if not isinstance(t, dict):
        return MagicFormula(), MagicFormula()
    base = {k: number(t.pop(k), f"vehicle.tyre.{k}") for k in SHAPE_KEYS if k in t}
    _checked(base, "vehicle.tyre")
    out = []
    for axle in ("front", "rear"):
        over = t.get(axle, {})
        vals = dict(base)
        if isinstance(over, dict):
            over = dict(over)
            vals.update({k: number(over.pop(k), f"vehicle.tyre.{axle}.{k}")
                         for k in SHAPE_KEYS if k in over})
            t[axle] = over
        out.append(_checked(vals, f"vehicle.tyre.{axle}"))
    return tuple(out)


def _checked(vals, where):
    """A MagicFormula of ``vals`` whose errors name ``where``."""
    try:
        return MagicFormula(**vals)
    except VehicleError as exc:
        raise VehicleError(str(exc).replace("vehicle.tyre.", f"{where}.", 1)) from None
