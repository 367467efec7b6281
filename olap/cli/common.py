"""What the commands share: their common options (the problem file, --ds, --track,
--vehicle, --set, --quiet), the problem they load, the heading line, the exit code of an input
error, the JSON records."""
from __future__ import annotations

import argparse
import math
import warnings

import numpy as np

from ..errors import OlapError, OlapWarning
from ..problem import Problem, default_problem_path

EXIT_INPUT = 2


def command(sub, name, help_text, func, ds=True):
    """A subcommand with the arguments every command shares: the problem file, --ds and the
    (hidden) --debug that may also come after the command."""
    p = sub.add_parser(name, help=help_text)
    p.add_argument("problem", nargs="?", help="problem TOML file (default: the bundled LMP3 "
                   "at Estoril)")
    if ds:
        p.add_argument("--ds", type=float, default=None, help="discretisation step [m]")
    p.add_argument("--track", default=None, metavar="FILE|NAME",
                   help="a track file (.csv, .geojson, .toml, .xml) or a catalogue track by name "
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


LINE_ARG = dict(choices=("fixed", "free"), default=None,
                help="OCP line: fixed centre line or free racing line")


def load_problem(args) -> Problem:
    """The problem of a command's options: its file (default: the bundled one), --ds, --track,
    --vehicle and --set."""
    path = args.problem or default_problem_path()
    return Problem.from_toml(path, ds=getattr(args, "ds", None),
                             track=getattr(args, "track", None),
                             vehicle=getattr(args, "vehicle", None),
                             overrides=getattr(args, "overrides", ()))


def warn_unused_tuning(problem, method):
    """[solver] OCP settings on a run that solves no OCP: said, never silently dropped."""
    from ..problem import OCP_TUNING

    unused = [k for k in OCP_TUNING if k in problem.solver]
    if unused and method == "qss":
        warnings.warn(f"[solver] {', '.join(unused)}: OCP settings, unused by this QSS run",
                      OlapWarning)


def header_line(problem) -> str:
    """The heading line of a run: the problem, its track (length, ds, smoothing, a sprint's
    start speed) and its car."""
    tr = problem.track
    return (f"{problem.name}: {tr.name}, {tr.length:.0f} m, ds = {tr.ds:.2f} m, smoothing = "
            f"{tr.smoothing}{'' if tr.closed else f', sprint from {tr.start_speed:g} m/s'}; "
            f"{problem.vehicle.name}")


def lap_arg(text):
    """``--lap``: None, 'fastest' or a lap number."""
    if text is None or text == "fastest":
        return text
    try:
        return int(text)
    except ValueError:
        raise OlapError(f"--lap {text!r}: expected a lap number or 'fastest'") from None


def json_ready(obj):
    """``obj`` for JSON: numpy numbers as Python's, a float that is not finite as None (a JSON
    file never holds a NaN)."""
    if isinstance(obj, dict):
        return {k: json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.generic):
        return obj.item()
    return obj
