"""Calibrating a car to a measured lap: weighted least squares over vehicle parameters.

``fit(track, vehicle, measured, parameters=[...])`` chooses the values of a few vehicle
parameters (any numeric parameter for the QSS; the OCP's NLP parameters for the optimal lap:
grip scales, aero areas, power or torque factor, mass, rolling resistance, efficiencies...) so
that the simulated lap matches a measured one (``olap.measured.MeasuredLap``) in the weighted
least-squares sense

    min_theta  sum_i ((sim_i(p(theta)) - meas_i) / sigma_i)^2,   p_j = theta_j p0_j,

with ``scipy.optimize.least_squares`` (trust-region reflective, bounds on theta). theta is the
ratio of each parameter to its starting value, so every unknown is of order one. The residuals
(``targets``):

* ``speed`` (also ``ax``, ``ay``): the measured trace, one residual per measured sample, against
  the simulated one at the same place. The place of each sample is the log's alignment to the
  simulated lap (``olap.alignment``: the start offset of its beacon along the track, its
  direction, and its distance scale error, found by cross-correlating the speed and curvature
  traces over every offset, both directions and a +-2.5 % range of scales) against the starting
  car's lap, then refined with the car: its shift [m] and scale [per mille] are unknowns of the
  least squares beside the car's parameters (``ALIGN_UNITS``, within +-``ALIGN_BOUND``), so the
  samples sit where the fitted car's lap puts them, and the car's standard errors include what
  the alignment leaves uncertain (``FitResult.alignment_errors``: the shift's and the scale's).
  A braking zone's speed changes by ~3 km/h per metre: an alignment 0.4 m off moves a fitted
  drag area by several standard errors. A log that runs the other way round to the track is
  fitted on the track reversed.
* ``time`` (lap time), ``top_speed``, ``min_speeds`` (the measured trace's corner minima, each
  against the simulated minimum in the same corner), ``energy`` (store energy per lap: fuel
  litres times the fuel's energy density, or battery kWh). A fit to summary figures only (a
  ``MeasuredLap.from_figures``) uses these alone, with at most as many parameters as figures.

sigma (``sigma=``): the standard deviation of each kind of residual in SI units; defaults in
``SIGMA`` (1 km/h on speeds, 0.5 m/s^2 on accelerations, 0.05 s on the lap time, 2 % of the
measured energy). With the true noise levels the fit is maximum likelihood.

Jacobians: the QSS by forward differences (a 1e-3 relative step: the QSS lap is piecewise
smooth in the parameters and costs milliseconds); the OCP from the parametric sensitivity of
its KKT conditions (``olap.ocp.gradients.lap_sensitivity``: one factorisation per iteration
instead of one solve per parameter).

Line (``line``): the line the car drove. A fit to a real lap uses the free racing line by default
(the OCP, ``line="free"``), or the log's own GPS line (``line="gps"``: the track rebuilt from the
lap's GPS trace, ``MeasuredLap.gps_track``, driven as a fixed line by the QSS, or the OCP with
``method="ocp"``). A centre-line fit (``method="qss"`` on a track's centre line, or
``line="fixed"``) is done only when asked for, with an ``OlapWarning``: a centre line is no
racing line (longer, tighter corners: the bundled LMP3 laps Estoril's centre line ~12 % slower than
its free line) and the fit makes up for it with too much grip. A track that is itself a GPS line
(``Track.from_gps``) is the driven line: no warning.

Goodness of fit (after every fit, ``FitResult.goodness``): the chi-square of the weighted
residuals, chi2 = |r|^2, with m - n degrees of freedom, and its reduced value chi2 / (m - n),
which is ~1 when the residuals are the stated noise; each trace's RMS over its sigma. Residuals of
a trace are correlated along the lap (a model error spans a braking zone, not a sample), so the
test's spread is taken from the effective sample count n_eff = n / (1 + 2 sum_k rho_k) of each
trace (rho_k its residuals' autocorrelation at lag k, summed up to the first lag where it turns
negative: Geyer's initial positive sequence, Geyer 1992, Stat. Sci. 7). A fit is a **misfit**
(``success=False``, ``status="misfit"``) when its residuals are ``MISFIT_RATIO`` = 2 times the
stated noise or more, and that excess is beyond the chance of n_eff samples: a reduced
chi-square or a trace's (RMS / sigma)^2 above MISFIT_RATIO^2 = 4 and above 1 + 3 sqrt(2 /
n_eff) (3 standard deviations of a chi-square's mean over n_eff independent samples), or a
single figure (lap time, top speed, energy) more than ``MISFIT_FIGURE`` = 5 sigma away. Its
message gives the figures and the likely causes: the log not aligned to the track, the wrong
line, a model too simple for the car, or noise larger than stated (``sigma``). A misfit's
parameters are identified by nothing.

Uncertainty (Bates & Watts, Nonlinear Regression Analysis, ch. 2): the covariance of theta is
s^2 (J^T J)^-1 with J the weighted Jacobian at the optimum and s^2 = |r|^2 / (m - n) the
residual variance (m residuals, n parameters; s^2 = 1 when m = n), hence standard errors and
the correlation matrix. A parameter the data cannot identify is flagged: |correlation| >
``CORRELATION_LIMIT`` with another, a near-singular J^T J (its condition number, of the
column-scaled J, above ``CONDITION_LIMIT``), a relative standard error above
``REL_ERROR_LIMIT``, or a value at its bound (least_squares' active bound, or within
``BOUND_TOLERANCE`` of it). Residuals of a speed trace are correlated in distance, so these errors
are lower bounds on the true ones: ``goodness["n_eff"]`` says by how much (the errors of n_eff
independent samples are sqrt(m / n_eff) times larger).
"""
from __future__ import annotations

import math
import re
import time as _time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import OlapError, ProblemError, SolverError, VehicleError

KWH = 3.6e6
TRACE = ("speed", "ax", "ay")
FIGURES = ("time", "top_speed", "min_speeds", "energy")
TARGETS = TRACE + FIGURES
SIGMA = {"speed": 1.0 / 3.6, "ax": 0.5, "ay": 0.5, "time": 0.05, "top_speed": 1.0 / 3.6,
         "min_speeds": 1.0 / 3.6, "energy": None}  # energy: ENERGY_SIGMA of the measured value
ENERGY_SIGMA = 0.02
UNITS = {"speed": "km/h", "ax": "m/s2", "ay": "m/s2", "time": "s", "top_speed": "km/h",
         "min_speeds": "km/h", "energy": "kWh"}
SHOW = {"speed": 3.6, "ax": 1.0, "ay": 1.0, "time": 1.0, "top_speed": 3.6, "min_speeds": 3.6,
        "energy": 1.0 / KWH}  # SI -> the unit shown
DEFAULT_BOUNDS = (0.5, 2.0)  # of theta = p / p0
FD_STEP = 1e-3  # relative forward-difference step of the QSS Jacobian
CORRELATION_LIMIT = 0.95
CONDITION_LIMIT = 1e8  # of J^T J with J's columns scaled to unit norm
REL_ERROR_LIMIT = 0.5  # a standard error above half the value: not identified
PENALTY = 1e3  # residual scale where the car cannot lap (a failed solve): the trust region shrinks
# least_squares' stops: a step below 1e-6 of theta (standard errors are ~1e-4 and up), a cost
# change below 1e-6 of the cost (the noise's share of it is ~1/sqrt(m)); tighter stops only
# spend evaluations on steps the data cannot tell apart
XTOL, FTOL, GTOL = 1e-6, 1e-6, 1e-8
OCP_TOL = 1e-8  # the sensitivities read the active set off the solution: solve it tightly
BOUND_TOLERANCE = 1e-4  # of theta's range: a value this close to a bound is at it
MISFIT_RATIO = 2.0  # residuals this many times the stated noise (RMS) are a misfit ...
MISFIT_SIGNIFICANCE = 3.0  # ... when the excess is this many standard deviations of chance
MISFIT_FIGURE = 5.0  # a single figure this many sigma away is a misfit
# the alignment's unknowns fitted with the car, counted from the first alignment in these units
# (metres of shift, per mille of scale: of the order of the car's theta), within +-ALIGN_BOUND
ALIGN_UNITS = {"shift": 1.0, "scale": 1e-3}
ALIGN_BOUND = 25.0  # units: +-25 m, +-2.5 %
ALIGN_STEP = 1e-3  # units: the forward-difference step of the alignment's columns (1 mm, 1e-6)
LINES = ("free", "fixed", "gps")
LINE_NAMES = {"free": "free line", "fixed": "centre line", "gps": "GPS line"}
MIN_PROMINENCE = 15.0 / 3.6  # m/s: a corner minimum of the measured speed trace stands out by this
FIT_MARKER = "# --- olap fit"


# ============================================================================ result
@dataclass(frozen=True)
class FitResult:
    """The outcome of ``fit``: like ``scipy.optimize.OptimizeResult``, ``success``, ``status``,
    ``message``, then the data.

    parameters: the fitted names (a tied group such as a two-track car's ``tyre.lambda_muy``
    moves its members, ``groups[name]``, by one factor); initial, values, std_errors: SI values
    by name; correlation: (n, n); identifiable: name -> bool and ``warnings``: why not;
    vehicle, lap: the fitted car and its lap; initial_lap; measured; residuals: kind -> (sim -
    measured) in SI at the optimum; sections: residual statistics of the speed trace by corner
    and straight; figures: kind -> (measured, initial, fitted) in SI; cost (1/2 sum of the
    squared weighted residuals), nfev, njev, wall_time, method, line ("free", "fixed": the
    track's centre line, or "gps": the log's GPS line); the log's alignment: shift [m] (the
    track's s at the log's first sample, on the track as given), scale (distance along the line
    per metre logged), reversed (the log runs the other way round: the fit drove the track
    reversed, ``track``), alignment (``olap.alignment.Alignment`` on the fitted lap's line, or
    None for figures); goodness: the goodness-of-fit test (chi2, dof, reduced_chi2, n_eff,
    noise_ratio: kind -> RMS / sigma, figure_sigmas: kind -> |residual| / sigma, misfit)."""

    success: bool
    status: str
    message: str
    parameters: tuple
    groups: dict
    initial: dict
    values: dict
    std_errors: dict
    correlation: np.ndarray
    identifiable: dict
    warnings: tuple
    vehicle: object
    lap: object
    initial_lap: object
    measured: object
    residuals: dict
    sections: tuple
    figures: dict
    targets: tuple
    sigma: dict
    cost: float
    initial_cost: float
    nfev: int
    njev: int
    wall_time: float
    method: str
    line: str
    shift: float = 0.0
    bounds: dict = field(default_factory=dict)
    initial_residuals: dict = field(default_factory=dict)
    predictions: dict = field(default_factory=dict)  # kind -> (measured, fitted): figures the
    #                                                 measured lap has that were not fitted
    trace_s: np.ndarray | None = None  # centre-line s [m] of each measured sample (fitted lap)
    scale: float = 1.0
    reversed: bool = False
    alignment: object = None
    goodness: dict = field(default_factory=dict)
    track: object = None
    alignment_errors: dict = field(default_factory=dict)  # "shift" [m], "scale": std errors

    @property
    def line_name(self) -> str:
        """'QSS, centre line', 'OCP, free line', 'QSS, GPS line'..."""
        return f"{self.method.upper()}, {LINE_NAMES.get(self.line, self.line)}"

    def table(self) -> str:
        """The fitted values with their standard errors, the alignment, the goodness of fit and
        the residuals, as text."""
        w = max([12] + [len(n) + 2 for n in self.parameters])
        misfit = self.goodness.get("misfit", False)
        out = [f"fit: {self.status} ({self.message if not misfit else 'see below'}); "
               f"{self.line_name}, {self.nfev} evaluations, {self.wall_time:.1f} s",
               f"{'parameter':<{w}}{'initial':>12}{'fitted':>12}{'std err':>11}{'change':>9}"
               f"  identified"]
        for n in self.parameters:
            p0, p, se = self.initial[n], self.values[n], self.std_errors[n]
            ch = (p / p0 - 1) * 100 if p0 else float("nan")
            out.append(f"{n:<{w}}{p0:>12.5g}{p:>12.5g}{se:>11.2g}{ch:>8.2f}%  "
                       f"{_identified_word(self, n)}")
        if len(self.parameters) > 1:
            out.append("correlation: " + "; ".join(
                f"{a}/{b} {self.correlation[i, j]:+.2f}"
                for i, a in enumerate(self.parameters) for j, b in enumerate(self.parameters)
                if j > i))
        out.append(f"{'target':<12}{'measured':>12}{'initial':>12}{'fitted':>12}  unit")
        for kind, (m, a, b) in self.figures.items():
            k = SHOW[kind]
            out.append(f"{kind:<12}{m * k:>12.4g}{a * k:>12.4g}{b * k:>12.4g}  {UNITS[kind]}")
        for kind, (m, b) in self.predictions.items():
            k = SHOW[kind]
            out.append(f"{kind:<12}{m * k:>12.4g}{'':>12}{b * k:>12.4g}  {UNITS[kind]} "
                       f"(not fitted: {(b / m - 1) * 100:+.1f} %)")
        for kind, rms, bias, n in self._trace_stats():
            out.append(f"{kind} trace: RMS {rms:.3g} {UNITS[kind]} = {rms / (self.sigma[kind] * SHOW[kind]):.2f} "
                       f"sigma, bias {bias:+.3g} over {n} samples")
        if self.alignment is not None:
            e = self.alignment_errors
            out.append(f"alignment: shift {self.shift:.1f}"
                       + (f" ± {e['shift']:.2g}" if "shift" in e else "")
                       + f" m, scale {self.scale:.5f}"
                       + (f" ± {e['scale']:.1g}" if "scale" in e else "")
                       + f", reversed {'yes' if self.reversed else 'no'} ({self.alignment.mode};"
                       f" r = {self.alignment.quality:.3f})")
        if self.goodness:
            out.append("goodness of fit: " + goodness_line(self.goodness))
        for w_ in self.warnings:
            out.append(f"warning: {w_}")
        if misfit:
            out.append(f"misfit: {self.message}")
        return "\n".join(out)

    def _trace_stats(self):
        """(kind, RMS, bias, samples) of each fitted trace's residual, in its shown unit."""
        for kind in TRACE:
            if kind in self.residuals:
                r = self.residuals[kind] * SHOW[kind]
                yield kind, float(np.sqrt(np.mean(r * r))), float(np.mean(r)), len(r)

    def _at_bound(self, name) -> bool:
        lo, hi = self.bounds.get(name, (None, None))
        if lo is None:
            return False
        p, span = self.values[name], abs(hi - lo)
        return bool(p <= lo + BOUND_TOLERANCE * span or p >= hi - BOUND_TOLERANCE * span)

    def sections_table(self) -> str:
        """Speed residual (sim - measured) by corner and straight, km/h."""
        if not self.sections:
            return ""
        lines = [f"{'section':<16}{'from m':>8}{'to m':>8}{'samples':>8}{'bias':>8}{'RMS':>7}"
                 f"{'min meas':>10}{'min sim':>9}"]
        for s in self.sections:
            lines.append(f"{s['name']:<16}{s['start']:>8.0f}{s['end']:>8.0f}{s['samples']:>8d}"
                         f"{s['bias_kmh']:>+8.2f}{s['rms_kmh']:>7.2f}"
                         f"{s['min_measured_kmh']:>10.1f}{s['min_sim_kmh']:>9.1f}")
        return "\n".join(lines)

    def as_dict(self) -> dict:
        """JSON-ready summary (SI values; times in s, speeds in m/s, energy in J)."""
        return {
            "success": self.success, "status": self.status, "message": self.message,
            "method": self.method, "line": self.line, "targets": list(self.targets),
            "parameters": {n: {"initial": self.initial[n], "value": self.values[n],
                               "std_error": self.std_errors[n],
                               "identifiable": self.identifiable[n],
                               "at_bound": self._at_bound(n),
                               "members": list(self.groups[n]),
                               "bounds": list(self.bounds.get(n, (None, None)))}
                           for n in self.parameters},
            "correlation": np.asarray(self.correlation).tolist(),
            "warnings": list(self.warnings),
            "figures": {k: {"measured": m, "initial": a, "fitted": b}
                        for k, (m, a, b) in self.figures.items()},
            "predictions": {k: {"measured": m, "simulated": b}
                            for k, (m, b) in self.predictions.items()},
            "trace_rms": {k: rms / SHOW[k] for k, rms, _b, _n in self._trace_stats()},
            "sections": list(self.sections), "sigma": dict(self.sigma),
            "cost": self.cost, "initial_cost": self.initial_cost, "nfev": self.nfev,
            "njev": self.njev, "wall_time": self.wall_time, "shift_m": self.shift,
            "scale": self.scale, "reversed": self.reversed,
            "alignment": None if self.alignment is None else self.alignment.as_dict(),
            "goodness": dict(self.goodness), "line_name": self.line_name,
        }

    def record(self) -> str:
        """The fit as TOML comment lines, for the fitted vehicle file."""
        lines = [f"{FIT_MARKER}: what was fitted, to what, and the residuals",
                 f"# method: {self.method}, {LINE_NAMES.get(self.line, self.line)}"
                 + f"; measured: {getattr(self.measured, 'name', 'measured')}; targets: "
                 + ", ".join(self.targets) + f"; status: {self.status}"]
        for n in self.parameters:
            lines.append(f"#   {n}: {self.initial[n]:.6g} -> {self.values[n]:.6g} "
                         f"(std error {self.std_errors[n]:.2g}"
                         + ("" if self.identifiable[n] else ", NOT identified")
                         + (", at its bound" if self._at_bound(n) else "") + ")")
        for kind, (m, _a, b) in self.figures.items():
            k = SHOW[kind]
            lines.append(f"#   {kind}: measured {m * k:.5g}, fitted {b * k:.5g} {UNITS[kind]} "
                         f"({(b / m - 1) * 100 if m else float('nan'):+.2f} %)")
        for kind, (m, b) in self.predictions.items():
            k = SHOW[kind]
            lines.append(f"#   {kind} (not fitted, predicted): measured {m * k:.5g}, "
                         f"simulated {b * k:.5g} {UNITS[kind]} ({(b / m - 1) * 100:+.1f} %)")
        for kind, rms, _bias, _n in self._trace_stats():
            lines.append(f"#   {kind} trace RMS {rms:.3g} {UNITS[kind]}")
        if self.alignment is not None:
            lines.append(f"#   alignment: shift {self.shift:.1f} m, scale {self.scale:.5f}, "
                         f"reversed {'yes' if self.reversed else 'no'}")
        if self.goodness:
            lines.append("#   goodness of fit: " + goodness_line(self.goodness))
        for w_ in self.warnings:
            lines.append(f"#   warning: {w_}")
        lines.append(f"{FIT_MARKER} end")
        return "\n".join(lines) + "\n"

    def to_toml(self, path, source, overrides=None) -> Path:
        """Write the fitted vehicle as TOML to ``path`` (atomically): the text of ``source``
        (the vehicle or problem file the car was read from, comments kept) with ``overrides``
        (dotted file key -> value, e.g. a ``--set vehicle.mass=1050`` of the run) and the
        fitted values put in place, and the fit recorded in comments at the top. The text is
        read back before it is written: it must load as this fit's car, every NLP parameter
        equal."""
        return write_fitted_vehicle(self, source, path, overrides)


def _identified_word(result, name) -> str:
    """The table's 'identified' cell: yes only for an identified parameter of a good fit."""
    if result.goodness.get("misfit"):
        return "no (misfit)"
    if result._at_bound(name):
        return "NO (at bound)"
    return "yes" if result.identifiable[name] else "NO"


def goodness_line(g: dict) -> str:
    """One line of a goodness-of-fit test (``FitResult.goodness``)."""
    if g.get("dof", 0) > 0:
        head = (f"reduced chi-square {g['reduced_chi2']:.3g} ({g['dof']} degrees of freedom; "
                f"~{g['n_eff']:.0f} independent samples)")
    else:
        head = f"chi-square {g['chi2']:.3g} (as many residuals as parameters)"
    parts = [head] + [f"{k} RMS {x:.2f} sigma" for k, x in g.get("noise_ratio", {}).items()]
    parts += [f"{k} {x:.1f} sigma off" for k, x in g.get("figure_sigmas", {}).items()
              if x >= 1.0]
    return "; ".join(parts) + (": MISFIT" if g.get("misfit") else "")


# ============================================================================ parameters
def parameter_groups(vehicle, names) -> dict:
    """name -> the car's parameters it moves, scaled by one common factor (their ratios stay
    as authored). A car's own parameter is a group of one; a name that is not one but whose
    per-axle forms are (``tyre.lambda_muy`` on a two-track car: ``tyre_front.lambda_muy`` and
    ``tyre_rear.lambda_muy``) ties the axles; names joined by '+' are tied
    (``tyre.lambda_mux+tyre.lambda_muy``: one grip scale). ``power`` is the car's power
    parameter."""
    from .vehicle.powertrain import POWER_PARAMETER
    from .ocp.parameters import check_parameter_names

    if not names:
        raise ProblemError("fit: no parameters given; name the vehicle parameters to fit, e.g. "
                           "tyre.lambda_muy, aero.cda, powertrain.torque_factor")
    if isinstance(names, str):
        names = [names]
    out = {}
    for raw in names:
        label = "+".join(p.strip().removeprefix("vehicle.") for p in str(raw).split("+"))
        members = []
        for part in label.split("+"):
            key = POWER_PARAMETER[vehicle.powertrain.kind] if part == "power" else part
            expanded = _axle_members(vehicle, key)
            if expanded is None:
                check_parameter_names(vehicle, [key])
                expanded = (key,)
            members += expanded
        for m in members:
            if members.count(m) > 1 or any(m in g for g in out.values()):
                raise ProblemError(f"fit: parameter '{m}' is given twice (in '{raw}')")
        if label == "power":
            label = members[0]
        out[label] = tuple(members)
    return out


def _axle_members(vehicle, key):
    head, dot, tail = key.partition(".")
    if not dot:
        return None
    try:
        vehicle.get(key)
        return None
    except (VehicleError, AttributeError):
        pass
    members = []
    for axle in ("front", "rear"):
        name = f"{head}_{axle}.{tail}"
        try:
            val = vehicle.get(name)
        except (VehicleError, AttributeError):
            return None
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            return None
        members.append(name)
    return tuple(members)


def _bounds_of(vehicle, groups, bounds):
    """(lo, hi) of theta per group, from ``bounds`` (SI values of the group's first member) or
    DEFAULT_BOUNDS, kept inside each member's domain (efficiencies and fractions <= 1)."""
    bounds = dict(bounds or {})
    for name in bounds:
        key = str(name).removeprefix("vehicle.")
        if key not in groups and name not in groups:
            raise ProblemError(f"fit: bounds given for '{name}', which is not fitted; fitted: "
                               f"{', '.join(groups)}")
    lo, hi = [], []
    for name, members in groups.items():
        p0 = float(vehicle.get(members[0]))
        if p0 == 0:
            raise ProblemError(f"fit: parameter '{name}' starts at 0; the fit scales parameters "
                               f"from their starting values, so give it a nonzero start")
        b = bounds.get(name, bounds.get(f"vehicle.{name}"))
        if b is None:
            t_lo, t_hi = DEFAULT_BOUNDS
        else:
            try:
                a, c = (float(x) for x in b)
            except (TypeError, ValueError):
                raise ProblemError(f"fit: bounds of '{name}' = {b!r}: expected (low, high) in "
                                   f"SI units") from None
            t_lo, t_hi = sorted((a / p0, c / p0))
            if not t_lo <= 1.0 <= t_hi:
                raise ProblemError(f"fit: bounds of '{name}' ({a:g}, {c:g}) exclude its "
                                   f"starting value {p0:g}")
        for m in members:
            if m.endswith(("efficiency", "fraction")):
                t_hi = min(t_hi, 1.0 / float(vehicle.get(m)))
        lo.append(t_lo)
        hi.append(max(t_hi, t_lo + 1e-9))
    return np.array(lo), np.array(hi)


def _car_at(vehicle, groups, p0, theta):
    values = {}
    for (name, members), t in zip(groups.items(), theta):
        for m in members:
            values[m] = p0[m] * float(t)
    return vehicle.with_params(values)


# ============================================================================ targets
@dataclass(frozen=True)
class _Data:
    """What the residuals are taken against: the measured trace (distance fraction u in [0, 1)
    of each sample, its values) and the figures (SI)."""

    u: np.ndarray | None
    trace: dict
    figures: dict
    corners: tuple  # (u0, u1, u_min) of each measured corner minimum's window
    length: float | None
    speed: np.ndarray | None = None  # the measured speed trace (for min_speeds, alignment)


def _measured_data(measured, vehicle, targets):
    has_trace = getattr(measured, "has_trace", False)
    trace, figures, u, corners = {}, {}, None, ()
    length = None
    if has_trace:
        s = np.asarray(measured.s, float)
        length = float(measured.length)
        u = (s - s[0]) / length
        for kind in TRACE:
            if kind in targets:
                arr = getattr(measured, "v" if kind == "speed" else kind, None)
                if arr is None:
                    raise ProblemError(f"fit: target '{kind}' but the measured lap has no "
                                       f"{kind} channel")
                trace[kind] = np.asarray(arr, float)
    if "time" in targets:
        figures["time"] = float(measured.time)
    if "top_speed" in targets:
        figures["top_speed"] = float(measured.top_speed)
    if "energy" in targets:
        e = measured.energy_kwh
        if e is None and measured.fuel_litres is not None:
            density = getattr(vehicle.powertrain, "fuel_energy_density", None)
            if density is None:
                raise ProblemError("fit: the measured lap gives fuel litres but the car has no "
                                   "fuel_energy_density (an electric car: give energy_kwh)")
            e = measured.fuel_litres * density
        if e is None:
            raise ProblemError("fit: target 'energy' but the measured lap has no energy or fuel "
                               "figure (fuel_litres= / energy_kwh=, or a fuel/energy column)")
        figures["energy"] = float(e) * KWH
    if "min_speeds" in targets:
        if not has_trace:
            raise ProblemError("fit: target 'min_speeds' needs a measured speed trace")
        corners = _corner_windows(u, np.asarray(measured.v, float))
        if not corners:
            raise ProblemError("fit: target 'min_speeds': no corner minimum stands out by "
                               f"{MIN_PROMINENCE * 3.6:.0f} km/h in the measured trace")
    speed = np.asarray(measured.v, float) if has_trace else None
    return _Data(u=u, trace=trace, figures=figures, corners=corners, length=length,
                 speed=speed)


def _corner_windows(u, v):
    """(u_lo, u_hi, u_min) windows around each local minimum of the measured speed that is at
    least MIN_PROMINENCE below the maxima on both sides (scipy.signal.find_peaks on -v)."""
    from scipy.signal import find_peaks

    idx, props = find_peaks(-v, prominence=MIN_PROMINENCE)
    out = []
    for i, lb, rb in zip(idx, props["left_bases"], props["right_bases"]):
        out.append((float(u[lb]), float(u[rb]), float(u[i])))
    return tuple(out)


def _resolve_targets(measured, targets):
    has_trace = getattr(measured, "has_trace", False)
    if targets is None:
        if has_trace:
            targets = ("speed", "time")
        else:
            targets = tuple(k for k, ok in (
                ("time", True), ("top_speed", measured.figures.get("top_speed") is not None
                                 if measured.figures else False),
                ("energy", measured.energy_kwh is not None or measured.fuel_litres is not None))
                if ok)
    if isinstance(targets, str):
        targets = tuple(t.strip() for t in targets.split(",") if t.strip())
    targets = tuple(targets)
    for t in targets:
        if t not in TARGETS:
            from .errors import did_you_mean

            raise ProblemError(f"fit: target '{t}'{did_you_mean(t, TARGETS)}; allowed: "
                               f"{', '.join(TARGETS)}")
        if t in TRACE and not has_trace:
            raise ProblemError(f"fit: target '{t}' needs a measured trace; this lap has summary "
                               f"figures only (targets for it: time, top_speed, energy)")
    if not targets:
        raise ProblemError("fit: nothing to fit to (no targets)")
    return tuple(dict.fromkeys(targets))


def _sigmas(sigma, data):
    out = {}
    sigma = dict(sigma or {})
    for k in sigma:
        if k not in TARGETS:
            raise ProblemError(f"fit: sigma for '{k}': allowed: {', '.join(TARGETS)}")
    for k in list(data.trace) + list(data.figures) + (["min_speeds"] if data.corners else []):
        val = sigma.get(k, SIGMA[k])
        if val is None:  # energy: a fraction of the measured value
            val = ENERGY_SIGMA * abs(data.figures["energy"])
        val = float(val)
        if not val > 0:
            raise ProblemError(f"fit: sigma of '{k}' = {val!r}: must be > 0 (SI units)")
        out[k] = val
    return out


# ============================================================================ simulation
def _path(lap):
    """Distance along the lap's own line at each node [m] (``olap.alignment.path_distance``)."""
    from .alignment import path_distance

    return path_distance(lap)


def _interp_matrix(xq, xp, closed):
    """Sparse linear-interpolation weights W with W @ f(xp) = np.interp(xq, xp, f)."""
    import scipy.sparse as sp

    xq = np.asarray(xq, float)
    j = np.clip(np.searchsorted(xp, xq, side="right") - 1, 0, len(xp) - 2)
    w = np.clip((xq - xp[j]) / (xp[j + 1] - xp[j]), 0.0, 1.0)
    rows = np.arange(len(xq))
    return sp.csr_matrix((np.concatenate([1 - w, w]), (np.concatenate([rows, rows]),
                                                      np.concatenate([j, j + 1]))),
                         shape=(len(xq), len(xp)))


class _Model:
    """The simulated side: residuals of a lap and, for the OCP, their Jacobian."""

    def __init__(self, track, vehicle, groups, data, sigma, method, line, ipopt):
        self.track, self.vehicle, self.groups = track, vehicle, groups
        self.data, self.sigma, self.method, self.line = data, sigma, method, line
        self.ipopt = dict({"tol": OCP_TOL}, **(ipopt or {}))
        self.u0, self.k = 0.0, 1.0  # the alignment: sample place = (u0 + k u) mod 1 of the line
        self.n_car = len(groups)
        self.nuisance = ()  # the alignment's unknowns fitted with the car ("shift", "scale")
        self.base = (0.0, 1.0, 1.0)  # (u0, k, line length [m]) they are counted from
        self.p0 = {m: float(vehicle.get(m)) for ms in groups.values() for m in ms}
        self.ocp = None
        self.warm = None
        self.cache = {}
        self.nfev = 0
        self.failures = 0
        self._measured = None
        if method == "ocp":
            from .ocp import LapOCP

            self.ocp = LapOCP(track, vehicle, line=line)

    # -------------------------------------------------------------- laps
    def lap(self, theta):
        theta = np.asarray(theta, float)[:self.n_car]
        key = tuple(np.round(theta, 15))
        if key in self.cache:
            return self.cache[key]
        self.nfev += 1
        try:
            car = _car_at(self.vehicle, self.groups, self.p0, theta)
            if self.method == "qss":
                from .qss import solve_qss

                lap = solve_qss(self.track, car)
            else:
                lap = self.ocp.solve(car, warm_start=self.warm, ipopt=self.ipopt)
                if lap.success and lap.solution is not None:
                    self.warm = lap
        except (VehicleError, SolverError) as exc:
            lap = exc
        if not isinstance(lap, Exception) and not lap.success:
            lap = SolverError(f"{lap.status}: {lap.message}")
        if len(self.cache) > 64:
            self.cache.clear()
        self.cache[key] = lap
        return lap

    # -------------------------------------------------------------- residuals
    def sim_values(self, lap):
        """kind -> simulated values at the measured points / figures, SI."""
        from .lap.energy import energy

        d, out = self.data, {}
        if d.trace or d.corners:
            path = _path(lap)
            xq = self._positions(path)
            W = _interp_matrix(xq, path, lap.closed)
            for kind in d.trace:
                arr = lap.v if kind == "speed" else getattr(lap, kind)
                out[kind] = W @ np.asarray(arr, float)
            if d.corners:
                out["min_speeds"] = np.array([self._corner_min(lap, path, c)[0]
                                              for c in d.corners])
        if "time" in d.figures:
            out["time"] = np.array([lap.time])
        if "top_speed" in d.figures:
            out["top_speed"] = np.array([lap.top_speed])
        if "energy" in d.figures:
            out["energy"] = np.array([energy(lap, lap.vehicle).store_kwh * KWH])
        return out

    def align_to(self, alignment, nuisance=()):
        """Place the samples by ``alignment`` (``olap.alignment.Alignment``, forward), and fit
        the ``nuisance`` unknowns of it with the car: "shift" [m] and "scale" [per mille] from
        it (``ALIGN_UNITS``), the last entries of theta."""
        self.u0, self.k = float(alignment.u0), float(alignment.k)
        self.base = (self.u0, self.k, float(alignment.path_length))
        self.nuisance = tuple(nuisance)

    def _set_nuisance(self, theta):
        a = np.asarray(theta, float)[self.n_car:]
        u0, k, length = self.base
        for name, x in zip(self.nuisance, a):
            if name == "shift":
                u0 = self.base[0] + x * ALIGN_UNITS["shift"] / length
            else:
                k = self.base[1] * (1.0 + x * ALIGN_UNITS["scale"])
        self.u0, self.k = u0, k

    def _fraction(self, u):
        return np.mod(self.u0 + self.k * np.asarray(u, float), 1.0)

    def _positions(self, path):
        return self._fraction(self.data.u) * path[-1]

    def _corner_min(self, lap, path, c):
        """(min speed, node index) of the simulated lap inside a measured corner window."""
        lo, hi = self._fraction(np.array(c[:2])) * path[-1]
        inside = (path >= lo) & (path <= hi) if lo <= hi else (path >= lo) | (path <= hi)
        idx = np.nonzero(inside)[0]
        if len(idx) == 0:
            idx = np.array([int(np.argmin(np.abs(path - lo)))])
        k = idx[int(np.argmin(lap.v[idx]))]
        return float(lap.v[k]), int(k)

    def measured_values(self):
        """kind -> the measured values the residuals are taken against, SI (fixed: made once)."""
        if self._measured is None:
            self._measured = self._measured_values()
        return self._measured

    def _measured_values(self):
        d, out = self.data, {}
        for kind, arr in d.trace.items():
            out[kind] = arr
        if d.corners:
            out["min_speeds"] = np.array([d.speed[np.argmin(np.abs(d.u - c[2]))]
                                          for c in d.corners])
        for kind, val in d.figures.items():
            out[kind] = np.array([val])
        return out

    def kinds(self):
        return list(self.data.trace) + (["min_speeds"] if self.data.corners else []) + \
            list(self.data.figures)

    def residual(self, theta):
        self._set_nuisance(theta)
        lap = self.lap(theta)
        meas = self.measured_values()
        if isinstance(lap, Exception):
            self.failures += 1
            n = sum(len(meas[k]) for k in self.kinds())
            return np.full(n, PENALTY)
        sim = self.sim_values(lap)
        return np.concatenate([(sim[k] - meas[k]) / self.sigma[k] for k in self.kinds()])

    # -------------------------------------------------------------- Jacobians
    def jacobian(self, theta):
        if self.method == "qss":
            return self._fd_jacobian(theta)
        self._set_nuisance(theta)
        lap = self.lap(theta)
        if isinstance(lap, Exception) or lap.solution is None:
            return self._fd_jacobian(theta)
        from .ocp.gradients import lap_sensitivity

        members = [m for ms in self.groups.values() for m in ms]
        S = lap_sensitivity(lap, members)
        col = {m: i for i, m in enumerate(S.parameters)}
        d = self.data
        path = _path(lap)
        blocks = {}
        if d.trace:
            W = _interp_matrix(self._positions(path), path, lap.closed)
            for kind in d.trace:
                if kind != "speed":
                    return self._fd_jacobian(theta)  # ax, ay: no closed-form sensitivity here
                blocks[kind] = W @ S.dv
        if d.corners:
            rows = [S.dv[self._corner_min(lap, path, c)[1]] for c in d.corners]
            blocks["min_speeds"] = np.array(rows)
        if "time" in d.figures:
            blocks["time"] = S.dT[None, :]
        if "top_speed" in d.figures:
            blocks["top_speed"] = S.dv[int(np.argmax(lap.v))][None, :]
        if "energy" in d.figures:
            blocks["energy"] = S.dE[None, :]
        Jp = np.vstack([blocks[k] / self.sigma[k] for k in self.kinds()])  # d r / d p_member
        J = np.zeros((Jp.shape[0], len(theta)))
        for j, (name, ms) in enumerate(self.groups.items()):
            for m in ms:
                J[:, j] += Jp[:, col[m]] * self.p0[m]
        if self.nuisance:  # the alignment's columns: the same lap, the samples moved
            cols = range(self.n_car, len(theta))
            J[:, self.n_car:] = self._fd_jacobian(theta, self.residual(theta), cols)[:, self.n_car:]
        return J

    def _fd_jacobian(self, theta, r0=None, columns=None):
        """Forward differences: a FD_STEP relative step of the car's theta (a solve each), an
        ALIGN_STEP of the alignment's (the lap cached: an interpolation each)."""
        theta = np.asarray(theta, float)
        r0 = self.residual(theta) if r0 is None else r0
        J = np.zeros((len(r0), len(theta)))
        for j in range(len(theta)) if columns is None else columns:
            h = FD_STEP * max(abs(theta[j]), 1e-3) if j < self.n_car else ALIGN_STEP
            t = theta.copy()
            t[j] += h
            J[:, j] = (self.residual(t) - r0) / h
        self._set_nuisance(theta)
        return J


# ============================================================================ fit
def fit(track, vehicle, measured, *, parameters, method: str | None = None,
        line: str | None = None, targets=None, sigma: dict | None = None,
        bounds: dict | None = None, align="auto", ipopt: dict | None = None,
        max_nfev: int | None = None, progress=None, gps: dict | None = None) -> FitResult:
    """Fit ``parameters`` of ``vehicle`` so that its lap on ``track`` matches ``measured``; see
    the module docstring.

    parameters: vehicle parameter names (``olap.ocp.parameters.resolve_parameters`` forms, a tied
    per-axle group such as ``tyre.lambda_muy`` on a two-track car, or ``power``); method:
    "qss" or "ocp"; line: "free" (the racing line inside the track's width: the OCP), "fixed"
    (the track's centre line: an ``OlapWarning`` says it is no racing line, unless the track
    is a GPS line) or "gps" (the log's own GPS line, ``MeasuredLap.gps_track`` at the track's
    step, with the keyword arguments ``gps``, e.g. ``{"smoothing": 1.5}``). Default: the free
    line (method "ocp"); method "qss" alone drives the centre line, and a fixed or GPS line
    defaults to the QSS. A track that is a GPS line (``Track.from_gps``) is driven as given.
    targets: residual kinds (default: speed trace and lap time for a trace, the figures given
    for a summary lap); sigma: kind -> standard deviation (SI); bounds: name -> (low, high) in
    SI (default 0.5x to 2x the start, inside the parameter's domain); align: how the log's
    samples are placed on the simulated line (``olap.alignment``): "auto" (default: start
    offset, direction and distance scale estimated, and refined to the fitted lap), "shift"
    (the start offset only, forward, the distance scaled to the line), "scale" (the distance
    scaled to the line's length from the track's s = 0, forward: the default before alignment
    was estimated), "none" (the distance as logged, from s = 0), or an
    ``olap.alignment.Alignment`` (applied as given; it must be forward, on this track); ipopt:
    options of the OCP solves; max_nfev: least_squares' limit per round (default 100 x
    parameters); progress: a callable ``progress(evaluations, cost)`` after each evaluation."""
    from scipy.optimize import least_squares

    from . import alignment as _al

    t0 = _time.perf_counter()
    method, line = resolve_line(method, line, track)
    mode = _align_mode(align)
    groups = parameter_groups(vehicle, parameters)
    if method == "ocp":
        from .ocp.parameters import resolve_parameters

        resolve_parameters(vehicle, [m for ms in groups.values() for m in ms])
    targets = _resolve_targets(measured, targets)
    data = _measured_data(measured, vehicle, targets)
    if data.u is None and not (isinstance(align, str) and align == "auto"):
        raise ProblemError(f"fit: align = {align!r} is for a measured trace; this lap has "
                           f"summary figures only")
    sig = _sigmas(sigma, data)
    lo, hi = _bounds_of(vehicle, groups, bounds)
    if line == "gps" and "gps" not in track.info:
        track = _gps_track(measured, track, gps)
    elif gps:
        raise ProblemError("fit: gps options are for line = 'gps'")
    if line == "fixed" and "gps" not in track.info:
        _warn_centre_line(method)
    model = _Model(track, vehicle, groups, data, sig, method, line, ipopt)
    n_res = sum(len(v) for v in model.measured_values().values())
    if n_res < len(groups):
        raise ProblemError(f"fit: {len(groups)} parameters but only {n_res} measured "
                           f"figure(s) ({', '.join(model.kinds())}): fit at most {n_res}, or "
                           f"add a speed trace")
    theta0 = np.ones(len(groups))
    lap0 = model.lap(theta0)
    if isinstance(lap0, Exception):
        raise SolverError(f"fit: the starting car does not lap: {lap0}")
    given_track, alignment = track, None
    if data.u is not None:
        alignment = _first_alignment(align, mode, lap0, measured)
        if alignment.reversed:  # the log runs the other way round: drive the track so
            track = _al.reversed_track(track)
            model = _Model(track, vehicle, groups, data, sig, method, line, ipopt)
            lap0 = model.lap(theta0)
            if isinstance(lap0, Exception):
                raise SolverError(f"fit: the starting car does not lap the reversed track: "
                                  f"{lap0}")
            alignment = _al.align(lap0, measured, mode=mode, directions="forward")
        nuisance = {"auto": ("shift", "scale"), "shift": ("shift",)}.get(mode, ())
        model.align_to(alignment, nuisance)
    n_car = len(groups)
    k_al = len(model.nuisance)
    theta0 = np.concatenate([theta0, np.zeros(k_al)])
    lo_all = np.concatenate([lo, np.full(k_al, -ALIGN_BOUND)])
    hi_all = np.concatenate([hi, np.full(k_al, ALIGN_BOUND)])
    r0 = model.residual(theta0)
    cost0 = 0.5 * float(r0 @ r0)

    def fun(theta):
        r = model.residual(theta)
        if progress:
            progress(model.nfev, 0.5 * float(r @ r))
        return r

    res = least_squares(fun, theta0, jac=model.jacobian, bounds=(lo_all, hi_all), x_scale=1.0,
                        method="trf", max_nfev=max_nfev or 100 * len(groups), xtol=XTOL,
                        ftol=FTOL, gtol=GTOL)
    njev = int(res.njev or 0)
    model._set_nuisance(res.x)
    theta = res.x[:n_car]
    lap = model.lap(theta)
    if isinstance(lap, Exception):
        raise SolverError(f"fit: the fitted car does not lap: {lap}")
    al_errors = {}
    if alignment is not None:  # the fitted alignment, its r against the fitted lap
        moved = replace(alignment, u0=model.u0, k=model.k)
        alignment = _al.align(lap, measured, mode=mode, start=moved, fixed=True)
    # least_squares' residuals and Jacobian at its solution (the Jacobian is evaluated at every
    # accepted point, this one included): no second sensitivity solve
    J, r = np.asarray(res.jac, float), np.asarray(res.fun, float)
    names = tuple(groups)
    p0 = {n: float(vehicle.get(groups[n][0])) for n in names}
    values = {n: p0[n] * float(t) for n, t in zip(names, theta)}
    active = np.asarray(getattr(res, "active_mask", np.zeros(len(res.x))), int)
    al_names = tuple(f"alignment {k}" for k in model.nuisance)
    units = {f"alignment {k}": ALIGN_UNITS[k] for k in model.nuisance}
    # the alignment's unknowns count from 0: their "theta" for the checks is 1 + x (a shift's
    # relative error is no test of it: the absolute one is, in its unit)
    se_all, corr_all, ident_all, warns = _uncertainty(
        J, r, np.concatenate([theta, 1.0 + res.x[n_car:]]), np.concatenate([lo, 1.0 + lo_all[n_car:]]),
        np.concatenate([hi, 1.0 + hi_all[n_car:]]), names + al_names, {**p0, **units}, active,
        relative=n_car)
    se = {n: se_all[n] for n in names}
    corr = corr_all[:n_car, :n_car]
    ident = {n: ident_all[n] for n in names}
    if "alignment shift" in se_all:
        al_errors["shift"] = se_all["alignment shift"]
    if "alignment scale" in se_all:
        al_errors["scale"] = se_all["alignment scale"] * model.k / (model.base[1] or 1.0)
    if model.failures:
        warns.append(f"{model.failures} trial car(s) did not lap (a failed solve counts as a "
                     f"large residual)")
    if alignment is not None:
        warns += alignment.warnings()
    meas = model.measured_values()
    sim0, sim1 = model.sim_values(lap0), model.sim_values(lap)
    good = _goodness(model, sim1, meas, len(res.x))
    ok = bool(res.success) and res.status > 0
    status = "converged" if ok else ("max_evaluations" if res.status == 0 else "failed")
    message = res.message
    if ok and good["misfit"]:
        ok, status = False, "misfit"
        message = _misfit_message(good, model, alignment, mode, line)
    if good["misfit"]:
        ident = {n: False for n in names}
    figures = {k: (float(meas[k][0]), float(sim0[k][0]), float(sim1[k][0]))
               for k in data.figures}
    residuals = {k: sim1[k] - meas[k] for k in model.kinds() if k in TRACE}
    predictions = _predictions(measured, vehicle, targets, lap)
    residuals0 = {k: sim0[k] - meas[k] for k in model.kinds() if k in TRACE}
    trace_s = None
    if data.u is not None:
        path = _path(lap)
        trace_s = np.interp(model._positions(path), path, np.asarray(lap.s, float))
    fitted_car = _car_at(vehicle, groups, model.p0, theta)
    shift, scale, rev = 0.0, 1.0, False
    if alignment is not None:
        shift, scale = alignment.shift, alignment.scale
        rev = track is not given_track
        if rev:  # on the track as given: s = L - s'
            shift = float((given_track.length - shift) % given_track.length)
    return FitResult(
        success=ok, status=status, message=message, parameters=names, groups=dict(groups),
        initial=p0, values=values, std_errors=se, correlation=corr, identifiable=ident,
        warnings=tuple(warns), vehicle=fitted_car, lap=lap, initial_lap=lap0,
        measured=measured, residuals=residuals,
        sections=_sections(track, lap, model) if "speed" in residuals else (),
        figures=figures, targets=targets, sigma=sig, cost=float(res.cost), initial_cost=cost0,
        nfev=model.nfev, njev=njev, wall_time=_time.perf_counter() - t0,
        method=method, line=line, shift=shift,
        bounds={n: (p0[n] * a, p0[n] * b) for n, a, b in zip(names, lo, hi)},
        initial_residuals=residuals0, trace_s=trace_s, predictions=predictions,
        scale=scale, reversed=rev, alignment=alignment, goodness=good, track=track,
        alignment_errors=al_errors)


def resolve_line(method, line, track):
    """(method, line) of a fit from the options given (None: the default); see ``fit``."""
    if method is not None and method not in ("qss", "ocp"):
        raise ProblemError(f"fit: method = {method!r}: allowed: 'qss', 'ocp'")
    if line is not None and line not in LINES:
        raise ProblemError(f"fit: line = {line!r}: allowed: {', '.join(map(repr, LINES))}")
    if line == "free" and method == "qss":
        raise ProblemError("fit: line = 'free' needs method = 'ocp' (the QSS drives the given "
                           "line)")
    if line is None:
        if "gps" in track.info:
            line = "gps"
        else:
            line = "fixed" if method == "qss" else "free"
    if method is None:
        method = "ocp" if line == "free" else "qss"
    return method, line


def _warn_centre_line(method):
    import warnings

    from .errors import OlapWarning

    how = "the QSS" if method == "qss" else "the OCP on a fixed line"
    warnings.warn(f"fit on the track's centre line ({how}): a centre line is no racing line; "
                  f"it is longer and tighter than the line a driver takes (the bundled LMP3 "
                  f"laps Estoril ~12 % slower on it), so the fit biases grip (and power) "
                  f"upward to make up for it. Fit on the free line (method 'ocp', line 'free'; "
                  f"the default) or the log's GPS line (line 'gps')", OlapWarning, stacklevel=3)


def _align_mode(align):
    from .alignment import MODES, Alignment

    if isinstance(align, Alignment):
        if align.reversed:
            raise ProblemError("fit: a given alignment must run forward on the track (reverse "
                               "the track: olap.alignment.reversed_track)")
        return "given"
    if align not in MODES:
        raise ProblemError(f"fit: align = {align!r}: allowed: {', '.join(map(repr, MODES))}, "
                           f"or an olap.alignment.Alignment")
    return align


def _first_alignment(align, mode, lap0, measured):
    from .alignment import align as _align

    if mode == "given":
        return _align(lap0, measured, mode="given", start=align, fixed=True)
    return _align(lap0, measured, mode=mode)


def _gps_track(measured, track, gps):
    """The log's own GPS line at the track's step (``MeasuredLap.gps_track``)."""
    if not getattr(measured, "has_gps", False):
        raise ProblemError(f"fit: line = 'gps' but {getattr(measured, 'name', 'the measured lap')} "
                           f"has no GPS latitude / longitude channels to build the driven line "
                           f"from")
    kw = dict(gps or {})
    kw.setdefault("ds", track.ds)
    return measured.gps_track(**kw)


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


def _goodness(model, sim, meas, n_params) -> dict:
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


def _misfit_message(g, model, alignment, mode, line) -> str:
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


def _predictions(measured, vehicle, targets, lap):
    """kind -> (measured, simulated) of the figures the measured lap has and the fit left out
    (a check on the fitted car: e.g. its fuel when only time and top speed were fitted)."""
    from .lap.energy import energy

    out = {}
    has = {"time": True, "top_speed": getattr(measured, "has_trace", False) or bool(
               (measured.figures or {}).get("top_speed")),
           "energy": measured.energy_kwh is not None or measured.fuel_litres is not None}
    for kind in ("time", "top_speed", "energy"):
        if kind in targets or not has[kind]:
            continue
        try:
            meas = _measured_data(measured, vehicle, (kind,)).figures[kind]
        except ProblemError:
            continue
        sim = {"time": lap.time, "top_speed": lap.top_speed,
               "energy": energy(lap, lap.vehicle).store_kwh * KWH}[kind]
        out[kind] = (float(meas), float(sim))
    return out


def _uncertainty(J, r, theta, lo, hi, names, p0, active=None, relative=None):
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


def _sections(track, lap, model):
    """Speed residual statistics by corner (``Track.corners``) and by the straights between."""
    d = model.data
    path = _path(lap)
    xq = model._positions(path)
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


# ============================================================================ writing
_HEADER = re.compile(r"^\s*\[([^\[\]]+)\]\s*(#.*)?$")


def _fmt_value(x) -> str:
    """A TOML value: a float to 7 significant digits (the fit's precision, far below its
    standard errors), other values as TOML writes them."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, str):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'
    x = float(x)
    return repr(float(f"{x:.7g}")) if x else "0.0"


def set_toml_value(text: str, table: str, key: str, value: float) -> str:
    """``text`` (TOML) with ``key = value`` in table ``[table]``: the existing line's value
    replaced (its comment kept), else a line added at the end of the table, else the table
    appended."""
    lines = text.splitlines()
    start = end = None
    for i, line in enumerate(lines):
        m = _HEADER.match(line)
        if m:
            if start is not None and end is None:
                end = i
            if m.group(1).strip() == table:
                start, end = i, None
    val = _fmt_value(value)
    if start is None:
        add = ["", f"[{table}]", f"{key} = {val}  # fitted (olap fit)"]
        return "\n".join(lines + add) + "\n"
    end = len(lines) if end is None else end
    pat = re.compile(rf"^(\s*){re.escape(key)}(\s*=\s*)([^#]*?)(\s*#.*)?$")
    for i in range(start + 1, end):
        m = pat.match(lines[i])
        if m:
            comment = (m.group(4) or "").lstrip()
            head = f"{m.group(1)}{key}{m.group(2)}{val}"
            if comment:  # keep the comment where it was, if the new value leaves room
                col = len(lines[i]) - len(comment)
                head = head.ljust(col) if len(head) < col else head + "  "
            lines[i] = head + comment
            return "\n".join(lines) + "\n"
    last = start
    for i in range(start + 1, end):
        if lines[i].strip() and not lines[i].lstrip().startswith("#"):
            last = i
    lines.insert(last + 1, f"{key} = {val}  # fitted (olap fit)")
    return "\n".join(lines) + "\n"


def _vehicle_source(source):
    """(text, table prefix) of the file a car is written from: a vehicle file (a [vehicle]
    table) or a problem file whose [vehicle] points at one (``file = ...``) or holds it."""
    from .util import fileio

    path = Path(source)
    data = fileio.read_toml(path, ProblemError)
    veh = data.get("vehicle")
    if not isinstance(veh, dict):
        raise ProblemError(f"{path}: no [vehicle] table to write the fitted car from")
    if "file" in veh and len(veh) == 1:
        return _vehicle_source(path.parent / veh["file"])
    if "file" in veh:
        raise ProblemError(f"{path}: [vehicle] has file = ... and keys of its own; write the "
                           f"fit from the vehicle file itself")
    return path.read_text(encoding="utf-8"), path


def write_fitted_vehicle(result: FitResult, source, path, overrides=None) -> Path:
    """See ``FitResult.to_toml``."""
    import tomllib

    from .util.fileio import write_text_atomic
    from .vehicle import load_vehicle

    text, src = _vehicle_source(source)
    car = load_vehicle(tomllib.loads(text)["vehicle"])
    for key, value in (overrides or {}).items():
        table, _, k = str(key).rpartition(".")
        if not table.startswith("vehicle"):
            raise OlapError(f"override {key}: not a vehicle key")
        text = set_toml_value(text, table, k, value)
    for shared_first in (True, False):
        out = text
        for name in result.parameters:
            out = _place(out, car, result, name, shared_first)
        out = _with_record(out, result.record())
        problem = _read_back_problem(out, result, src)
        if problem is None:
            break
    if problem is not None:
        raise OlapError(problem)
    text = out
    write_text_atomic(path, text)
    return Path(path)


def _place(text, car, result, name, shared_first):
    """``text`` with the fitted values of group ``name`` set: with ``shared_first``, members
    that differ only by axle and carry one value (a two-track car's front and rear
    lambda_muy) go to their one shared key ([vehicle.tyre] lambda_muy); the rest, and all
    without ``shared_first``, to each member's own key."""
    members = list(result.groups[name])
    keys = {m: car.file_key(m) for m in members}
    if shared_first:
        for shared, subset in _shared_keys(car, result, members, keys).items():
            table, _, key = shared.rpartition(".")
            text = set_toml_value(text, table, key, float(result.vehicle.get(subset[0])))
            members = [m for m in members if m not in subset]
    for m in members:
        table, _, key = keys[m].rpartition(".")
        text = set_toml_value(text, table, key, float(result.vehicle.get(m)))
    return text


def _read_back_problem(text, result, src):
    """None if ``text`` loads as a car with the fitted values, else what is wrong."""
    import tomllib

    from .vehicle import load_vehicle

    try:
        back = load_vehicle(tomllib.loads(text)["vehicle"])
    except (tomllib.TOMLDecodeError, OlapError) as exc:
        return f"writing the fitted car from {src}: the result does not load: {exc}"
    for m in result.vehicle.parameter_names():
        want, got = float(result.vehicle.get(m)), float(back.get(m))
        if not math.isclose(got, want, rel_tol=1e-5, abs_tol=1e-12):
            return (f"writing the fitted car from {src}: {m} reads back as {got:g}, not "
                    f"{want:g} (a key the writer cannot place, or the car was changed after "
                    f"it was read; edit the file by hand)")
    return None


def _shared_keys(car, result, members, keys) -> dict:
    """shared file key -> the members it stands for: members whose keys differ only by an axle
    table ('vehicle.tyre.front.x', 'vehicle.tyre.rear.x' -> 'vehicle.tyre.x') and whose fitted
    values are equal."""
    by = {}
    for m in members:
        parts = keys[m].split(".")
        if len(parts) >= 3 and parts[-2] in ("front", "rear"):
            by.setdefault(".".join(parts[:-2] + parts[-1:]), []).append(m)
    return {k: v for k, v in by.items()
            if len(v) == 2 and len({float(result.vehicle.get(m)) for m in v}) == 1}


def _with_record(text, record):
    """``text`` with a previous fit record removed and ``record`` at the top."""
    lines = text.splitlines()
    out, skip = [], False
    for line in lines:
        if line.startswith(FIT_MARKER):
            skip = not line.startswith(f"{FIT_MARKER} end")
            continue
        if not skip:
            out.append(line)
    return record + "\n".join(out) + "\n"


__all__ = ["fit", "FitResult", "resolve_line", "parameter_groups", "set_toml_value", "write_fitted_vehicle",
           "SIGMA", "TARGETS"]
