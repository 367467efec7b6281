"""``olap fit``: a car calibrated to a measured lap (a log or its figures), printed and
written (fit.json, the fitted vehicle file, the laps, fit.png)."""
from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import OlapError, SolverError
from ..util import fileio
from ..util.fileio import write_text_atomic
from .common import ALIGN_ARG, command, header_line, json_ready, lap_arg, load_problem


def add_fit(sub):
    """The parser of ``olap fit``: a car calibrated to a measured lap."""
    fi = command(sub, "fit", "calibrate vehicle parameters to a measured lap (weighted least "
                  "squares); writes fit.json, the fitted vehicle TOML and laps", cmd_fit)
    fi.add_argument("--measured", default=None, metavar="LOG",
                    help="logged lap CSV (generic, AIM or MoTeC export); or give summary "
                    "figures with --lap-time/--top-speed/--fuel/--energy")
    fi.add_argument("--param", action="append", default=None, metavar="NAME", required=True,
                    help="parameter to fit (repeat), e.g. vehicle.tyre.lambda_muy, aero.cda, "
                    "power; on a two-track car tyre.X ties both axles")
    fi.add_argument("--method", choices=("qss", "ocp"), default=None,
                    help="solver (default: ocp on the free line; qss on a fixed or GPS line)")
    fi.add_argument("--line", choices=("free", "fixed", "gps"), default=None,
                    help="the line the car drove: free (default: the racing line, OCP), gps "
                    "(the log's own GPS line, Track.from_gps) or fixed (the track's centre "
                    "line: no racing line, it biases grip upward; a warning says so)")
    fi.add_argument("--target", default=None, metavar="KINDS",
                    help="comma-separated residuals: speed, ax, ay, time, top_speed, "
                    "min_speeds, energy (default: speed,time for a trace, else the figures "
                    "given)")
    fi.add_argument("--sigma", action="append", default=[], metavar="KIND=VALUE",
                    help="standard deviation of a residual kind in its unit (speed, top_speed, "
                    "min_speeds km/h; ax, ay m/s2; time s; energy kWh) (repeat)")
    fi.add_argument("--bounds", action="append", default=[], metavar="NAME=LO:HI",
                    help="bounds of a fitted parameter in SI units (default 0.5x..2x start)")
    fi.add_argument("--align", **ALIGN_ARG)
    fi.add_argument("--lap", default=None, metavar="N|fastest",
                    help="the lap of a multi-lap log: its number (the out-lap is 0) or "
                    "'fastest' (needed when the log has more than one complete lap)")
    fi.add_argument("--gps-track", action="store_true",
                    help="the same as --line gps")
    fi.add_argument("--gps-noise", type=float, default=None, metavar="M",
                    help="GPS fix noise [m] for --line gps's smoothing (default 1.5)")
    fi.add_argument("--lap-time", default=None, metavar="TIME",
                    help="measured lap time, seconds or m:ss.sss (with or without a log)")
    fi.add_argument("--top-speed", type=float, default=None, metavar="KMH",
                    help="measured top speed [km/h]")
    fi.add_argument("--fuel", type=float, default=None, metavar="LITRES",
                    help="measured fuel per lap [L]")
    fi.add_argument("--energy", type=float, default=None, metavar="KWH",
                    help="measured store energy per lap [kWh]")
    fi.add_argument("--fuel-per-lap", default=None, metavar="AMOUNT",
                    help="fit one figure of the loss chain (--param powertrain.engine_map."
                    "indicated_efficiency, powertrain.engine_efficiency, ...) to a measured "
                    "consumption per lap: litres (2.0) or kWh (19.2kWh); labelled as a fit")
    fi.add_argument("--out", default="olap_fit", help="output folder (default: olap_fit)")
    fi.add_argument("--plot", action="store_true", help="also write fit.png")


def _parse_lap_time(text):
    """Seconds from '98.295' or '1:38.295' (``olap.lap.reference.parse_time``)."""
    from ..lap.reference import parse_time

    try:
        return parse_time(text)
    except ValueError:
        raise OlapError(f"--lap-time {text!r}: expected a positive time, seconds (98.295) or "
                        f"m:ss.sss (1:38.295)") from None


def _fit_measured(args):
    """The measured lap of ``olap fit``: a log (one lap of it), summary figures, or a log with
    figures that override its own (a lap time from the timing beacon, fuel from the pump)."""
    from ..measured import MeasuredLap

    t = _parse_lap_time(args.lap_time) if args.lap_time is not None else None
    for name, val in (("--top-speed", args.top_speed), ("--fuel", args.fuel),
                      ("--energy", args.energy)):
        if val is not None and not (math.isfinite(val) and val > 0):
            raise OlapError(f"{name} {val:g}: must be a positive number")
    if args.measured is None:
        if t is None:
            raise OlapError("olap fit: give --measured LOG.csv, or the lap's figures with "
                            "--lap-time (and --top-speed, --fuel or --energy)")
        return MeasuredLap.from_figures(t, top_speed_kmh=args.top_speed,
                                        energy_kwh=args.energy, fuel_litres=args.fuel)
    if args.top_speed is not None:
        raise OlapError("--top-speed with --measured: the log's own trace gives the top speed")
    if t is not None:
        raise OlapError("--lap-time with --measured: the log's own lap time is used")
    return MeasuredLap.from_csv(args.measured, fuel_litres=args.fuel, energy_kwh=args.energy,
                                lap=lap_arg(args.lap))


def _vehicle_overrides(items) -> dict:
    """The ``--set vehicle.KEY=VALUE`` items as file key -> TOML value, for the fitted car's
    file."""
    from ..problem import setting_value

    out = {}
    for item in items or ():
        key, _, val = item.partition("=")
        if key.strip().startswith("vehicle."):
            out[key.strip()] = setting_value(val)
    return out


def _fit_sigma(items):
    from ..calibration import SHOW, TARGETS

    out = {}
    for item in items:
        kind, eq, val = item.partition("=")
        kind = kind.strip()
        if not eq or kind not in TARGETS:
            raise OlapError(f"--sigma {item!r}: expected KIND=VALUE with KIND one of "
                            f"{', '.join(TARGETS)}")
        try:
            out[kind] = float(val) / SHOW[kind]
        except ValueError:
            raise OlapError(f"--sigma {item!r}: VALUE must be a number") from None
    return out


def _fit_bounds(items):
    out = {}
    for item in items:
        name, eq, spec = item.partition("=")
        lo, colon, hi = spec.partition(":")
        try:
            if not eq or not colon:
                raise ValueError
            out[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise OlapError(f"--bounds {item!r}: expected NAME=LO:HI (SI units)") from None
    return out


def cmd_fit_fuel(args, problem, out) -> int:
    """``olap fit --fuel-per-lap AMOUNT --param NAME``: one chain figure to the consumption, on
    the lap of the fit's method and line (``olap.calibration.fuel``)."""
    from .. import solve_ocp, solve_qss
    from ..calibration import resolve_line
    from ..calibration.fuel import fit_chain_figure, measured_store

    if len(args.param) != 1:
        raise OlapError(f"--fuel-per-lap fits one figure: give one --param (got "
                        f"{len(args.param)})")
    for name in ("measured", "lap_time", "top_speed", "fuel", "energy", "target"):
        if getattr(args, name) is not None:
            raise OlapError(f"--fuel-per-lap with --{name.replace('_', '-')}: the fuel fit "
                            f"takes the consumption alone")
    method, line = resolve_line(args.method, args.line, problem.track)
    if line == "gps":
        raise OlapError("--fuel-per-lap: --line gps needs a log; allowed: free, fixed")
    car = problem.vehicle
    measured = measured_store(args.fuel_per_lap, car)
    print(header_line(problem))
    lap = solve_qss(problem.track, car) if method == "qss" else \
        solve_ocp(problem.track, car, line=line, ipopt=problem.ipopt_options())
    if not lap.success:
        raise SolverError(f"fit: the lap did not solve ({lap.status}: {lap.message})")
    print(f"lap: {lap.label}, {lap.time:.3f} s")
    res = fit_chain_figure(lap, car, args.param[0], measured)
    print(res.table())
    write_text_atomic(out / "fuel_fit.json", json.dumps(json_ready(
        {"fit": "chain figure to the measured consumption", "param": res.param,
         "initial": res.initial, "value": res.value, "measured_kwh": res.measured / 3.6e6,
         "predicted_kwh": res.predicted / 3.6e6, "litres": res.litres,
         "lap": lap.label, "lap_time": lap.time}), indent=2) + "\n")
    print(f"wrote {out}/fuel_fit.json")
    return 0


def cmd_fit(args) -> int:
    from ..calibration import fit, resolve_line

    out = Path(args.out)
    fileio.check_writable(out)
    problem = load_problem(args)
    if args.fuel_per_lap is not None:
        return cmd_fit_fuel(args, problem, out)
    measured = _fit_measured(args)
    line = args.line
    if args.gps_track:
        if line not in (None, "gps"):
            raise OlapError(f"--gps-track with --line {line}: --gps-track is --line gps")
        line = "gps"
    if line == "gps" and not getattr(measured, "has_gps", False):
        raise OlapError(f"--line gps: {args.measured or 'the lap figures'} has no GPS "
                        f"latitude/longitude channels to build the driven line from")
    if args.method == "qss" and line == "free":
        raise OlapError("--method qss --line free: the QSS drives the given line; a free line "
                        "needs --method ocp")
    # the fit's own defaults (olap.fit): the free line, whatever [solver] says for solves
    method, line = resolve_line(args.method, line, problem.track)
    track = problem.track
    if args.gps_noise is not None and line != "gps":
        raise OlapError("--gps-noise is the smoothing of --line gps's GPS line; no --line gps "
                        "given")
    if line == "gps":
        track = measured.gps_track(ds=problem.track.ds, smoothing=1.5 if args.gps_noise is None
                                   else args.gps_noise)
    print(header_line(problem) if track is problem.track else
          f"{problem.vehicle.name} on the driven line of {measured.name} (GPS, "
          f"{track.length:.0f} m, ds = {track.ds:.2f} m)")
    print(f"measured: {measured!r}")
    print(f"fit on: {method.upper()}, " + {"free": "free line (the racing line)",
                                          "fixed": "centre line",
                                          "gps": "the log's GPS line"}[line])
    from .. import progress as _progress

    with _progress.bar(None, "fit", unit="eval") as bar, \
            _progress.ipopt_lines("OCP", enabled=None if method == "ocp" else False):
        def step(n, cost):
            bar.update()
            bar.status(f"cost {cost:.4g}")

        result = fit(track, problem.vehicle, measured, parameters=args.param,
                     method=method, line=line, targets=args.target,
                     sigma=_fit_sigma(args.sigma), bounds=_fit_bounds(args.bounds),
                     align=args.align, ipopt=problem.ipopt_options() if method == "ocp" else None,
                     progress=step)
    print(result.table())
    if result.sections:
        print()
        print(result.sections_table())
    if result.success:
        result.lap.to_csv(out / "lap_fitted.csv")
        result.initial_lap.to_csv(out / "lap_initial.csv")
        if problem.vehicle_path is not None and problem.vehicle_path.exists():
            result.to_toml(out / "vehicle_fitted.toml", problem,
                           _vehicle_overrides(args.overrides))
    if args.plot:  # a misfit's figure shows why
        from ..plots import write_fit_figure

        print(f"wrote {write_fit_figure(result, out / 'fit.png')}")
    write_text_atomic(out / "fit.json", json.dumps(json_ready(result.as_dict()), indent=2) + "\n")
    print(f"wrote {out}/")
    if not result.success:
        raise SolverError(f"fit {result.status}: {result.message}")
    return 0
