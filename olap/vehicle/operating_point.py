"""The powertrain's smooth operating point over speed: the engine speed and the driveline
efficiency of the gear with the most power (``ICE.operating_point``) averaged over the gear
shifts, smooth functions of the speed at which the energy functional (``olap.lap.energy``) and
the OCP's energy row (``olap.ocp.chain_terms``) both evaluate the loss chain, so that an energy
budget bounds in the NLP what the lap's balance counts after it.

The exact operating point is piecewise in v: the engine speed of the gear with the most power
is a sawtooth that drops at every upshift (on the LMP3 by 13-25 %, ~10 m/s apart) and a
per-gear driveline efficiency steps. An NLP needs smooth functions of v (on the sawtooth a
Willans engine's fuel per metre rises and falls with speed and IPOPT wanders; where the row
and the functional differ, the optimum sits at the speeds where the row's engine speed is below
the lap's), and a fuel model that jumps at the shift points is no better a model of a driver,
who at part load shifts where he likes: each is a cubic B-spline over v (``speed_spline``)
through the exact values averaged over SHIFT_SMOOTH (``smoothed``), built once per powertrain
shape and cached. The lap's own gear and rpm channels stay the exact ones.
"""
from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np

from ..util.numeric import is_symbolic
from .chain import Driveline


# m/s: the window of the operating point's smoothing (``smoothed``). The engine speed in the
# gear with the most power is a sawtooth in v (on the LMP3 it climbs to 6800 rpm and drops by
# 13-25 % at each upshift, ~10 m/s apart); a spline through it makes the fuel per metre of a
# Willans engine rise and fall with speed and IPOPT wander: LMP3 at Estoril, 5 m, 90 %
# budget, overrun "idle": 101 iterations on the exact sawtooth (ramped at the shifts), 23 on
# a constant engine speed. Averaged over 6 m/s (twice) the teeth go and the trend stays.
SHIFT_SMOOTH = 6.0
SPEED_GRID = 601  # points of the splines over 0 ... 1.2 max_speed (0.15 m/s on the LMP3)


def has_friction(engine) -> bool:
    """Whether ``engine`` burns a friction power of its own while it fires (a Willans line:
    ``friction_power``), by what it can do (the stage's kind is the chain's business)."""
    return hasattr(engine, "friction_power")


def is_table(engine) -> bool:
    """Whether ``engine`` is an efficiency table over speed and torque (``brake_efficiency``)."""
    return hasattr(engine, "brake_efficiency")


def smoothed(v, values, width=SHIFT_SMOOTH):
    """``values`` at the evenly spaced speeds ``v`` [m/s] averaged twice over a window
    ``width`` m/s wide (a triangular kernel 2 width wide; held at the ends): the steps at gear
    changes and the sawtooth between them become a smooth trend for a spline."""
    step = v[1] - v[0]
    k = max(int(round(width / step)) | 1, 1)
    out = np.asarray(values, float)
    for _ in range(2):
        padded = np.pad(out, k // 2, mode="edge")
        out = np.convolve(padded, np.ones(k) / k, mode="valid")
    return out


def speed_data(shape, quantity):
    """(grid [m/s], values): the points ``speed_spline`` interpolates, ``quantity`` ("rpm":
    the engine speed [rpm]; "eta": the driveline's efficiency in the engaged gear) of the ICE
    of ``shape`` (``ice_shape``) on SPEED_GRID speeds over 0 ... 1.2 max_speed, averaged over
    SHIFT_SMOOTH (``smoothed``); held beyond max_speed."""
    from .powertrain import ICE

    fields, eff = dict(shape), shape_efficiency(shape)
    ice = ICE(**dict(fields, driveline_efficiency=1.0))
    vmax = ice.max_speed
    grid = np.linspace(0.0, 1.2 * vmax, SPEED_GRID)
    gear, rpm = ice.operating_point(np.minimum(grid, vmax * (1 - 1e-12)))
    values = rpm if quantity == "rpm" else Driveline(eff).eta(gear)
    return grid, smoothed(grid, values)


@lru_cache(maxsize=32)
def speed_spline(shape, quantity):
    """A CasADi cubic B-spline over v [m/s] through ``speed_data`` (its "not-a-knot"
    interpolation; 0 outside the grid, where its basis vanishes). Cached per shape."""
    import casadi

    grid, values = speed_data(shape, quantity)
    return casadi.interpolant(f"chain_{quantity}", "bspline", [grid], values)


@lru_cache(maxsize=32)
def speed_spline_numeric(shape, quantity):
    """``speed_spline`` for numpy speeds: the same cubic (the interpolating not-a-knot cubic
    through the same points, scipy's, as one polynomial a grid interval; equal to CasADi's to
    3e-14 of the LMP3's engine speed) as a function of an array, 0 outside the grid as
    CasADi's. CasADi's numeric call took 6.3 ms for a lap's 3500 segments (Spa at 2 m), most
    of olap.lap.energy's time; scipy's spline 0.23 ms (a search of its knots), this 0.05 ms.
    Cached per shape."""
    from scipy.interpolate import make_interp_spline

    grid, values = speed_data(shape, quantity)
    # the cubic of each grid interval, its Taylor coefficients at the interval's start (a
    # spline evaluates at a knot on the piece to its right), highest power first, found by
    # the interval's index: the grid is uniform (no search)
    spline = make_interp_spline(grid, values, k=3, bc_type="not-a-knot")
    x0 = grid[:-1]
    coeffs = np.array([spline(x0, 3) / 6.0, spline(x0, 2) / 2.0, spline(x0, 1), spline(x0)])
    lo, step, cells = float(grid[0]), float(grid[1] - grid[0]), len(grid) - 1

    def at(v):
        k = np.clip(np.floor((v - lo) / step).astype(np.intp), 0, cells - 1)
        x = v - grid[k]
        out = ((coeffs[0, k] * x + coeffs[1, k]) * x + coeffs[2, k]) * x + coeffs[3, k]
        return np.where((v >= grid[0]) & (v <= grid[-1]), out, 0.0)

    return at


def speed_at(shape, quantity, v):
    """``quantity`` of ``speed_data`` at the speeds ``v`` [m/s]: ``speed_spline`` for CasADi
    symbols, ``speed_spline_numeric`` for numbers (an array back, v's shape)."""
    if is_symbolic(v):
        return speed_spline(shape, quantity)(v)
    v = np.asarray(v, float)
    return np.asarray(speed_spline_numeric(shape, quantity)(v.ravel())).reshape(v.shape)


def ice_shape(powertrain) -> tuple:
    """The fields of an ICE that decide its operating point (hashable, for ``speed_spline``)."""
    return tuple((k, getattr(powertrain, k)) for k in
                 ("rpm", "torque", "gear_ratios", "final_drive", "wheel_radius", "rpm_limit",
                  "driveline_efficiency"))


def shape_efficiency(shape):
    """The driveline efficiency of an ``ice_shape`` (one number or one per gear)."""
    return dict(shape)["driveline_efficiency"]


def smooth_chain(powertrain):
    """(chain, rpm of v or None, driveline efficiency of v or None): the powertrain's
    ``chain`` and its smooth operating point: the smooth engine speed of v (``speed_spline``)
    where the engine needs it (a Willans engine, a map) and a per-gear driveline efficiency as
    its smooth function of v (None for one efficiency). numpy or CasADi speeds."""
    chain = powertrain.chain
    engine = chain.engine
    needs_rpm = has_friction(engine) or is_table(engine)
    shape = ice_shape(powertrain) if powertrain.kind in ("ice", "hybrid") else None
    rpm = (lambda v: speed_at(shape, "rpm", v)) if needs_rpm else None
    per_gear = isinstance(chain.driveline.efficiency, tuple)
    return chain, rpm, (lambda v: speed_at(shape, "eta", v)) if per_gear else None


def chain_at(powertrain, speed):
    """(chain, rpm) of the powertrain at ``speed`` [m/s] (numpy or CasADi): ``smooth_chain``
    with its driveline at the smooth efficiency of that speed; rpm None where no stage needs
    it."""
    chain, rpm_of, eta_of = smooth_chain(powertrain)
    if eta_of is not None:
        chain = replace(chain, driveline=Driveline(eta_of(speed)))
    return chain, None if rpm_of is None else rpm_of(speed)


__all__ = ["SHIFT_SMOOTH", "chain_at", "has_friction", "ice_shape", "is_table", "smooth_chain",
           "smoothed", "speed_at", "speed_data", "speed_spline", "speed_spline_numeric"]
