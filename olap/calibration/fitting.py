"""``fit``: the weighted least squares of a car's parameters against a measured lap (see
``olap.calibration``): the parameters and their bounds, the line, the alignment, the solve."""
from __future__ import annotations

import time as _time
from dataclasses import dataclass, replace

import numpy as np

from ..errors import ProblemError, SolverError, VehicleError
from .alignment import path_distance
from .goodness import goodness, misfit_message, speed_sections, uncertainty
from .model import ALIGN_UNITS, FitModel, car_at
from .result import LINES, FitResult
from .targets import KWH, TRACE, measured_data, resolve_targets, sigmas


DEFAULT_BOUNDS = (0.5, 2.0)  # of theta = p / p0


# least_squares' stops: a step below 1e-6 of theta (standard errors are ~1e-4 and up), a cost
# change below 1e-6 of the cost (the noise's share of it is ~1/sqrt(m)); tighter stops only
# spend evaluations on steps the data cannot tell apart
XTOL, FTOL, GTOL = 1e-6, 1e-6, 1e-8


ALIGN_BOUND = 25.0  # units: +-25 m, +-2.5 %


# ============================================================================ parameters
def parameter_groups(vehicle, names) -> dict:
    """name -> the car's parameters it moves, scaled by one common factor (their ratios stay
    as authored). A car's own parameter is a group of one; a name that is not one but whose
    per-axle forms are (``tyre.lambda_muy`` on a two-track car: ``tyre_front.lambda_muy`` and
    ``tyre_rear.lambda_muy``) ties the axles; names joined by '+' are tied
    (``tyre.lambda_mux+tyre.lambda_muy``: one grip scale). ``power`` is the car's power
    parameter."""
    from ..vehicle.powertrain import POWER_PARAMETER
    from ..ocp.parameters import check_parameter_names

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


# ============================================================================ fit
def fit(track, vehicle, measured, *, parameters, method: str | None = None,
        line: str | None = None, targets=None, sigma: dict | None = None,
        bounds: dict | None = None, align="auto", ipopt: dict | None = None,
        max_nfev: int | None = None, progress=None, gps: dict | None = None) -> FitResult:
    """Fit ``parameters`` of ``vehicle`` so that its lap on ``track`` matches ``measured``; see
    the module docstring.

    parameters: vehicle parameter names (``olap.ocp.parameters.resolve_parameters`` forms, a tied
    per-axle group such as ``tyre.lambda_muy`` on a two-track car, or ``power``); method: "qss" or
    "ocp"; line: "free" (the racing line inside the track's width: the OCP), "fixed" (the track's
    centre line: an ``OlapWarning`` says it is no racing line, unless the track is a GPS line) or
    "gps" (the log's own GPS line, ``MeasuredLap.gps_track`` at the track's step, with the keyword
    arguments ``gps``, e.g. ``{"smoothing": 1.5}``). Default: the free line (method "ocp"); method
    "qss" alone drives the centre line, and a fixed or GPS line defaults to the QSS. A track that
    is a GPS line (``Track.from_gps``) is driven as given. targets: residual kinds (default: speed
    trace and lap time for a trace, the figures given for a summary lap); sigma: kind -> standard
    deviation (SI); bounds: name -> (low, high) in SI (default 0.5x to 2x the start, inside the
    parameter's domain); align: how the log's samples are placed on the simulated line
    (``olap.calibration.alignment``): "auto" (default: start offset, direction and distance scale
    estimated, and refined to the fitted lap), "shift" (the start offset only, forward, the
    distance scaled to the line), "scale" (the distance scaled to the line's length from the
    track's s = 0, forward: the default before alignment was estimated), "none" (the distance as
    logged, from s = 0), or an ``olap.calibration.alignment.Alignment`` (applied as given; it must
    be forward, on this track); ipopt: options of the OCP solves; max_nfev: least_squares' limit
    per round (default 100 x parameters); progress: a callable ``progress(evaluations, cost)``
    after each evaluation."""
    from scipy.optimize import least_squares

    from . import alignment as _al

    t0 = _time.perf_counter()
    method, line = resolve_line(method, line, track)
    mode = _align_mode(align)
    groups = parameter_groups(vehicle, parameters)
    if method == "ocp":
        from ..ocp.parameters import resolve_parameters

        resolve_parameters(vehicle, [m for ms in groups.values() for m in ms])
    targets = resolve_targets(measured, targets)
    data = measured_data(measured, vehicle, targets)
    if data.u is None and not (isinstance(align, str) and align == "auto"):
        raise ProblemError(f"fit: align = {align!r} is for a measured trace; this lap has "
                           f"summary figures only")
    sig = sigmas(sigma, data)
    lo, hi = _bounds_of(vehicle, groups, bounds)
    if line == "gps" and "gps" not in track.info:
        track = _gps_track(measured, track, gps)
    elif gps:
        raise ProblemError("fit: gps options are for line = 'gps'")
    if line == "fixed" and "gps" not in track.info:
        _warn_centre_line(method)
    model = FitModel(track, vehicle, groups, data, sig, method, line, ipopt)
    setup = _Setup(track, vehicle, measured, groups, targets, data, sig, lo, hi, mode, method,
                   line, t0)
    n_res = sum(len(v) for v in model.measured_values().values())
    if n_res < len(groups):
        raise ProblemError(f"fit: {len(groups)} parameters but only {n_res} measured "
                           f"figure(s) ({', '.join(model.kinds())}): fit at most {n_res}, or "
                           f"add a speed trace")
    theta0 = np.ones(len(groups))
    lap0 = model.lap(theta0)
    if isinstance(lap0, Exception):
        raise SolverError(f"fit: the starting car does not lap: {lap0}")
    alignment = None
    if data.u is not None:
        alignment = _first_alignment(align, mode, lap0, measured)
        if alignment.reversed:  # the log runs the other way round: drive the track so
            model = FitModel(_al.reversed_track(track), vehicle, groups, data, sig, method,
                             line, ipopt)
            lap0 = model.lap(theta0)
            if isinstance(lap0, Exception):
                raise SolverError(f"fit: the starting car does not lap the reversed track: "
                                  f"{lap0}")
            alignment = _al.align(lap0, measured, mode=mode, directions="forward")
        nuisance = {"auto": ("shift", "scale"), "shift": ("shift",)}.get(mode, ())
        model.align_to(alignment, nuisance)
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
    return _result(setup, model, res, lap0, alignment, cost0, (lo_all, hi_all))


@dataclass(frozen=True)
class _Setup:
    """What ``fit`` was asked (its arguments, checked) and began from (``t0``: its start, s)."""

    track: object  # as given (the model's is reversed when the log runs the other way)
    vehicle: object
    measured: object
    groups: dict
    targets: tuple
    data: object
    sigma: dict
    lo: np.ndarray
    hi: np.ndarray
    mode: str
    method: str
    line: str
    t0: float


def _result(setup, model, res, lap0, alignment, cost0, bounds_all) -> FitResult:
    """The ``FitResult`` of ``least_squares``' solution ``res`` of ``model`` (``fit``): the
    fitted car and lap, the fitted alignment, the uncertainty, the goodness of fit."""
    from . import alignment as _al

    vehicle, measured, groups, mode = setup.vehicle, setup.measured, setup.groups, setup.mode
    lo, hi, (lo_all, hi_all), line = setup.lo, setup.hi, bounds_all, setup.line
    given_track, track, data = setup.track, model.track, setup.data
    n_car = len(groups)
    njev = int(res.njev or 0)
    model.set_nuisance(res.x)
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
    se_all, corr_all, ident_all, warns = uncertainty(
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
    good = goodness(model, sim1, meas, len(res.x))
    ok = bool(res.success) and res.status > 0
    status = "converged" if ok else ("max_evaluations" if res.status == 0 else "failed")
    message = res.message
    if ok and good["misfit"]:
        ok, status = False, "misfit"
        message = misfit_message(good, model, alignment, mode, line)
    if good["misfit"]:
        ident = {n: False for n in names}
    figures = {k: (float(meas[k][0]), float(sim0[k][0]), float(sim1[k][0]))
               for k in data.figures}
    residuals = {k: sim1[k] - meas[k] for k in model.kinds() if k in TRACE}
    predictions = _predictions(measured, vehicle, setup.targets, lap)
    residuals0 = {k: sim0[k] - meas[k] for k in model.kinds() if k in TRACE}
    trace_s = None
    if data.u is not None:
        path = path_distance(lap)
        trace_s = np.interp(model.positions(path), path, np.asarray(lap.s, float))
    fitted_car = car_at(vehicle, groups, model.p0, theta)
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
        sections=speed_sections(track, lap, model) if "speed" in residuals else (),
        figures=figures, targets=setup.targets, sigma=setup.sigma, cost=float(res.cost),
        initial_cost=cost0, nfev=model.nfev, njev=njev,
        wall_time=_time.perf_counter() - setup.t0, method=setup.method, line=line, shift=shift,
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

    from ..errors import OlapWarning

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
                               "the track: olap.calibration.alignment.reversed_track)")
        return "given"
    if align not in MODES:
        raise ProblemError(f"fit: align = {align!r}: allowed: {', '.join(map(repr, MODES))}, "
                           f"or an olap.calibration.alignment.Alignment")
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


def _predictions(measured, vehicle, targets, lap):
    """kind -> (measured, simulated) of the figures the measured lap has and the fit left out
    (a check on the fitted car: e.g. its fuel when only time and top speed were fitted)."""
    from ..lap.energy import energy

    out = {}
    has = {"time": True, "top_speed": getattr(measured, "has_trace", False) or bool(
               (measured.figures or {}).get("top_speed")),
           "energy": measured.energy_kwh is not None or measured.fuel_litres is not None}
    for kind in ("time", "top_speed", "energy"):
        if kind in targets or not has[kind]:
            continue
        try:
            meas = measured_data(measured, vehicle, (kind,)).figures[kind]
        except ProblemError:
            continue
        sim = {"time": lap.time, "top_speed": lap.top_speed,
               "energy": energy(lap, lap.vehicle).store_kwh * KWH}[kind]
        out[kind] = (float(meas), float(sim))
    return out
