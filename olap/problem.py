"""Problem files: a track, a vehicle and solver options in one TOML file.

```toml
name = "LMP3 at Estoril"
[track]
file = "../tracks/estoril.toml"   # .csv, .geojson or .toml (segment table), relative to this file
ds = 2.0                          # m, discretisation step
smoothing = 0.5                   # m RMS (point data only; see olap.track)
closed = true                     # false: open sprint, from start_speed [m/s]
# width = 12.0                    # m, GeoJSON (and default for segments)
# [[track.segment]] ...           # inline segment table instead of file
[vehicle]                         # inline vehicle (see olap.vehicle) or: file = "car.toml"
[solver]
method = "qss"                    # "qss" | "ocp" | "both"
line = "fixed"                    # "fixed" | "free"
```
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

from . import _io
from .errors import OlapError, ProblemError, TrackError, VehicleError, check_keys
from .track import DEFAULT_DS, DEFAULT_SMOOTHING, Track
from .vehicle import Vehicle

TRACK_KEYS = {"file", "ds", "smoothing", "closed", "width", "start_speed", "segment", "name",
              "start_x", "start_y", "start_heading"}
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
            if key not in data or not isinstance(data[key], dict):
                raise ProblemError(f"{path}: missing [{key}] table")
        solver = data.get("solver", {})
        if not isinstance(solver, dict):
            raise ProblemError(f"{path}: [solver] must be a table")
        check_keys(solver, SOLVER_KEYS, f"{path}: [solver]", ProblemError)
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


def load_track(spec: dict, base: Path, where: str = "[track]") -> Track:
    """Build the track of a ``[track]`` table; relative file paths are relative to ``base``."""
    ds = spec.get("ds", DEFAULT_DS)
    closed = spec.get("closed", None)
    if closed is not None and not isinstance(closed, bool):
        raise ProblemError(f"{where}: [track] closed = {closed!r}: must be true or false")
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
                               f"(found {', '.join(sorted(extra))})")
        vfile = Path(table["file"])
        if not vfile.is_absolute():
            vfile = path.parent / vfile
        return Vehicle.from_toml(vfile)
    try:
        return Vehicle.from_dict(table)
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
