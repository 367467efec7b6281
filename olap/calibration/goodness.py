"""Goodness of fit and uncertainty (see ``olap.calibration``): the chi-square test with the
effective sample counts of correlated residuals (Geyer 1992), the misfit and its likely causes,
the standard errors, correlations and identifiability (Bates & Watts, ch. 2), and the speed
residual by corner and straight."""
from __future__ import annotations

import math

import numpy as np

from .alignment import path_distance
from .targets import SHOW, TRACE, UNITS


CORRELATION_LIMIT = 0.95
CONDITION_LIMIT = 1e8  # of J^T J with J's columns scaled to unit norm
REL_ERROR_LIMIT = 0.5  # a standard error above half the value: not identified


BOUND_TOLERANCE = 1e-4  # of theta's range: a value this close to a bound is at it
MISFIT_RATIO = 2.0  # residuals this many times the stated noise (RMS) are a misfit ...
MISFIT_SIGNIFICANCE = 3.0  # ... when the excess is this many standard deviations of chance
MISFIT_FIGURE = 5.0  # a single figure this many sigma away is a misfit


def _effective_samples(r) -> float:
    """n / tau of a residual sequence, tau = 1 + 2 sum_k rho_k = -1 + 2 sum_m (rho_2m +
    rho_2m+1), summed while the pairs are positive (Geyer's initial positive sequence, Geyer
    1992, Stat. Sci. 7: a sum to the first negative rho stops early on the noise of the rho)."""
    n = len(r)
    if n < 4:
        return float(n)
    x = np.asarray(r, float) - np.mean(r)
    var = float(x @ x)
    if var <= 0:
        return float(n)
    f = np.fft.rfft(x, n=2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n] / var
    pairs = acf[: 2 * (n // 2)].reshape(-1, 2).sum(axis=1)
    stop = np.nonzero(pairs <= 0)[0]
    m = int(stop[0]) if len(stop) else len(pairs)
    tau = -1.0 + 2.0 * float(pairs[:m].sum())
    return float(min(max(n / max(tau, 1e-12), 1.0), n))


def goodness(model, sim, meas, n_params) -> dict:
    """The goodness-of-fit test of the module docstring: chi2, dof, reduced_chi2, n_eff,
    noise_ratio (trace kind -> RMS / sigma), figure_sigmas (figure -> |residual| / sigma),
    misfit and why (``reasons``)."""
    kinds = model.kinds()
    z = {k: (sim[k] - meas[k]) / model.sigma[k] for k in kinds}
    order = np.argsort(model.data.u) if model.data.u is not None else None
    chi2 = float(sum(float(v @ v) for v in z.values()))
    m = sum(len(v) for v in z.values())
    dof = m - n_params
    n_eff = 0.0
    ratio = {}
    reasons = []
    for k in kinds:
        if k in TRACE:
            ne = _effective_samples(z[k][order])
            n_eff += ne
            q = float(np.sqrt(np.mean(z[k] ** 2)))
            ratio[k] = q
            if _excess(q * q, ne):
                reasons.append(k)
        else:
            n_eff += len(z[k])
    figs = {k: float(np.max(np.abs(z[k]))) for k in kinds if k not in TRACE}
    red = chi2 / dof if dof > 0 else float("nan")
    if dof > 0 and _excess(red, max(n_eff - n_params, 1.0)):
        reasons.append("chi2")
    if dof <= 0 and figs and max(figs.values()) > MISFIT_RATIO:
        reasons.append("figures")
    reasons += [k for k, x in figs.items() if x > MISFIT_FIGURE and k not in reasons]
    return {"chi2": chi2, "dof": int(dof), "reduced_chi2": red, "n_eff": float(n_eff),
            "noise_ratio": ratio, "figure_sigmas": figs, "misfit": bool(reasons),
            "reasons": reasons}


def _excess(red, n_eff) -> bool:
    """A mean squared weighted residual ``red`` beyond the noise: above MISFIT_RATIO^2 and more
    than MISFIT_SIGNIFICANCE standard deviations (sqrt(2 / n_eff)) above 1."""
    return bool(red > MISFIT_RATIO ** 2
                and red > 1.0 + MISFIT_SIGNIFICANCE * math.sqrt(2.0 / max(n_eff, 1.0)))


def misfit_message(g, model, alignment, mode, line) -> str:
    """One line: the misfit's figures and its likely causes, the likeliest first."""
    figures = []
    for k, q in g["noise_ratio"].items():
        figures.append(f"{k} RMS {q * model.sigma[k] * SHOW[k]:.3g} {UNITS[k]} against sigma "
                       f"{model.sigma[k] * SHOW[k]:.3g} {UNITS[k]} ({q:.1f}x)")
    for k, q in g["figure_sigmas"].items():
        if q > 1.0:
            figures.append(f"{k} {q:.1f} sigma off")
    if g["dof"] > 0:
        figures.append(f"reduced chi-square {g['reduced_chi2']:.3g} with {g['dof']} degrees of "
                       f"freedom (~{g['n_eff']:.0f} independent samples)")
    causes = []
    from .alignment import QUALITY_MIN

    poor = alignment is not None and (mode == "none" or alignment.quality < QUALITY_MIN)
    if poor:
        causes.append("the log is not aligned to the track (its start offset, direction or "
                      "distance scale: align 'auto')" if mode != "auto" else
                      f"a log that matches this track at no alignment (r = "
                      f"{alignment.quality:.2f}: another circuit or layout, or the wrong lap)")
    causes.append({"fixed": "the wrong line (a centre line is no racing line: fit on the free "
                            "line, or the log's GPS line)",
                   "free": "the wrong line (a driver off the optimal line, or a log driven on "
                           "another: fit on the log's GPS line)",
                   "gps": "the wrong line (a GPS line rebuilt with errors: see its smoothing)"
                   }[line])
    causes.append("a model too simple for the car (or parameters that cannot move what is "
                  "wrong)")
    if alignment is not None and not poor:
        causes.append("a log not aligned to the track")
    causes.append("noise larger than stated (sigma)")
    return ("the residuals are far above the stated noise: " + "; ".join(figures)
            + ". Likely causes: " + ", ".join(causes))


def uncertainty(J, r, theta, lo, hi, names, p0, active=None, relative=None):
    """Standard errors (SI), correlation, identifiability and warnings; see the module doc.
    active: least_squares' active_mask (-1 / +1: at the lower / upper bound); relative: the
    first this many are tested against REL_ERROR_LIMIT (default all; the alignment's unknowns
    have no value to be relative to)."""
    relative = len(names) if relative is None else relative
    active = np.zeros(len(theta), int) if active is None else np.asarray(active, int)
    m, n = J.shape
    s2 = float(r @ r) / (m - n) if m > n else 1.0
    JtJ = J.T @ J
    norms = np.sqrt(np.diag(JtJ))
    warns = []
    ident = {k: True for k in names}
    with np.errstate(divide="ignore", invalid="ignore"):
        scaled = JtJ / np.outer(norms, norms)
    cond = np.linalg.cond(scaled) if np.all(norms > 0) else np.inf
    cov = s2 * np.linalg.pinv(JtJ)
    sd_theta = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(sd_theta, sd_theta)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    se = {k: abs(p0[k]) * float(sd_theta[i]) for i, k in enumerate(names)}
    for i, k in enumerate(names):
        if norms[i] == 0:
            ident[k] = False
            warns.append(f"{k}: the targets do not depend on it (zero sensitivity)")
            continue
        if i < relative and sd_theta[i] > REL_ERROR_LIMIT * abs(theta[i]):
            ident[k] = False
            warns.append(f"{k}: standard error {se[k]:.3g} is over "
                         f"{REL_ERROR_LIMIT:.0%} of its value: not identified by these data")
        span = BOUND_TOLERANCE * (hi[i] - lo[i])
        if active[i] != 0 or theta[i] <= lo[i] + span or theta[i] >= hi[i] - span:
            ident[k] = False
            warns.append(f"{k}: at its bound ({p0[k] * theta[i]:.5g}); the data push it further")
    for i, a in enumerate(names):
        for j in range(i + 1, n):
            if abs(corr[i, j]) > CORRELATION_LIMIT:
                ident[a] = ident[names[j]] = False
                warns.append(f"{a} and {names[j]} are correlated {corr[i, j]:+.3f}: the data "
                             f"fix a combination of them, not each")
    if cond > CONDITION_LIMIT:
        _, _, vt = np.linalg.svd(J / np.where(norms > 0, norms, 1.0))
        weak = [names[i] for i in np.nonzero(np.abs(vt[-1]) > 0.3)[0]]
        for k in weak:
            ident[k] = False
        warns.append(f"J^T J is near-singular (condition {cond:.2g}); not identified: "
                     f"{', '.join(weak)}")
    return se, corr, ident, warns


def speed_sections(track, lap, model):
    """Speed residual statistics by corner (``Track.corners``) and by the straights between."""
    d = model.data
    path = path_distance(lap)
    xq = model.positions(path)
    s_q = np.interp(xq, path, np.asarray(lap.s, float))  # centre-line s of each sample
    sim_v = np.interp(xq, path, lap.v)
    res = sim_v - d.trace["speed"]
    meas_v = d.trace["speed"]
    corners = track.corners()
    spans = []
    edges = sorted((float(c[1]), float(c[3]), f"T{c[0]} ({c[4]})") for c in corners)
    pos = 0.0
    k = 1
    for s0, s1, name in edges:
        if s0 > pos + 1.0:
            spans.append((pos, s0, f"straight {k}"))
            k += 1
        spans.append((s0, s1, name))
        pos = max(pos, s1)
    if track.length > pos + 1.0:
        spans.append((pos, track.length, f"straight {k}"))
    out = []
    for s0, s1, name in spans:
        sel = (s_q >= s0) & (s_q < s1)
        if not np.any(sel):
            continue
        r = res[sel] * 3.6
        out.append({"name": name, "start": s0, "end": s1, "samples": int(sel.sum()),
                    "bias_kmh": float(np.mean(r)), "rms_kmh": float(np.sqrt(np.mean(r * r))),
                    "min_measured_kmh": float(np.min(meas_v[sel]) * 3.6),
                    "min_sim_kmh": float(np.min(sim_v[sel]) * 3.6)})
    return tuple(out)
