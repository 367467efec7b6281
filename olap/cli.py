"""Command-line interface: ``olap solve [PROBLEM.toml]`` and friends.

Errors an input can cause (``OlapError``) print one line on stderr and exit with code 2;
``--debug`` shows the traceback instead.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np

from . import __version__
from .util import fileio
from . import progress
from .util.fileio import write_text_atomic
from .lap.energy import energy
from .errors import OlapError, OlapWarning, SolverError
from .lap import format_time
from .problem import Problem, default_problem_path

EXIT_INPUT = 2


def _one_line_warnings(message, category, filename, lineno, file=None, line=None):
    """olap's own warnings as one line on stderr, like its errors."""
    from .errors import OlapWarning

    if issubclass(category, OlapWarning):
        print(f"olap: warning: {message}", file=sys.stderr)
    else:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def main(argv=None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    warnings.showwarning = _one_line_warnings
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_INPUT
    stdout = sys.stdout
    sys.stdout = _PipeSafe(stdout)  # `olap solve | head`: the run still writes its files
    try:
        with progress.quiet(getattr(args, "quiet", False)):
            return args.func(args)
    except BrokenPipeError:  # output piped into head & co.
        return 0
    except OlapError as exc:
        if args.debug:
            raise
        print(f"olap: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("olap: interrupted", file=sys.stderr)
        return 130
    finally:
        sys.stdout = stdout


class _PipeSafe:
    """stdout whose reader may go away (a pipe into head): output is then dropped, and the
    command goes on to write its result files instead of stopping half way."""

    def __init__(self, stream):
        self._stream, self._closed = stream, False

    def write(self, text):
        if not self._closed:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._closed = True
        return len(text)

    def flush(self):
        if not self._closed:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._closed = True

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _command(sub, name, help_text, func, ds=True):
    """A subcommand with the arguments every command shares: the problem file, --ds and the
    (hidden) --debug that may also come after the command."""
    p = sub.add_parser(name, help=help_text)
    p.add_argument("problem", nargs="?", help="problem TOML file (default: the bundled LMP3 "
                   "at Estoril)")
    if ds:
        p.add_argument("--ds", type=float, default=None, help="discretisation step [m]")
    p.add_argument("--track", default=None, metavar="FILE|NAME",
                   help="a track file (.csv, .geojson, .toml) or a catalogue track by name "
                   "(`olap tracks list`) instead of the problem's [track]")
    p.add_argument("--quiet", action="store_true",
                   help="no progress output on stderr (shown only on a terminal anyway)")
    p.add_argument("--vehicle", default=None, metavar="FILE",
                   help="a vehicle file instead of the problem's [vehicle]")
    p.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE",
                   dest="overrides", help="override a problem key, e.g. vehicle.mass=1050, "
                   "vehicle.aero.cla=3.0, track.ds=1, solver.line=free (repeat)")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help=argparse.SUPPRESS)
    p.set_defaults(func=func)
    return p


ALIGN_ARG = dict(choices=("auto", "shift", "scale", "none"), default="auto",
                 help="how the log is laid on the simulated lap (olap.calibration.alignment): auto "
                 "(default: its start offset, direction and distance scale estimated), shift "
                 "(the start offset only), scale (the distance scaled to the lap, from the "
                 "track's start), none (the distance as logged)")


def _parser():
    p = argparse.ArgumentParser(prog="olap", description="Minimum-lap-time simulation and "
                                "energy planning for race cars.")
    p.add_argument("--version", action="version", version=f"olap {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = p.add_subparsers(dest="command")
    line = dict(choices=("fixed", "free"), default=None,
                help="OCP line: fixed centre line or free racing line")

    s = _command(sub, "solve", "simulate a lap (QSS, OCP or both) and write lap.csv, "
                 "summary.json", cmd_solve)
    s.add_argument("--method", choices=("qss", "ocp", "both"), default=None,
                   help="solver (default: [solver] method, else qss)")
    s.add_argument("--line", **line)
    s.add_argument("--out", default="olap_out", help="output folder (default: olap_out)")
    s.add_argument("--plot", action="store_true", help="also write PNG figures")
    s.add_argument("--report", default=None, metavar="HTML",
                   help="also write an interactive lap report (one self-contained HTML file; "
                   "needs the [report] extra)")
    s.add_argument("--budget", type=float, default=None, metavar="KWH",
                   help="OCP: store energy allowed per lap [kWh] (fuel or battery)")
    s.add_argument("--compare-models", action="store_true",
                   help="a two-track problem: also drive its equivalent point mass (QSS) and "
                   "show where the time goes")

    pa = _command(sub, "pareto", "lap time against energy budget (OCP), with the marginal "
                  "value of energy and a capped-power QSS baseline", cmd_pareto)
    pa.add_argument("--points", type=int, default=5, help="number of budgets (default 5)")
    pa.add_argument("--lowest", type=float, default=80.0,
                    help="lowest budget, %% of the unconstrained lap's energy (default 80)")
    pa.add_argument("--line", **line)
    pa.add_argument("--out", default="olap_pareto", help="output folder (default: olap_pareto)")

    va = _command(sub, "validate", "compare a simulated lap with a measured (logged) one: "
                  "the paper's Table 1/2", cmd_validate)
    va.add_argument("--measured", required=True, help="logged lap CSV (distance or time, "
                    "speed; optional ax, ay, throttle, fuel or energy)")
    va.add_argument("--method", choices=("qss", "ocp", "both"), default=None,
                    help="solver (default: [solver] method, else qss)")
    va.add_argument("--line", **line)
    va.add_argument("--lap", default=None, metavar="N|fastest",
                    help="the lap of a multi-lap log: its number (the out-lap is 0) or "
                    "'fastest' (needed when the log has more than one complete lap)")
    va.add_argument("--fuel-litres", type=float, default=None,
                    help="the measured lap's fuel use, if the log has no fuel column")
    va.add_argument("--align", **ALIGN_ARG)
    va.add_argument("--plot", default=None, metavar="DIR",
                    help="write figures of measured against simulated laps into DIR")

    sw = _command(sub, "sweep", "parameter sweep (grid or one-at-a-time) on a process pool or "
                  "a dask cluster; writes sweep.csv", cmd_sweep)
    sw.add_argument("--param", action="append", required=True, metavar="NAME=LO:HI:N",
                    help="e.g. vehicle.aero.cda=0.6:1.2:7 or tyre.pdy1=1.5,1.6,1.7 (repeat)")
    sw.add_argument("--method", choices=("qss", "ocp"), default=None,
                    help="solver (default: [solver] method, else qss; a free line selects the "
                    "ocp)")
    sw.add_argument("--design", choices=("grid", "oat"), default="grid")
    sw.add_argument("--line", **line)
    sw.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="dask.distributed scheduler address (needs the [dask] extra)")
    sw.add_argument("--connect-timeout", type=float, default=5.0, metavar="SECONDS",
                    help="give up on a scheduler that does not answer within this (default 5)")
    sw.add_argument("--out", default=None, metavar="CSV", help="output CSV, written as the "
                    "rows finish (default sweep.csv)")
    sw.add_argument("--resume", default=None, metavar="CSV",
                    help="continue the sweep in CSV (an interrupted run's output; the same "
                    "--param, --design, problem, --method and --line): its variants are not "
                    "run again, except those lost with their workers")
    sw.add_argument("--chunk-size", type=int, default=None, metavar="N",
                    help="variants per task (default: about 4 tasks per worker, at most 16 "
                    "QSS or 8 OCP variants; the OCP variants of a task share one NLP)")
    sw.epilog = ("The output is rewritten atomically as rows finish: it is always a whole CSV, "
                 "in design order (column 'variant'). A worker that dies costs only the "
                 "variants it was running: they are run once more, then become rows with "
                 "status 'lost' and the reason. Ctrl-C stops at once (exit 130): the rows "
                 "finished so far stay in the output and --resume continues it. Failed "
                 "variants are listed on stderr, one line each; the exit code is 0 when any "
                 "variant succeeded, 2 when none did (or on an input error).")

    gr = _command(sub, "gradients", "dT/dp and dE/dp of the optimal lap, from one solve (NLP "
                  "parametric sensitivity)", cmd_gradients)
    gr.add_argument("--param", action="append", default=None, metavar="NAME",
                    help="parameter (repeat), dotted (aero.cda) or its last part when that is "
                    "unique (cda); 'power' is the power or torque factor; default: mass, cda, "
                    "cla, frr, pdx1/2, pdy1/2, power (a two-track car: its chassis and tyre "
                    "figures)")
    gr.add_argument("--line", **line)
    gr.add_argument("--plot", default=None, metavar="PNG", help="write a tornado plot")

    tk = sub.add_parser("tracks", help="the catalogue of real circuits, downloaded on first "
                        "use: list, info NAME, get NAME")
    tk.add_argument("action", choices=("list", "info", "get", "seed"),
                    help="list the catalogue; info NAME: its source, licence and cache; get "
                    "NAME...: download (if not cached) and print the cached file; seed DIR: "
                    "fill the cache from local copies of the source repositories (by digest)")
    tk.add_argument("names", nargs="*", metavar="NAME", help="catalogue track name(s)")
    tk.add_argument("--all", action="store_true", help="get: every track of the catalogue "
                    "(to pre-seed a machine without a network)")
    tk.add_argument("--source", default=None, help="list/get --all: one source only")
    tk.add_argument("--quiet", action="store_true", help="no download notes on stderr")
    tk.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                    help=argparse.SUPPRESS)
    tk.set_defaults(func=cmd_tracks)

    rp = sub.add_parser("report", help="an interactive lap report of lap CSVs (one "
                        "self-contained HTML file; needs the [report] extra)")
    rp.add_argument("laps", nargs="+", metavar="LAP.csv",
                    help="lap CSVs written by olap solve (the first is the reference of the "
                    "time delta)")
    rp.add_argument("-o", "--out", default="report.html", metavar="HTML",
                    help="output file (default: report.html)")
    rp.add_argument("--measured", default=None, metavar="LOG",
                    help="a logged lap CSV to overlay, aligned to the first lap (its start "
                    "offset, direction and distance scale: --align)")
    rp.add_argument("--lap", default=None, metavar="N|fastest",
                    help="--measured: the lap of a multi-lap log: its number (the out-lap is "
                    "0) or 'fastest' (needed when the log has more than one complete lap)")
    rp.add_argument("--align", **ALIGN_ARG)
    rp.add_argument("--label", action="append", default=None, metavar="TEXT",
                    help="a label per lap CSV, in order (repeat; default: from summary.json "
                    "beside the CSV, else the file name)")
    rp.add_argument("--problem", default=None, metavar="TOML",
                    help="the problem the laps were solved on: adds the track edges, the energy "
                    "split and the store energy (its car)")
    rp.add_argument("--track", default=None, metavar="FILE|NAME",
                    help="the track of the laps, for its edges (a file or a catalogue name)")
    rp.add_argument("--vehicle", default=None, metavar="FILE",
                    help="the car of the laps, for the energy split")
    rp.add_argument("--quiet", action="store_true", help="no progress output on stderr")
    rp.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                    help=argparse.SUPPRESS)
    rp.set_defaults(func=cmd_report)

    fi = _command(sub, "fit", "calibrate vehicle parameters to a measured lap (weighted least "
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
    fi.add_argument("--out", default="olap_fit", help="output folder (default: olap_fit)")
    fi.add_argument("--plot", action="store_true", help="also write fit.png")

    st = _command(sub, "stint", "plan a stint or a race: per-lap energy budgets from one "
                  "allowance (OCP); writes stint.csv, stint.png and each lap's CSV", cmd_stint)
    st.add_argument("--laps", type=int, default=None, help="laps of the stint (default: "
                    "[stint] laps)")
    allowance = st.add_mutually_exclusive_group()
    allowance.add_argument("--energy", type=float, default=None, metavar="KWH",
                           help="the allowance: store energy for the whole stint [kWh] "
                           "(battery; fuel energy on an ICE car)")
    allowance.add_argument("--fuel", type=float, default=None, metavar="LITRES",
                           help="the allowance as fuel for the whole stint [L] (ICE)")
    st.add_argument("--fuel-density", type=float, default=None, metavar="KG_PER_L",
                    help="fuel density for the mass burnt off (ICE; default 0.745, petrol; 0: "
                    "no burn-off)")
    st.add_argument("--grip-decay", default=None, metavar="RATE",
                    help="grip lost per lap on the tyres' lambda_mu, e.g. 0.2%%/lap or 0.002")
    st.add_argument("--fixed-time", action="append", default=[], metavar="LAPS=SECONDS",
                    help="laps at a fixed lap time (safety car: the least energy for it), e.g. "
                    "8-10=140 (laps from 1; repeat)")
    st.add_argument("--speed-cap", action="append", default=[], metavar="LAPS=KMH[@FROM-TO]",
                    help="laps under a speed cap, over FROM-TO metres of the lap (pit lane), "
                    "e.g. 1,20=60@0-350 (repeat)")
    st.add_argument("--line", **line)
    st.add_argument("--no-compare", action="store_true",
                    help="skip the 'equal energy per lap' and 'flat out until empty' baselines")
    st.add_argument("--out", default="olap_stint", help="output folder (default: olap_stint)")
    return p


def _load(args) -> Problem:
    path = args.problem or default_problem_path()
    return Problem.from_toml(path, ds=getattr(args, "ds", None),
                             track=getattr(args, "track", None),
                             vehicle=getattr(args, "vehicle", None),
                             overrides=getattr(args, "overrides", ()))


def _warn_unused_tuning(problem, method):
    """[solver] OCP settings on a run that solves no OCP: said, never silently dropped."""
    from .problem import OCP_TUNING

    unused = [k for k in OCP_TUNING if k in problem.solver]
    if unused and method == "qss":
        warnings.warn(f"[solver] {', '.join(unused)}: OCP settings, unused by this QSS run",
                      OlapWarning)


def lap_summary(lap, problem, vehicle=None) -> dict:
    """The summary.json record of one lap: what it is (``label``: model, method, line), its
    solver status and figures. A lap that is not finite is a ``SolverError`` (before anything
    is printed or written)."""
    lap.check_finite()
    car = vehicle or lap.vehicle or problem.vehicle
    e = energy(lap, car)
    tr = problem.track
    rec = {
        "label": lap.label,
        "problem": problem.name,
        "track": tr.name,
        "vehicle": car.name,
        "model": car.model,
        "method": lap.method,
        "line": lap.line,
        "success": bool(lap.success),
        "status": lap.status,
        "message": lap.message,
        "iterations": int(lap.iterations),
        "solve_time_s": float(lap.solve_time),
        "lap_time_s": lap.time,
        "lap_time": format_time(lap.time),
        "length_m": tr.length,
        "distance_m": lap.distance,
        "avg_speed_kmh": lap.avg_speed * 3.6,
        "top_speed_kmh": lap.top_speed * 3.6,
        "min_speed_kmh": lap.min_speed * 3.6,
        "sector_times_s": [float(x) for x in lap.sector_times()],
        "wheel_energy_kWh": e.traction_kwh,
        "net_wheel_energy_kWh": e.net_kwh,
        "braking_energy_kWh": e.braking / 3.6e6,
        "regen_energy_kWh": e.regen_kwh,
        "store_energy_kWh": e.store_kwh,
        "store": e.store_kind,
        "fuel_litres": e.fuel_litres,
        "energy_split": e.fractions("traction"),
        "energy_split_net_kWh": {k: v / 3.6e6 for k, v in e.net_split.items()},
        "ds_m": tr.ds,
        "smoothing": tr.smoothing,
        "closed": tr.closed,
    }
    if not tr.closed:
        rec["start_speed_kmh"] = (tr.start_speed or 0.0) * 3.6
    return rec


def _table(recs: list, budget: float | None = None) -> str:
    """Paper Table-2-like text table, one column per lap; ``budget`` [kWh] the OCP's energy
    budget, named in its column's head."""
    rows = [
        ("Lap time (m:ss.sss)", lambda r: r["lap_time"]),
        ("Avg speed (km/h)", lambda r: f"{r['avg_speed_kmh']:.1f}"),
        ("Top speed (km/h)", lambda r: f"{r['top_speed_kmh']:.1f}"),
        ("Min speed (km/h)", lambda r: f"{r['min_speed_kmh']:.1f}"),
        ("Wheel energy, traction (kWh)", lambda r: f"{r['wheel_energy_kWh']:.3f}"),
        ("  inertia / aero / rolling / grade (%)", _split_cell),
        ("Wheel energy, net (kWh)", lambda r: f"{r['net_wheel_energy_kWh']:.3f}"),
        (lambda r: f"{'Fuel' if r['store'] == 'fuel' else 'Battery' if r['store'] == 'battery' else 'Store'} energy (kWh)",
         lambda r: f"{r['store_energy_kWh']:.2f}" + (f" ({r['fuel_litres']:.2f} L)"
                                                      if r.get("fuel_litres") else "")),
        ("Status", lambda r: r["status"] + (f" ({r['iterations']} it)" if r["iterations"]
                                            else "")),
    ]
    def title(r):  # the lap's label; a QSS beside a budgeted OCP is the unbudgeted baseline
        return r["label"] + (", no budget" if r["method"] == "qss" and budget is not None
                             else "")

    head = ["", *[title(r) for r in recs]]
    lines = []
    for label, fn in rows:
        name = label(recs[0]) if callable(label) else label
        lines.append([name, *[fn(r) for r in recs]])
    widths = [max(len(str(row[c])) for row in [head] + lines) for c in range(len(head))]
    out = ["  ".join(str(x).ljust(w) if c == 0 else str(x).rjust(w)
                     for c, (x, w) in enumerate(zip(row, widths))) for row in [head] + lines]
    out.insert(1, "-" * len(out[0]))
    return "\n".join(out)


def _header(problem) -> str:
    tr = problem.track
    return (f"{problem.name}: {tr.name}, {tr.length:.0f} m, ds = {tr.ds:.2f} m, smoothing = "
            f"{tr.smoothing}{'' if tr.closed else f', sprint from {tr.start_speed:g} m/s'}; "
            f"{problem.vehicle.name}")


def cmd_solve(args) -> int:
    out = Path(args.out)
    fileio.check_writable(out)  # before any work (loading a problem runs its mesh check)
    if args.report:
        from .report import require

        require("--report")  # the [report] extra, before the work
        fileio.check_file_writable(args.report)
    problem = _load(args)
    from .problem import resolve_method

    if args.budget is not None and not (math.isfinite(args.budget) and args.budget > 0):
        raise OlapError(f"--budget {args.budget:g}: must be a positive number of kWh per lap")
    method, line, note = resolve_method(problem, args.method, args.line, args.budget)
    _warn_unused_tuning(problem, method)
    budget = args.budget if args.budget is not None else \
        problem.solver.get("energy_budget_kwh")
    tiers = []  # the simpler models of the car, simplest first (--compare-models)
    if args.compare_models:
        tiers = simpler_models(problem.vehicle)
        if not tiers:
            raise OlapError("--compare-models needs a two-track or dynamic vehicle (model = "
                            "\"two_track\" or \"dynamic\") or another model with a simpler "
                            "one to compare with; this car is the simplest, a point mass")
        tier_laps = [problem.laps(method, line, args.budget, vehicle=car, live=None)
                     for car in tiers]
    laps = problem.laps(method, line, args.budget, live=None)
    tr = problem.track
    recs = [lap_summary(lap, problem) for lap in laps]  # a lap that is not finite: an error now
    if args.compare_models:
        for tl in tier_laps:
            for x in tl:
                x.check_finite()
    print(_header(problem))
    if note:
        print(f"method: {note}")
    print(_table(recs, budget=budget))
    print()
    print(_sections(laps))
    if len(laps) == 2:
        print()
        print(_comparison(laps[0], laps[1], tr))
    summary = dict(recs[-1])
    if len(recs) > 1:
        summary["laps"] = {r["method"]: r for r in recs}
    files = {("lap.csv" if len(laps) == 1 else f"lap_{lap.method}.csv"): lap for lap in laps}
    if args.compare_models:
        summary["compare_models"] = {}
        cars = tiers + [problem.vehicle]
        for k, lap in enumerate(laps):
            kind = lap.method + (f" {lap.line}" if lap.method == "ocp" else "")
            row = [tl[k] for tl in tier_laps] + [lap]
            recs_k = [lap_summary(x, problem.with_vehicle(car)) for x, car in zip(row, cars)]
            summary["compare_models"][kind] = {car.model: r for car, r in zip(cars, recs_k)}
            print()
            own, common = _parts([x.label for x in row])
            print(f"{' / '.join(own)}{', ' + common if common else ''}:")
            print(_table(recs_k))
            for a in range(len(row) - 1):
                print()
                print(_comparison(row[a], row[a + 1], tr))
            for x, car in zip(row[:-1], cars[:-1]):
                files[f"lap_{car.model}{'' if len(laps) == 1 else '_' + x.method}.csv"] = x
    for name, lap in files.items():
        if lap.success:
            lap.to_csv(out / name)
        else:  # never leave an older run's lap beside this run's failed summary
            (out / name).unlink(missing_ok=True)
    write_text_atomic(out / "summary.json", json.dumps(_clean(summary), indent=2) + "\n")
    if args.plot:
        from .plots import write_figures

        write_figures(laps, problem, out)
        if args.compare_models:
            _compare_figures(tier_laps, laps, tiers, problem, out)
    print(f"wrote {out}/")
    if args.report:
        from .report import write_report

        shown = list(laps)
        if args.compare_models:  # each method's simpler models beside the car's lap
            shown = [x for k, lap in enumerate(laps) for x in [tl[k] for tl in tier_laps] + [lap]]
        write_report(shown, args.report, track=problem.track, title=_header(problem))
        print(f"wrote {args.report}")
    failed = [lap for lap in files.values() if not lap.success]
    if failed:
        raise SolverError(f"{failed[0].label}: {failed[0].status}: {failed[0].message}")
    hint = _next_steps(args, problem, laps)
    if hint:
        print(hint)
    return 0


def _next_steps(args, problem, laps) -> str:
    """One line on what to try next after a run on the centre line (the default): the racing
    line, both methods side by side, the paper's table (on the paper's problem), the report;
    empty when the run already asked for them."""
    if any(lap.line == "free" for lap in laps) or args.budget is not None:
        return ""
    tips = ["the racing line: `olap solve --line free`"]
    if len(laps) == 1:
        tips.append("QSS and OCP side by side: `--method both`")
    if problem.path is not None and problem.path.resolve() == default_problem_path().resolve():
        tips.append("the paper's table: `python bench/paper_table.py`")
    if not args.report:
        tips.append("an interactive report: `--report lap.html`")
    return ("next: this is the centre line, no racing line; try " + "; ".join(tips))


def _split_cell(r) -> str:
    """The traction split in %: inertia / aero / rolling / grade, and a dynamic car's tyre
    (cornering drag) and brakes (braking while driving) terms after a '+'."""
    def pct(k):
        return f"{round(100 * r['energy_split'].get(k, 0.0), 1) + 0.0:.1f}"  # never "-0.0"

    cell = " / ".join(pct(k) for k in ("inertia", "aero", "rolling", "grade"))
    extra = [f"{k} {pct(k)}" for k in ("tyre", "brakes") if k in r["energy_split"]]
    return cell + (" + " + ", ".join(extra) if extra else "")


def simpler_models(vehicle) -> list:
    """The car's simpler models, simplest first (``simpler_model`` down to the point mass)."""
    out = []
    car = vehicle.simpler_model()
    while car is not None:
        out.insert(0, car)
        car = car.simpler_model()
    return out


def _compare_figures(tier_laps, laps, tiers, problem, out):
    """Figures of each method's laps of every model together."""
    from .plots import write_figures

    for k, lap in enumerate(laps):
        sub = out / ("compare_models" if len(laps) == 1 else f"compare_models_{lap.method}")
        write_figures([tl[k] for tl in tier_laps] + [lap], problem, sub)


def _sections(laps) -> str:
    """Sector times and, corner by corner, the minimum speed and the time from entry to exit
    (the corners of ``Track.corners``), one column per lap."""
    track = laps[0].track
    names = [lap.label for lap in laps]
    w = max(16, *(len(n) + 2 for n in names))
    head = f"{'':<24}" + "".join(f"{n:>{w}}" for n in names)
    lines = [head, "-" * len(head)]
    sec = [lap.sector_times() for lap in laps]
    for k in range(len(sec[0])):
        lines.append(f"{f'Sector {k + 1} (s)':<24}" + "".join(f"{s[k]:>{w}.3f}" for s in sec))
    for num, s0, apex, s1, side in track.corners():
        cells = []
        for lap in laps:
            t0, t1 = lap.time_at([s0, s1])
            inside = (lap.s >= s0) & (lap.s <= s1)
            vmin = float(np.min(lap.v[inside])) if inside.any() else float(np.interp(apex, lap.s,
                                                                                  lap.v))
            cells.append(f"{t1 - t0:7.3f} s {vmin * 3.6:4.0f}")
        lines.append(f"{f'T{num} {side[0].upper()} {s0:.0f}-{s1:.0f} m':<24}"
                     + "".join(f"{c:>{w}}" for c in cells))
    if track.corners():
        lines.append("(corners: time from entry to exit, minimum speed in km/h)")
    return "\n".join(lines)


def cmd_pareto(args) -> int:
    from .planning import capped_power_lap, pareto
    from .plots import write_pareto

    if args.points < 2:
        raise OlapError(f"--points {args.points}: need at least 2")
    if not 0 < args.lowest < 100:
        raise OlapError(f"--lowest {args.lowest}: must be a percentage in (0, 100)")
    out = Path(args.out)
    fileio.check_writable(out)
    problem = _load(args)
    line = args.line or problem.solver.get("line", "fixed")
    fractions = np.linspace(1.0, args.lowest / 100.0, args.points)
    tr, car = problem.track, problem.vehicle
    opts = problem.ocp_options()
    file_budget = opts.pop("energy_budget", None)
    from .lap import describe

    print(f"{problem.name}: {tr.name}, {tr.length:.0f} m, ds = {tr.ds:.2f} m; {car.name}: "
          f"{describe(car.model, 'ocp', line)}")
    if file_budget is not None:  # the problem's own budget is one point of the front
        print(f"  with the problem's budget, {file_budget / 3.6e6:.3f} kWh")
    include = () if file_budget is None else (file_budget,)

    def point(pt):  # the bar (a terminal's) counts the budgets and shows the last one solved;
        # the workers finish in any order: the front's table below gives them in order
        bar.update()
        bar.status(f"budget {pt.budget / 3.6e6:.3f} kWh: {pt.time:.3f} s ({pt.lap.status})")

    with progress.bar(len(fractions) + len(include), "pareto", unit="budget") as bar, \
            progress.ipopt_lines("OCP"):
        front = pareto(tr, car, fractions=fractions, line=line, include=include,
                       regularisation=opts.get("regularisation", 1e-3),
                       ipopt=problem.ipopt_options(), retry=opts.get("retry", True),
                       progress=point)
    heuristics = []
    for pt in front.points:  # the QSS baseline: a failure here never costs the front
        try:
            heuristics.append(capped_power_lap(tr, car, pt.budget))
        except OlapError as exc:
            warnings.warn(f"capped-power QSS baseline at {pt.budget / 3.6e6:.3f} kWh: {exc}",
                          OlapWarning)
            heuristics.append(None)
    print(front.table())
    rows = ["budget_pct,budget_kWh,energy_kWh,lap_time_s,delta_s,s_per_kWh,status,"
            "heuristic_lap_time_s,heuristic_power_pct,heuristic_status,label"]
    print(f"\n{'budget %':>9}{'optimal s':>11}{'capped-power QSS s':>20}{'gain s':>9}")
    laps = {}
    for k, (pt, h) in enumerate(zip(front.points, heuristics)):
        spk = pt.seconds_per_kwh
        pct = 100 * pt.budget / front.energy_unconstrained
        ht = h.time if h is not None and h.success else float("nan")
        hf = 100 * h.info.get("power_factor", float("nan")) if h is not None and h.success \
            else float("nan")
        rows.append(f"{pct:.2f},{pt.budget / 3.6e6:.6f},{pt.store / 3.6e6:.6f},{pt.time:.4f},"
                    f"{pt.time - front.unconstrained.time:.4f},"
                    f"{'' if spk is None else f'{spk:.4f}'},{pt.lap.status},"
                    f"{'' if not math.isfinite(ht) else f'{ht:.4f}'},"
                    f"{'' if not math.isfinite(hf) else f'{hf:.2f}'},"
                    f"{'error' if h is None else h.status},\"{pt.lap.label}\"")
        hs = f"{ht:>20.3f}{ht - pt.time:>9.3f}" if math.isfinite(ht) else \
            f"{('(' + (h.status if h is not None else 'error') + ')'):>20}{'':>9}"
        print(f"{pct:>9.1f}{pt.time:>11.3f}{hs}")
        if pt.lap.success:
            laps[f"lap_{k:02d}_{pct:.0f}pct.csv"] = pt.lap
    for name, lap in laps.items():
        lap.to_csv(out / name)
    write_text_atomic(out / "pareto.csv", "\n".join(rows) + "\n")
    write_pareto(front, out / "pareto.png")
    print(f"wrote {out}/")
    failed = [pt for pt in front.points if not pt.lap.success]
    if failed:
        raise SolverError(f"{len(failed)} budget(s) did not converge: {failed[0].lap.message}")
    return 0


def cmd_validate(args) -> int:
    from dataclasses import replace

    from .calibration.alignment import laid_on
    from .measured import MeasuredLap, compare, table
    from .problem import resolve_method

    problem = _load(args)
    method, line, note = resolve_method(problem, args.method, args.line)
    _warn_unused_tuning(problem, method)
    if args.plot:
        fileio.check_writable(args.plot)
    measured = MeasuredLap.from_csv(args.measured, fuel_litres=args.fuel_litres,
                                    lap=_lap_arg(args.lap))
    if note:
        print(f"method: {note}")
    laps = problem.laps(method, line, live=None)
    for lap in laps:
        if not lap.success:
            raise SolverError(f"{lap.method} {lap.status}: {lap.message}")
    print(f"measured: {measured.name}: " + measured.describe_columns())
    alignments = [None] * len(laps)
    if measured.has_trace:
        first = _measured_alignment(laps[0], measured, args.align)
        if first.reversed:  # the log runs the other way round: drive the track so
            from .calibration.alignment import reversed_track

            problem = replace(problem, track=reversed_track(problem.track))
            print(f"alignment: {measured.name} runs the other way round to "
                  f"{problem.track.name.removesuffix(' (reversed)')}: simulated on the track "
                  f"reversed")
            laps = problem.laps(method, line, live=None)
            for lap in laps:
                if not lap.success:
                    raise SolverError(f"{lap.method} {lap.status}: {lap.message}")
        alignments = [_measured_alignment(lap, measured, args.align, forward=first.reversed)
                      for lap in laps]
        print(f"alignment to {laps[0].label}: {alignments[0].describe()}")
        for w in alignments[0].warnings():
            print(f"warning: {w}")
    comps = [compare(lap, measured, problem.vehicle, sim_label=lap.label,
                     alignment=al) for lap, al in zip(laps, alignments)]
    print(comps[0].to_text() if len(comps) == 1 else table(comps))
    if args.plot:
        from .plots import write_validation_figures

        shown = measured if alignments[0] is None else laid_on(laps[0], measured, alignments[0])
        for path in write_validation_figures(laps, shown, Path(args.plot)):
            print(f"wrote {path}")
    return 0


def _measured_alignment(lap, measured, mode, forward=False):
    """The alignment of a log to a simulated lap (``olap.calibration.alignment.align``), for validate and
    report: the same as the fit's first."""
    from .calibration.alignment import align

    return align(lap, measured, mode=mode, directions="forward" if forward else "both")


def _parse_lap_time(text):
    """Seconds from '98.295' or '1:38.295'."""
    try:
        mins, _, secs = str(text).rpartition(":")
        t = float(secs) + (60.0 * int(mins) if mins else 0.0)
    except ValueError:
        raise OlapError(f"--lap-time {text!r}: expected seconds (98.295) or m:ss.sss "
                        f"(1:38.295)") from None
    if not (math.isfinite(t) and t > 0):
        raise OlapError(f"--lap-time {text!r}: must be a positive time")
    return t


def _fit_measured(args):
    """The measured lap of ``olap fit``: a log (one lap of it), summary figures, or a log with
    figures that override its own (a lap time from the timing beacon, fuel from the pump)."""
    from .measured import MeasuredLap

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
                                lap=_lap_arg(args.lap))


def _vehicle_overrides(items) -> dict:
    """The ``--set vehicle.KEY=VALUE`` items as file key -> TOML value, for the fitted car's
    file."""
    from .problem import setting_value

    out = {}
    for item in items or ():
        key, _, val = item.partition("=")
        if key.strip().startswith("vehicle."):
            out[key.strip()] = setting_value(val)
    return out


def _lap_arg(text):
    """``--lap``: None, 'fastest' or a lap number."""
    if text is None or text == "fastest":
        return text
    try:
        return int(text)
    except ValueError:
        raise OlapError(f"--lap {text!r}: expected a lap number or 'fastest'") from None


def _fit_sigma(items):
    from .calibration import SHOW, TARGETS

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


def cmd_fit(args) -> int:
    from .calibration import fit, resolve_line

    out = Path(args.out)
    fileio.check_writable(out)
    problem = _load(args)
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
    print(_header(problem) if track is problem.track else
          f"{problem.vehicle.name} on the driven line of {measured.name} (GPS, "
          f"{track.length:.0f} m, ds = {track.ds:.2f} m)")
    print(f"measured: {measured!r}")
    print(f"fit on: {method.upper()}, " + {"free": "free line (the racing line)",
                                          "fixed": "centre line",
                                          "gps": "the log's GPS line"}[line])
    from . import progress as _progress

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
        from .plots import write_fit_figure

        print(f"wrote {write_fit_figure(result, out / 'fit.png')}")
    write_text_atomic(out / "fit.json", json.dumps(_clean(result.as_dict()), indent=2) + "\n")
    print(f"wrote {out}/")
    if not result.success:
        raise SolverError(f"fit {result.status}: {result.message}")
    return 0


def _parse_param(text):
    name, eq, spec = text.partition("=")
    if not eq or not name.strip():
        raise OlapError(f"--param {text!r}: expected NAME=LO:HI:N or NAME=v1,v2,...")
    try:
        if ":" in spec:
            lo, hi, n = spec.split(":")
            n = int(n)
            if n < 1:
                raise OlapError(f"--param {text!r}: N = {n}: must be at least 1 (LO:HI:N)")
            values = np.linspace(float(lo), float(hi), n)
        else:
            values = np.array([float(v) for v in spec.split(",")])
    except ValueError:
        raise OlapError(f"--param {text!r}: values must be numbers (LO:HI:N or v1,v2,...)") \
            from None
    if len(values) == 0:
        raise OlapError(f"--param {text!r}: no values")
    if not np.all(np.isfinite(values)):
        raise OlapError(f"--param {text!r}: values must be finite numbers")
    return name.strip(), values


def cmd_sweep(args) -> int:
    from .sweeps import LOST, VARIES, design

    out = args.resume or args.out or "sweep.csv"
    if args.resume and args.out and Path(args.out).resolve() != Path(args.resume).resolve():
        raise OlapError(f"--resume {args.resume} with --out {args.out}: a resumed sweep goes on "
                        f"in its own file; give --resume alone")
    if not args.connect_timeout > 0:
        raise OlapError(f"--connect-timeout {args.connect_timeout:g}: must be > 0 (seconds)")
    if args.chunk_size is not None and args.chunk_size < 1:
        raise OlapError(f"--chunk-size {args.chunk_size}: must be at least 1")
    fileio.check_file_writable(out)  # before the problem's mesh check and any variant
    problem = _load(args)
    from .problem import resolve_method

    args.method, args.line, note = resolve_method(problem, args.method, args.line,
                                                  allowed=("qss", "ocp"))
    _warn_unused_tuning(problem, args.method)
    if args.method == "ocp" and "energy_budget_kwh" in problem.solver:
        print(f"each variant within the problem's energy budget, "
              f"{problem.solver['energy_budget_kwh']:g} kWh per lap")
    if note:
        print(f"method: {note}")
    params = dict(_parse_param(p) for p in args.param)
    from .ocp.parameters import check_parameter_names
    from .sweeps import base_values

    check_parameter_names(problem.vehicle, params)  # before connecting to a cluster
    base = base_values(problem.vehicle, params)
    n_variants = len(design(params, args.design, base))
    client = None
    if args.scheduler:
        try:
            from dask.distributed import Client
        except ImportError:
            raise OlapError("--scheduler needs dask.distributed: pip install 'olap[dask]'") \
                from None
        try:
            client = Client(args.scheduler, timeout=args.connect_timeout)
        except (OSError, TimeoutError, ValueError) as exc:  # unreachable, or a bad address
            reason = " ".join(str(exc).split()) or type(exc).__name__
            raise OlapError(f"--scheduler {args.scheduler}: cannot connect ({reason})") \
                from None
    where = f"dask scheduler {args.scheduler}" if client is not None else "local processes"
    resuming = (" (resuming it)" if Path(out).exists() else " (not found: a new sweep)") \
        if args.resume else ""
    from .lap import describe

    kind = "one at a time" if args.design == "oat" else "grid"
    what = describe(problem.vehicle.model, args.method, args.line)
    print(f"sweep of {n_variants} variants ({what}; {kind}) on {where} -> {out}{resuming}",
          flush=True)
    try:
        table = problem.sweep(params, method=args.method, design_kind=args.design,
                              line=args.line, executor=client, out=out,
                              resume=bool(args.resume), chunk_size=args.chunk_size)
    finally:
        if client is not None:
            client.close()
    ok = sum(1 for r in table.rows if r.get("success"))
    print(f"{len(table)} variants ({ok} ok) in {table.wall_time:.2f} s -> {out}")
    print(_sweep_table(table, list(base), args.design, base))
    failed = table.failed()
    shown = 20  # one line per failed variant, up to this many
    names = list(base)
    for r in failed[:shown]:
        vals = ", ".join(f"{n}={r[n]:g}" for n in ([r[VARIES]] if VARIES in r else names))
        text = " ".join(str(r.get("message") or "").split())
        msg = f"olap: warning: variant {r.get('variant')} ({vals}) {r.get('status')}: {text}"
        print(msg if len(msg) <= 160 else msg[:157] + "...", file=sys.stderr)
    if len(failed) > shown:
        print(f"olap: warning: ... and {len(failed) - shown} more failed variants (columns "
              f"status and message of {out})", file=sys.stderr)
    lost = sum(1 for r in failed if r.get("status") == LOST)
    if lost:
        print(f"olap: warning: {lost} variant(s) lost with their workers: run the same command "
              f"with --resume {out} to run them again", file=sys.stderr)
    if table.rows and len(failed) == len(table.rows):
        raise SolverError(f"all {len(table.rows)} variants failed (first: "
                          f"{' '.join(str(failed[0].get('message') or '').split())[:100]}); "
                          f"see {out}")
    return 0


def _sweep_table(table, names, kind, base) -> str:
    """The console table of a sweep: every parameter's value (a one-at-a-time row's varied
    one marked with '*', the others at the car's own value), lap time, top speed, energy and
    status; the label of its laps above it."""
    from .sweeps import VARIES

    tails = [n.split(".")[-1] for n in names]
    widths = [max(12, len(t) + 2) for t in tails]
    lines = []
    if kind == "oat":
        lines.append("one at a time: * the parameter a row varies, the others at the car's "
                     "own value (" + ", ".join(f"{t} = {base[n]:.6g}"
                                               for n, t in zip(names, tails)) + ")")
    lines.append("".join(f"{t:>{w}}" for t, w in zip(tails, widths))
                 + f"{'lap time s':>12}{'top km/h':>10}{'store kWh':>11}  status")
    for r in table.rows:
        def cell(n, w):
            mark = "*" if r.get(VARIES) == n else " "
            return f"{r[n]:>{w - 1}.4g}{mark}"

        def num(key, w, spec):  # a failed variant has no figures: '-', never 'nan'
            x = r.get(key)
            return f"{x:>{w}{spec}}" if x is not None and math.isfinite(x) else f"{'-':>{w}}"

        lines.append("".join(cell(n, w) for n, w in zip(names, widths))
                     + num("lap_time_s", 12, ".3f") + num("top_speed_kmh", 10, ".1f")
                     + num("store_energy_kWh", 11, ".3f") + f"  {r['status']}")
    return "\n".join(lines)


def cmd_stint(args) -> int:
    """``olap stint PROBLEM [--laps N] [--energy KWH | --fuel L] ...``: plan, print the lap
    table and the totals against the baselines, write ``--out``/stint.csv, stint.png and
    lap_NN.csv. An unconverged lap is an error (exit 2) and writes nothing; Ctrl-C stops at
    once (exit 130) and writes nothing."""
    from .planning.stint import make_spec, settings_from, strategy_label
    from .plots import write_stint

    out = Path(args.out)
    fileio.check_writable(out)
    path = args.problem or default_problem_path()
    problem = Problem.from_toml(path, ds=args.ds, track=args.track, vehicle=args.vehicle,
                                overrides=args.overrides, stint=True)
    kw = settings_from(args, problem.stint_table, problem.vehicle, str(path))
    make_spec(problem.vehicle, **{k: v for k, v in kw.items() if k != "anchors"})  # errors first
    if problem.solver.get("method") == "qss":
        print("method: olap stint plans with the OCP ([solver] method = 'qss' is for olap solve)")
    if "energy_budget_kwh" in problem.solver:
        warnings.warn("[solver] energy_budget_kwh is a per-lap budget: olap stint plans the "
                      "budgets itself, it does not apply", OlapWarning)
    tr, car = problem.track, problem.vehicle
    line = args.line or problem.solver.get("line", "fixed")
    print(f"{problem.name}: {tr.name}, {tr.length:.0f} m, ds = {tr.ds:.2f} m, {line} line; "
          f"{car.name}, {car.mass:g} kg at the start")
    with progress.ipopt_lines("OCP"):
        result = problem.stint(line=line, compare=not args.no_compare,
                               progress=lambda text: print(text, flush=True), **kw)
    print()
    print(result.table())
    print()
    print(result.totals())
    if not result.success:
        raise SolverError(f"the plan failed: {result.message}")
    print(f"planned in {result.wall_time:.1f} s ({result.solves} OCP solves); total "
          f"{format_time(result.total_time)}")
    for name, st in result.baselines.items():
        if not st.success:
            warnings.warn(f"baseline '{strategy_label(name)}': {st.status}: {st.message}",
                          OlapWarning)
    write_stint(result, out)
    print(f"wrote {out}/ (stint.csv, stint.png, lap_*.csv)")
    return 0


def cmd_gradients(args) -> int:
    if args.plot:
        fileio.check_file_writable(args.plot)
    problem = _load(args)
    opts = problem.ocp_options()
    if "energy_budget" in opts:
        warnings.warn("gradients are of the minimum-time lap: the problem's [solver] "
                      "energy_budget_kwh does not apply", OlapWarning)
    with progress.bar(2, "gradients", unit="step") as bar, progress.ipopt_lines("OCP"):
        g = problem.gradients(args.param, line=args.line, progress=lambda step: bar.update())
    print(f"{problem.name}: {g.lap.label}, lap "
          f"{format_time(g.time)}, store energy {g.energy / 3.6e6:.3f} kWh "
          f"(solve {g.lap.solve_time:.2f} s, sensitivities {g.wall_time:.2f} s)")
    print(g.table())
    if args.plot:
        from .plots import write_tornado

        write_tornado(g, args.plot)
        print(f"wrote {args.plot}")
    return 0


def cmd_tracks(args) -> int:
    """olap tracks list | info NAME | get NAME... | get --all."""
    from . import tracks

    if args.action == "list":
        if args.names or args.all:
            raise OlapError("olap tracks list takes no names (nor --all); `olap tracks info "
                            "NAME` describes one")
        srcs = tracks.sources()
        if args.source is not None:
            tracks.names(args.source)  # an unknown source is an error naming the known ones
        for key, src in srcs.items():
            if args.source not in (None, key):
                continue
            print(f"{key}: {src.repository} at {src.commit[:12]}, {src.licence}")
            print(f"  {src.description}")
            for name in tracks.names(key):
                e = tracks.entry(name)
                alias = f" ({', '.join(e.aliases)})" if e.aliases else ""
                mark = "cached" if tracks.is_cached(name) else ""
                print(f"  {name + alias:<28}{e.title:<64}{mark}".rstrip())
        print(f"cache: {tracks.cache_dir()}; `olap tracks info NAME` for a track's source and "
              f"licence; `olap solve --track NAME` to drive it")
        return 0
    if args.source is not None and not ((args.action == "get" and args.all)
                                        or args.action == "seed"):
        raise OlapError("--source goes with `olap tracks list`, `olap tracks get --all` or "
                        "`olap tracks seed`")
    if args.action == "info":
        if len(args.names) != 1 or args.all:
            raise OlapError("olap tracks info takes one NAME (`olap tracks list` lists them)")
        e = tracks.entry(args.names[0])
        src = e.source
        lic = src.licence_key
        print(f"{e.name}: {e.title}")
        if e.aliases:
            print(f"  aliases: {', '.join(e.aliases)}")
        print(f"  kind: {e.kind}")
        print(f"  source: {src.repository} at commit {src.commit} ({src.page})")
        print(f"    {src.description}")
        print(f"  licence: {src.licence} (https://github.com/{src.repository}/blob/{src.commit}/"
              f"{src.licence_file}); the data are not part of olap and keep their licence")
        print(f"  file: {e.path}, SHA-256 {e.sha256}")
        print(f"  url: {e.url()}")
        cached = tracks.is_cached(e.name)
        state = "cached" if cached else f"not downloaded yet: `olap tracks get {e.name}`"
        print(f"  cache: {e.cache_path()} ({state})")
        if cached:
            print(f"  licence file: {tracks.cache_dir() / lic}")
        if e.note:
            print(f"  note: {e.note}")
        print(f"  use: olap solve --track {e.name}, or [track] catalogue = \"{e.name}\" in a "
              f"problem file")
        return 0
    if args.action == "seed":
        if len(args.names) != 1 or args.all:
            raise OlapError("olap tracks seed takes one DIR: a folder with copies of the "
                            "catalogue's files (a clone of a source repository, a cache)")
        got = tracks.seed(args.names[0], source=args.source)
        print(f"{len(got)} of {len(tracks.names(args.source))} catalogue tracks cached in "
              f"{tracks.cache_dir()}" + (f": {', '.join(got)}" if got else ""))
        return 0
    # get
    if args.all == bool(args.names):
        raise OlapError("olap tracks get: give NAME(s) or --all")
    names = tracks.names(args.source) if args.all else [tracks.entry(n).name for n in args.names]

    def said(what, url):
        progress.note(f"olap: downloading {what} from {url}")

    for name in names:
        print(f"{name}: {tracks.path(name, on_download=said)}", flush=True)
    return 0


def cmd_report(args) -> int:
    """olap report LAP.csv... -o report.html: the interactive report of lap CSVs."""
    from .report import read_lap_csv, require, write_report

    require("olap report")
    fileio.check_file_writable(args.out)
    if args.label is not None and len(args.label) != len(args.laps):
        raise OlapError(f"--label given {len(args.label)} times for {len(args.laps)} lap CSVs; "
                        f"give one per lap, in order")
    track = vehicle = title = None
    if args.problem:
        problem = Problem.from_toml(args.problem, track=args.track, vehicle=args.vehicle)
        track, vehicle, title = problem.track, problem.vehicle, _header(problem)
    else:
        if args.track:
            from . import tracks
            from .track import Track

            track = Track.from_file(args.track) if Path(args.track).exists() or \
                not tracks.is_name(args.track) else tracks.get(args.track)
        if args.vehicle:
            from .vehicle import load_vehicle

            vehicle = load_vehicle(args.vehicle)
    laps = [read_lap_csv(path, label=None if args.label is None else args.label[k],
                         vehicle=vehicle) for k, path in enumerate(args.laps)]
    measured = None
    if args.measured:
        from .measured import MeasuredLap

        measured = MeasuredLap.from_csv(args.measured, lap=_lap_arg(args.lap))
    elif args.lap is not None or args.align != "auto":
        raise OlapError(f"{'--lap' if args.lap is not None else '--align'} is for the "
                        f"--measured log; no --measured given")
    write_report(laps, args.out, track=track, vehicle=vehicle, measured=measured, title=title,
                 align=args.align)
    print(f"wrote {args.out}")
    return 0


def _comparison(a, b, track) -> str:
    """Where along the lap lap b gains on lap a: per corner (entry to next entry) deltas; the
    columns headed by what tells the two laps apart (the parts of their labels that differ)."""
    (ha, hb), common = _parts([a.label, b.label])
    shared = f" ({common})" if common else ""
    corners = track.corners()
    lines = [f"{hb} vs {ha}{shared}: {b.time - a.time:+.3f} s "
             f"({100 * (b.time / a.time - 1):+.2f} %)"]
    if not corners:
        return lines[0]
    w = max(11, len(ha) + 2, len(hb) + 2)
    edges = [c[1] for c in corners] + [track.length]
    edges = [0.0] + edges if edges[0] > 0 else edges
    lines.append(f"{'section':<22}{'from (m)':>9}{'to (m)':>9}{ha:>{w}}{hb:>{w}}"
                 f"{'delta (s)':>11}")
    ta, tb = a.time_at(np.asarray(edges)), b.time_at(np.asarray(edges))
    names = {c[1]: f"T{c[0]} ({c[4]})" for c in corners}
    for k in range(len(edges) - 1):
        name = names.get(edges[k], "start")
        da, db = ta[k + 1] - ta[k], tb[k + 1] - tb[k]
        lines.append(f"{name:<22}{edges[k]:>9.0f}{edges[k + 1]:>9.0f}{da:>{w}.3f}{db:>{w}.3f}"
                     f"{db - da:>+11.3f}")
    return "\n".join(lines)


def _parts(labels):
    """(each label's own parts, the parts all share) of labels like "point mass, QSS, centre
    line": (["point mass", "two-track"], "QSS, centre line"); the whole labels, and nothing
    shared, when they are alike."""
    split = [x.split(", ") for x in labels]
    common = [p for p in split[0] if all(p in q for q in split[1:])]
    own = [", ".join(p for p in q if p not in common) for q in split]
    if not all(own):
        return list(labels), ""
    return own, ", ".join(common)


def _clean(obj):
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
