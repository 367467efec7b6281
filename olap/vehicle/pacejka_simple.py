"""The load-dependent "simple Pacejka" tyre with combined slip (docs/dynamic.md, "The simple
Pacejka tyre"): the tyre of Perantoni & Limebeer, "Optimal control for a Formula One car with
variable parameters", Vehicle System Dynamics 52(5), 2014 (after Tremlett & Limebeer, 2016), as
fastest-lap's ``tire-pacejka-simple`` states it. Written from the paper's equations, not from
fastest-lap's code.

Per wheel, at its own normal load Fz [N], each of the peak friction coefficients mu_x, mu_y and
the nominal peak slips kappa_max (longitudinal slip ratio) and lambda_max (slip angle, rad) is
linear in Fz between the two reference loads Fz1, Fz2 (p(Fz) = p1 + (p2 - p1) (Fz - Fz1) /
(Fz2 - Fz1)); the friction coefficients are held above ``mu_min`` by a smooth floor. With the
normalised slips kn = kappa / kappa_max, ln = lambda / lambda_max and the combined slip
rho = sqrt(kn^2 + ln^2):

    Fx = mu_x Fz sin(Qx atan(Sx rho)) kn / rho,   Sx = pi / (2 atan Qx)
    Fy = mu_y Fz sin(Qy atan(Sy rho)) ln / rho,   Sy = pi / (2 atan Qy)

so each force points along its own slip's share of the combined slip, and with no slip of the
other kind it is the pure-slip curve mu Fz sin(Q atan(S s)). That curve's maximum is mu Fz, at
s* = tan(pi / (2 Q)) / S (0.756 for Q = 1.9: the "peak slip" kappa_max, lambda_max is the slip
where the curve reaches sin(Q atan S) of it, 0.965 for Q = 1.9, not its maximum).

Arithmetic and sin/atan/sqrt only: floats, numpy arrays and CasADi expressions alike (the OCP
passes CasADi symbols for its parameters). SI units: N, rad, slip ratios dimensionless.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..errors import VehicleError, check_keys
from ..util.numeric import is_number, is_symbolic
from .parse import axle_tables
from .tyre import Tyre

MODEL = "pacejka_simple"  # [vehicle.tyre] model = "pacejka_simple"
FLOOR_WIDTH = 1e-3  # width of the smooth floor of mu at mu_min (1/2 (x + sqrt(x^2 + w^2)))
RHO_EPS = 1e-12  # rho = sqrt(kn^2 + ln^2 + RHO_EPS): smooth at zero slip


def _ops(*xs):
    """The elementary functions for the arguments: CasADi's for symbols, else numpy's."""
    if any(is_symbolic(x) for x in xs):
        import casadi

        return casadi
    return np


@dataclass(frozen=True)
class PacejkaSimple:
    """One axle's tyre (module docstring). Fields are the file's keys in [vehicle.tyre]:

    reference_load_1, reference_load_2: the reference loads Fz1 < Fz2 per wheel [N];
    mu_x_max_1, mu_x_max_2, mu_y_max_1, mu_y_max_2: peak friction coefficients at Fz1, Fz2;
    kappa_max_1, kappa_max_2: nominal peak longitudinal slip ratios at Fz1, Fz2;
    lambda_max_1, lambda_max_2: nominal peak slip angles at Fz1, Fz2 [rad];
    qx, qy: shape factors Q (> 1: the curve has a maximum below infinite slip);
    mu_min: the friction coefficients' smooth floor (0: none; fastest-lap's is 1.0);
    frr: rolling-resistance coefficient, F_rr = frr Fz (seed paper eq. 8c).
    Defaults: Perantoni & Limebeer's F1 tyre (fastest-lap's limebeer-2014-f1.xml)."""

    reference_load_1: float = 2000.0
    reference_load_2: float = 6000.0
    mu_x_max_1: float = 1.75
    mu_x_max_2: float = 1.40
    mu_y_max_1: float = 1.80
    mu_y_max_2: float = 1.45
    kappa_max_1: float = 0.11
    kappa_max_2: float = 0.10
    lambda_max_1: float = math.radians(9.0)
    lambda_max_2: float = math.radians(8.0)
    qx: float = 1.9
    qy: float = 1.9
    mu_min: float = 0.0
    frr: float = 0.0

    def __post_init__(self):
        where = "vehicle.tyre"
        for f in fields(self):
            val = getattr(self, f.name)
            if is_number(val) and not math.isfinite(val):
                raise VehicleError(f"{where}.{f.name} = {val!r}: must be a finite number")
        rules = [(k, "> 0", lambda x: x > 0) for k in
                 ("reference_load_1", "mu_x_max_1", "mu_x_max_2", "mu_y_max_1", "mu_y_max_2",
                  "kappa_max_1", "kappa_max_2", "lambda_max_1", "lambda_max_2")]
        rules += [("qx", "> 1 (a shape with a peak)", lambda x: x > 1),
                  ("qy", "> 1 (a shape with a peak)", lambda x: x > 1),
                  ("mu_min", ">= 0", lambda x: x >= 0), ("frr", "in [0, 0.5)",
                                                          lambda x: 0 <= x < 0.5)]
        for key, rule, ok in rules:
            val = getattr(self, key)
            if is_number(val) and not ok(val):
                raise VehicleError(f"{where}.{key} = {val!r}: must be {rule}")
        f1, f2 = self.reference_load_1, self.reference_load_2
        if is_number(f1) and is_number(f2) and not f2 > f1:
            raise VehicleError(f"{where}.reference_load_2 = {f2!r}: must be > "
                               f"reference_load_1 = {f1!r} (N per wheel)")
        for key in ("lambda_max_1", "lambda_max_2"):
            val = getattr(self, key)
            if is_number(val) and val >= 0.5 * math.pi:
                raise VehicleError(f"{where}.{key} = {val!r}: must be < pi/2 (a slip angle "
                                   f"in rad, not degrees)")

    # ------------------------------------------------------------------ load dependence
    def linear(self, fz, p1, p2):
        """p1 + (p2 - p1) (Fz - Fz1) / (Fz2 - Fz1): a figure linear in the wheel's load fz [N]
        through (Fz1, p1) and (Fz2, p2)."""
        f1, f2 = self.reference_load_1, self.reference_load_2
        return p1 + (p2 - p1) * (fz - f1) / (f2 - f1)

    def _floored(self, mu):
        if is_number(self.mu_min) and self.mu_min == 0:
            return mu
        m = _ops(mu, self.mu_min)
        x = mu - self.mu_min
        return self.mu_min + 0.5 * (x + m.sqrt(x * x + FLOOR_WIDTH ** 2))

    def mu_x(self, fz):
        """Peak longitudinal friction coefficient at the wheel's load fz [N]."""
        return self._floored(self.linear(fz, self.mu_x_max_1, self.mu_x_max_2))

    def mu_y(self, fz):
        """Peak lateral friction coefficient at the wheel's load fz [N]."""
        return self._floored(self.linear(fz, self.mu_y_max_1, self.mu_y_max_2))

    def kappa_max(self, fz):
        """Nominal peak longitudinal slip ratio at the wheel's load fz [N]."""
        return self.linear(fz, self.kappa_max_1, self.kappa_max_2)

    def lambda_max(self, fz):
        """Nominal peak slip angle [rad] at the wheel's load fz [N]."""
        return self.linear(fz, self.lambda_max_1, self.lambda_max_2)

    # ------------------------------------------------------------------ the shape
    @staticmethod
    def stretch(q):
        """S = pi / (2 atan Q) of a shape factor Q (numpy or CasADi)."""
        m = _ops(q)
        return math.pi / (2.0 * (m.arctan(q) if m is np else m.atan(q)))

    @classmethod
    def peak_rho(cls, q):
        """The normalised slip of the curve's maximum, tan(pi / (2 Q)) / S: sin(Q atan(S
        rho)) = 1 there (numpy or CasADi)."""
        m = _ops(q)
        return m.tan(math.pi / (2.0 * q)) / cls.stretch(q)

    @classmethod
    def curve(cls, q, rho):
        """sin(Q atan(S rho)): the force over its peak mu Fz along the combined slip rho."""
        m = _ops(q, rho)
        return m.sin(q * (m.arctan(cls.stretch(q) * rho) if m is np else
                          m.atan(cls.stretch(q) * rho)))

    def normalised(self, fz, kappa, lam):
        """(kn, ln, rho): the slips over their nominal peaks at load fz [N] and the combined
        slip sqrt(kn^2 + ln^2) (smoothed at zero by RHO_EPS)."""
        m = _ops(fz, kappa, lam)
        kn = kappa / self.kappa_max(fz)
        ln = lam / self.lambda_max(fz)
        return kn, ln, m.sqrt(kn * kn + ln * ln + RHO_EPS)

    def forces(self, fz, kappa, lam):
        """(Fx, Fy) [N] at the wheel's load fz [N], longitudinal slip ratio kappa and slip angle
        lam [rad]: the combined-slip law of the module docstring."""
        kn, ln, rho = self.normalised(fz, kappa, lam)
        fx = self.mu_x(fz) * fz * self.curve(self.qx, rho) * kn / rho
        fy = self.mu_y(fz) * fz * self.curve(self.qy, rho) * ln / rho
        return fx, fy

    def pure_lateral_b(self, fz) -> float:
        """B = Sy / lambda_max(Fz) [1/rad] of the pure lateral curve at load fz [N]: with C =
        Qy and E = 0, the Magic Formula mu_y Fz sin(C atan(B lambda)) it is there."""
        return self.stretch(self.qy) / self.lambda_max(fz)

    def reduced(self) -> Tyre:
        """The reduced-Pacejka tyre (``olap.vehicle.tyre.Tyre``, seed paper eq. 4) with the same
        peak friction, for the quasi-static twin: fz0 = Fz1, pdx1 = mu_x_max_1, pdx2 =
        (mu_x_max_2 - mu_x_max_1) Fz1 / (Fz2 - Fz1) (and so for y), exact while mu is above
        its floor."""
        f1, f2 = self.reference_load_1, self.reference_load_2
        k = f1 / (f2 - f1)
        return Tyre(frr=self.frr, fz0=f1, pdx1=self.mu_x_max_1,
                    pdx2=(self.mu_x_max_2 - self.mu_x_max_1) * k, pdy1=self.mu_y_max_1,
                    pdy2=(self.mu_y_max_2 - self.mu_y_max_1) * k)


KEYS = tuple(f.name for f in fields(PacejkaSimple))


def tyres_of(t: dict) -> tuple:
    """(front, rear) ``PacejkaSimple`` tyres of a [vehicle.tyre] table with model =
    "pacejka_simple": its keys shared, overridden per axle in [vehicle.tyre.front|rear]; every
    key checked, errors naming it (an unknown key lists the allowed ones)."""
    t = {k: v for k, v in t.items() if k != "model"}
    check_keys(t, KEYS + ("front", "rear"), f"[vehicle.tyre] (model = '{MODEL}')",
               VehicleError)
    return axle_tables(t, KEYS, PacejkaSimple, f" (model = '{MODEL}')")

