"""The tyre seen per wheel: ``olap.vehicle.tyre.Tyre``'s formulas take a car load shared by four
tyres (``mu(4 Fz)``, seed paper eq. 4); a two-track wheel carries its own load Fz
(docs/two_track.md, "Wheels"). Arithmetic only: floats, numpy arrays and CasADi expressions."""
from __future__ import annotations

from ..tyre import N_TYRES

# order of the wheel arrays; "outer" is the right-hand side, the outer one for ay > 0 (left turn)
WHEELS = ("front_outer", "front_inner", "rear_outer", "rear_inner")


def mu_x(tyre, fz_wheel):
    """A wheel's longitudinal friction coefficient mu_x at its own load fz_wheel [N] (eq. 4a at
    the car load 4 fz_wheel)."""
    return tyre.mu_x(N_TYRES * fz_wheel)


def mu_y(tyre, fz_wheel):
    """A wheel's lateral friction coefficient mu_y at its own load fz_wheel [N] (eq. 4b at the
    car load 4 fz_wheel)."""
    return tyre.mu_y(N_TYRES * fz_wheel)


def wheel_coeffs(coeffs):
    """(c0, c1) of a wheel's capacity c0 Fz + c1 Fz^2 [N] at its own load Fz [N] from a tyre's
    ``longitudinal_coeffs()`` or ``lateral_coeffs()`` (which are per car load: mu(4 Fz) Fz)."""
    c0, c1 = coeffs
    return c0, N_TYRES * c1


def cap_y(tyre, fz_wheel):
    """A wheel's pure lateral capacity mu_y(Fz) Fz [N] at its own load fz_wheel [N]."""
    return tyre.mu_y(N_TYRES * fz_wheel) * fz_wheel
