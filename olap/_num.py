"""Tiny backend shim so that one physics formula serves numpy arrays and CasADi expressions."""
from __future__ import annotations

import numbers

import numpy as np


def is_number(x) -> bool:
    """True for a real Python/numpy number (not a CasADi symbol)."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def is_symbolic(x) -> bool:
    """True for a CasADi SX/MX/DM object."""
    return type(x).__module__.startswith("casadi")


def sqrt(x):
    if is_symbolic(x):
        import casadi

        return casadi.sqrt(x)
    return np.sqrt(x)
