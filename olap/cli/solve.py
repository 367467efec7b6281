"""``olap solve`` (a lap: QSS, OCP or both, optionally beside the car's simpler models),
``olap validate`` (against a measured lap) and ``olap report`` (the interactive report)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..errors import OlapError, SolverError
from ..problem import Problem, default_problem_path
from ..util import fileio
from ..util.fileio import write_text_atomic
from .common import (ALIGN_ARG, LINE_ARG, command, header_line, json_ready, lap_arg, load_problem,
                     warn_unused_tuning)
from .tables import (balance_table, comparison_table, label_parts, lap_summary, lap_table,
                     reference_note, sections_table, states_table)


def add_solve(sub):
    """The parser of ``olap solve``: a lap (QSS, OCP or both), its tables and files."""
    s = command(sub, "solve", "simulate a lap (QSS, OCP or both) and write lap.csv, "
                 "summary.json", cmd_solve)
    s.add_argument("--method", choices=("qss", "ocp", "both"), default=None,
                   help="solver (default: [solver] method, else qss)")
    s.add_argument("--line", **LINE_ARG)
    s.add_argument("--out", default="olap_out", help="output folder (default: olap_out)")
    s.add_argument("--plot", action="store_true", help="also write PNG figures")
    s.add_argument("--report", default=None, metavar="HTML",
                   help="also write an interactive lap report (one self-contained HTML file; "
                   "needs the [report] extra)")
    s.add_argument("--budget", default=None, metavar="KWH|LITRES",
                   help="OCP: store energy allowed per lap (fuel or battery): kWh (17.5 or "
                   "17.5kWh) or litres of fuel (1.9L)")
    s.add_argument("--compare-models", action="store_true",
                   help="a two-track or dynamic car: also drive its simpler models (the point "
                   "mass, the quasi-static two-track) by the same method and line, and show "
                   "where the time and the energy go")


def add_validate(sub):
    """The parser of ``olap validate``: a simulated lap against a measured one."""
    va = command(sub, "validate", "compare a simulated lap with a measured (logged) one: "
                  "the paper's Table 1/2", cmd_validate)
    va.add_argument("--measured", required=True, help="logged lap CSV (distance or time, "
                    "speed; optional ax, ay, throttle, fuel or energy)")
    va.add_argument("--method", choices=("qss", "ocp", "both"), default=None,
                    help="solver (default: [solver] method, else qss)")
    va.add_argument("--line", **LINE_ARG)
    va.add_argument("--lap", default=None, metavar="N|fastest",
                    help="the lap of a multi-lap log: its number (the out-lap is 0) or "
                    "'fastest' (needed when the log has more than one complete lap)")
    va.add_argument("--fuel-litres", type=float, default=None,
                    help="the measured lap's fuel use, if the log has no fuel column")
    va.add_argument("--align", **ALIGN_ARG)
    va.add_argument("--plot", default=None, metavar="DIR",
                    help="write figures of measured against simulated laps into DIR")


def add_report(sub):
    """The parser of ``olap report``: the interactive report of lap CSVs."""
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


def cmd_solve(args) -> int:
    out = Path(args.out)
    fileio.check_writable(out)  # before any work (loading a problem runs its mesh check)
    if args.report:
        from ..report import require

        require("--report")  # the [report] extra, before the work
        fileio.check_file_writable(args.report)
    problem = load_problem(args)
    from ..problem import resolve_method

    from ..problem import parse_budget, solver_budget

    if args.budget is not None:  # kWh from here on (the problem's unit of a lap's budget)
        args.budget = parse_budget(args.budget, problem.vehicle, "--budget") / 3.6e6
    method, line, note = resolve_method(problem, args.method, args.line, args.budget)
    warn_unused_tuning(problem, method)
    budget = args.budget
    if budget is None:  # the problem's own, for the table's head
        joules = solver_budget(problem.solver, problem.vehicle, problem.path)
        budget = None if joules is None else joules / 3.6e6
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
    print(header_line(problem))
    if note:
        print(f"method: {note}")
    print(lap_table(recs, budget=budget))
    if reference_note(recs):
        print(reference_note(recs))
    print()
    print(balance_table(laps, problem))
    if states_table(laps):  # a car with powertrain states (SOC, temperatures)
        print()
        print(states_table(laps))
    print()
    print(sections_table(laps))
    if len(laps) == 2:
        print()
        print(comparison_table(laps[0], laps[1], tr))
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
            own, common = label_parts([x.label for x in row])
            print(f"{' / '.join(own)}{', ' + common if common else ''}:")
            print(lap_table(recs_k))
            for a in range(len(row) - 1):
                print()
                print(comparison_table(row[a], row[a + 1], tr))
            for x, car in zip(row[:-1], cars[:-1]):
                files[f"lap_{car.model}{'' if len(laps) == 1 else '_' + x.method}.csv"] = x
    for name, lap in files.items():
        if lap.success:
            lap.to_csv(out / name)
        else:  # never leave an older run's lap beside this run's failed summary
            (out / name).unlink(missing_ok=True)
    write_text_atomic(out / "summary.json", json.dumps(json_ready(summary), indent=2) + "\n")
    if args.plot:
        from ..plots import write_figures

        write_figures(laps, problem, out)
        if args.compare_models:
            _compare_figures(tier_laps, laps, tiers, problem, out)
    print(f"wrote {out}/")
    if args.report:
        from ..report import write_report

        shown = list(laps)
        if args.compare_models:  # each method's simpler models beside the car's lap
            shown = [x for k, lap in enumerate(laps) for x in [tl[k] for tl in tier_laps] + [lap]]
        write_report(shown, args.report, track=problem.track, title=header_line(problem),
                     reference=problem.reference)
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
    if problem.path is not None and problem.path.name.startswith("lmp3_estoril") and \
            problem.path.resolve().parent == default_problem_path().resolve().parent:
        tips.append("the paper's table: `python bench/paper_table.py`")
    if not args.report:
        tips.append("an interactive report: `--report lap.html`")
    return ("next: this is the centre line, no racing line; try " + "; ".join(tips))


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
    from ..plots import write_figures

    for k, lap in enumerate(laps):
        sub = out / ("compare_models" if len(laps) == 1 else f"compare_models_{lap.method}")
        write_figures([tl[k] for tl in tier_laps] + [lap], problem, sub)


def cmd_validate(args) -> int:
    from dataclasses import replace

    from ..calibration.alignment import laid_on
    from ..measured import MeasuredLap, compare, table
    from ..problem import resolve_method

    problem = load_problem(args)
    method, line, note = resolve_method(problem, args.method, args.line)
    warn_unused_tuning(problem, method)
    if args.plot:
        fileio.check_writable(args.plot)
    measured = MeasuredLap.from_csv(args.measured, fuel_litres=args.fuel_litres,
                                    lap=lap_arg(args.lap))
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
            from ..calibration.alignment import reversed_track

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
        from ..plots import write_validation_figures

        shown = measured if alignments[0] is None else laid_on(laps[0], measured, alignments[0])
        for path in write_validation_figures(laps, shown, Path(args.plot)):
            print(f"wrote {path}")
    return 0


def _measured_alignment(lap, measured, mode, forward=False):
    """The alignment of a log to a simulated lap (``olap.calibration.alignment.align``), for
    validate and report: the same as the fit's first."""
    from ..calibration.alignment import align

    return align(lap, measured, mode=mode, directions="forward" if forward else "both")


def cmd_report(args) -> int:
    """olap report LAP.csv... -o report.html: the interactive report of lap CSVs."""
    from ..report import read_lap_csv, require, write_report

    require("olap report")
    fileio.check_file_writable(args.out)
    if args.label is not None and len(args.label) != len(args.laps):
        raise OlapError(f"--label given {len(args.label)} times for {len(args.laps)} lap CSVs; "
                        f"give one per lap, in order")
    track = vehicle = title = reference = None
    if args.problem:
        problem = Problem.from_toml(args.problem, track=args.track, vehicle=args.vehicle)
        track, vehicle, title = problem.track, problem.vehicle, header_line(problem)
        reference = problem.reference
    else:
        if args.track:
            from .. import tracks
            from ..track import Track

            track = Track.from_file(args.track) if Path(args.track).exists() or \
                not tracks.is_name(args.track) else tracks.get(args.track)
        if args.vehicle:
            from ..vehicle import load_vehicle

            vehicle = load_vehicle(args.vehicle)
    laps = [read_lap_csv(path, label=None if args.label is None else args.label[k],
                         vehicle=vehicle) for k, path in enumerate(args.laps)]
    measured = None
    if args.measured:
        from ..measured import MeasuredLap

        measured = MeasuredLap.from_csv(args.measured, lap=lap_arg(args.lap))
    elif args.lap is not None or args.align != "auto":
        raise OlapError(f"{'--lap' if args.lap is not None else '--align'} is for the "
                        f"--measured log; no --measured given")
    write_report(laps, args.out, track=track, vehicle=vehicle, measured=measured, title=title,
                 align=args.align, reference=reference)
    print(f"wrote {args.out}")
    return 0
