"""Problem files: a track, a vehicle and solver options in one TOML file.

```toml
name = "LMP3 at Estoril"
[track]
file = "../tracks/estoril.toml"   # .csv, .geojson or .toml (segment table), relative to this file
# catalogue = "Spa"               # or a track of the catalogue by name (olap.tracks), instead
ds = 2.0                          # m, discretisation step
smoothing = 0.5                   # m RMS (point data only; see olap.track)
closed = true                     # false: open sprint, from start_speed [m/s]
# width = 12.0                    # m, GeoJSON (and default for segments)
# allow_crossing = true           # point data: accept a centre line that crosses itself
#                                 # (default: only where it can be a bridge, see olap.track)
# [[track.segment]] ...           # inline segment table instead of file
[vehicle]                         # inline vehicle (see olap.vehicle) or: file = "car.toml"
[solver]
method = "qss"                    # "qss" | "ocp" | "both"
line = "fixed"                    # "fixed" | "free"
[stint]                           # optional: the settings of `olap stint` (olap.planning.stint)
[reference]                       # optional: the real car's lap (olap.lap.reference)
lap_time = "1:38.295"             # s or "m:ss.sss"; top_speed_kmh, avg_speed_kmh,
                                  # fuel_per_lap_l, fuel_per_lap_kwh, source
```

This module is the one reader of problem files (``Problem.from_toml``: every table, the
``--set`` overrides, the resolved vehicle file kept as ``Problem.vehicle_path`` with its table
``Problem.vehicle_table``) and the one dispatcher of a problem's laps (``Problem.laps``: the
method, the warm start and the retries, for the API and the command line alike). The analyses
are functions of a track and a car (``olap.gradients``, ``olap.sweep``, ``olap.pareto``,
``olap.stint``, ``olap.fit``); a ``Problem``'s methods run them with its [solver] options.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

from . import progress
from .errors import OlapError, ProblemError, TrackError, VehicleError, check_keys
from .lap.reference import Reference
from .track import DEFAULT_DS, DEFAULT_SMOOTHING, Track, check_ds
from .util import fileio
from .vehicle import Vehicle, load_vehicle, read_vehicle_table, resolve_vehicle_file

TRACK_KEYS = {"file", "ds", "smoothing", "closed", "width", "start_speed", "segment", "name",
              "start_x", "start_y", "start_heading", "allow_crossing", "check_mesh", "catalogue",
              "flatten", "kml"}
SOLVER_KEYS = {"method", "line", "ipopt", "max_iter", "tol", "print_level",
               "energy_budget_kwh", "energy_budget_l", "regularisation", "retry"}
BUDGET_KEYS = ("energy_budget_kwh", "energy_budget_l")  # [solver]: one of them, per lap
# [stint]: the settings of `olap stint` (``Problem.stint_table``, read with stint=True); a lap of
# such a problem (olap solve, ...) is the stint's car on its first lap
TOP_KEYS = {"name", "description", "track", "vehicle", "solver", "stint", "reference"}
# the tables --set sets (and [stint]'s, when read)
OVERRIDE_TABLES = ("track", "vehicle", "solver", "reference")


@dataclass(frozen=True, eq=False)
class Problem:
    """A track, a vehicle and solver options (``solver`` is the [solver] table).

    ``vehicle_path``: the file the car's [vehicle] table was read from (its vehicle file, or the
    problem file itself for a car given inline; None for a car built in Python), and
    ``vehicle_table`` that table as the car was built from it (``--set vehicle.KEY`` applied):
    a fitted car is written from them (``olap.calibration.FitResult.to_toml``). ``stint_table``:
    the [stint] table (``olap stint``'s settings), checked when read with ``stint=True``.
    ``reference``: the real car's lap of the [reference] table (``olap.lap.reference``; None:
    none, or ``--track`` replaced the track it was driven on)."""

    name: str
    track: Track
    vehicle: Vehicle
    solver: dict = field(default_factory=dict)
    path: Path | None = None
    track_spec: dict = field(default_factory=dict)
    vehicle_path: Path | None = None
    vehicle_table: dict = field(default_factory=dict)
    stint_table: dict = field(default_factory=dict)
    reference: Reference | None = None

    @classmethod
    def from_toml(cls, path, ds: float | None = None, *, track: str | Path | None = None,
                  vehicle: str | Path | None = None, overrides=(),
                  stint: bool = False) -> "Problem":
        """Read a problem file; ``ds`` overrides ``[track] ds``.

        ``track`` / ``vehicle``: a track file (.csv, .geojson, .toml) or vehicle file that
        replaces the problem's [track] (keeping its ds) or [vehicle] table; paths relative to
        the working directory. ``track`` may also be a catalogue name (``olap.tracks``) when no
        such file exists. ``overrides``: ``"table.key=value"`` strings (TOML values; a bare
        word is a string), e.g. ``"vehicle.mass=1050"``, ``"vehicle.aero.cla=3.0"``,
        ``"track.ds=1"``, ``"solver.line=free"``; a vehicle in its own file is read first, so
        its keys can be set too. ``stint``: also read the [stint] table (checked for its keys;
        ``overrides`` may then set ``stint.KEY=VALUE`` too), as ``olap stint`` does.
        """
        path = Path(path)
        data = fileio.read_toml(path, ProblemError)
        return cls.from_dict(data, path, ds=ds, track=track, vehicle=vehicle,
                             overrides=overrides, stint=stint)

    @classmethod
    def from_files(cls, track, vehicle=None, ds: float | None = None, overrides=(),
                   name: str | None = None) -> "Problem":
        """A problem from a track file and a vehicle file (default: the bundled default
        problem's car), with the default solver options."""
        vehicle = vehicle or _default_vehicle_file()
        data = {"track": {"file": str(Path(track).resolve())},
                "vehicle": {"file": str(Path(vehicle).resolve())}}
        if name:
            data["name"] = name
        return cls.from_dict(data, Path.cwd() / "<command line>", ds=ds, overrides=overrides)

    @classmethod
    def from_dict(cls, data: dict, path, ds: float | None = None, *, track=None, vehicle=None,
                  overrides=(), stint: bool = False) -> "Problem":
        """A problem from the tables of a problem file (``path``: where it came from, for
        messages and relative paths); see ``from_toml`` for the other arguments. An error of
        a table a command-line option replaced or set names that option (``--track NAME``,
        ``--vehicle FILE``, ``--set KEY=VALUE``), not the problem file."""
        stint_table, overrides = _stint_table(data, Path(path), overrides, stint)
        try:
            problem = cls._from_dict(data, Path(path), ds, track, vehicle, overrides)
        except OlapError as exc:
            raise _blame_option(exc, Path(path), overrides) from None
        return replace(problem, stint_table=stint_table)

    @classmethod
    def _from_dict(cls, data, path, ds, track, vehicle, overrides) -> "Problem":
        data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
        check_keys(data, TOP_KEYS, str(path), ProblemError)
        if track is not None:
            keep = {k: data["track"][k] for k in ("ds",) if isinstance(data.get("track"), dict)
                    and k in data["track"]}
            data["track"] = {**_track_argument(track), **keep}
        if vehicle is not None:
            data["vehicle"] = {"file": str(Path(vehicle).resolve())}
        if track is not None or vehicle is not None:
            data.pop("name", None)
        if track is not None:  # the real lap was driven on the problem's own track
            data.pop("reference", None)
        for key in ("track", "vehicle"):
            if key not in data:
                raise ProblemError(f"{path}: missing [{key}] table")
        for key in ("track", "vehicle", "solver"):
            if key in data and not isinstance(data[key], dict):
                raise ProblemError(f"{path}: {key} = {data[key]!r}: must be a table ([{key}]"
                                   + (" with file = ..." if key != "solver" else "") + ")")
        vehicle_file = _apply_overrides(data, overrides, path) if overrides else None
        solver = data.get("solver", {})
        check_keys(solver, SOLVER_KEYS, f"{path}: [solver]", ProblemError)
        _check_solver(solver, path)
        for key, allowed in (("method", ("qss", "ocp", "both")), ("line", ("fixed", "free"))):
            if key in solver and solver[key] not in allowed:
                raise ProblemError(f"{path}: [solver] {key} = {solver[key]!r}: allowed: "
                                   f"{', '.join(allowed)}")
        if solver.get("method") == "qss":  # the QSS cannot honour these: never ignore them
            for key in ocp_only(solver):
                raise ProblemError(f"{path}: [solver] {key} = {solver[key]!r} needs the OCP, but "
                                   f"method = 'qss'; allowed: method = 'ocp' or 'both' (or "
                                   f"remove {key})")
        spec = dict(data["track"])
        check_keys(spec, TRACK_KEYS, f"{path}: [track]", ProblemError)
        if ds is not None:
            check_ds(ds, "--ds")  # the command line's (or the caller's) step, named as such
            spec["ds"] = ds
        check = spec.pop("check_mesh", True)
        if not isinstance(check, bool):
            raise ProblemError(f"{path}: [track] check_mesh = {check!r}: must be true or false")
        built = load_track(spec, path.parent,
                           where=str(path) if track is None else f"--track {track}")
        car, vehicle_path, vehicle_table = _load_vehicle(
            data["vehicle"], path, where=None if vehicle is None else f"--vehicle {vehicle}")
        solver_budget(solver, car, path)  # the budget's unit needs the car's store
        if check:  # a ds that costs more than MESH_TOL of lap time is an error (olap.mesh)
            from .mesh import check_mesh

            try:
                check_mesh(built, car)
            except TrackError as exc:
                raise TrackError(f"{path}: {exc} (or [track] check_mesh = false)") from None
        spec["check_mesh"] = check
        reference = None
        if "reference" in data:
            reference = Reference.from_table(data["reference"], str(path)).with_length(
                built.length)
        renamed = track is not None or vehicle is not None or path.name.startswith("<")
        name = data.get("name") or (f"{car.name} at {built.name}" if renamed else path.stem)
        return cls(name=str(name), track=built, vehicle=car, solver=solver, path=path,
                   track_spec=spec, vehicle_path=vehicle_file or vehicle_path,
                   vehicle_table=vehicle_table, reference=reference)

    def with_ds(self, ds: float) -> "Problem":
        """The same problem discretised with step ``ds`` [m]."""
        spec = dict(self.track_spec, ds=ds)
        base = self.path.parent if self.path else Path.cwd()
        return replace(self, track=load_track(spec, base, where=str(self.path)), track_spec=spec)

    def with_vehicle(self, vehicle: Vehicle) -> "Problem":
        return replace(self, vehicle=vehicle)

    @classmethod
    def of(cls, track, vehicle, solver: dict | None = None, name: str | None = None):
        """A problem of a track and a vehicle built in Python (default solver options)."""
        return cls(name=name or f"{getattr(vehicle, 'name', 'car')} at {track.name}",
                   track=track, vehicle=vehicle, solver=dict(solver or {}))

    # ------------------------------------------------------------------ the dispatcher
    def laps(self, method: str | None = None, line: str | None = None,
             budget_kwh: float | None = None, *, vehicle=None, live: bool | None = False) -> list:
        """The laps of ``method`` ("qss", "ocp" or "both"; default: [solver] method, with the
        rule of ``resolve_method`` for a free line or a budget) of ``vehicle`` (default: the
        problem's car) on the problem's track, the QSS lap first: the one dispatcher of
        ``solve`` and the command line. The OCP runs with the [solver] options
        (``ocp_options``: IPOPT options, regularisation, retry) within ``budget_kwh`` (store
        energy per lap [kWh]; default: [solver] energy_budget_kwh), from the car's QSS lap
        where that is a feasible point of its OCP (``qss_feasible_in_ocp``), else from the
        OCP's own warm start (``LapOCP.solve``). ``live``: the OCP's IPOPT iterations as one
        live line on stderr (``olap.progress.ipopt_lines``; None: when it is a terminal)."""
        from .ocp import solve_ocp
        from .qss import solve_qss

        method, line, _ = resolve_method(self, method, line, budget_kwh)
        car = vehicle or self.vehicle
        qss = solve_qss(self.track, car)
        laps = [qss] if method in ("qss", "both") else []
        if method in ("ocp", "both"):
            opts = self.ocp_options()
            opts.pop("energy_budget", None)
            budget = float(budget_kwh) * 3.6e6 if budget_kwh is not None else \
                solver_budget(self.solver, car, self.path)
            if budget is not None:
                opts["energy_budget"] = budget
            warm = qss if car.qss_feasible_in_ocp else None
            with progress.ipopt_lines(f"OCP {line} line", enabled=live):
                laps.append(solve_ocp(self.track, car, line=line, warm_start=warm, **opts))
        return laps

    # ------------------------------------------------------------------ the analyses
    def solve(self, method: str | None = None, line: str | None = None,
              budget_kwh: float | None = None):
        """The lap of ``method`` ("qss", "ocp"; default: [solver] method, with the rule of
        ``resolve_method`` for a free line or a budget), or [QSS, OCP] for "both"; the
        [solver] options apply (``laps``). ``budget_kwh``: store energy per lap for the OCP."""
        laps = self.laps(method, line, budget_kwh)
        return laps if len(laps) == 2 else laps[0]

    def gradients(self, parameters=None, *, line: str | None = None, **kw):
        """``olap.gradients`` of this problem's track and car (``olap.ocp.gradients``), with its
        [solver] line and IPOPT options."""
        from .ocp.gradients import gradients

        kw.setdefault("ipopt", self.ipopt_options())
        return gradients(self.track, self.vehicle, parameters=parameters,
                         line=line or self.solver.get("line", "fixed"), **kw)

    def sweep(self, params: dict, *, line: str | None = None, **kw):
        """``olap.sweep`` of this problem's track and car (``olap.sweeps``), with its [solver]
        line, IPOPT options, regularisation, retry and energy budget."""
        from .sweeps import sweep

        kw = self._ocp_defaults(kw, line)
        kw.setdefault("energy_budget", self.ocp_options().get("energy_budget"))
        return sweep(self.track, self.vehicle, params, **kw)

    def pareto(self, **kw):
        """``olap.planning.pareto`` of this problem's track and car, with its [solver] IPOPT
        options, regularisation, retry and line."""
        from .planning import pareto

        kw = self._ocp_defaults(kw)
        opts = self.ocp_options()
        if "energy_budget" in opts:
            kw.setdefault("include", (opts["energy_budget"],))
        return pareto(self.track, self.vehicle, **kw)

    def stint(self, **kw):
        """``olap.stint`` of this problem's track and car: the settings of its [stint] table
        (laps, allowance, fuel density, grip decay, capped laps, anchors) with ``kw`` over them
        (``olap.planning.stint.table_settings``: an allowance given replaces the table's), and
        its [solver] line, IPOPT options, regularisation and retry."""
        from .planning.stint import STINT_KEYS, stint, table_settings

        where = str(self.path) if self.path else self.name
        check_keys(self.stint_table, STINT_KEYS, f"{where}: [stint]", ProblemError)
        kw = self._ocp_defaults(table_settings(self.stint_table, where, **kw))
        return stint(self.track, self.vehicle, **kw)

    def fit(self, measured, **kw):
        """``olap.fit`` of this problem's car on its track to ``measured``, with its [solver]
        IPOPT options (for the OCP's solves); ``FitResult.to_toml(path, problem.vehicle_path)``
        writes the fitted car from the file it came from."""
        from .calibration import fit

        kw.setdefault("ipopt", self.ipopt_options())
        return fit(self.track, self.vehicle, measured, **kw)

    def _ocp_defaults(self, kw: dict, line: str | None = None) -> dict:
        """``kw`` with the [solver] OCP settings where it has none: the line (``line`` over the
        file's; "fixed"), the IPOPT options, regularisation and retry."""
        kw = dict(kw)
        kw["line"] = line or kw.get("line") or self.solver.get("line", "fixed")
        kw.setdefault("ipopt", self.ipopt_options())
        for key in ("regularisation", "retry"):
            if key in self.solver:
                kw.setdefault(key, self.solver[key])
        return kw

    def ipopt_options(self) -> dict:
        """The IPOPT options of [solver]: its [solver.ipopt] table and the max_iter, tol and
        print_level shortcuts."""
        ipopt = dict(self.solver.get("ipopt") or {})
        for key in ("max_iter", "tol", "print_level"):
            if key in self.solver:
                ipopt[key] = self.solver[key]
        return ipopt

    def ocp_options(self) -> dict:
        """Keyword arguments of ``solve_ocp`` from the [solver] table (SI units)."""
        opts = {k: v for k, v in self.solver.items()
                if k in ("ipopt", "max_iter", "tol", "print_level", "regularisation", "retry")}
        budget = solver_budget(self.solver, self.vehicle, self.path)
        if budget is not None:
            opts["energy_budget"] = budget
        return opts


def parse_budget(value, vehicle, where: str) -> float:
    """A per-lap energy budget [J] of store energy from ``value``: a number or a string of one
    in kWh ("17.5"), or one with its unit, "17.5kWh" or "1.9L" (litres of fuel: a car whose
    store is fuel, through its chain's fuel, ``Fuel.energy_density``). ``where`` names the
    option or key in an error (``OlapError``, one line)."""
    text = str(value).strip()
    unit = "kwh"
    low = text.lower()
    for suffix in ("kwh", "l"):
        if low.endswith(suffix):
            text, unit = text[: -len(suffix)].strip(), suffix
            break
    try:
        number = float(text)
    except ValueError:
        number = math.nan
    if isinstance(value, bool) or not (math.isfinite(number) and number > 0):
        raise OlapError(f"{where} {value!r}: must be a positive store energy per lap, in kWh "
                        f"(17.5, 17.5kWh) or in litres of fuel (1.9L)")
    if unit == "kwh":
        return number * 3.6e6
    chain = vehicle.powertrain.chain
    if chain.store != "fuel":
        raise OlapError(f"{where} {value!r}: a budget in litres is of fuel, and "
                        f"{vehicle.name}'s store is its {chain.store} ({vehicle.powertrain.kind} "
                        f"powertrain): give it in kWh, e.g. 4.5kWh")
    return number * chain.fuel.energy_density


def solver_budget(solver: dict, vehicle, path) -> float | None:
    """The [solver] table's energy budget per lap [J]: energy_budget_kwh [kWh] or
    energy_budget_l [L of fuel] (one of them; ``parse_budget``), or None."""
    given = [k for k in BUDGET_KEYS if k in solver]
    if not given:
        return None
    if len(given) > 1:
        raise ProblemError(f"{path}: [solver] energy_budget_kwh and energy_budget_l: give one "
                           f"of them (store energy per lap, kWh, or fuel per lap, L)")
    key = given[0]
    value = solver[key]
    unit = "L" if key == "energy_budget_l" else "kWh"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not (math.isfinite(value) and value > 0):
        what = "litres of fuel" if unit == "L" else "kWh of store energy"
        raise ProblemError(f"{path}: [solver] {key} = {value!r}: must be a positive number "
                           f"({what} per lap)")
    try:
        return parse_budget(f"{value}{unit}", vehicle, f"{path}: [solver] {key} =")
    except OlapError as exc:
        raise ProblemError(str(exc)) from None


OCP_ONLY = {"line": lambda v: v == "free", "energy_budget_kwh": lambda v: v is not None,
            "energy_budget_l": lambda v: v is not None}
OCP_TUNING = ("ipopt", "max_iter", "tol", "print_level", "regularisation", "retry")


def ocp_only(solver: dict) -> list:
    """The [solver] keys whose values only the OCP can honour (a free line, an energy budget)."""
    return [k for k, needs in OCP_ONLY.items() if k in solver and needs(solver[k])]


def resolve_method(problem, method=None, line=None, budget=None, allowed=("qss", "ocp", "both"),
                   what="--method"):
    """The one rule for options that need the OCP, on the command line and in [solver].

    A free line or an energy budget needs the OCP. Such an option selects the OCP when no
    method was asked for at its own level or above (the command line over the problem file):
    ``--line free`` on a problem whose [solver] says method = "qss" runs the OCP. A method
    that cannot honour it, asked for at that level or above, is an error naming both. Returns
    (method, line, note): ``note`` says what selected the OCP, or "".
    """
    solver = problem.solver
    cli_needs = [opt for opt, on in (("--line free", line == "free"),
                                     ("--budget", budget is not None)) if on]
    file_needs = [f"[solver] {k} = {solver[k]!r}" for k in ocp_only(solver)
                  if not (k == "line" and line is not None)
                  and not (k in BUDGET_KEYS and budget is not None)]
    file_method = solver.get("method")
    note = ""
    if method is not None:
        if method == "qss" and (cli_needs or file_needs):
            need = (cli_needs + file_needs)[0]
            fixed = " (or --line fixed: the centre line)" if need.startswith("[solver] line") \
                else ""
            raise ProblemError(f"{need} needs the OCP, but {what} qss was asked for; allowed: "
                               f"{what} " + " or ".join(m for m in allowed if m != "qss")
                               + fixed)
    elif cli_needs:
        method = file_method if file_method in allowed and file_method != "qss" else "ocp"
        if file_method in (None, "qss"):
            note = f"{' and '.join(cli_needs)} selects the OCP"
    else:
        method = file_method or "qss"
        if method not in allowed:
            method = "ocp" if "ocp" in allowed else allowed[0]
        if file_needs and file_method is None:
            method, note = "ocp", f"{file_needs[0]} selects the OCP"
    line = line or solver.get("line", "fixed")
    return method, line, note


def setting_value(text: str):
    """The value of a ``--set TABLE.KEY=VALUE`` setting: a TOML value (1050, 3.0, true,
    [1, 2], "x"), or a bare word as a string (``solver.line=free``)."""
    import tomllib

    try:
        return tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def _stint_table(data: dict, path: Path, overrides, read: bool):
    """(the [stint] table, the overrides left): with ``read``, the table checked for its keys
    (``olap.planning.stint.STINT_KEYS``) with the ``stint.KEY=VALUE`` overrides applied (TOML
    values), which are taken off the others; else the table as it is (a [stint] of a problem
    solved otherwise is not read) and every override."""
    table = data.get("stint", {})
    if not read:
        return (dict(table) if isinstance(table, dict) else {}), tuple(overrides)
    from .planning.stint import STINT_KEYS

    if not isinstance(table, dict):
        raise ProblemError(f"{path}: stint = {table!r}: must be a table ([stint])")
    table = dict(table)
    rest = []
    for item in overrides:
        key, eq, text = str(item).partition("=")
        if key.strip().startswith("stint."):
            name = key.strip()[len("stint."):]
            if not eq or not name:
                raise ProblemError(f"--set {item!r}: expected stint.KEY=VALUE")
            table[name] = setting_value(text)
        else:
            rest.append(item)
    check_keys(table, STINT_KEYS, f"{path}: [stint]", ProblemError)
    return table, tuple(rest)


def _apply_overrides(data: dict, overrides, path: Path) -> Path | None:
    """Apply ``table.key=value`` settings (``--set``) to the problem's tables, in place; a
    vehicle key of a car in its own file sets a copy of that file's [vehicle] table, which
    becomes the problem's. Returns that file (None: no such key)."""
    followed = None
    for item in overrides:
        key, eq, text = str(item).partition("=")
        key = key.strip()
        parts = key.split(".")
        if not eq or len(parts) < 2 or not all(parts) or parts[0] not in OVERRIDE_TABLES:
            raise ProblemError(f"--set {item!r}: expected TABLE.KEY=VALUE with TABLE one of "
                               f"track, vehicle, solver, reference (e.g. vehicle.mass=1050, "
                               f"track.ds=1, solver.line=free, reference.lap_time=1:38.295)")
        value = setting_value(text)
        table = data.setdefault(parts[0], {})
        if parts[0] == "vehicle" and "file" in table:  # set keys of the car's own file

            followed = resolve_vehicle_file(table["file"], path.parent)
            table = data["vehicle"] = _deep_copy(read_vehicle_table(followed))
        node = table
        for part in parts[1:-1]:
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise ProblemError(f"--set {item!r}: {part} is a value, not a table")
            node = nxt
        node[parts[-1]] = value
        if parts[0] == "track" and parts[-1] == "file" and isinstance(value, str):
            node["file"] = str(Path(value).resolve())
    return followed


def _deep_copy(d):
    return {k: _deep_copy(v) if isinstance(v, dict) else v for k, v in d.items()}


def _default_vehicle_file() -> Path:
    """The vehicle file of the bundled default problem."""

    path = default_problem_path()
    return resolve_vehicle_file(fileio.read_toml(path, ProblemError)["vehicle"]["file"],
                                path.parent)


def _check_solver(solver: dict, path: Path) -> None:
    """Types and ranges of the [solver] options handed to IPOPT (it would fail obscurely)."""
    def bad(key, rule):
        raise ProblemError(f"{path}: [solver] {key} = {solver[key]!r}: must be {rule}")

    def number(key):
        val = solver[key]
        return not isinstance(val, bool) and isinstance(val, (int, float)) and \
            math.isfinite(val)

    if "max_iter" in solver and not (isinstance(solver["max_iter"], int)
                                     and not isinstance(solver["max_iter"], bool)
                                     and solver["max_iter"] > 0):
        bad("max_iter", "a positive integer (IPOPT iterations)")
    if "print_level" in solver and not (isinstance(solver["print_level"], int)
                                        and not isinstance(solver["print_level"], bool)
                                        and 0 <= solver["print_level"] <= 12):
        bad("print_level", "an integer in [0, 12]")
    if "tol" in solver and not (number("tol") and solver["tol"] > 0):
        bad("tol", "a positive number")
    if "regularisation" in solver and not (number("regularisation")
                                           and solver["regularisation"] >= 0):
        bad("regularisation", "a number >= 0")
    if "retry" in solver and not isinstance(solver["retry"], bool):
        bad("retry", "true or false")
    if "ipopt" in solver:
        ipopt = solver["ipopt"]
        if not isinstance(ipopt, dict):
            bad("ipopt", "a table of IPOPT options ([solver.ipopt])")
        for key, val in ipopt.items():
            if isinstance(val, (dict, list)) or isinstance(val, bool):
                raise ProblemError(f"{path}: [solver.ipopt] {key} = {val!r}: must be a number "
                                   f"or a string (an IPOPT option value)")


def load_track(spec: dict, base: Path, where: str = "[track]") -> Track:
    """Build the track of a ``[track]`` table; relative file paths are relative to ``base``."""
    ds = spec.get("ds", DEFAULT_DS)
    closed = spec.get("closed", None)
    if closed is not None and not isinstance(closed, bool):
        raise ProblemError(f"{where}: [track] closed = {closed!r}: must be true or false")
    if "file" in spec and not isinstance(spec["file"], str):
        raise ProblemError(f"{where}: [track] file = {spec['file']!r}: must be a string (a path "
                           f"to a .csv, .geojson or .toml)")
    track = _build_track(spec, base, where, ds, closed)
    if "start_speed" in spec and track.closed:
        raise ProblemError(f"{where}: [track] start_speed = {spec['start_speed']!r} on a closed "
                           f"lap, which has no start speed; allowed: start_speed with "
                           f"closed = false (an open sprint)")
    return track


def _track_argument(track) -> dict:
    """The [track] table of a ``track`` argument: an existing file, else a catalogue name
    (``olap.tracks``), else (a path-like text) a file, whose error says it is missing."""
    from . import tracks

    text = str(track)
    parts = text.split(",")
    if isinstance(track, str) and len(parts) == 2 and all(p.lower().endswith(".kml")
                                                          for p in parts):
        return {"kml": [str(Path(p).resolve()) for p in parts]}
    if Path(text).exists() or not isinstance(track, str) or "/" in text or os.sep in text \
            or Path(text).suffix.lower() in (".csv", ".geojson", ".json", ".toml", ".xml"):
        return {"file": str(Path(text).resolve())}
    try:
        return {"catalogue": tracks.entry(text).name}
    except tracks.CatalogueError as exc:
        raise ProblemError(f"--track {text}: no such file, and {exc}") from None


def _catalogue_file(spec, where):
    """(file, loader defaults) of a [track] catalogue = NAME (``olap.tracks``)."""
    from . import tracks

    name = spec["catalogue"]
    if not isinstance(name, str):
        raise ProblemError(f"{where}: [track] catalogue = {name!r}: must be a string (a track "
                           f"name of `olap tracks list`)")
    for other in ("file", "segment"):
        if other in spec:
            raise ProblemError(f"{where}: [track] has both 'catalogue' and '{other}'; use one")
    try:
        e = tracks.entry(name)
        if "width" in spec and not e.outline:
            raise ProblemError(f"{where}: [track] width = {spec['width']!r}: catalogue track "
                               f"'{e.name}' has its own widths; allowed: width with outlines "
                               f"(GeoJSON) only")
        file = tracks.path(e.name, on_download=_said_download)
        return (tracks.kml_paths(e.name) if e.kml else file), e.load_options()
    except tracks.CatalogueError as exc:
        if where.startswith("--"):  # the command line's --track NAME, not the problem file
            raise ProblemError(f"{where}: {exc}") from None
        raise ProblemError(f"{where}: [track] catalogue = {name!r}: {exc}") from None


def _said_download(what, url):
    """A catalogue download, said on a terminal (``olap.progress.note``)."""
    from .progress import note

    note(f"olap: downloading {what} from {url}")


def _build_track(spec, base, where, ds, closed):
    try:
        defaults = {}
        if "catalogue" in spec:
            file, defaults = _catalogue_file(spec, where)
            spec = {**spec, **({"kml": [str(f) for f in file]} if isinstance(file, tuple)
                               else {"file": str(file)})}
            spec.pop("catalogue")
        if "kml" in spec:
            return _kml_track(spec, base, where, ds, closed)
        if "segment" in spec:
            if "file" in spec:
                raise ProblemError(f"{where}: [track] has both 'file' and 'segment'; use one")
            _refuse(spec, "smoothing", where, "segments are exact geometry, not point data; "
                    "allowed: smoothing with a .csv or .geojson file")
            opts = {k: spec[k] for k in ("width", "start_speed", "name", "start_x", "start_y",
                                         "start_heading") if k in spec}
            return Track.from_segments(spec["segment"], ds=ds,
                                       closed=True if closed is None else closed, **opts)
        if "file" not in spec:
            raise ProblemError(f"{where}: [track] needs 'file' (a .csv, .geojson or .toml), "
                               f"'catalogue' (a track name of `olap tracks list`) or a "
                               f"[[track.segment]] table")
        file = Path(spec["file"])
        if not file.is_absolute():
            file = (base / file)
        ext = file.suffix.lower()
        kw = {}
        if "start_speed" in spec:
            kw["start_speed"] = spec["start_speed"]
        if ext != ".xml":
            _refuse(spec, "flatten", where, "only a 3D road can be flattened; allowed: flatten "
                    "with a fastest-lap .xml circuit")
        if ext in (".csv", ".geojson", ".json"):
            kw["smoothing"] = spec.get("smoothing", DEFAULT_SMOOTHING)
            if "allow_crossing" in spec or "allow_crossing" in defaults:
                kw["allow_crossing"] = spec.get("allow_crossing", defaults.get("allow_crossing"))
            if closed is not None:
                kw["closed"] = closed
            if ext == ".csv":
                _refuse(spec, "width", where, "a racetrack CSV has its own widths (its "
                        "w_tr_right_m and w_tr_left_m columns); allowed: width with a .geojson "
                        "outline or [[track.segment]] tables")
            elif "width" in spec:
                kw["width"] = spec["width"]
        elif ext == ".xml":
            for key in ("smoothing", "width"):
                _refuse(spec, key, where, "a fastest-lap circuit carries its own smooth centre "
                        "line and widths; allowed: ds, closed, start_speed, name, flatten")
            if closed is not None:
                kw["closed"] = closed
            if "flatten" in spec:
                if not isinstance(spec["flatten"], bool):
                    raise ProblemError(f"{where}: [track] flatten = {spec['flatten']!r}: must "
                                       f"be true or false")
                kw["flatten"] = spec["flatten"]
        elif ext == ".toml":
            _refuse(spec, "smoothing", where, "a segment file is exact geometry, not point "
                    "data; allowed: smoothing with a .csv or .geojson file")
            if closed is not None:
                kw["closed"] = closed
            if "width" in spec:
                kw["width"] = spec["width"]
        return Track.from_file(file, ds=ds, **kw)
    except TrackError as exc:
        raise TrackError(f"{where}: {exc}" if not str(exc).startswith(where) else str(exc)) \
            from None


def _kml_track(spec, base, where, ds, closed):
    """The track of a [track] kml = [left, right] pair of KML edge files (``Track.from_kml``)."""
    pair = spec["kml"]
    if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(p, str) for p in pair)):
        raise ProblemError(f"{where}: [track] kml = {pair!r}: must be two paths, [left, right] "
                           f"(the road's edges, .kml files)")
    for other in ("file", "segment", "width"):
        _refuse(spec, other, where, "a KML pair is the track, with its widths; allowed: ds, "
                "smoothing, closed, start_speed, name, allow_crossing, flatten")
    files = [Path(p) if Path(p).is_absolute() else base / p for p in pair]
    kw = {k: spec[k] for k in ("smoothing", "start_speed", "name", "allow_crossing", "flatten")
          if k in spec}
    if closed is not None:
        kw["closed"] = closed
    return Track.from_kml(*files, ds=ds, **kw)


def _refuse(spec, key, where, why):
    """A ProblemError when the [track] table ``spec`` has ``key``, which its kind of track
    cannot honour (``why``): no option is silently ignored."""
    if key in spec:
        raise ProblemError(f"{where}: [track] {key} = {spec[key]!r}: {why}")


def _blame_option(exc, path, overrides):
    """``exc`` naming the ``--set`` item whose key its message names, instead of the problem
    file (a message that starts with ``path``); ``exc`` itself otherwise."""
    msg = str(exc)
    for item in overrides or ():
        key = str(item).partition("=")[0].strip()
        table, _, rest = key.partition(".")
        if not rest:
            continue
        names = (f"{key} =", f"{key}:", f"[{table}] {rest} =", f"[{table}] {rest}:") + \
            ((f": {rest} = ",) if table == "track" else ()) + \
            ((f"{key.rsplit('.', 1)[0]}: ", f"{key.rsplit('.', 1)[0]}.")
             if key.count(".") > 1 else ())  # a figure of the same [vehicle.X] table
        if any(n in msg for n in names):
            for prefix in (f"{path}: ", str(path)):
                msg = msg.removeprefix(prefix)
            return type(exc)(f"--set {item}: {msg}")
    return exc


def _load_vehicle(table: dict, path: Path, where: str | None = None):
    """(the problem's car, the file its [vehicle] table is in, that table); ``where``: the
    command-line option that gave its file (errors name it instead of the problem file)."""

    if where is not None and "file" in table:
        try:
            return _vehicle_of_file(resolve_vehicle_file(table["file"], Path.cwd()))
        except VehicleError as exc:
            raise VehicleError(f"{where}: {exc}") from None
    if "file" in table:
        extra = set(table) - {"file"}
        if extra:
            raise ProblemError(f"{path}: [vehicle] with 'file' takes no other keys "
                               f"(found {', '.join(sorted(extra))}); allowed: file alone, or "
                               f"the vehicle's keys inline without file")
        if not isinstance(table["file"], str):
            raise ProblemError(f"{path}: [vehicle] file = {table['file']!r}: must be a string "
                               f"(a path to a vehicle .toml)")
        try:
            return _vehicle_of_file(resolve_vehicle_file(table["file"], path.parent))
        except VehicleError as exc:
            raise VehicleError(f"{path}: [vehicle] file = {table['file']!r}: {exc}") from None
    try:
        return load_vehicle(table), path, table
    except VehicleError as exc:
        raise VehicleError(f"{path}: {exc}") from None


def _vehicle_of_file(vfile: Path):
    """(the car of a vehicle file, the file, its [vehicle] table)."""

    table = read_vehicle_table(vfile)
    try:
        return load_vehicle(table), vfile, table
    except VehicleError as exc:
        raise VehicleError(f"{vfile}: {exc}") from None


def bundled_dir(kind: str) -> Path:
    """Folder of the problems (or tracks) shipped with olap: inside an installed wheel, or the
    repository's own folder in a source checkout / editable install."""
    inside = Path(str(resources.files("olap"))) / "_bundled" / kind
    if inside.is_dir():
        return inside
    return Path(__file__).resolve().parent.parent / kind


# the lap a driver drives: the calibrated two-track LMP3 on the free racing line (OCP) beside
# the centre-line QSS, with the real lap's figures; the paper's point mass: lmp3_estoril.toml
DEFAULT_PROBLEM = "lmp3_estoril_two_track.toml"


def default_problem_path() -> Path:
    path = bundled_dir("problems") / DEFAULT_PROBLEM
    if not path.is_file():
        raise OlapError(f"the bundled default problem {DEFAULT_PROBLEM} was not found "
                        f"(looked in {path.parent})")
    return path
