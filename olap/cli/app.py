"""The command line's entry: ``olap COMMAND ...`` parsed (``build_parser``: every command's
options, from its module) and run (``main``): an error an input can cause (``OlapError``) prints
one line on stderr and exits with code 2 (``--debug``: the traceback instead), Ctrl-C exits 130,
a closed pipe on stdout (``| head``) lets the run write its files."""
from __future__ import annotations

import argparse
import sys
import warnings

from .. import __version__, progress
from ..errors import OlapError
from .analyses import add_gradients, add_pareto, add_stint, add_sweep
from .common import EXIT_INPUT
from .fitting import add_fit
from .solve import add_report, add_solve, add_validate
from .tracks import add_tracks


def _one_line_warnings(message, category, filename, lineno, file=None, line=None):
    """olap's own warnings as one line on stderr, like its errors."""
    from ..errors import OlapWarning

    if issubclass(category, OlapWarning):
        print(f"olap: warning: {message}", file=sys.stderr)
    else:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def main(argv=None) -> int:
    parser = build_parser()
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


def build_parser():
    """The parser of ``olap``: every command's, in the order of the help's list (each
    command's options from its module's ``add_*``)."""
    p = argparse.ArgumentParser(prog="olap", description="Minimum-lap-time simulation and "
                                "energy planning for race cars.")
    p.add_argument("--version", action="version", version=f"olap {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = p.add_subparsers(dest="command")
    for add in (add_solve, add_pareto, add_validate, add_sweep, add_gradients, add_tracks,
                add_report, add_fit, add_stint):  # the order of the help's list
        add(sub)
    return p
