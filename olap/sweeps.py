"""Parameter sweeps on any executor (seed paper section 3.3, done properly).

``sweep(track, vehicle, {"vehicle.aero.cda": values, ...}, method="qss" | "ocp")``: a grid or
one-at-a-time design (``design``), run on any ``concurrent.futures.Executor`` (default a local
process pool; a ``dask.distributed.Client`` or its ``get_executor()`` for a cluster); the
workers get the track and the car (pickled) and the solver options. Every variant is a row of
a ``SweepTable`` with its status; a failed variant never stops the sweep, nor does a dead worker
(its variants are retried once). ``out=`` writes the rows as they finish, ``resume=True``
continues a sweep file. OCP variants of one task share one NLP (parameter updates, no rebuild; a
new one when a variant's structure differs) and warm-start from each other.
``olap.problem.Problem.sweep`` runs one with a problem file's [solver] options.
"""
from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import io
import itertools
import math
import os
import signal
import sys
import time as _time
from collections import deque
from concurrent.futures import (FIRST_COMPLETED, BrokenExecutor, CancelledError, Executor,
                                ProcessPoolExecutor)
from concurrent.futures import wait as _wait_futures
from dataclasses import dataclass, field

import numpy as np

from . import progress as _progress
from .errors import OlapError, ProblemError, SolverError
from .lap.energy import TERMS, energy
from .ocp.parameters import check_parameter_names
from .vehicle.state_figures import parameter_value, with_parameters
from .util.fileio import write_text_atomic


# Bookkeeping columns of a sweep file, after the results: the variant's index in the design and
# digests of the design and of the problem (so that --resume can tell a file of another sweep).
KEY_COLUMNS = ("variant", "design_key", "problem_key")
VARIES = "varies"  # the column of a one-at-a-time design: the parameter its row varies
TEXT_COLUMNS = ("status", "message", "design_key", "problem_key", VARIES, "label", "nlp")
LOST = "lost"  # status of a variant whose worker died on every attempt (resume re-runs it)
ATTEMPTS = 2  # a variant whose worker dies is run once more (alone), then it is a lost row
MAX_CHUNK = {"qss": 16, "ocp": 8}  # default variants per task at most (one NLP per OCP chunk)
FLUSH_INTERVAL = 1.0  # s between two rewrites of the output file, at least
PARQUET_SUFFIXES = (".parquet", ".pq")  # a sweep file by these is Parquet (pyarrow), else CSV


@dataclass(frozen=True)
class SweepTable:
    """One row per variant: its parameters, lap time, speeds, energy and split, status, and the
    bookkeeping columns ``variant`` (index in the design), ``design_key``, ``problem_key``."""

    columns: tuple
    rows: list = field(default_factory=list)
    wall_time: float = 0.0

    def column(self, name):
        return np.array([r.get(name, np.nan) for r in self.rows], dtype=float)

    def failed(self) -> list:
        """The rows that did not succeed (solver failures, errors and lost variants)."""
        return [r for r in self.rows if not r.get("success")]

    def to_csv(self, path=None) -> str:
        """The table as CSV text (floats at full precision: they read back exactly); written
        atomically to ``path`` if given."""
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(self.columns), lineterminator="\n",
                           extrasaction="ignore")
        w.writeheader()
        for r in self.rows:
            w.writerow({k: _cell(r.get(k)) for k in self.columns})
        text = buf.getvalue()
        if path is not None:
            write_text_atomic(path, text)
        return text

    def to_dataframe(self):
        """The table as a pandas DataFrame (``olap.frames``): one row per variant, the columns
        in order (units in their names), a value a row lacks missing; ``attrs["wall_time_s"]``.
        ``read_sweep(path)`` reads a sweep file (CSV or Parquet) into the same frame."""
        from .frames import records

        return records(self.rows, self.columns, {"wall_time_s": self.wall_time})

    def to_parquet(self, path) -> None:
        """Write the table as a Parquet file (pyarrow: ``pip install 'olap[parquet]'``),
        atomically: one row group, a typed column per column (text, bool, int64, float64;
        a missing or non-finite value null), ``olap`` and the column order in its metadata."""
        _write_parquet(path, self.columns, self.rows)

    @classmethod
    def from_csv(cls, path) -> "SweepTable":
        """Read a sweep file written by ``sweep(out=...)`` or ``olap sweep``: a CSV, or a
        Parquet file by its suffix (``PARQUET_SUFFIXES``)."""
        columns, rows = _read_sweep(path)
        return cls(columns=tuple(columns), rows=rows)

    read = from_csv

    def __len__(self):
        return len(self.rows)


def _cell(v):
    if isinstance(v, float):  # repr: the shortest text that reads back as the same float
        return "" if not math.isfinite(v) else repr(float(v))
    return "" if v is None else v


def is_parquet(path) -> bool:
    """Whether a sweep file is Parquet (by its suffix, ``PARQUET_SUFFIXES``) rather than CSV."""
    return str(path).lower().endswith(PARQUET_SUFFIXES)


def _arrow_type(pa, name):
    if name in TEXT_COLUMNS:
        return pa.string()
    if name == "success":
        return pa.bool_()
    return pa.int64() if name in ("variant", "iterations") else pa.float64()


def _write_parquet(path, columns, rows) -> None:
    """The rows as a Parquet file, atomically (``SweepTable.to_parquet``)."""
    from .frames import require
    from .util.fileio import atomic_path

    pa = require("pyarrow", "a Parquet sweep file")
    import pyarrow.parquet as pq

    def value(v, name):
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return None
        return str(v) if name in TEXT_COLUMNS else v

    arrays = [pa.array([value(r.get(c), c) for r in rows], type=_arrow_type(pa, c))
              for c in columns]
    table = pa.Table.from_arrays(arrays, names=list(columns)).replace_schema_metadata(
        {"olap": "sweep", "columns": ",".join(columns)})
    with atomic_path(path) as tmp:
        pq.write_table(table, str(tmp))


def _read_parquet(path):
    """(columns, rows) of a Parquet sweep file: a null cell is left out of its row, as an
    empty CSV cell is."""
    from .frames import require

    require("pyarrow", "a Parquet sweep file")
    import pyarrow.parquet as pq

    if not os.path.exists(path):
        raise ProblemError(f"{path}: file not found")
    try:
        table = pq.read_table(str(path))
    except (OSError, ValueError) as exc:  # pyarrow's ArrowInvalid is a ValueError
        raise ProblemError(f"{path}: cannot read it as a Parquet sweep file ({exc})") from None
    columns = list(table.column_names)
    rows = [{k: v for k, v in r.items() if v is not None} for r in table.to_pylist()]
    return columns, rows


def _read_sweep(path):
    """(columns, rows) of a sweep CSV or Parquet file, each cell typed back (floats exact,
    bools, ints)."""
    if is_parquet(path):
        columns, rows = _read_parquet(path)
        _check_sweep_columns(path, columns)
        return columns, rows
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            columns = list(reader.fieldnames or [])
            raw = list(reader)
    except FileNotFoundError:
        raise ProblemError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ProblemError(f"{path}: cannot read it as a sweep CSV ({exc})") from None
    _check_sweep_columns(path, columns)
    rows = []
    for n, cells in enumerate(raw, start=2):
        row = {}
        for k, text in cells.items():
            if k is None or text is None:
                raise ProblemError(f"{path}: line {n}: {len(columns)} columns expected")
            if k in TEXT_COLUMNS:
                row[k] = text
            elif k == "success":
                row[k] = text == "True"
            elif text != "":
                try:
                    row[k] = int(text) if k in ("variant", "iterations") else float(text)
                except ValueError:
                    raise ProblemError(f"{path}: line {n}: {k} = {text!r} is not a number") \
                        from None
        rows.append(row)
    return columns, rows


def _check_sweep_columns(path, columns):
    missing = [c for c in ("status",) + KEY_COLUMNS if c not in columns]
    if missing:
        raise ProblemError(f"{path}: not a sweep file of olap (no {', '.join(missing)} "
                           f"column{'s' if len(missing) > 1 else ''})")


def read_sweep(path):
    """A sweep file (``sweep(out=...)``, ``olap sweep --out``: CSV, or Parquet by its suffix)
    as a pandas DataFrame (``SweepTable.to_dataframe``): one row per variant, every cell as
    written (floats exact), a missing one NaN / None."""
    return SweepTable.from_csv(path).to_dataframe()


def design(params: dict, kind: str = "grid", base: dict | None = None) -> list:
    """Variants from {parameter: values}, each a dict holding every parameter's value: the full
    grid, or one-at-a-time ("oat"): each parameter swept with the others at their ``base``
    value ({parameter: value}, the car's own: ``vehicle.get``; needed for "oat"), and the
    name of the one it varies under ``VARIES``. The order is the variants' index (``variant``
    column): the grid varies the last parameter fastest, "oat" sweeps the parameters in
    turn."""
    names = [n.removeprefix("vehicle.") for n in params]
    values = [[float(x) for x in np.atleast_1d(np.asarray(v, dtype=float))]
              for v in params.values()]
    if kind == "grid":
        return [dict(zip(names, combo)) for combo in itertools.product(*values)]
    if kind == "oat":
        if base is None:
            raise ProblemError("sweep design 'oat' needs the base values of its parameters "
                               "(the car's own)")
        base = {n.removeprefix("vehicle."): float(v) for n, v in base.items()}
        missing = [n for n in names if n not in base]
        if missing:
            raise ProblemError(f"sweep design 'oat': no base value of {', '.join(missing)}")
        return [{**{m: base[m] for m in names}, n: v, VARIES: n}
                for n, vals in zip(names, values) for v in vals]
    raise ProblemError(f"sweep design = {kind!r}: allowed: 'grid', 'oat'")


def base_values(vehicle, params) -> dict:
    """{parameter: the car's own value} of the parameters of a sweep (``vehicle.get``): the
    values an "oat" design holds the others at."""
    return {n.removeprefix("vehicle."): float(parameter_value(vehicle, n)) for n in params}


def _changes(variant) -> dict:
    """The parameters a variant sets on the car: an "oat" variant only the one it varies (its
    other values are the car's own, written in its row for the reader)."""
    if VARIES in variant:
        return {variant[VARIES]: variant[variant[VARIES]]}
    return dict(variant)


def _design_key(variants) -> str:
    """Digest of the variants in their order (names and exact values)."""
    h = hashlib.sha256()
    for var in variants:
        h.update(repr(sorted((k, v if isinstance(v, str) else float(v))
                             for k, v in var.items())).encode())
        h.update(b";")
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class SweepJob:
    """What every variant of a sweep shares, sent to its workers (pickled): the track, the car
    (each variant sets some of its parameters), the method ("qss" or "ocp"), the line and the
    OCP's options (IPOPT options, regularisation, retry, the store-energy budget per lap [J] or
    None)."""

    track: object
    vehicle: object
    method: str
    line: str
    ipopt: dict = field(default_factory=dict)
    regularisation: float = 1e-3
    retry: bool = True
    energy_budget: float | None = None

    def settings(self) -> dict:
        """The OCP options that differ from their defaults (the job's key counts them)."""
        default = SweepJob(None, None, "", "")
        return {k: getattr(self, k) for k in ("ipopt", "regularisation", "retry", "energy_budget")
                if getattr(self, k) != getattr(default, k)}


def _problem_key(job) -> str:
    """Digest of what a variant's result depends on beyond its parameters: the track's
    geometry, the vehicle, the OCP's settings (those not at their defaults), the method and
    line (names and file paths left out)."""
    h = hashlib.sha256()
    _digest(h, (job.method, job.line, job.track, job.vehicle, job.settings()))
    return h.hexdigest()[:16]


def _digest(h, obj):
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        h.update(type(obj).__name__.encode())
        for f in dataclasses.fields(obj):
            if f.name not in ("name", "source", "info"):
                h.update(f.name.encode())
                _digest(h, getattr(obj, f.name))
    elif isinstance(obj, np.ndarray):
        a = obj.astype(np.float32) if obj.dtype.kind == "f" else obj  # last-bit noise aside
        h.update(f"{a.dtype}{a.shape}".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    elif isinstance(obj, dict):
        h.update(b"{")
        for k in sorted(obj, key=str):
            h.update(repr(k).encode())
            _digest(h, obj[k])
        h.update(b"}")
    elif isinstance(obj, (list, tuple)):
        h.update(b"(")
        for v in obj:
            _digest(h, v)
        h.update(b")")
    elif isinstance(obj, float):
        h.update(repr(float(obj)).encode())
    else:
        h.update(repr(obj).encode())


def _run_chunk(job, variants):
    """Solve a chunk of variants in one worker: each variant's QSS lap, and for the OCP one
    NLP per vehicle structure met (``vehicle.serves``; one for the whole chunk unless a
    parameter changes the structure, e.g. a CoG height that lets an inner wheel lift), each
    solve warm-started from the previous solution of its NLP."""
    from .qss import solve_qss

    out = []
    built = []  # [LapOCP, last converged lap], in build order
    for var in variants:
        row = dict(var)
        t0 = _time.perf_counter()
        try:
            car = with_parameters(job.vehicle, _changes(var))
            lap = solve_qss(job.track, car)
            if job.method == "ocp" and lap.success:
                n_built = len(built)
                lap = _ocp_variant(job, car, lap, built)
                row["nlp"] = "built" if len(built) > n_built else "shared"
            row.update(_lap_row(lap, car))
        except OlapError as exc:
            row.update(status="error", success=False, message=str(exc))
        except Exception as exc:  # a broken variant is a row, never a crash of the sweep
            row.update(status="error", success=False, message=f"{type(exc).__name__}: {exc}")
        row["wall_s"] = _time.perf_counter() - t0
        out.append(row)
    return out


def _ocp_variant(job, car, qss, built):
    """The OCP lap of one variant on the first NLP of ``built`` that serves its car (a new
    one, appended, if none does), warm-started from that NLP's last converged lap (the first:
    from the variant's QSS lap where that is a point of its OCP, else the OCP's own start)."""
    from .ocp import LapOCP

    key = car.structure_key()
    entry = next((e for e in built if e[0].vehicle.serves(key)), None)
    budget = job.energy_budget  # J
    if entry is None:  # no NLP of this chunk serves this car: build one for it
        entry = [LapOCP(job.track, car, line=job.line, regularisation=job.regularisation,
                        planning=None if budget is None else "budget"), None]
        built.append(entry)
    warm = entry[1] or (qss if car.qss_feasible_in_ocp else None)
    lap = entry[0].solve(car, warm_start=warm, ipopt=job.ipopt, retry=job.retry,
                         **({} if budget is None else {"energy_budget": budget}))
    if lap.success:
        entry[1] = lap
    return lap


def _lap_row(lap, car):
    row = {"status": lap.status, "success": bool(lap.success), "label": lap.label,
           "message": lap.message, "iterations": lap.iterations}
    try:
        lap.check_finite()
    except SolverError as exc:  # no NaN in a row: a lap that is not finite has no figures
        if lap.success:
            row.update(status="error", success=False, message=str(exc))
    else:
        e = energy(lap, car)
        row.update(lap_time_s=lap.time, avg_speed_kmh=lap.avg_speed * 3.6,
                   top_speed_kmh=lap.top_speed * 3.6, min_speed_kmh=lap.min_speed * 3.6,
                   wheel_energy_kWh=e.traction_kwh, net_energy_kWh=e.net_kwh,
                   store_energy_kWh=e.store_kwh,
                   **{f"{k}_fraction": v for k, v in e.fractions("traction").items()})
        row.update(state_figures(lap, car))
    return row


AT_LIMIT = 0.05  # K: a temperature this near its limit (or above) counts as derating there


def state_columns(vehicle) -> tuple:
    """The sweep table's columns of a car's powertrain states: ``final_soc``, each
    temperature's ``peak_<state>_degC`` and ``at_limit_s``; () without states."""
    st = vehicle.powertrain_states()
    if st is None:
        return ()
    temps = st.thermal.states if st.thermal is not None else ()
    return ("final_soc",) * (st.battery is not None) + \
        tuple(f"peak_{k}_degC" for k in temps) + ("at_limit_s",) * bool(temps)


def state_figures(lap, car) -> dict:
    """A lap's figures of its powertrain states (``state_columns``): the SOC at its end, each
    temperature's peak [degC], and ``at_limit_s``, the time [s] of the segments that end with
    a temperature within AT_LIMIT of its limit or above it (where the car derates; a lap that
    is not an OCP's may exceed its limits: it counts there too). Its own channels, else
    integrated forward (``olap.lap.states``)."""
    from .lap.states import node_channel, state_channels
    from .vehicle.battery_state import CELSIUS

    st = car.powertrain_states()
    if st is None:
        return {}
    ch = {**lap.channels, **state_channels(lap, car)}
    out = {}
    if st.battery is not None:
        out["final_soc"] = float(ch["soc"][-1])
    if st.thermal is not None:
        dt = np.diff(np.asarray(lap.t, float))
        near = np.zeros(len(dt), dtype=bool)
        for name, (_, hi) in st.thermal.limits().items():
            temp = np.asarray(ch[node_channel(name)], float)
            out[f"peak_{name}_degC"] = float(temp.max())
            near |= temp[1:len(dt) + 1] >= hi - CELSIUS - AT_LIMIT
        out["at_limit_s"] = float(dt[near].sum())
    return out


def _ignore_sigint():
    """Initializer of the pools a sweep creates: Ctrl-C is the parent's to handle (it
    terminates the workers); a worker must not print its own KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _executor_of(executor, n_tasks, workers=None):
    """(executor, owned): a given Executor, a dask Client (an executor of it that never
    merges tasks by key: ``pure=False``), or a local process pool of ``workers`` (default:
    one per CPU, at most ``n_tasks``) we create. Owned executors are ours to shut down."""
    if executor is None:
        workers = workers or min(os.cpu_count() or 1, max(n_tasks, 1))
        return ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint), True
    client = getattr(executor, "_client", None)
    if type(executor).__name__ == "ClientExecutor" and client is not None:
        # the dask executor of the docs (client.get_executor()): the same without key merging,
        # else a retried task would get its failed predecessor's result
        return client.get_executor(**dict(getattr(executor, "_kwargs", {}), pure=False)), True
    if isinstance(executor, Executor):
        return executor, False
    if hasattr(executor, "get_executor"):  # dask.distributed.Client
        return executor.get_executor(pure=False), True
    raise ProblemError("sweep executor: give a concurrent.futures.Executor or a "
                       "dask.distributed.Client")


def _lost_errors() -> tuple:
    """Exceptions of a future that say its worker died (or its result was lost), not that
    the task failed: a broken process pool, a dask KilledWorker, a cancelled (lost) future."""
    types = [BrokenExecutor, CancelledError]
    if "distributed" in sys.modules:  # dask futures exist only if it is imported
        from distributed import KilledWorker

        types.append(KilledWorker)
    return tuple(types)


def _death_note(pool) -> str:
    """' (a worker process was killed by SIGKILL)' or '... exited with code 3', from the
    processes of a broken pool."""
    manager = getattr(pool, "_executor_manager_thread", None)
    if manager is not None:  # it reaps the processes of a broken pool, then ends
        manager.join(timeout=2.0)
    codes = [p.exitcode for p in (getattr(pool, "_processes", None) or {}).values()
             if p.exitcode not in (None, 0)]
    codes.sort(key=lambda c: c == -signal.SIGTERM)  # the pool terminates the others itself
    if not codes:
        return ""
    c = codes[0]
    if c < 0:
        with contextlib.suppress(ValueError):
            return f" (a worker process was killed by {signal.Signals(-c).name})"
        return f" (a worker process was killed by signal {-c})"
    return f" (a worker process exited with code {c})"


@dataclass
class _Task:
    indices: tuple  # variant indices
    attempt: int = 1


class _Executors:
    """The executor(s) of one sweep. Tasks go to the given executor (or our process pool), as
    many in flight as it has workers (a queue of our own, not the executor's, so that a death
    costs the task running only). A process pool breaks as a whole when one of its processes
    dies (all its unfinished tasks fail, whoever died), so there the last attempts run one at a
    time in a one-process pool of their own: a death there names its variant. A broken pool is
    replaced by a new one of the same size."""

    def __init__(self, executor, n_tasks, workers=None):
        self.main, owned = _executor_of(executor, n_tasks, workers)
        self.mine = [self.main] if owned else []  # the executors we created (and close)
        self.process = isinstance(self.main, ProcessPoolExecutor)
        self.retry = None
        self.aborted = False
        self._workers, self._counted = None, -math.inf

    def recount(self):
        """Count the workers again at the next ``workers()`` (one died: fewer tasks in flight
        until its replacement is up, so no retry waits behind a task on a worker that dies)."""
        self._counted = -math.inf

    def workers(self) -> int:
        client = getattr(self.main, "_client", None)
        if client is not None and _time.monotonic() - self._counted > 5.0:  # dask may scale
            self._counted = _time.monotonic()
            try:
                self._workers = max(1, sum(client.nthreads().values()))
            except Exception:  # noqa: BLE001 - a count for pacing only
                self._workers = self._workers or (os.cpu_count() or 1)
        if self._workers is None:
            self._workers = getattr(self.main, "_max_workers", None) or (os.cpu_count() or 1)
        return self._workers

    def cap(self, pool) -> int:
        """Tasks in flight on ``pool``: one per worker (a dask worker that dies then takes
        only the task it was running with it), one on the retry pool."""
        return 1 if pool is self.retry else self.workers()

    def pool_for(self, task):
        if self.process and task.attempt >= ATTEMPTS:
            if self.retry is None:
                self.retry = self._new_pool(1)
            return self.retry
        return self.main

    def _new_pool(self, workers):
        base = self.main
        pool = ProcessPoolExecutor(max_workers=workers,
                                   mp_context=getattr(base, "_mp_context", None),
                                   initializer=getattr(base, "_initializer", None)
                                   or _ignore_sigint,
                                   initargs=getattr(base, "_initargs", ()))
        self.mine.append(pool)
        return pool

    def replace(self, pool):
        """A process pool broke: later tasks go to a new one. Another broken executor (a
        thread pool whose initializer failed, ...) cannot be replaced: a ``SolverError``."""
        if not isinstance(pool, ProcessPoolExecutor):
            raise SolverError(f"sweep: the executor broke ({type(pool).__name__} cannot take "
                              f"tasks any more)")
        if pool is self.main:
            self.main = self._new_pool(pool._max_workers)
        elif pool is self.retry:
            self.retry = None
        if pool in self.mine:
            pool.shutdown(wait=False)

    def close(self):
        if self.aborted:  # its pools are shut down already
            return
        for pool in self.mine:
            if isinstance(pool, ProcessPoolExecutor):
                pool.shutdown(wait=True)

    def abort(self, futures):
        """Stop now (Ctrl-C): cancel every task, terminate the processes of our pools and
        cancel the dask tasks of our client executor (a given executor's running tasks cannot
        be stopped from here: they finish in the background)."""
        self.aborted = True
        for fut in futures:
            fut.cancel()
        for pool in self.mine:
            with contextlib.suppress(Exception):
                if isinstance(pool, ProcessPoolExecutor):
                    procs = list((getattr(pool, "_processes", None) or {}).values())
                    manager = getattr(pool, "_executor_manager_thread", None)
                    for p in procs:
                        p.terminate()
                    pool.shutdown(wait=False, cancel_futures=True)
                    for p in procs:
                        p.join(timeout=2.0)
                    # and its manager thread, which closes its wake-up pipe as it ends: else
                    # the interpreter's exit (concurrent.futures' _python_exit, unlocked in
                    # CPython 3.11) may write to that pipe as the thread closes it and print
                    # "Exception ignored in: <module 'threading'>" after "olap: interrupted"
                    if manager is not None:
                        manager.join(timeout=2.0)
                else:
                    pool.shutdown(wait=False)


def _default_chunk(method, n, workers) -> int:
    """Variants per task: about four tasks per worker (a dead worker costs a quarter of its
    share), at most MAX_CHUNK (an OCP task still shares one NLP)."""
    return max(1, min(MAX_CHUNK[method], math.ceil(n / (4 * workers))))


def _run(execs, job, variants, tasks, on_rows, show):
    """Run ``tasks`` on ``execs``, calling ``on_rows({index: row})`` as each one ends. A task
    whose worker dies is split into single-variant tasks run once more; on a second death its
    variant becomes a ``lost`` row with the reason."""
    fresh, retries = deque(tasks), deque()
    running = {}  # future -> (task, pool)
    lost_types = _lost_errors()
    total = sum(len(t.indices) for t in tasks)
    bar = _progress.bar(total, "sweep", unit="variant", enabled=show)  # rate and ETA

    def submit(queue, task):
        pool = execs.pool_for(task)
        if sum(1 for _, p in running.values() if p is pool) >= execs.cap(pool):
            return False
        queue.popleft()
        try:
            # looked up at each call: a test may put a wrapper of its own module in its place
            fut = pool.submit(_run_chunk, job, [variants[i] for i in task.indices])
        except BrokenExecutor:  # broke before we saw a future fail: the task never ran
            execs.replace(pool)
            queue.appendleft(task)
            return True
        except Exception as exc:
            raise SolverError(f"sweep: the executor refused a task ({type(exc).__name__}: "
                              f"{exc})") from exc
        running[fut] = (task, pool)
        return True

    try:
        while fresh or retries or running:
            for queue in (retries, fresh):
                while queue and submit(queue, queue[0]):
                    pass
            finished, _ = _wait_futures(list(running), timeout=0.5, return_when=FIRST_COMPLETED)
            out = {}
            for fut in finished:
                task, pool = running.pop(fut)
                try:
                    result = fut.result()
                except lost_types as exc:
                    execs.recount()
                    note = ""
                    if isinstance(exc, BrokenExecutor):
                        note = _death_note(pool)  # before its shutdown forgets its processes
                        execs.replace(pool)
                    if task.attempt < ATTEMPTS:
                        retries.extend(_Task((i,), task.attempt + 1) for i in task.indices)
                        continue
                    reason = (f"{type(exc).__name__}: {exc}" if str(exc) else
                              type(exc).__name__) + note
                    for i in task.indices:
                        out[i] = dict(variants[i], status=LOST, success=False,
                                      message=f"lost with its worker on {ATTEMPTS} attempts "
                                      f"(last: {reason})")
                except Exception as exc:  # the task itself failed (e.g. could not be sent)
                    for i in task.indices:
                        out[i] = dict(variants[i], status="error", success=False,
                                      message=f"{type(exc).__name__}: {exc}")
                else:
                    out.update(zip(task.indices, result))
            on_rows(out)
            bar.update(len(out))
        bar.close()
    except BaseException:  # Ctrl-C (KeyboardInterrupt) or an error: stop every worker now
        bar.close()
        execs.abort(list(running))
        raise


class _Output:
    """The sweep file, rewritten atomically (always a whole CSV) as rows come in: at most
    every FLUSH_INTERVAL s, or 20 times as long as a write takes, so that writing stays cheap."""

    def __init__(self, path, columns, rows):
        self.path, self.columns, self.rows = path, columns, rows
        self.dirty, self.last, self.cost = False, -math.inf, 0.0

    def flush(self, force=False):
        now = _time.monotonic()
        if not self.dirty or (not force and now - self.last < max(FLUSH_INTERVAL,
                                                                  20 * self.cost)):
            return
        table = SweepTable(self.columns, [r for r in self.rows if r is not None])
        if is_parquet(self.path):
            table.to_parquet(self.path)
        else:
            table.to_csv(self.path)
        self.last = _time.monotonic()
        self.cost, self.dirty = self.last - now, False


def _resumed(path, names, variants, dkey, pkey):
    """{index: row} of the variants ``path`` holds, checked against this run's sweep; lost
    rows are left out (to be run again)."""
    columns, rows = _read_sweep(path)
    theirs = columns[:columns.index("status")]
    oat = any(VARIES in v for v in variants)
    if theirs != list(names) + ([VARIES] if oat else []):
        theirs = [c for c in theirs if c != VARIES]
        if theirs == list(names):
            raise ProblemError(f"{path}: its sweep is {'a grid' if oat else 'one-at-a-time'}"
                               f", this run's {'one-at-a-time' if oat else 'a grid'} (--design); "
                               f"cannot resume it (use the same design, or another output "
                               f"file)")
        raise ProblemError(f"{path}: its sweep has other parameters ({', '.join(theirs)}) "
                           f"than this run ({', '.join(names)}); cannot resume it (use the "
                           f"same parameters, or another output file)")
    done = {}
    for n, row in enumerate(rows, start=2):
        if row.get("problem_key") != pkey:
            raise ProblemError(f"{path}: its sweep was run on another problem than this run "
                               f"(track, vehicle, solver settings, method or line); cannot "
                               f"resume it (use the same problem, or another output file)")
        if row.get("design_key") != dkey:
            raise ProblemError(f"{path}: its sweep has another design than this run (other "
                               f"values of {', '.join(names)}, or another design kind); cannot "
                               f"resume it (use the same design, or another output file)")
        k = row.get("variant")
        if not isinstance(k, int) or not 0 <= k < len(variants):
            raise ProblemError(f"{path}: line {n}: variant = {k!r} is not a variant of the "
                               f"design (0 to {len(variants) - 1})")
        for name in list(names) + ([VARIES] if oat else []):
            if row.get(name) != variants[k][name]:  # floats are written to read back exactly
                raise ProblemError(f"{path}: line {n}: {name} = {row.get(name)!r} is not "
                                   f"variant {k}'s {variants[k][name]!r}")
        if row.get("status") != LOST:
            done[k] = row
    return done


def sweep(track, vehicle, params: dict, *, method: str = "qss", design_kind: str = "grid",
          line: str | None = None, ipopt: dict | None = None, regularisation: float = 1e-3,
          retry: bool = True, energy_budget: float | None = None, executor=None,
          chunks: int | None = None, progress: bool | None = None, out=None,
          resume: bool = False, chunk_size: int | None = None) -> SweepTable:
    """Run the variants of ``params`` ({dotted parameter: values}, names as in ``Vehicle.get``,
    with or without ``vehicle.``) of ``vehicle`` on ``track``
    (``olap.problem.Problem.sweep``: with a problem file's [solver] options).

    method: "qss" or "ocp"; design_kind: "grid" or "oat"; line: "fixed" (default) or "free";
    the OCP's options: ipopt (IPOPT options), regularisation, retry, energy_budget (store
    energy per lap [J]: every variant within it); executor: any
    ``concurrent.futures.Executor`` or a ``dask.distributed.Client`` (default: a local process
    pool, one process per CPU). Variants go in tasks of ``chunk_size`` variants (default: about
    four tasks per worker, at most 16 QSS or 8 OCP variants, so that a dead worker costs little)
    or in ``chunks`` tasks; the OCP variants of a task share one NLP (one per vehicle
    structure met) and warm-start from each other. Every variant is a row of the table, in
    design order, with its status: a failed variant never stops the sweep. A progress bar with ETA
    goes to stderr when it is a terminal outside ``olap.progress.quiet()`` (or
    ``progress=True``; ``False``: none).

    out: a CSV file the rows are written to as they finish (atomically: it is always a whole
    CSV, in design order; floats at full precision), then the whole table; a Parquet file
    by its suffix (``.parquet``, ``.pq``; pyarrow), rewritten atomically the same way, a whole
    Parquet file after any interruption; a file there is
    replaced (from the first finished row on) unless ``resume``. resume: continue the sweep in
    ``out``: the variants it holds are not run again, except lost ones (a missing file starts a
    new sweep); a file of another sweep (other parameters, values, design, problem, method or
    line) is a ``ProblemError``. Variants are matched by their index and exact values.

    A worker that dies (a killed process, a lost dask worker: ``BrokenProcessPool``,
    ``KilledWorker``, a lost future) costs its unfinished tasks only: their variants are run
    once more, each alone, and a variant whose worker dies again is a row with status "lost"
    and the reason (``resume`` runs lost rows again). On a process pool every unfinished task
    of the pool fails with the process, so it has at most one task per process and a broken
    pool is replaced. dask's scheduler re-runs a task itself before it reports ``KilledWorker``
    (``distributed.scheduler.allowed-failures``).

    Ctrl-C (``KeyboardInterrupt``) stops at once: queued tasks are cancelled, the processes of
    the pool the sweep created are terminated (and the dask tasks of a client cancelled), the
    rows finished so far are written to ``out``, and the ``KeyboardInterrupt`` propagates.
    """
    if method not in ("qss", "ocp"):
        raise ProblemError(f"sweep method = {method!r}: allowed: 'qss', 'ocp'")
    check_parameter_names(vehicle, params)
    if resume and out is None:
        raise ProblemError("sweep(resume=True) needs out= (the file of the sweep to resume)")
    if out is not None and is_parquet(out):  # before any variant runs
        from .frames import require

        require("pyarrow", f"{out}: a Parquet sweep file")
    if chunks is not None and chunk_size is not None:
        raise ProblemError("sweep: give chunks (number of tasks) or chunk_size (variants per "
                           "task), not both")
    for name, val in (("chunks", chunks), ("chunk_size", chunk_size)):
        if val is not None and (isinstance(val, bool) or not isinstance(val, int) or val < 1):
            raise ProblemError(f"sweep {name} = {val!r}: must be a positive integer")
    own = base_values(vehicle, params)
    with_parameters(vehicle, own)  # a parameter the car cannot vary: an error before any variant
    variants = design(params, design_kind, own if design_kind == "oat" else None)
    names = [n.removeprefix("vehicle.") for n in params]
    job = SweepJob(track, vehicle, method, line or "fixed", dict(ipopt or {}),
                   float(regularisation), bool(retry), energy_budget)
    t0 = _time.perf_counter()
    cols = tuple(names) + ((VARIES,) if design_kind == "oat" else ()) + \
        ("status", "success", "label", "lap_time_s", "avg_speed_kmh", "top_speed_kmh",
         "min_speed_kmh", "wheel_energy_kWh", "net_energy_kWh", "store_energy_kWh") + \
        tuple(f"{k}_fraction" for k in TERMS) + state_columns(vehicle) + \
        (("nlp",) if method == "ocp" else ()) + ("iterations", "wall_s", "message") + \
        KEY_COLUMNS
    dkey, pkey = _design_key(variants), _problem_key(job)
    rows = [None] * len(variants)
    if resume and os.path.exists(out):
        for k, row in _resumed(out, names, variants, dkey, pkey).items():
            rows[k] = row
    todo = [k for k, r in enumerate(rows) if r is None]
    output = _Output(out, cols, rows) if out is not None else None
    if output is not None and todo:  # an unwritable file is an error now, not after the runs
        probe = os.path.join(os.path.dirname(os.path.abspath(out)),
                             f".{os.path.basename(out)}.write-check")
        write_text_atomic(probe, "")
        with contextlib.suppress(OSError):
            os.unlink(probe)

    def on_rows(new):
        for k, row in new.items():
            row.update(variant=k, design_key=dkey, problem_key=pkey)
            rows[k] = row
        if output is not None and new:
            output.dirty = True
            output.flush()

    if todo:
        size = chunk_size or (math.ceil(len(todo) / chunks) if chunks else None)
        if executor is None:  # our pool: sized by its tasks, and they by the CPUs
            cpus = os.cpu_count() or 1
            size = size or _default_chunk(method, len(todo), cpus)
            tasks = [_Task(tuple(todo[j:j + size])) for j in range(0, len(todo), size)]
            execs = _Executors(None, len(tasks), min(cpus, len(tasks)))
        else:
            execs = _Executors(executor, 0)
            size = size or _default_chunk(method, len(todo), execs.workers())
            tasks = [_Task(tuple(todo[j:j + size])) for j in range(0, len(todo), size)]
        try:
            _run(execs, job, variants, tasks, on_rows,
                 _progress.wanted(progress))
        except BaseException:
            if output is not None:  # the rows finished so far stay: --resume continues
                with contextlib.suppress(OlapError):
                    output.flush(force=True)
            raise
        finally:
            execs.close()
    if output is not None:
        output.dirty = output.dirty or not os.path.exists(out)
        output.flush(force=True)
    return SweepTable(columns=cols, rows=rows, wall_time=_time.perf_counter() - t0)


__all__ = ["ATTEMPTS", "KEY_COLUMNS", "LOST", "MAX_CHUNK", "PARQUET_SUFFIXES", "SweepJob",
           "SweepTable", "VARIES", "base_values", "design", "is_parquet", "read_sweep", "sweep"]
