"""Alignment of a logged lap to a simulated one: where the log starts, which way it runs, and
how far off its distance is.

A logger's lap starts at its beacon, rarely at the track file's s = 0; a track file may be
digitised the other way round from the way the car drove it; and a logger's distance (wheel
speed or GPS speed integrated) is typically 0.5-1 % off. Before a measured trace can be compared
with a simulated one, sample by sample, each measured sample needs its place on the simulated
lap's line. ``align(lap, measured)`` finds it as the map

    p_j = (u0 + sign * k * d_j / L_m) mod 1        (a fraction of the simulated line)

of the measured distance d_j [m] since the log's first sample (L_m: the log's distance
driven), with the start u0, the direction sign (+1, or -1 for a log that runs the other way
round) and the stretch k (1: the log's lap is exactly one lap of the simulated line; a partial
log starts at k = L_m / L, its distance as logged). It maximises the normalised
cross-correlation (Pearson's r over the samples, Lewis 1995, "Fast normalized
cross-correlation", Vision Interface) of

* the speed, v_meas(d_j) against v_sim(p_j), and, where the log has it,
* the curvature of the line driven: ay / v^2 [1/m] of a logged lateral acceleration (or the
  heading change per metre of the smoothed GPS trace) against the simulated lap's ay / v^2 (its
  line's curvature); a log that runs the other way round turns the other way (kappa -> -kappa).

Search, then refinement: every start on a grid of at most ``GRID_STEP`` = 1 m, both directions,
and stretches k in ``SCALE_RANGE`` = +-2.5 % in steps of ``SCALE_STEP`` = 0.1 %, by FFT (a masked
circular cross-correlation, Padfield 2012, "Masked object registration in the Fourier domain",
IEEE TIP 21: a log that covers less than a lap is compared over what it covers); then (u0, k)
refined continuously (Nelder-Mead on r over the samples themselves, no grid). The result says
how well the traces match (``quality``: r at the optimum, 1 for identical shapes; a log of
another circuit scores ~0.3-0.6) and how clearly the optimum stands out (``margin``: r at the
optimum minus the best r of the other direction or of any start more than ``DISTINCT`` = 5 %
of a lap away).

The speeds of a car a few percent off the logged one differ in level, not in shape, and r is
blind to level and scale, so the alignment to a starting car's lap is already within a few
metres; ``olap.fit`` aligns again to the fitted car's lap and refits until the alignment stays
put.

``shift`` [m] is reported on the simulated lap's track (its centre line's s at the log's first
sample), ``scale`` as the factor from the logged distance to the distance along the simulated
line (path length / distance logged for a full lap; 1.0 when the log's distance is exact).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ProblemError

GRID_STEP = 1.0  # m: the search grid's step along the line, at most
SCALE_RANGE = 0.025  # the stretch k is searched within (1 +- this) of its nominal value
SCALE_STEP = 0.001  # ... in steps of this
DISTINCT = 0.05  # of a lap: a start this far from the optimum is another candidate (margin)
MIN_SPEED = 10.0  # m/s: the curvature ay / v^2 of slower samples is not used (pit lane, spins)
GPS_SMOOTHING = 8.0  # m: the Gaussian smoothing of a GPS trace before its curvature is taken
FULL_LAP = 0.05  # a log within 5 % of the line's length is a full lap: nominal k = 1
MODES = ("auto", "shift", "scale", "none")
QUALITY_MIN = 0.8  # below this r, the log matches the lap poorly at its best alignment
MARGIN_MIN = 0.05  # below this margin, another start or direction matches nearly as well


@dataclass(frozen=True)
class Alignment:
    """Where a log's samples lie on a simulated lap (``align``; see the module docstring).

    shift [m]: the simulated lap's track's s (centre line) at the log's first sample; scale:
    distance along the simulated line per metre logged; reversed: the log runs the other way
    round to the track; quality: Pearson's r of the traces at the alignment (speed and, when
    used, curvature, averaged); margin: quality minus the best r elsewhere (another start more
    than 5 % of a lap away, or the other direction); signals: the traces used; mode: how it was
    found ("auto", "shift", "scale", "none", or "given"); u0, k: the map p = u0 + sign k d / L_m
    in fractions of the simulated line (``positions``); path_length [m]: that line's length when
    aligned; measured_length [m]: the log's distance."""

    shift: float
    scale: float
    reversed: bool
    quality: float
    margin: float
    signals: tuple
    mode: str
    u0: float
    k: float
    path_length: float
    measured_length: float

    def fractions(self, measured) -> np.ndarray:
        """Each measured sample's place on the simulated line, as a fraction of it in [0, 1)."""
        d = _distance(measured)
        sign = -1.0 if self.reversed else 1.0
        return np.mod(self.u0 + sign * self.k * d / self.measured_length, 1.0)

    def positions(self, measured, path_length: float | None = None) -> np.ndarray:
        """Each measured sample's distance [m] along a simulated line of ``path_length``
        (default: the line aligned to; a refitted free line's length changes a little)."""
        return self.fractions(measured) * (path_length or self.path_length)

    def describe(self) -> str:
        """One line: 'start 1234.5 m, distance x1.0050, reversed; r = 0.991 (margin 0.42)'."""
        if self.mode == "none":
            return "none (the log's distance as logged, from the track's start)"
        return (f"start {self.shift:.1f} m, distance x{self.scale:.4f}"
                + (", reversed" if self.reversed else "")
                + f"; r = {self.quality:.3f} on {'+'.join(self.signals)}"
                + (f" (margin {self.margin:.2f})" if math.isfinite(self.margin) else ""))

    def warnings(self) -> list:
        """What a user should hear of this alignment: a poor match, an ambiguous one."""
        out = []
        if self.mode == "none":
            return out
        if self.quality < QUALITY_MIN:
            out.append(f"alignment: the log matches the simulated lap poorly at its best "
                       f"alignment (r = {self.quality:.2f} < {QUALITY_MIN}): another circuit or "
                       f"layout, a lap with an incident, or the wrong lap of the log")
        if self.mode in ("auto", "shift") and self.margin < MARGIN_MIN:
            out.append(f"alignment: ambiguous (another start or direction matches nearly as "
                       f"well: margin {self.margin:.3f}); check the shift, or give it")
        return out

    def as_dict(self) -> dict:
        return {"shift_m": self.shift, "scale": self.scale, "reversed": self.reversed,
                "quality": self.quality, "margin": self.margin if math.isfinite(self.margin)
                else None, "signals": list(self.signals), "mode": self.mode}


# ============================================================================ the lap's line
def path_distance(lap) -> np.ndarray:
    """Distance along the lap's own line at each node [m] (``olap.lap.segment_path_lengths``,
    as the lap's times were made: a free line's, else the centre line's; a lap without its
    track, such as a lap CSV read back, by its time and speed: dt times the mean speed of each
    segment)."""
    from ..lap import segment_path_lengths

    if getattr(lap, "track", None) is None:
        t, v = np.asarray(lap.t, float), np.asarray(lap.v, float)
        return np.concatenate([[0.0], np.cumsum(np.diff(t) * 0.5 * (v[:-1] + v[1:]))])
    xi = lap.channels.get("xi_rad")
    free = xi is not None and np.any(lap.n)
    seg = segment_path_lengths(lap.track, lap.n if free else None, xi if free else None)
    return np.concatenate([[0.0], np.cumsum(seg)])


def reversed_track(track):
    """``track`` driven the other way round: the node arrays in reverse order, s measured from
    the old end (s' = L - s), the heading turned by pi, curvature and grade negated, the left
    and right widths swapped. A node's place is kept, so s on the reversed track is L - s on
    this one. Only for a closed track (a sprint has a start and a finish)."""
    from ..track import Track

    if not track.closed:
        raise ProblemError(f"{track.name}: cannot reverse an open track (a sprint's start and "
                           f"finish are its own)")
    L = float(track.s[-1])
    name = track.name[:-len(" (reversed)")] if track.name.endswith(" (reversed)") else \
        track.name + " (reversed)"
    return Track(name=name, s=L - track.s[::-1], x=track.x[::-1].copy(),
                 y=track.y[::-1].copy(), heading=track.heading[::-1] + math.pi,
                 kappa=-track.kappa[::-1], z=track.z[::-1].copy(), grade=-track.grade[::-1],
                 w_left=track.w_right[::-1].copy(), w_right=track.w_left[::-1].copy(),
                 closed=True, start_speed=track.start_speed, smoothing=track.smoothing,
                 source=track.source, closure_gap=track.closure_gap, info=dict(track.info))


# ============================================================================ the signals
def _distance(measured) -> np.ndarray:
    s = np.asarray(measured.s, float)
    return s - s[0]


def _measured_curvature(measured):
    """ay / v^2 [1/m] of each sample (NaN where v < MIN_SPEED), from the logged ay, else from
    the GPS trace (heading change per metre of distance, smoothed over GPS_SMOOTHING m), else
    None."""
    v = np.asarray(measured.v, float)
    fast = v >= MIN_SPEED
    if getattr(measured, "ay", None) is not None:
        ay = np.asarray(measured.ay, float)
        return np.where(fast, ay / np.maximum(v, MIN_SPEED) ** 2, np.nan)
    if not getattr(measured, "has_gps", False):
        return None
    from scipy.ndimage import gaussian_filter1d

    from ..track import wgs84_to_local

    lat, lon = np.asarray(measured.lat, float), np.asarray(measured.lon, float)
    ok = np.isfinite(lat) & np.isfinite(lon)
    if ok.sum() < 20:
        return None
    x, y = wgs84_to_local(lat[ok], lon[ok])[:2]
    d = _distance(measured)[ok]
    keep = np.concatenate([[True], np.diff(d) > 1e-6])
    x, y, d = x[keep], y[keep], d[keep]
    grid = np.arange(d[0], d[-1], 1.0)
    if len(grid) < 50:
        return None
    gx = gaussian_filter1d(np.interp(grid, d, x), GPS_SMOOTHING, mode="nearest")
    gy = gaussian_filter1d(np.interp(grid, d, y), GPS_SMOOTHING, mode="nearest")
    psi = np.unwrap(np.arctan2(np.gradient(gy), np.gradient(gx)))
    kappa = np.gradient(psi)  # per metre: the grid's step is 1 m
    out = np.interp(_distance(measured), grid, kappa)
    return np.where(fast, out, np.nan)


def _simulated_signals(lap):
    """(speed, curvature or None) at the lap's nodes: ay / v^2 of its ay (a ``Lap``'s, or a
    report lap's ay channel)."""
    v = np.asarray(lap.v, float)
    ay = getattr(lap, "ay", None)
    if ay is None:
        ay = getattr(lap, "channels", {}).get("ay")
    if ay is None:
        return v, None
    return v, np.asarray(ay, float) / np.maximum(v, MIN_SPEED) ** 2


# ============================================================================ the search
def _grid_size(length):
    n = 1
    while length / n > GRID_STEP:
        n *= 2
    return max(n, 512)


def _masked_ncc(a, w, b):
    """Pearson's r of a (weights w, 0 outside the log) against b circularly shifted by every
    lag: r[tau] = corr over j of a[j] and b[j + tau] (Padfield 2012, eq. 8-9)."""
    fa, fw = np.fft.rfft(a * w), np.fft.rfft(w)
    fb, fb2 = np.fft.rfft(b), np.fft.rfft(b * b)
    n = len(a)

    def xc(f, g):  # sum_j f[j] g[j + tau]
        return np.fft.irfft(np.conj(f) * g, n=n)

    sw = float(w.sum())
    sa, saa = float((w * a).sum()), float((w * a * a).sum())
    var_a = saa - sa * sa / sw
    if not var_a > 1e-12 * max(saa, 1e-300):  # a flat trace matches every lag alike: r = 0
        return np.zeros(n)
    sb, sbb, sab = xc(fw, fb), xc(fw, fb2), xc(fa, fb)
    num = sab - sa * sb / sw
    var_b = sbb - sb * sb / sw
    with np.errstate(invalid="ignore", divide="ignore"):
        r = num / np.sqrt(var_a * var_b)
    return np.where(np.isfinite(r) & (var_b > 1e-12 * np.maximum(sbb, 1e-300)), r, 0.0)


def _on_grid(frac, values, n):
    """A measured signal laid on the grid of n cells of the line: the mean of the samples in each
    cell (gaps filled linearly inside the log), and the cells it covers (weights)."""
    ok = np.isfinite(values)
    frac, values = frac[ok], values[ok]
    idx = np.floor(frac * n).astype(int)
    inside = (idx >= 0) & (idx < n)
    idx, values = idx[inside], values[inside]
    cnt = np.bincount(idx, minlength=n).astype(float)
    tot = np.bincount(idx, weights=values, minlength=n)
    have = cnt > 0
    if have.sum() < 8:
        return np.zeros(n), np.zeros(n)
    cells = np.nonzero(have)[0]
    mean = tot[have] / cnt[have]
    lo, hi = cells[0], cells[-1]
    a = np.zeros(n)
    a[lo:hi + 1] = np.interp(np.arange(lo, hi + 1), cells, mean)
    w = np.zeros(n)
    w[lo:hi + 1] = 1.0
    return a, w


def _search(meas, sim, d_frac, k_nominal, modes, n):
    """The grid search: (r, u0, k, reversed) of the best alignment, and the best r more than
    DISTINCT away from it (other starts, the other direction)."""
    sims = [np.interp(np.arange(n) / n, sim["grid_u"], s) for s in sim["values"]]
    if modes["scale"]:
        ks = k_nominal * (1.0 + np.arange(-SCALE_RANGE, SCALE_RANGE + 1e-12, SCALE_STEP))
    else:
        ks = np.array([k_nominal])
    best, candidates = None, []
    for rev in ((False, True) if modes["direction"] else (False,)):
        for k in ks:
            frac = k * d_frac
            rs = []
            for m_vals, s_vals, flips in zip(meas, sims, sim["flips"]):
                if m_vals is None:
                    continue
                a, w = _on_grid(frac, m_vals * (-1.0 if (rev and flips) else 1.0), n)
                if not w.any():
                    continue
                if rev:  # a'[j] = a[-j]: the log laid backwards from the start
                    a, w = np.roll(a[::-1], 1), np.roll(w[::-1], 1)
                rs.append(_masked_ncc(a, w, s_vals))
            r = np.mean(rs, axis=0)
            if not modes["shift"]:
                r = np.full(n, r[0])  # only the start as given
            j = int(np.argmax(r))
            candidates.append((float(r[j]), j / n, float(k), rev, r))
            if best is None or r[j] > best[0]:
                best = candidates[-1]
    r_best, u_best, k_best, rev_best, _ = best
    others = []
    for r, u, k, rev, curve in candidates:
        if rev != rev_best:
            others.append(float(curve.max()))
        elif k == k_best:
            lags = np.arange(n) / n
            far = np.abs(((lags - u_best + 0.5) % 1.0) - 0.5) > DISTINCT
            if far.any() and modes["shift"]:
                others.append(float(curve[far].max()))
    margin = r_best - max(others) if others else float("inf")
    return r_best, u_best, k_best, rev_best, margin


def _pearson(x, y, w):
    ok = np.isfinite(x) & np.isfinite(y)
    x, y, w = x[ok], y[ok], w[ok]
    if len(x) < 8:
        return -1.0
    sw = w.sum()
    mx, my = (w * x).sum() / sw, (w * y).sum() / sw
    dx, dy = x - mx, y - my
    den = math.sqrt(float((w * dx * dx).sum() * (w * dy * dy).sum()))
    return float((w * dx * dy).sum() / den) if den > 0 else 0.0


def _refine(meas, sim, d_frac, u0, k, rev, modes, weights):
    """(r, u0, k) refined continuously: Nelder-Mead on r over the samples."""
    from scipy.optimize import minimize

    sign = -1.0 if rev else 1.0
    signals = [(m, s, fl) for m, s, fl in zip(meas, sim["values"], sim["flips"])
               if m is not None]

    def r_at(u, kk):
        p = np.mod(u + sign * kk * d_frac, 1.0)
        rs = [_pearson(m * (-1.0 if (rev and fl) else 1.0),
                       np.interp(p, sim["grid_u"], s, period=1.0), weights)
              for m, s, fl in signals]
        return float(np.mean(rs))

    free = [modes["shift"], modes["scale"]]
    if not any(free):
        return r_at(u0, k), u0, k
    x0 = np.array([u0, k])[free]
    step = np.array([2.0 * GRID_STEP / sim["length"], 2.0 * SCALE_STEP])[free]

    def f(x):
        z = np.array([u0, k], float)
        z[free] = x
        return -r_at(z[0], z[1])

    simplex = np.vstack([x0] + [x0 + np.eye(len(x0))[i] * step[i] for i in range(len(x0))])
    res = minimize(f, x0, method="Nelder-Mead",
                   options={"initial_simplex": simplex, "xatol": 1e-7, "fatol": 1e-9,
                            "maxiter": 400})
    z = np.array([u0, k], float)
    z[free] = res.x
    r = -float(res.fun)
    if r < r_at(u0, k):
        return r_at(u0, k), u0, k
    return r, float(z[0] % 1.0), float(z[1])


# ============================================================================ align
def align(lap, measured, *, mode: str = "auto", start: Alignment | None = None,
          directions: str = "both", curvature: bool = True, fixed: bool = False) -> Alignment:
    """The alignment of ``measured`` (a ``MeasuredLap`` with a trace) to the simulated ``lap``
    (a ``Lap``, or a ``Track``: then its centre line's curvature alone is matched); see the
    module docstring.

    mode: "auto" (start, direction and distance scale; on an open track, a sprint, whose log
    starts at its start, the distance scaled to its length: "scale"), "shift" (the start alone; the distance
    scaled to the line's length, forward), "scale" (the distance scaled to the line's length,
    the log's start at the track's s = 0, forward; what ``compare`` did before alignment) or
    "none" (the distance as logged, from s = 0). start: an alignment to refine (a local search
    from it, its direction kept: ``olap.fit`` re-aligns to the fitted lap so). directions:
    "both" or "forward". curvature: also match ay / v^2 where the log has ay or GPS. fixed:
    ``start`` as it is, on this lap (its shift and quality computed here; mode "given" for an
    alignment the user gave)."""
    if fixed and start is None:
        raise ProblemError("align: fixed = True needs an alignment (start) to keep")
    if mode not in MODES and not (fixed and mode == "given"):
        raise ProblemError(f"align: mode = {mode!r}: allowed: {', '.join(MODES)}")
    if directions not in ("both", "forward"):
        raise ProblemError(f"align: directions = {directions!r}: allowed: 'both', 'forward'")
    if not getattr(measured, "has_trace", False):
        raise ProblemError(f"align: {getattr(measured, 'name', 'the measured lap')} has no "
                           f"trace to align (figures only)")
    track = getattr(lap, "track", None)
    if not hasattr(lap, "v"):  # a Track: its centre line's curvature
        track = lap
        path = np.asarray(track.s, float)
        values, flips = [np.asarray(track.kappa, float)], [True]
        use = (False, True)
    else:
        path = path_distance(lap)
        v, kappa = _simulated_signals(lap)
        values, flips = [v, kappa if kappa is not None else v], [False, True]
        use = (True, kappa is not None)
    if track is not None and not track.closed:
        if mode == "shift":
            raise ProblemError("align: mode 'shift' on an open track (a sprint): its log starts "
                               "at the sprint's start; use 'auto', 'scale' or 'none'")
        if mode == "auto":  # a sprint's start and direction are its own: the scale is left
            mode = "scale"
    L = float(path[-1])
    d = _distance(measured)
    Lm = float(d[-1])
    if not Lm > 0:
        raise ProblemError(f"align: {getattr(measured, 'name', 'the log')} covers no distance")
    full = abs(Lm / L - 1.0) < FULL_LAP
    k_nominal = 1.0 if full else Lm / L
    d_frac = d / Lm
    kappa_m = _measured_curvature(measured) if curvature else None
    meas = [np.asarray(measured.v, float) if use[0] else None,
            kappa_m if use[1] and kappa_m is not None and np.isfinite(kappa_m).sum() > 20
            else None]
    if all(m is None for m in meas):
        raise ProblemError(f"align: a track alone is matched by curvature, and "
                           f"{getattr(measured, 'name', 'the log')} has neither ay nor GPS")
    signals = tuple(nm for nm, m in zip(("speed", "curvature"), meas) if m is not None)
    sim = {"grid_u": path / L, "values": values, "flips": flips, "length": L}
    weights = np.gradient(d) + 1e-9

    def result(r, u0, k, rev, margin, how):
        s_track = np.asarray(track.s if track is not None else lap.s, float)
        shift = float(np.interp(u0 * L, path, s_track))
        return Alignment(shift=shift, scale=float(k * L / Lm), reversed=bool(rev),
                         quality=float(r), margin=float(margin), signals=signals, mode=how,
                         u0=float(u0), k=float(k), path_length=L, measured_length=Lm)

    if mode == "none":
        return result(_refine(meas, sim, d_frac, 0.0, Lm / L, False,
                              {"shift": False, "scale": False}, weights)[0],
                      0.0, Lm / L, False, float("nan"), "none")
    modes = {"shift": mode in ("auto", "shift"), "scale": mode == "auto",
             "direction": mode == "auto" and directions == "both"}
    if fixed:
        r = _refine(meas, sim, d_frac, start.u0, start.k, start.reversed,
                    {"shift": False, "scale": False}, weights)[0]
        return result(r, start.u0, start.k, start.reversed, start.margin, mode)
    if start is not None:
        r, u0, k = _refine(meas, sim, d_frac, start.u0, start.k, start.reversed, modes, weights)
        return result(r, u0, k, start.reversed, start.margin, mode)
    n = _grid_size(L)
    r, u0, k, rev, margin = _search(meas, sim, d_frac, k_nominal, modes, n)
    r, u0, k = _refine(meas, sim, d_frac, u0, k, rev, modes, weights)
    return result(r, u0, k, rev, margin, mode)


def laid_on(lap, measured, alignment: Alignment):
    """A copy of ``measured`` laid on ``lap`` by ``alignment``, to draw the two on one distance
    axis: its samples in the order of the lap's s, ``s`` the lap's centre-line s of each [m]
    (a sample where an earlier one already is, where the log overlaps itself, left out), ``t``
    integrated from s and v, and ay's sign turned for a log that runs the other way round. Not
    for figures: its length and time are the lap's, not the log's."""
    from dataclasses import replace

    path = path_distance(lap)
    frac = alignment.fractions(measured)
    frac = np.where((frac < 1e-12) & (_distance(measured) > 0), 1.0, frac)  # a lap's end
    s = np.interp(frac * path[-1], path, np.asarray(lap.s, float))
    order = np.argsort(s, kind="stable")
    s = s[order]
    keep = np.concatenate([[True], np.diff(s) > 1e-6])
    idx, s = order[keep], s[keep]

    def pick(a):
        return None if a is None else np.asarray(a, float)[idx]

    v = pick(measured.v)
    vm = np.maximum(v, 0.1)
    t = np.concatenate([[0.0], np.cumsum(np.diff(s) * 0.5 * (1 / vm[:-1] + 1 / vm[1:]))])
    ay = pick(measured.ay)
    if ay is not None and alignment.reversed:
        ay = -ay
    return replace(measured, s=s, v=v, t=t, ax=pick(measured.ax), ay=ay,
                   throttle=pick(measured.throttle), lat=pick(measured.lat),
                   lon=pick(measured.lon))


__all__ = ["Alignment", "align", "laid_on", "reversed_track", "path_distance", "MODES"]
