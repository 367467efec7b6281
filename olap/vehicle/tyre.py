"""Tyre friction: the reduced Pacejka 2002 (MF 5.2) peak friction coefficients, seed paper eq. 4.

Every formula here is written with arithmetic operators only, so it evaluates on floats, numpy
arrays and CasADi expressions alike (the OCP passes CasADi symbols for parameters it differentiates).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..util.numeric import is_number
from ..errors import VehicleError

N_TYRES = 4


@dataclass(frozen=True)
class Tyre:
    """Reduced Pacejka 2002 tyre, per tyre (the car's load is shared by 4 equal tyres).

    mu_x = (pdx1 + pdx2 dfz) lambda_mux                       (eq. 4a)
    mu_y = (pdy1 + pdy2 dfz) / (1 + pdy3 gamma^2) lambda_muy  (eq. 4b, as printed in the paper)
    dfz  = (Fz/4 - fz0) / fz0, Fz the car's total normal load [N].
    frr: rolling-resistance coefficient, F_rr = frr Fz (eq. 8c).
    """

    frr: float = 0.012
    fz0: float = 2452.5
    pdx1: float = 1.6
    pdx2: float = -0.1
    pdy1: float = 1.7
    pdy2: float = -0.1
    pdy3: float = 0.0
    gamma: float = 0.0
    lambda_mux: float = 1.0
    lambda_muy: float = 1.0

    def __post_init__(self):
        def bad(key, rule):
            raise VehicleError(f"vehicle.tyre.{key} = {getattr(self, key)!r}: must be {rule}")

        for key in ("frr", "fz0", "pdx1", "pdx2", "pdy1", "pdy2", "pdy3", "gamma",
                    "lambda_mux", "lambda_muy"):
            val = getattr(self, key)
            if is_number(val) and not (val == val and abs(val) != float("inf")):
                bad(key, "a finite number")
        if is_number(self.fz0) and self.fz0 <= 0:
            bad("fz0", "> 0 (nominal load per tyre, N)")
        if is_number(self.frr) and not 0 <= self.frr < 0.5:
            bad("frr", "in [0, 0.5)")
        for key in ("pdx1", "pdy1", "lambda_mux", "lambda_muy"):
            if is_number(getattr(self, key)) and getattr(self, key) <= 0:
                bad(key, "> 0 (a friction coefficient must be positive)")

    def dfz(self, fz):
        """Normalised load change per tyre, fz = total normal load of the car [N]."""
        return (fz / N_TYRES - self.fz0) / self.fz0

    def mu_x(self, fz):
        """Longitudinal peak friction coefficient at total normal load fz [N] (eq. 4a)."""
        return (self.pdx1 + self.pdx2 * self.dfz(fz)) * self.lambda_mux

    def mu_y(self, fz):
        """Lateral peak friction coefficient at total normal load fz [N] (eq. 4b)."""
        return ((self.pdy1 + self.pdy2 * self.dfz(fz)) / (1.0 + self.pdy3 * self.gamma**2)
                * self.lambda_muy)

    def longitudinal_coeffs(self):
        """(c0, c1) with Fx_max(Fz) = c0 Fz + c1 Fz^2 [N], the quadratic form of eq. 3a + 4a."""
        c0 = (self.pdx1 - self.pdx2) * self.lambda_mux
        c1 = self.pdx2 * self.lambda_mux / (N_TYRES * self.fz0)
        return c0, c1

    def lateral_coeffs(self):
        """(c0, c1) with Fy_max(Fz) = c0 Fz + c1 Fz^2 [N], the quadratic form of eq. 3b + 4b."""
        den = 1.0 + self.pdy3 * self.gamma**2
        c0 = (self.pdy1 - self.pdy2) * self.lambda_muy / den
        c1 = self.pdy2 * self.lambda_muy / (N_TYRES * self.fz0 * den)
        return c0, c1


# ---------------------------------------------------------------------- slip shapes
# The Magic Formula shapes (B, C, E) the energy balance inverts for the tyres' slip
# (``olap.lap.energy``; Pacejka, Tyre and Vehicle Dynamics, 3rd ed. 2012, eq. 4.49 with the
# book's typical shape factors C = 1.65 for the longitudinal force and 1.3 for the lateral
# force, E = 0), B from the slip of the peak, C atan(B s) = pi / 2: a racing slick's
# longitudinal force peaks near 10 % slip, its side force near 7 degrees (0.12 rad; the
# bundled LMP3 dynamic car's own lateral shape peaks at 0.118 rad).
def peak_stiffness(c: float, peak_slip: float) -> float:
    """B of a Magic Formula with E = 0 whose peak is at ``peak_slip``: tan(pi / (2 C)) / s."""
    return math.tan(math.pi / (2.0 * c)) / peak_slip


LONGITUDINAL_PEAK_SLIP = 0.10
LATERAL_PEAK_SLIP = 0.12  # rad
LONGITUDINAL_SHAPE = (peak_stiffness(1.65, LONGITUDINAL_PEAK_SLIP), 1.65, 0.0)
LATERAL_SHAPE = (peak_stiffness(1.3, LATERAL_PEAK_SLIP), 1.3, 0.0)
