"""Problem files: a track, a vehicle and solver options in one TOML file.

```toml
name = "LMP3 at Estoril"
[track]
file = "../tracks/estoril.toml"   # .csv, .geojson or .toml (segment table), relative to this file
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
```
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

from . import _io
from .errors import OlapError, ProblemError, TrackError, VehicleError, check_keys
from .track import DEFAULT_DS, DEFAULT_SMOOTHING, Track
from .two_track import vehicle_from_dict, vehicle_from_toml
from .vehicle import Vehicle

TRACK_KEYS = {"file", "ds", "smoothing", "closed", "width", "start_speed", "segment", "name",
              "start_x", "start_y", "start_heading", "allow_crossing"}
SOLVER_KEYS = {"method", "line", "ipopt", "max_iter", "tol", "print_level",
               "energy_budget_kwh", "regularisation", "retry"}
TOP_KEYS = {"name", "description", "track", "vehicle", "solver"}


@dataclass(frozen=True, eq=False)
class Problem:
    """A track, a vehicle and solver options (``solver`` is the [solver] table)."""

    name: str
    track: Track
    vehicle: Vehicle
    solver: dict = field(default_factory=dict)
    path: Path | None = None
    track_spec: dict = field(default_factory=dict)

    @classmethod
    def from_toml(cls, path, ds: float | None = None) -> "Problem":
        """Read a problem file; ``ds`` overrides ``[track] ds``."""
        path = Path(path)
        data = _io.read_toml(path, ProblemError)
        check_keys(data, TOP_KEYS, str(path), ProblemError)
        for key in ("track", "vehicle"):
            if key not in data:
                raise ProblemError(f"{path}: missing [{key}] table")
        for key in ("track", "vehicle", "solver"):
            if key in data and not isinstance(data[key], dict):
                raise ProblemError(f"{path}: {key} = {data[key]!r}: must be a table ([{key}]"
                                   + (" with file = ..." if key != "solver" else "") + ")")
        solver = data.get("solver", {})
        check_keys(solver, SOLVER_KEYS, f"{path}: [solver]", ProblemError)
        _check_solver(solver, path)
        for key, allowed in (("method", ("qss", "ocp", "both")), ("line", ("fixed", "free"))):
            if key in solver and solver[key] not in allowed:
                raise ProblemError(f"{path}: [solver] {key} = {solver[key]!r}: allowed: "
                                   f"{', '.join(allowed)}")
        budget = solver.get("energy_budget_kwh")
        if budget is not None and (isinstance(budget, bool) or not isinstance(budget, (int, float))
                                   or not budget > 0):
            raise ProblemError(f"{path}: [solver] energy_budget_kwh = {budget!r}: must be a "
                               f"positive number (store energy per lap, kWh)")
        spec = dict(data["track"])
        check_keys(spec, TRACK_KEYS, f"{path}: [track]", ProblemError)
        if ds is not None:
            spec["ds"] = ds
        track = load_track(spec, path.parent, where=str(path))
        vehicle = _load_vehicle(data["vehicle"], path)
        name = data.get("name", path.stem)
        return cls(name=str(name), track=track, vehicle=vehicle, solver=solver, path=path,
                   track_spec=spec)

    def with_ds(self, ds: float) -> "Problem":
        """The same problem discretised with step ``ds`` [m]."""
        spec = dict(self.track_spec, ds=ds)
        base = self.path.parent if self.path else Path.cwd()
        return replace(self, track=load_track(spec, base, where=str(self.path)), track_spec=spec)

    def with_vehicle(self, vehicle: Vehicle) -> "Problem":
        return replace(self, vehicle=vehicle)

    def ocp_options(self) -> dict:
        """Keyword arguments of ``solve_ocp`` from the [solver] table (SI units)."""
        opts = {k: v for k, v in self.solver.items()
                if k in ("ipopt", "max_iter", "tol", "print_level", "regularisation", "retry")}
        if "energy_budget_kwh" in self.solver:
            opts["energy_budget"] = float(self.solver["energy_budget_kwh"]) * 3.6e6
        return opts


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


def _build_track(spec, base, where, ds, closed):
    try:
        if "segment" in spec:
            if "file" in spec:
                raise ProblemError(f"{where}: [track] has both 'file' and 'segment'; use one")
            opts = {k: spec[k] for k in ("width", "start_speed", "name", "start_x", "start_y",
                                         "start_heading") if k in spec}
            return Track.from_segments(spec["segment"], ds=ds,
                                       closed=True if closed is None else closed, **opts)
        if "file" not in spec:
            raise ProblemError(f"{where}: [track] needs 'file' (a .csv, .geojson or .toml) or "
                               f"a [[track.segment]] table")
        file = Path(spec["file"])
        if not file.is_absolute():
            file = (base / file)
        ext = file.suffix.lower()
        kw = {}
        if "start_speed" in spec:
            kw["start_speed"] = spec["start_speed"]
        if ext in (".csv", ".geojson", ".json"):
            kw["smoothing"] = spec.get("smoothing", DEFAULT_SMOOTHING)
            if "allow_crossing" in spec:
                kw["allow_crossing"] = spec["allow_crossing"]
            if closed is not None:
                kw["closed"] = closed
            if ext != ".csv" and "width" in spec:
                kw["width"] = spec["width"]
        elif ext == ".toml":
            if closed is not None:
                kw["closed"] = closed
            if "width" in spec:
                kw["width"] = spec["width"]
        return Track.from_file(file, ds=ds, **kw)
    except TrackError as exc:
        raise TrackError(f"{where}: {exc}" if not str(exc).startswith(where) else str(exc)) \
            from None


def _load_vehicle(table: dict, path: Path) -> Vehicle:
    if "file" in table:
        extra = set(table) - {"file"}
        if extra:
            raise ProblemError(f"{path}: [vehicle] with 'file' takes no other keys "
                               f"(found {', '.join(sorted(extra))}); allowed: file alone, or "
                               f"the vehicle's keys inline without file")
        if not isinstance(table["file"], str):
            raise ProblemError(f"{path}: [vehicle] file = {table['file']!r}: must be a string "
                               f"(a path to a vehicle .toml)")
        vfile = Path(table["file"])
        if not vfile.is_absolute():
            vfile = path.parent / vfile
        try:
            return vehicle_from_toml(vfile)
        except VehicleError as exc:
            raise VehicleError(f"{path}: [vehicle] file = {table['file']!r}: {exc}") from None
    try:
        return vehicle_from_dict(table)
    except VehicleError as exc:
        raise VehicleError(f"{path}: {exc}") from None


def bundled_dir(kind: str) -> Path:
    """Folder of the problems (or tracks) shipped with olap: inside an installed wheel, or the
    repository's own folder in a source checkout / editable install."""
    inside = Path(str(resources.files("olap"))) / "_bundled" / kind
    if inside.is_dir():
        return inside
    return Path(__file__).resolve().parent.parent / kind


DEFAULT_PROBLEM = "lmp3_estoril.toml"


def default_problem_path() -> Path:
    path = bundled_dir("problems") / DEFAULT_PROBLEM
    if not path.is_file():
        raise OlapError(f"the bundled default problem {DEFAULT_PROBLEM} was not found "
                        f"(looked in {path.parent})")
    return path
