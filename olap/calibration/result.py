"""The outcome of a fit (``FitResult``): the fitted values with their standard errors, the
alignment, the goodness of fit and the residuals, as text, a dict, and a fitted vehicle file."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..lap import LINE_NAMES, describe
from .goodness import BOUND_TOLERANCE
from .targets import SHOW, TRACE, UNITS
from .writeback import FIT_MARKER, write_fitted_vehicle


LINES = ("free", "fixed", "gps")


# ============================================================================ result
@dataclass(frozen=True)
class FitResult:
    """The outcome of ``fit``: like ``scipy.optimize.OptimizeResult``, ``success``, ``status``,
    ``message``, then the data.

    parameters: the fitted names (a tied group such as a two-track car's ``tyre.lambda_muy`` moves
    its members, ``groups[name]``, by one factor); initial, values, std_errors: SI values by name;
    correlation: (n, n); identifiable: name -> bool and ``warnings``: why not; vehicle, lap: the
    fitted car and its lap; initial_lap; measured; residuals: kind -> (sim - measured) in SI at the
    optimum; sections: residual statistics of the speed trace by corner and straight; figures: kind
    -> (measured, initial, fitted) in SI; cost (1/2 sum of the squared weighted residuals), nfev,
    njev, wall_time, method, line ("free", "fixed": the track's centre line, or "gps": the log's
    GPS line); the log's alignment: shift [m] (the track's s at the log's first sample, on the
    track as given), scale (distance along the line per metre logged), reversed (the log runs the
    other way round: the fit drove the track reversed, ``track``), alignment
    (``olap.calibration.alignment.Alignment`` on the fitted lap's line, or None for figures);
    goodness: the goodness-of-fit test (chi2, dof, reduced_chi2, n_eff, noise_ratio: kind -> RMS /
    sigma, figure_sigmas: kind -> |residual| / sigma, misfit)."""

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
        return describe(None, self.method, self.line)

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

    def to_dataframe(self, table: str = "parameters"):
        """One of the fit's tables as a pandas DataFrame (``olap.frames``), SI units:
        "parameters" (default; by name: initial, fitted, std_error, change_pct, identifiable,
        at_bound, lower, upper; attrs: status, line, cost, the alignment and the goodness of
        fit), "sections" (the speed residual by corner and straight, km/h), "figures" (by
        target: measured, initial, fitted, unit SI), "residuals" (the speed trace: the
        measured samples' centre-line s_m, speed residual_mps = sim - measured) or
        "correlation" (the parameters' correlation matrix)."""
        from ..errors import ProblemError
        from ..frames import frame, records

        p = list(self.parameters)
        attrs = {"status": self.status, "success": bool(self.success), "message": self.message,
                 "line_name": self.line_name, "cost": self.cost, "nfev": self.nfev,
                 "shift_m": self.shift, "scale": self.scale, "reversed": bool(self.reversed),
                 "goodness": dict(self.goodness), "warnings": list(self.warnings)}
        if table == "parameters":
            return frame({"parameter": p, "initial": [self.initial[n] for n in p],
                          "fitted": [self.values[n] for n in p],
                          "std_error": [self.std_errors[n] for n in p],
                          "change_pct": [(self.values[n] / self.initial[n] - 1) * 100
                                         if self.initial[n] else float("nan") for n in p],
                          "identifiable": [bool(self.identifiable[n]) for n in p],
                          "at_bound": [self._at_bound(n) for n in p],
                          "lower": [self.bounds.get(n, (None, None))[0] for n in p],
                          "upper": [self.bounds.get(n, (None, None))[1] for n in p]},
                         attrs, index="parameter")
        if table == "sections":
            return records(self.sections, ("name", "start", "end", "samples", "bias_kmh",
                                           "rms_kmh", "min_measured_kmh", "min_sim_kmh"),
                           attrs, index="name")
        if table == "figures":
            k = list(self.figures)
            return frame({"target": k, "measured": [self.figures[x][0] for x in k],
                          "initial": [self.figures[x][1] for x in k],
                          "fitted": [self.figures[x][2] for x in k]}, attrs, index="target")
        if table == "residuals":
            res = self.residuals.get("speed")
            s = self.trace_s if self.trace_s is not None and res is not None \
                and len(self.trace_s) == len(res) else np.full(0 if res is None else len(res),
                                                               np.nan)
            return frame({"s_m": s, "residual_mps": [] if res is None else res}, attrs)
        if table == "correlation":
            c = np.asarray(self.correlation, float).reshape(len(p), len(p))
            return frame({n: c[:, j] for j, n in enumerate(p)} | {"parameter": p}, attrs,
                         index="parameter")
        raise ProblemError(f"FitResult.to_dataframe: table = {table!r}: allowed: parameters, "
                           f"sections, figures, residuals, correlation")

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
        (the vehicle or problem file the car was read from, or a ``Problem``: the file of its
        ``vehicle_path``; ``olap.calibration.writeback.vehicle_source``), comments kept, with
        ``overrides`` (dotted file key -> value, e.g. a ``--set vehicle.mass=1050`` of the run)
        and the fitted values put in place, and the fit recorded in comments at the top. The
        text is read back before it is written: it must load as this fit's car, every NLP
        parameter equal."""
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
