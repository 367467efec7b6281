"""Error hierarchy of olap.

Every error a user can provoke with bad input is an :class:`OlapError`; its message names the
file, the row or key, and what is allowed. The CLI turns them into one line on stderr and exit
code 2.
"""
from __future__ import annotations

import difflib


class OlapError(Exception):
    """Base class of every error olap raises on purpose."""


class TrackError(OlapError):
    """A track file or segment table that cannot be turned into a track."""


class VehicleError(OlapError):
    """A vehicle description with a missing, unknown or out-of-range parameter."""


class ProblemError(OlapError):
    """A problem file (track + vehicle + solver options) that is malformed."""


class SolverError(OlapError):
    """A solver that could not run or did not converge."""


class InfeasibleError(SolverError):
    """A problem with no feasible solution (e.g. a sprint start speed above a corner's limit)."""


class OlapWarning(UserWarning):
    """An input olap accepts but cannot fully check (e.g. a track that crosses itself with no
    elevation data to tell a bridge from a level crossing)."""


def did_you_mean(key: str, allowed) -> str:
    """' (did you mean 'x'?)' when ``key`` is close to one of ``allowed``, else ''."""
    close = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def check_keys(d: dict, allowed, where: str, error=ProblemError) -> None:
    """Raise ``error`` naming the first key of ``d`` that is not in ``allowed``."""
    allowed = list(allowed)
    for key in d:
        if key not in allowed:
            raise error(
                f"{where}: unknown key '{key}'{did_you_mean(key, allowed)}; "
                f"allowed: {', '.join(sorted(allowed))}"
            )
