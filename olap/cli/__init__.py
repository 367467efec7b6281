"""Command-line interface: ``olap solve [PROBLEM.toml]`` and friends.

Errors an input can cause (``OlapError``) print one line on stderr and exit with code 2;
``--debug`` shows the traceback instead. The command line only parses and prints: the laps come
from the one dispatcher (``olap.problem.Problem.laps``), the analyses from their functions.

The modules: ``app`` (the parser and ``main``), ``common`` (the options and helpers the
commands share), one module per group of commands (``solve``: solve, validate, report;
``analyses``: pareto, sweep, gradients, stint; ``fitting``: fit; ``tracks``: tracks), and
``tables`` (the text tables).
"""
from .app import build_parser, main
from .tables import lap_summary

__all__ = ["build_parser", "lap_summary", "main"]
