"""The exact envelope solve, shared by the car's own limits (``olap.vehicle.two_track.model``), the
grip it gives the QSS (``force_capacity``, tabulated by ``olap.qss.tables``) and the B-spline
grid (``envelope``): the largest force reached from 0 (docs/two_track.md, "Consistency: the
force solve"), the drive split of a differential that is not open (docs/two_track.md,
"Differential") and the first speed beyond a lateral limit."""
from __future__ import annotations

import numpy as np

from ..base import G
from .wheels import cap_y, mu_x

SCAN, BISECT = 24, 34  # scan steps and bisection halvings of the envelope's force solve
# the modules the exact envelope solves run: a cache of what they compute keys on their code
SOLVE_MODULES = ("olap.vehicle.two_track.solve", "olap.vehicle.two_track.model",
                 "olap.vehicle.two_track.wheels", "olap.vehicle.tyre", "olap.vehicle.base")
TOL = 1e-9  # slack on the lateral utilisation (the grid's s = 1 sits exactly on the limit)
GOLDEN = 60  # golden-section steps of the all-wheel-drive split (0.618^60 ~ 3e-13 of its range)


def first_crossing(kappa, ay_limit, grid):
    """Largest v [m/s] <= grid[-1] with v^2 |kappa| <= ay_limit(v) from standstill up (the
    pure-lateral speed limit at curvature kappa [1/m] of a lateral limit ay_limit(v) [m/s^2],
    eq. 9-10), vectorised over kappa: a scan of ``grid`` [m/s] for the first speed beyond the
    limit, then bisection (48 halvings) between it and the grid speed before."""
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


def max_force(car, v, ay, sign):
    """Largest |F| [N] (F = sign |F|: sign 1 drive, -1 braking) of the total longitudinal tyre
    force reached from 0 with the car's envelope feasible all the way (``car._feasible``), per
    point (v [m/s], ay [m/s^2]) (docs/two_track.md, "Consistency: the force solve"): a scan of
    SCAN steps up to an upper bound of any tyre capacity, then bisection between the last
    feasible and the first infeasible step."""
    fz = car.normal_load(v)
    mu_peak = 0.0
    for t in (car.tyre_front, car.tyre_rear):  # mu is linear in the load: extreme at an end
        mu_peak = np.maximum(mu_peak, np.maximum(mu_x(t, 0.0 * fz), mu_x(t, fz)))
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


def force_capacity(car, v, ay, sign):
    """``max_force`` (the largest |F| [N] reached from 0 with the envelope
    feasible all the way: a scan of SCAN steps up to a bound of any tyre capacity, then BISECT
    halvings between the last feasible and the first infeasible step), the same numbers to the
    last bit at a fraction of the cost: each step asks only the points still scanning, and only
    the side of the envelope it solves (``_feasible`` evaluates both, and the braking side's
    ideal-brake split is most of its cost). Every operation is elementwise, so a subset gives
    the same bits."""
    v, ay = np.broadcast_arrays(np.asarray(v, dtype=float), np.asarray(ay, dtype=float))
    shape = v.shape
    v, ay = v.ravel(), ay.ravel()
    fz = car.normal_load(v)
    mu_peak = 0.0
    for tyre in (car.tyre_front, car.tyre_rear):  # mu is linear in the load: extreme at an end
        mu_peak = np.maximum(mu_peak, np.maximum(mu_x(tyre, 0.0 * fz), mu_x(tyre, fz)))
    fhi = 1.01 * np.maximum(mu_peak, 0.0) * fz  # sum of the 4 wheels' mu Fz: no force beyond

    def feasible(i, f):  # the side of car._feasible(v, ay, sign f) that f > 0 selects
        if sign > 0:
            return car._drive_ok(v[i], ay[i], f)
        return car._brake_ok(v[i], ay[i], f)

    lo = np.zeros_like(fz)
    hi = fhi.copy()
    scanning = np.arange(fz.size)
    for k in range(1, SCAN + 1):
        if scanning.size == 0:
            break
        fk = fhi[scanning] * (k / SCAN)
        bad = ~feasible(scanning, fk)
        hi[scanning[bad]] = fk[bad]
        lo[scanning[~bad]] = fk[~bad]
        scanning = scanning[~bad]
    every = np.arange(fz.size)
    for _ in range(BISECT):
        mid = 0.5 * (lo + hi)
        ok = feasible(every, mid)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return lo.reshape(shape)


# ---------------------------------------------------------------------- the differential's split
def _quadratic_interval(a, b, c):
    """(lo, hi): the x with a x^2 + b x + c <= 0 (a > 0), vectorised, with the roots in their
    stable form (q = -(b + sign(b) sqrt(disc)) / 2, roots q / a and c / q); lo > hi where there
    is none."""
    disc = b * b - 4.0 * a * c
    sq = np.sqrt(np.maximum(disc, 0.0))
    q = -0.5 * (b + np.copysign(sq, b))
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = q / a
        r2 = np.where(q != 0.0, c / q, r1)
    real = disc >= 0.0
    return (np.where(real, np.minimum(r1, r2), np.inf),
            np.where(real, np.maximum(r1, r2), -np.inf))


def _linear_interval(r0, r1, bound):
    """(lo, hi): the x with |r0 + r1 x| <= bound (r1 != 0), vectorised."""
    with np.errstate(divide="ignore", invalid="ignore"):
        u, w = (bound - r0) / r1, (-bound - r0) / r1
    return np.minimum(u, w), np.maximum(u, w)


def differential_split(car, v, ay, fx):
    """A differential that is not open, driving with the total tyre force fx >= 0 [N] at speed v
    [m/s] and lateral acceleration ay [m/s^2]: (ok,
    x_front, x_rear), ok where some split the differential allows keeps every wheel inside its
    ellipse and every axle within its lateral limit, with the axles' lateral forces balancing
    the split's yaw moment (docs/two_track.md, "Differential"); x_axle the right-minus-left
    drive force of each axle [N] (0 where not driven): the split of the model (at the envelope
    the only one left, the one that maximises traction). Numpy, vectorised.

    Per driven axle with force F (a driven axle's share of fx) and split x: the wheels drive
    with (F + x) / 2 (right, the outer one for ay > 0) and (F - x) / 2 (left), each within
    X0 sqrt(1 - r^2), X0 = mu_x(Fz) Fz; the split's yaw moment -(track / 2) x enters the yaw
    balance a Fy_f - b Fy_r = Delta, so r is linear in x; the differential allows |x| <= A(F)
    (``TwoTrackVehicle._split_bound``). One driven axle: each condition is an interval of x
    (a wheel's ellipse a quadratic in x, a lateral limit linear), and x is the proportional
    split F (X0_right - X0_left) / (X0_right + X0_left) held within their intersection. Both
    axles driven: the yaw moment couples them; for each Delta each axle's allowed x is an
    interval, and the split exists where Delta is within the moments they can make: the margin
    of that (the smallest of the interval widths and the distances of Delta to the moments'
    ends, concave in Delta) is maximised by GOLDEN golden-section steps, and each axle takes
    the same fraction of its interval."""
    v, ay, fx = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (v, ay, fx)))
    fz = car.wheel_loads(v, ay, fx)
    fzp = np.maximum(fz, 0.0)
    tyres = (car.tyre_front, car.tyre_front, car.tyre_rear, car.tyre_rear)
    x0 = [np.maximum(mu_x(t, fzp[k]), 0.0) * fzp[k] for k, t in enumerate(tyres)]
    sy = (cap_y(car.tyre_front, fzp[0]) + cap_y(car.tyre_front, fzp[1]),
          cap_y(car.tyre_rear, fzp[2]) + cap_y(car.tyre_rear, fzp[3]))
    ch = car.chassis
    L, R = ch.wheelbase, 1.0 + TOL
    mg = car.mass * G
    ok = (fz.min(axis=0) >= -1e-9 * mg) & (sy[0] > 0) & (sy[1] > 0)
    sy = tuple(np.where(ok, s, 1.0) for s in sy)
    # lateral forces: Fy_f = (M_f + Delta) / L, Fy_r = (M_r - Delta) / L
    moment = (car.mass * ay * ch.b, car.mass * ay * ch.a)
    sign = (1.0, -1.0)
    track = (ch.track_front, ch.track_rear)
    driven = {"front": (0,), "rear": (1,), "all": (0, 1)}[car.driven]
    forces = car._axle_drive(fx)
    xs = [np.zeros_like(fx), np.zeros_like(fx)]
    if len(driven) == 1:
        k = driven[0]
        o = 1 - k
        F, A = forces[k], car._split_bound(forces[k])
        xr, xl = x0[2 * k], x0[2 * k + 1]
        # r_k = rho0 + rho1 x, r_o = sig0 + sig1 x (Delta = -(track_k / 2) x)
        rho0 = moment[k] / (L * sy[k])
        rho1 = -sign[k] * 0.5 * track[k] / (L * sy[k])
        sig0 = moment[o] / (L * sy[o])
        sig1 = -sign[o] * 0.5 * track[k] / (L * sy[o])
        lo, hi = -A, A
        for cap, side in ((xr, 1.0), (xl, -1.0)):  # ((F +- x) / 2)^2 + cap^2 (r / R)^2 <= cap^2
            w = cap * cap / (R * R)
            qlo, qhi = _quadratic_interval(0.25 + w * rho1 * rho1,
                                           side * 0.5 * F + 2.0 * w * rho0 * rho1,
                                           0.25 * F * F + w * rho0 * rho0 - cap * cap)
            lo, hi = np.maximum(lo, qlo), np.minimum(hi, qhi)
        for r0, r1 in ((rho0, rho1), (sig0, sig1)):  # |r| <= R on both axles
            llo, lhi = _linear_interval(r0, r1, R)
            lo, hi = np.maximum(lo, llo), np.minimum(hi, lhi)
        ok &= lo <= hi
        with np.errstate(divide="ignore", invalid="ignore"):
            prop = np.where(xr + xl > 0, F * (xr - xl) / (xr + xl), 0.0)
            # beyond the envelope (a guess's grip): the middle of the crossed ends, allowed
            xs[k] = np.clip(np.where(ok, np.clip(prop, lo, np.maximum(lo, hi)),
                                     np.nan_to_num(0.5 * (lo + hi))), -A, A)
        return ok, xs[0], xs[1]
    # all-wheel drive: the yaw moment Delta couples the axles
    bounds = [car._split_bound(forces[k]) for k in (0, 1)]
    dlo = -0.5 * (track[0] * bounds[0] + track[1] * bounds[1])
    dhi = -dlo
    for k in (0, 1):  # |r_k(Delta)| <= R
        e1 = sign[k] * (R * L * sy[k] - moment[k])
        e2 = sign[k] * (-R * L * sy[k] - moment[k])
        dlo, dhi = np.maximum(dlo, np.minimum(e1, e2)), np.minimum(dhi, np.maximum(e1, e2))
    scale = 2.0 / (track[0] + track[1])

    def intervals(delta):
        out = []
        for k in (0, 1):
            r = (moment[k] + sign[k] * delta) / (L * sy[k] * R)
            c = np.sqrt(np.maximum(1.0 - r * r, 0.0))
            F, A = forces[k], bounds[k]
            out.append((np.maximum(F - 2.0 * x0[2 * k + 1] * c, -A),
                        np.minimum(2.0 * x0[2 * k] * c - F, A)))
        return out

    def margin(delta):
        (lf, hf), (lr, hr) = intervals(delta)
        top = -0.5 * (track[0] * lf + track[1] * lr) - delta  # Delta <= the largest moment
        bot = delta + 0.5 * (track[0] * hf + track[1] * hr)  # and >= the smallest
        return np.minimum(np.minimum(hf - lf, hr - lr), scale * np.minimum(top, bot))

    g = 0.5 * (np.sqrt(5.0) - 1.0)
    a, b = dlo, np.maximum(dhi, dlo)
    c, d = b - g * (b - a), a + g * (b - a)
    mc, md = margin(c), margin(d)
    for _ in range(GOLDEN):
        left = mc >= md  # the maximum is in [a, d]
        a, b = np.where(left, a, c), np.where(left, d, b)
        c_new, d_new = b - g * (b - a), a + g * (b - a)
        # the kept interior point moves to the other side; one new evaluation
        mp = margin(np.where(left, c_new, d_new))
        c, d = np.where(left, c_new, d), np.where(left, c, d_new)
        mc, md = np.where(left, mp, md), np.where(left, mc, mp)
    delta = np.where(mc >= md, c, d)
    ok &= (dlo <= dhi) & (margin(delta) >= -1e-9 * mg)
    (lf, hf), (lr, hr) = intervals(delta)
    span = track[0] * (hf - lf) + track[1] * (hr - lr)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(span > 0, (-2.0 * delta - track[0] * lf - track[1] * lr) / span, 0.5)
    lam = np.clip(np.nan_to_num(lam, nan=0.5), 0.0, 1.0)
    return (ok, np.clip(lf + lam * (hf - lf), -bounds[0], bounds[0]),
            np.clip(lr + lam * (hr - lr), -bounds[1], bounds[1]))
