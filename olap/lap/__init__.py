"""One result type for every solver: a lap (or sprint) on a discretised track.

Node arrays run from s = 0 to s = length (N + 1 nodes; on a closed lap the last node is the
first again). Segment quantities (longitudinal acceleration, drive and brake force, which are
constant over a segment in olap's discretisation) are stored at the segment's start node; the
last node repeats the first (closed) or the previous (open) value.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..util.fileio import write_text_atomic
from .table import lap_csv_text
from ..errors import SolverError


@dataclass(frozen=True, eq=False)
class Lap:
    """A lap; see the module docstring. SI units: s [m], v [m/s], t [s], ax, ay [m/s^2],
    n [m], Fz, drive, brake [N], power [W], rpm [1/min]. ``solution``: the OCP's solver state
    of an OCP lap (``olap.ocp.OCPSolution``), which a lap sent to another process (pickled)
    does not carry."""

    s: np.ndarray
    v: np.ndarray
    t: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    n: np.ndarray
    x: np.ndarray
    y: np.ndarray
    gear: np.ndarray
    rpm: np.ndarray
    fz: np.ndarray
    drive: np.ndarray
    brake: np.ndarray
    power: np.ndarray
    grade: np.ndarray
    kappa: np.ndarray
    closed: bool
    method: str
    success: bool
    status: str
    message: str = ""
    iterations: int = 0
    solve_time: float = 0.0
    track: object = None
    vehicle: object = None
    channels: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    solution: object = None  # an OCP lap's solver state (olap.ocp.OCPSolution): warm starts
    #                          and gradients from it; None for other solvers, and once pickled

    # ------------------------------------------------------------------ summaries
    @property
    def time(self) -> float:
        """Lap (or sprint) time [s]."""
        return float(self.t[-1])

    @property
    def length(self) -> float:
        return float(self.s[-1])

    @property
    def distance(self) -> float:
        """Distance driven along the lap's own line [m] (= track length on the centre line)."""
        return float(self.info.get("path_length", self.length))

    @property
    def avg_speed(self) -> float:
        """Average speed [m/s]: the track's length / lap time, on any line (as timing sheets
        give it; a free line's own path length is ``distance``)."""
        return self.length / self.time if self.time > 0 else 0.0

    @property
    def top_speed(self) -> float:
        return float(np.max(self.v))

    @property
    def min_speed(self) -> float:
        return float(np.min(self.v))

    def time_at(self, s):
        """Elapsed time at arc length(s) s [s], linear in between nodes."""
        return np.interp(s, self.s, self.t)

    def sector_times(self, boundaries=None):
        """Times of the sectors between ``boundaries`` (arc lengths, m); default 3 equal ones."""
        if boundaries is None:
            boundaries = [self.length / 3, 2 * self.length / 3]
        edges = np.concatenate([[0.0], np.asarray(boundaries, float), [self.length]])
        return np.diff(self.time_at(edges))

    @property
    def line(self) -> str:
        """The line driven: "free" (the OCP's racing line inside the track), "gps" (a fixed
        line that is the one a logged car drove, ``Track.from_gps``) or "fixed" (the track's
        centre line)."""
        line = self.info.get("line", "fixed")
        if line == "fixed" and isinstance(getattr(self.track, "info", None), dict) \
                and "gps" in self.track.info:
            return "gps"
        return line

    @property
    def label(self) -> str:
        """What the lap is, for every table, legend, file header and report: the vehicle
        model, the method, the line and, where there is one, the energy budget or time cap
        ("point mass, QSS, centre line"; "two-track, OCP, free line, budget 4.2 kWh")."""
        info = self.info
        extra = []
        if info.get("energy_budget") is not None:
            extra.append(f"budget {info['energy_budget'] / 3.6e6:.4g} kWh")
        if info.get("time_cap") is not None:
            extra.append(f"least energy in {info['time_cap']:.4g} s")
        if info.get("power_factor") is not None:
            extra.append(f"power capped at {100 * info['power_factor']:.1f} %")
        return describe(getattr(self.vehicle, "model", None), self.method, self.line, extra)

    def check_finite(self) -> None:
        """Raise ``SolverError`` if a channel of the lap is not finite (NaN, or an infinite
        time where the car stops): such a lap is never summarised, printed or written. Called
        where a lap is written (``to_csv``) or summarised (the CLI's summary, the report).
        Gear and rpm are left out: a car without gears (``type = "power"``) has none (NaN, an
        empty cell)."""
        for name, attr in self.COLUMNS:
            if attr in (None, "gear", "rpm"):
                continue
            arr = np.asarray(getattr(self, attr), dtype=float)
            bad = np.nonzero(~np.isfinite(arr))[0]
            if len(bad):
                k = int(bad[0])
                why = f" ({self.message})" if self.message and not self.success else ""
                raise SolverError(
                    f"{self.label}: the lap is not finite ({name} = {arr[k]:g} from s = "
                    f"{self.s[k]:.0f} m, {len(bad)} of {len(arr)} nodes){why}; status "
                    f"{self.status}: nothing written. Check the car's figures (the vehicle "
                    f"file's units) and the track")

    def __repr__(self):
        state = "success" if self.success else f"FAILED ({self.status})"
        return (f"Lap({self.label}, {format_time(self.time)}, top {self.top_speed * 3.6:.1f} "
                f"km/h, {state})")

    # ------------------------------------------------------------------ output
    COLUMNS = (("s_m", "s"), ("t_s", "t"), ("v_mps", "v"), ("v_kmh", None), ("ax_mps2", "ax"),
               ("ay_mps2", "ay"), ("n_m", "n"), ("x_m", "x"), ("y_m", "y"), ("gear", "gear"),
               ("rpm", "rpm"), ("fz_N", "fz"), ("drive_N", "drive"), ("brake_N", "brake"),
               ("power_W", "power"), ("kappa_1pm", "kappa"), ("grade_rad", "grade"))

    def csv_comment(self) -> str:
        """The lap CSV's first line: what the lap is (``label``), its solver status and the
        track and car it was driven on."""
        where = ", ".join(x for x in (getattr(self.track, "name", ""),
                                      getattr(self.vehicle, "name", "")) if x)
        state = "converged" if self.success else "FAILED"
        return (f"# olap lap: {self.label}; status {self.status} ({state}"
                f"{f', {self.iterations} iterations' if self.iterations else ''})"
                f"{f'; {where}' if where else ''}")

    def csv_columns(self) -> tuple:
        """(names, arrays) of the lap CSV's columns, in order: ``COLUMNS`` (``v_kmh`` from v),
        then the car's ``channels``, the loss chain's power channels (``chain_channels``) and,
        for a car with powertrain states, its SOC and temperatures (its own, or integrated
        forward: ``olap.lap.states.state_channels``)."""
        from .states import state_channels

        channels = {**self.channels, **chain_channels(self), **state_channels(self)}
        names = [name for name, _ in self.COLUMNS] + list(channels)
        cols = [self.v * 3.6 if attr is None else getattr(self, attr)
                for _, attr in self.COLUMNS] + [np.asarray(a) for a in channels.values()]
        return names, cols

    def to_csv(self, path) -> None:
        """Write every channel as CSV (atomically: a temporary file renamed into place): a
        comment line (``csv_comment``: model, method, line, solver status), the header, one
        row per node. A lap that is not finite is a ``SolverError`` and writes nothing."""
        self.check_finite()
        write_text_atomic(path, lap_csv_text(self.csv_comment(), *self.csv_columns()))

    def to_dataframe(self):
        """The lap as a pandas DataFrame (``olap.lap.frames.lap_frame``): the lap CSV's columns
        at full precision, what the lap is in ``attrs``; ``olap.lap.frames.write_lap_csv``
        writes it as the lap CSV, byte for byte."""
        from .frames import lap_frame

        return lap_frame(self)


def chain_channels(lap) -> dict:
    """The loss chain's power channels of a lap with a vehicle [W] at the nodes (the segment
    after each node's, the last node the closing segment's or the last): the store power and
    each balance item's (``olap.lap.energy.chain_powers``); {} without a vehicle."""
    if lap.vehicle is None or len(lap.v) < 2:
        return {}
    from .energy import energy

    pw = energy(lap).powers
    names = {"store": "store_power_W", "hub": "hub_power_W", "cornering drag":
             "cornering_drag_power_W", "tyre slip": "tyre_slip_power_W", "driveline":
             "driveline_loss_W", "engine": "engine_loss_W", "machine": "machine_loss_W",
             "battery": "battery_loss_W", "recovered": "recovered_power_W"}
    out = {}
    for key, name in names.items():
        seg = np.asarray(pw[key], float)
        out[name] = np.concatenate([seg, seg[:1] if lap.closed else seg[-1:]])
    return out


MODEL_NAMES = {"point_mass": "point mass", "two_track": "two-track", "dynamic": "dynamic"}
METHOD_NAMES = {"qss": "QSS", "ocp": "OCP", "qss-capped": "QSS"}
LINE_NAMES = {"fixed": "centre line", "free": "free line", "gps": "GPS line"}


def describe(model=None, method=None, line=None, extra=()) -> str:
    """The one label of a result, from its parts (``Lap.label``; a lap read back from a file
    has its parts only): "point mass, QSS, centre line", "two-track, OCP, free line, budget 4
    kWh". model: a vehicle model ("point_mass", "two_track", "dynamic"); method: "qss",
    "ocp"; line: "fixed", "free", "gps"; extra: further parts (a budget). Parts that are None
    are left out."""
    parts = [MODEL_NAMES.get(model, str(model).replace("_", " ")) if model else None,
             METHOD_NAMES.get(method, str(method).upper()) if method else None,
             LINE_NAMES.get(line, f"{line} line") if line else None, *extra]
    return ", ".join(p for p in parts if p)


def format_time(t: float) -> str:
    """Seconds as m:ss.sss."""
    if not math.isfinite(t):
        return "--:--.---"
    m, s = divmod(t, 60.0)
    return f"{int(m)}:{s:06.3f}"


def segment_grade(track) -> np.ndarray:
    """Grade of each segment [rad]: the mean of its two nodes (used alike by QSS, OCP, energy)."""
    return 0.5 * (track.grade[:-1] + track.grade[1:])


def segment_path_lengths(track, n=None, xi=None) -> np.ndarray:
    """The length [m] of each segment along a line at lateral offset n [m] with heading error
    xi [rad] from the centre line (nodes; None: the centre line itself): ds * mean((1 - n
    kappa) / cos xi) of its two nodes, the curvilinear path element."""
    ds = np.diff(track.s)
    if n is None:
        return ds
    sigma = (1.0 - np.asarray(n, float) * track.kappa) / np.cos(np.asarray(xi, float))
    return ds * 0.5 * (sigma[:-1] + sigma[1:])


ROAD_3D_METHODS = frozenset({"qss", "ocp"})  # the solvers whose laps drive a 3D road's banking


def road_frame_terms(track, v, n=None, xi=None, ay=None) -> dict:
    """The road frame of a lap on a 3D ``track`` at its node speeds v [m/s] (a free line's
    offsets n [m], heading errors xi [rad] and lateral accelerations ay [m/s^2]; None: the
    centre line, ay = v^2 kappa), ``olap.track.road.path_terms``: per node gz, the apparent
    vertical acceleration, and ay_tyre, the tyres' lateral acceleration (ay plus gravity's
    component across the path) [m/s^2]; grade, the path's slope per node [rad] (the track's
    on the centre line, asin(gx_path / g) on a free line) and seg_grade, per segment (the QSS's
    and the fixed-line OCP's ``segment_grade`` on the centre line, the mean of the nodes' on
    a free line: ``olap.ocp.road_frame``'s)."""
    from ..track.road import node_road, path_terms
    from ..vehicle import G

    road = node_road(track, G)
    w = np.asarray(v, float) ** 2
    if n is None:
        ay = w * track.kappa if ay is None else np.asarray(ay, float)
        gz, gy = road["gz"] + w * road["kappa_n"], road["gy"]
        grade, seg = track.grade, segment_grade(track)
    else:
        xi = np.asarray(xi, float)
        gz, gy, gx = path_terms(road, track.kappa, w, np.asarray(n, float), np.cos(xi),
                                np.sin(xi))
        grade = np.arcsin(np.clip(gx / G, -1.0, 1.0))
        seg = 0.5 * (grade[:-1] + grade[1:])
    return {"gz": gz, "ay_tyre": np.asarray(ay, float) + gy, "grade": grade, "seg_grade": seg}


def make_lap(track, vehicle, v, *, n=None, xi=None, ay=None, method="qss", success=True,
             status="ok", message="", iterations=0, solve_time=0.0, channels=None,
             info=None, solution=None, tyre_drag=None) -> Lap:
    """Post-process a speed profile on ``track`` into a Lap.

    v: node speeds [m/s] (N + 1). For a free racing line, n (lateral offset [m]), xi (heading
    error [rad]) and ay (lateral acceleration [m/s^2]) at the nodes; ``solution``: the solver
    state the lap carries (``Lap.solution``). The segment path length is
    ds * mean((1 - n kappa) / cos xi). v^2 is linear in distance over a segment (constant
    acceleration), so the segment time is 2 L / (v_i + v_i+1) and the wheel force
    F = (m + m_f) a + kd mean(v^2) + c(grade) of eq. 1 is exact for the profile; a dynamic
    car's tyres also drag in corners (``tyre_drag``: per segment [N], added to F).

    A 3D road (``track.is_3d``: banking, crests) is driven only by the solvers of
    ``ROAD_3D_METHODS``; a lap of another on it is a SolverError (its banking was ignored).
    On it the lap's load, friction usage, path grade and wheel force are those of the road
    frame (``road_frame_terms``).
    """
    if getattr(track, "is_3d", False) and method not in ROAD_3D_METHODS:
        raise SolverError(f"{track.name}: a 3D road (banking, crests) is not yet supported by "
                          f"the {method} solver; allowed: the QSS (olap.solve_qss), or a flat "
                          f"track")
    v = np.asarray(v, dtype=float)
    road = road_frame_terms(track, v, n, xi, ay) if getattr(track, "is_3d", False) else None
    seg_len = segment_path_lengths(track, n, xi)
    n = np.zeros_like(v) if n is None else np.asarray(n, float)
    v2 = v * v
    with np.errstate(divide="ignore"):
        dt = 2.0 * seg_len / (v[:-1] + v[1:])
    t = np.concatenate([[0.0], np.cumsum(dt)])
    a = (v2[1:] - v2[:-1]) / (2.0 * seg_len)
    kd, c = vehicle.resistance_coeffs(segment_grade(track) if road is None
                                      else road["seg_grade"])
    force = vehicle.mass_long * a + kd * 0.5 * (v2[:-1] + v2[1:]) + c
    if tyre_drag is not None:
        force = force + np.asarray(tyre_drag, float)

    def nodes(seg):
        return np.concatenate([seg, seg[:1] if track.closed else seg[-1:]])

    drive = nodes(np.maximum(force, 0.0))
    brake = nodes(np.maximum(-force, 0.0))
    if ay is None:
        ay = v2 * track.kappa
    x = track.x - n * np.sin(track.heading)
    y = track.y + n * np.cos(track.heading)
    info = dict(info or {})
    info["path_length"] = float(seg_len.sum())
    ok = bool(success and np.all(np.isfinite(t)))
    if success and not ok:
        status, message = "stalled", "the car comes to a stop on the track (infinite time)"
    gear, rpm = vehicle.powertrain.operating_point(v)
    # the tyre force at a node: the mean of the two segments' (constant) forces that meet there
    f_node = np.concatenate([[force[0]], 0.5 * (force[:-1] + force[1:]), [force[-1]]])
    if track.closed:
        f_node[0] = f_node[-1] = 0.5 * (force[0] + force[-1])
    with np.errstate(divide="ignore", invalid="ignore"):
        if road is None:
            diag = vehicle.lap_channels(v, np.asarray(ay, float), f_node)
        else:  # at the road's load, the tyres' lateral force with banking's gravity
            diag = vehicle.lap_channels(v, road["ay_tyre"], f_node, gz=road["gz"])
    channels = {**{k: np.asarray(a, float) for k, a in diag.items()}, **(channels or {})}
    return Lap(s=track.s.copy(), v=v, t=t, ax=nodes(a), ay=np.asarray(ay, float), n=n, x=x, y=y,
               gear=gear, rpm=rpm,
               fz=vehicle.normal_load(v) if road is None else vehicle.normal_load(v, road["gz"]),
               drive=drive, brake=brake, power=drive * v,
               grade=(track.grade if road is None else road["grade"]).copy(),
               kappa=track.kappa.copy(), closed=track.closed,
               method=method, success=ok, status=status, message=message,
               iterations=iterations, solve_time=solve_time, track=track, vehicle=vehicle,
               channels=dict(channels or {}), info=info, solution=solution)
