"""olap's results as pandas DataFrames: the one module that imports pandas (and the one that asks
for pyarrow), lazily, so that olap runs without either.

Every result that is a table has ``to_dataframe()`` (``Lap``, ``MeasuredLap``, ``SweepTable``,
``Gradients``, ``FitResult``, ``Pareto``, ``Stint``, ``Comparison``): its columns carry their
units in their names, as the CSV files do (``v_mps``, ``lap_time_s``, ``energy_kWh``), and what
the table is (its label, status, track and car) goes in ``DataFrame.attrs``. Without pandas
the call is one ``MissingDependency`` line saying what to install (``pip install
'olap[pandas]'``; Parquet: ``pip install 'olap[parquet]'``).
"""
from __future__ import annotations

import importlib

from .errors import OlapError

EXTRAS = {"pandas": "pandas", "pyarrow": "parquet", "fastf1": "fastf1"}  # module -> extra


class MissingDependency(OlapError, ImportError):
    """An optional package a call needs is not installed: the message says what to install."""


def require(module: str, what: str = ""):
    """The module ``module`` (an optional dependency: pandas, pyarrow), imported; a
    ``MissingDependency`` naming the extra that installs it when it is missing."""
    try:
        return importlib.import_module(module)
    except ImportError:
        extra = EXTRAS.get(module, module)
        need = f"{what} needs {module}" if what else f"{module} is not installed"
        raise MissingDependency(f"{need}: pip install 'olap[{extra}]'") from None


def pandas(what: str = "to_dataframe()"):
    """pandas, imported (``require``)."""
    return require("pandas", what)


def frame(columns: dict, attrs: dict | None = None, index=None, what: str = "to_dataframe()"):
    """A DataFrame of ``columns`` ({name: values}, in order), ``attrs`` in its
    ``DataFrame.attrs`` and, optionally, the column named ``index`` as its index."""
    pd = pandas(what)
    df = pd.DataFrame(dict(columns))
    if index is not None:
        df = df.set_index(index)
    df.attrs.update(attrs or {})
    return df


def records(rows, columns, attrs: dict | None = None, index=None,
            what: str = "to_dataframe()"):
    """A DataFrame of ``rows`` (dicts; a key a row lacks is a missing value) with the
    ``columns`` in that order (``frame``)."""
    rows = list(rows)
    return frame({c: [r.get(c) for r in rows] for c in columns}, attrs, index, what)


def is_dataframe(obj) -> bool:
    """Whether ``obj`` is a pandas DataFrame (or a subclass: FastF1's ``Telemetry``), without
    importing pandas when it is not loaded."""
    import sys

    pd = sys.modules.get("pandas")
    return pd is not None and isinstance(obj, pd.DataFrame)


__all__ = ["EXTRAS", "MissingDependency", "frame", "is_dataframe", "pandas", "records",
           "require"]
