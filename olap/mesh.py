"""Is the step ds fine enough? The lap-time error it causes, by Richardson extrapolation.

The QSS (and the OCP, on the same discretisation) converges to second order in the step on
point data and on segment tables (``olap.track``): T(h) = T(0) + C h^2 + O(h^3). With QSS laps at
the track's nominal step h and at h/2 on the same geometry (``Track.resampled``), Richardson
extrapolation (L. F. Richardson, Phil. Trans. R. Soc. A 210, 1911; P. J. Roache,
"Verification and Validation in Computational Science and Engineering", 1998, ch. 5) gives

    T(0) ~= T(h/2) + (T(h/2) - T(h)) / (2^p - 1),   p = 2
    error(h) = |T(h) - T(0)| / T(0) = 4/3 |T(h) - T(h/2)| / T(0)        (relative)

That needs h to be in the asymptotic range. A step that skips the tightest corners is not, and
can be at h and h/2 alike: a 200 m oval with 5 m hairpins at h = 50 m (4 nodes) is 56 % fast
at both, and the pair says 0.25 %. So a third lap at h/4 extrapolates T(0) again from h/2 and
h/4, and the error of h is the larger of the two |T(h) - T(0)| / T(0) (the oval: 57 %; in the
asymptotic range the two agree). Where h/4 (or h/2) is below the smallest step allowed (0.05 m)
the finer laps are left out (for h/2: the pair 2 h, h instead).

With error ~ h^2 the largest step that meets a tolerance tol is about h sqrt(tol / error). At
steps too coarse for the asymptotic law that prediction is rough and the error is not even
monotonic in ds (it depends on where the nodes fall in the tightest corners), so the suggested
step is checked the same way, and a step that fails makes the prediction more cautious
(``_largest_ds``).

``check_mesh`` raises a ``TrackError`` when the estimate exceeds ``MESH_TOL``.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace

from .errors import OlapWarning, TrackError

# 0.5 % of the lap time. A guard against steps that give wrong answers, not an accuracy target:
# every shipped problem at its own ds (<= 0.11 %; 0.02 % at the default 2 m) and every real
# circuit of the racetrack database with the LMP3 at ds = 2 m (<= 0.11 %) and 5 m (<= 0.39 %,
# Sochi) pass, so a sensible step never trips it, while steps that cut or skip corners fail
# (Norisring at 20 m: 2.6 %, Monza at 50 m: 10.5 %, Estoril at 20 m: 0.76 %). 0.5 % is also
# below the model's own uncertainties (the smoothing level of point data moves a Spa lap by 2 %
# between 0.25 and 0.5 m; the paper's QSS is ~1 % off the measured Estoril lap), so a mesh
# error that passes does not change what a lap time says.
MESH_TOL = 0.005
ORDER = 2  # the scheme's order of convergence in ds (olap.qss, olap.track)
MIN_DS = 0.05  # m, the smallest step a track accepts
MAX_DS = 50.0  # m, the largest
PHASES = (1.0, 0.85, 0.7)  # a suggested step must pass at these fractions of it too


@dataclass(frozen=True)
class MeshEstimate:
    """The estimated lap-time error of a track's step (module docstring). SI units.

    ds: the track's nominal step [m]; steps: the steps of the QSS laps used [m] (ds, ds/2,
    ds/4; ds and 2 ds when ds/2 is below 0.05 m); times: their lap times [s];
    time_extrapolated: Richardson's T(0) from the two finest laps [s]; error: the relative
    lap-time error of ds, max |T(ds) - T(0)| / T(0) over the extrapolations (nan when a lap
    time is not finite); tol: the tolerance ds_max is for; ds_max: the largest step found to
    meet tol [m], 0.05 to 50 m (ds itself when it passes and no larger step was found to;
    ``_largest_ds``), nan when not searched.
    """

    ds: float
    error: float
    time_extrapolated: float
    steps: tuple
    times: tuple
    tol: float
    ds_max: float

    @property
    def time(self) -> float:
        """The lap time at ds [s]."""
        return self.times[0]

    @property
    def ok(self) -> bool:
        """Whether the error meets the tolerance (a nan error, no estimate, is not a failure)."""
        return not (self.error > self.tol)

    @property
    def error_pct(self) -> float:
        return 100.0 * self.error


def _lap_time(track, vehicle) -> float:
    from .qss import solve_qss

    return float(solve_qss(track, vehicle).time)


def _resample(track, ds):
    with warnings.catch_warnings():  # a bridge warning was given when the track was built
        warnings.simplefilter("ignore", OlapWarning)
        return track.resampled(ds)


def _richardson(t_coarse, t_fine):
    """T(0) from laps at steps 2 h and h (order ORDER)."""
    return t_fine + (t_fine - t_coarse) / (2.0 ** ORDER - 1.0)


def _estimate(track, vehicle):
    """(error, T(0), steps, times) of the track as it is (module docstring)."""
    h = track.ds
    t_h = _lap_time(track, vehicle)
    if h / 2.0 < MIN_DS:  # ds / 2 is not a step: the error of h from the laps at 2 h and h
        steps = (h, 2.0 * h)
        times = (t_h, _lap_time(_resample(track, 2.0 * h), vehicle))
        pairs = [(times[1], t_h)]
    else:
        steps = (h, h / 2.0) + ((h / 4.0,) if h / 4.0 >= MIN_DS else ())
        times = (t_h,) + tuple(_lap_time(_resample(track, x), vehicle) for x in steps[1:])
        pairs = list(zip(times[:-1], times[1:]))
    if not all(math.isfinite(t) and t > 0 for t in times):
        return math.nan, math.nan, steps, times
    t0s = [_richardson(a, b) for a, b in pairs]
    err = max(abs(t_h - t0) / t0 if t0 > 0 else math.inf for t0 in t0s)
    return err, t0s[-1], steps, times


def _nice_floor(ds):
    """ds rounded down to 0.1 m (0.01 m below 1 m), within the allowed range."""
    q = 0.1 if ds >= 1.0 else 0.01
    return min(MAX_DS, max(MIN_DS, round(math.floor(ds / q + 1e-9) * q, 2)))


def _error_at(track, vehicle, ds):
    """The estimated error of the track resampled at ds (inf when too coarse to build)."""
    try:
        return _estimate(_resample(track, ds), vehicle)[0]
    except TrackError:  # too coarse for the geometry itself (a segment table's arc)
        return math.inf


def _largest_ds(track, vehicle, tol, h, err):
    """The largest step found to meet tol. The error is ~ C ds^2 on average, but at coarse
    steps it also depends on where the nodes fall in the tightest corners, so it is not
    monotonic in ds (Monza: 0.9 % at 11.4 m, 0.1 % at 12.8 m). C is taken as the largest
    err / ds^2 seen, the next step tried is 0.95 sqrt(tol / C), and a step is accepted when it
    and PHASES of it (other node placements) all meet tol; ds itself when it passes and no
    larger step is found to."""
    c = max(err, 1e-12) / (h * h)
    best = h if err <= tol else None  # a step known to pass
    for _ in range(12):
        ds = _nice_floor(0.95 * math.sqrt(tol / c))
        if best is not None and ds <= best:
            return best
        for f in PHASES:
            x = _nice_floor(f * ds)
            e = _error_at(track, vehicle, x)
            if e > tol:
                c = max(c, e / (x * x)) if math.isfinite(e) else c / 0.8 ** 2
                break
        else:
            return ds
        if ds <= MIN_DS:
            return MIN_DS
    return best if best is not None else MIN_DS


def discretisation_error(track, vehicle, tol: float = MESH_TOL,
                         find_ds_max: bool = True) -> MeshEstimate:
    """The relative lap-time error of ``track``'s step for ``vehicle`` (QSS laps at ds, ds/2
    and ds/4, Richardson extrapolation of order 2; module docstring), and the largest step
    that meets ``tol`` (``_largest_ds``: more laps; ``find_ds_max=False`` skips it and leaves
    ds_max nan). Needs a track built by a ``Track`` constructor (``Track.resampled``)."""
    err, t0, steps, times = _estimate(track, vehicle)
    h = track.ds
    ds_max = _largest_ds(track, vehicle, tol, h, err) if find_ds_max and math.isfinite(err) \
        else math.nan
    return MeshEstimate(ds=h, error=err, time_extrapolated=t0, steps=steps, times=times,
                        tol=tol, ds_max=ds_max)


def check_mesh(track, vehicle, tol: float = MESH_TOL) -> MeshEstimate:
    """``discretisation_error``, raising a ``TrackError`` (one line: the track, its ds, the
    estimated lap-time error in % and the largest ds that works) when the error exceeds
    ``tol`` (relative; default ``MESH_TOL``). Returns the estimate otherwise, without the
    search for ds_max (nan): three QSS laps and two resamplings of the track."""
    est = discretisation_error(track, vehicle, tol, find_ds_max=False)
    if not est.ok:
        est = replace(est, ds_max=_largest_ds(track, vehicle, tol, est.ds, est.error))
        where = track.source or track.name
        what = f" for {track.name}" if track.source else ""
        laps = ", ".join(f"{x:.4g}" for x in est.steps)
        raise TrackError(
            f"{where}: ds = {est.ds:.4g} m is too coarse{what}: its lap time is off by about "
            f"{est.error_pct:.2f} % ({est.time:.3f} s vs {est.time_extrapolated:.3f} s at ds -> "
            f"0, Richardson extrapolation of the QSS laps at ds = {laps} m); allowed: an error "
            f"of at most {100 * tol:.2g} %, here ds <= {est.ds_max:g} m")
    return est
