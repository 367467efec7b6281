"""Numerical helpers shared by the vehicle models and the solvers: a backend shim so that one
physics formula serves numpy arrays and CasADi expressions, and tables of limits for the QSS
kernel that never exceed the limits they sample."""
from __future__ import annotations

import numbers

import numpy as np


def is_number(x) -> bool:
    """True for a real Python/numpy number (not a CasADi symbol)."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def is_symbolic(x) -> bool:
    """True for a CasADi SX/MX/DM object."""
    return type(x).__module__.startswith("casadi")


def sqrt(x):
    if is_symbolic(x):
        import casadi

        return casadi.sqrt(x)
    return np.sqrt(x)


TABLE_MARGIN = 1e-9  # relative, below the vehicle's limits: the exact apex speed is left no grip


def table_from_below(f, skip_first=False):
    """Table values whose linear interpolation stays below the function f they sample (on a
    uniform grid), contiguous floats. A chord over a cell exceeds a smooth f by at most
    dv^2 max f''/8, a convex kink of slope jump J at a fraction t of the cell by J dv t (1 - t),
    a step down of size S (a gear's rev limit) by S (1 - t); the second differences
    d_k = f_k+1 - 2 f_k + f_k-1 at the cell's two nodes are ~dv^2 f'', J dv (1 - t, t) and
    (-S, S). So each node is lowered by the larger of its two cells' bounds
    max(d_k, d_k+1, 0) / 2 (4 x the smooth excess, the kink's exactly) or, where d_k < 0 < d_k+1,
    min(-d_k, d_k+1), and by TABLE_MARGIN of itself. ``skip_first``: the first cell is left as
    it is (the drive envelope: below dv only a standing start, where the tyres limit, and the
    power limit's P / max(v, 1e-3) is not smooth there)."""
    f = np.asarray(f, dtype=float)
    d2 = np.zeros_like(f)
    d2[1:-1] = f[2:] - 2.0 * f[1:-1] + f[:-2]
    if skip_first:
        d2[1] = 0.0
    lo, hi = d2[:-1], d2[1:]
    cell = np.maximum(0.5 * np.maximum(np.maximum(lo, hi), 0.0),
                      np.where((lo < 0.0) & (hi > 0.0), np.minimum(-lo, hi), 0.0))
    drop = np.zeros_like(f)
    drop[:-1] = cell
    drop[1:] = np.maximum(drop[1:], cell)
    return np.ascontiguousarray(np.maximum(f - drop - TABLE_MARGIN * np.abs(f), 0.0))


def apex_from_table(kappa, dv, AY, cap):
    """Largest v <= cap with v^2 |kappa| <= ay_limit(v), ay_limit tabulated every dv (the
    lateral limit grows with downforce, so bisection on the sign of the margin)."""
    grid = np.arange(len(AY)) * dv
    k = np.abs(kappa)
    lo, hi = np.zeros_like(k), np.full_like(k, cap)
    ok = hi * hi * k <= np.interp(hi, grid, AY)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        fits = mid * mid * k <= np.interp(mid, grid, AY)
        lo = np.where(fits, mid, lo)
        hi = np.where(fits, hi, mid)
    return np.ascontiguousarray(np.where(ok, cap, lo))
