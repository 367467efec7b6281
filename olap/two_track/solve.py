"""The exact envelope solve, shared by the car's own limits (``olap.two_track.model``), the
QSS tables (``tables``) and the B-spline grid (``envelope``): the largest force reached from 0
(docs/two_track.md, "Consistency: the force solve") and the first speed beyond a lateral
limit."""
from __future__ import annotations

import numpy as np

from .wheels import _mu_x

SCAN, BISECT = 24, 34  # scan steps and bisection halvings of the envelope's force solve


def _first_crossing(kappa, ay_limit, grid):
    """Largest v <= grid[-1] with v^2 |kappa| <= ay_limit(v) from standstill up, vectorised over
    kappa: a scan of ``grid`` for the first speed beyond the limit, then bisection (48
    halvings) between it and the grid speed before."""
    kappa = np.abs(np.asarray(kappa, dtype=float))
    k = kappa.ravel()
    over = grid[None, :] ** 2 * k[:, None] > ay_limit(grid)[None, :]
    idx = np.nonzero(over.any(axis=1))[0]
    j = over[idx].argmax(axis=1)
    lo, hi, kk = grid[np.maximum(j - 1, 0)], grid[j], k[idx]
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        ok = mid * mid * kk <= ay_limit(mid)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    out = np.full(k.shape, float(grid[-1]))
    out[idx] = lo
    return out.reshape(kappa.shape)


def _max_force(car, v, ay, sign):
    """Largest |F| (F = sign |F|) reached from 0 with the envelope feasible all the way, per
    grid point: a scan of SCAN steps up to an upper bound of any tyre capacity, then bisection
    between the last feasible and the first infeasible step."""
    fz = car.normal_load(v)
    mu_peak = 0.0
    for t in (car.tyre_front, car.tyre_rear):  # mu is linear in the load: extreme at an end
        mu_peak = np.maximum(mu_peak, np.maximum(_mu_x(t, 0.0 * fz), _mu_x(t, fz)))
    fhi = 1.01 * np.maximum(mu_peak, 0.0) * fz  # sum of the 4 wheels' mu Fz: no force beyond
    lo = np.zeros_like(fz)
    hi = fhi.copy()
    found = np.zeros(fz.shape, dtype=bool)
    for k in range(1, SCAN + 1):
        fk = fhi * (k / SCAN)
        bad = ~car._feasible(v, ay, sign * fk) & ~found
        hi = np.where(bad, fk, hi)
        found |= bad
        lo = np.where(found, lo, fk)
    for _ in range(BISECT):
        mid = 0.5 * (lo + hi)
        ok = car._feasible(v, ay, sign * mid)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return lo
