"""Numerical helpers shared by the vehicle models and the solvers: a backend shim so that one
physics formula serves numpy arrays and CasADi expressions, and tables of limits for the QSS
kernel that never exceed the limits they sample."""
from __future__ import annotations

import math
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
    """Largest v <= cap with v^2 |kappa| <= ay_limit(v), ay_limit tabulated every dv (linear
    between its points; it grows with downforce, so the margin ay_limit(v) - v^2 |kappa| changes
    sign once). A bisection over the table's cells finds the cell where the margin changes sign
    (11 steps for 2000 cells, each a lookup of table points), and the quadratic
    AY_k + (AY_k+1 - AY_k) t = (k + t)^2 dv^2 |kappa| gives the crossing in it exactly
    (t in [0, 1]); a root that rounding left a hair outside the limit is moved down by ulps
    until it fits. Only the nodes whose apex is below the cap are solved. 7x faster than 50
    bisections on the speed with an interpolation each (Spa, 1 m: 0.5 against 3.7 ms), the
    same speeds to ~1e-14."""
    AY = np.asarray(AY, dtype=float)
    k_abs = np.abs(np.asarray(kappa, dtype=float))
    n = AY.shape[0]
    cap = float(cap)

    def limit(v):  # the table's linear interpolation, held beyond its end
        x = v / dv
        k = np.minimum(x.astype(np.int64), n - 2)
        f = np.minimum(x - k, 1.0)
        return AY[k] * (1.0 - f) + AY[k + 1] * f

    def fits(v):
        return v * v * k_abs <= limit(v)

    out = np.full(k_abs.shape, cap)
    below = ~fits(out)  # the nodes whose apex is below the cap
    k_abs = k_abs[below]
    lo = np.zeros(k_abs.shape, dtype=np.int64)  # a table point that fits (v = 0 always does)
    hi = np.full(k_abs.shape, int(min(math.ceil(cap / dv), n - 1)))  # min(hi dv, cap) does not
    grid = np.arange(n) * dv
    while True:
        open_ = hi - lo > 1
        if not open_.any():
            break
        mid = (lo + hi) // 2
        ok = grid[mid] * grid[mid] * k_abs <= AY[mid]
        lo = np.where(open_ & ok, mid, lo)
        hi = np.where(open_ & ~ok, mid, hi)
    # the crossing in the cell [lo dv, (lo + 1) dv]: q(t) = A t^2 + B t + C = 0, t in [0, 1]
    v0 = lo * dv
    slope = AY[lo + 1] - AY[lo]
    A = dv * dv * k_abs
    B = 2.0 * v0 * dv * k_abs - slope
    C = v0 * v0 * k_abs - AY[lo]  # <= 0: the cell's start fits
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = np.sqrt(np.maximum(B * B - 4.0 * A * C, 0.0))
        t = np.where(B > 0, -2.0 * C / (B + disc), (disc - B) / (2.0 * A))  # stable root
    v = np.minimum(v0 + np.clip(np.nan_to_num(t), 0.0, 1.0) * dv, cap)
    for _ in range(8):  # rounding: step down by ulps until the limit holds
        bad = ~fits(v)
        if not bad.any():
            break
        v = np.where(bad, np.nextafter(v, 0.0), v)
    out[below] = np.where(fits(v), v, v0)
    return out
