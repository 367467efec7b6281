"""Measured (logged) laps and their comparison with a simulated one, seed paper Tables 1-2.

``MeasuredLap.from_csv`` reads a data-logger export, one of

* a plain CSV: a header row, optionally a units row, then one row per sample;
* an **AiM Race Studio CSV export** (Race Studio 2 and 3, first line ``"Format","AiM CSV
  File"``): quoted metadata lines (``Venue``/``Session``, ``Vehicle``, ``Racer``, ``Date``,
  ``Time``, ``Sample Rate``, ``Duration``, ``Segment``, ``Beacon Markers`` = the session times
  [s] of the lap ends, the last one being the session's end, ``Segment Times``), a blank line,
  the channel-name row (``"Time","GPS Speed","GPS Latitude",...``), the units row (``"s",
  "km/h","deg",...``), in some Race Studio 2 versions a repeated name row before it or a row of
  channel ids after it, then the samples, every field quoted;
* a **MoTeC i2 CSV export** (first line ``"Format","MoTeC CSV File",...``): metadata lines of
  one or two key/value pairs each (``Venue``, ``Vehicle``, ``Driver``, ``Device``, ``Log
  Date``, ``Log Time``, ``Sample Rate``, ``Duration``, ``Range``, ``Beacon Markers`` = the
  beacon times [s], space separated), blank lines, the channel-name row (``"Time",
  "Distance","Ground Speed","G Force Lat",...,"Lap Number"``), the units row (``"s","m",
  "km/h","G",...,""``), blank lines, the samples.

The layouts are those of the exports as documented by open-source readers of them (e.g. the
AiM CSV notes of the MyChron2Insta360 and Telemetry Overlay projects, several MoTeC i2 CSV
readers on GitHub): the format is recognised from the first line, the channel row is the last
row starting with "Time" above the first row of numbers, the units row the one after it.

Columns are found by name (``COLUMN_NAMES`` lists the names recognised for each role,
case-insensitive, ignoring spaces, dashes and dots) or mapped explicitly with
``columns={"speed": "GPS Speed", ...}``. Units come from ``units={"speed": "mph", ...}``, else
from the units row, else from the header itself ("Speed [km/h]", "speed (mph)", "v_kmh",
"t_ms"), else the defaults in ``DEFAULT_UNITS`` (speed in km/h, as loggers show it); "g" / "G"
is olap's ``vehicle.G`` = 9.81 m/s^2 (the seed paper's; loggers mean standard gravity, 9.80665,
0.034 % less). Latitude and longitude stay in WGS84 degrees (a coordinate, not a quantity: they
only go to ``Track.from_gps``); a fix of exactly (0, 0) is "no fix" (NaN).

**Laps.** A log of several laps is split at the line crossings, found from (in this order) a
lap-number channel (``Lap Number``; the crossing time taken from a beacon marker or a distance
reset within the sample interval where the number changes, else its middle), the metadata's
beacon markers, or a distance channel that resets to ~0 (a drop to <= 5 % of a value >= 100
m). The samples either side of a crossing are interpolated to it, so each lap runs from line
to line and its time is the crossing times' difference. The part before the first crossing is
the **out-lap**, the one after the last the **in-lap** (incomplete, unless a beacon marks the
log's start or, except AiM's session-end marker, its end); a lap whose distance differs by more
than ``LAP_LENGTH_TOLERANCE`` = 5 % from the laps' usual distance (the one most laps share) is
flagged "short" or "long" (a split beacon, a missed one); none of these is ever the "fastest".
Laps are numbered as Race Studio does: the out-lap 0, then 1, 2, ...

``from_csv(path, lap=...)``: ``lap=None`` takes the log's only complete lap (a file of one lap
is one lap); a log of several complete laps is an error listing them with their times, since
which lap a simulation is compared with or fitted to is the user's choice (``lap="fastest"``,
the fastest complete lap, or ``lap=N``, any lap by number, also an out-lap). ``read_log(path)``
lists the laps without building them; ``MeasuredLap.laps(path)`` builds every one.

The samples are aligned by distance: with distance and speed the time is integrated at constant
acceleration per interval (as olap's own laps are); with time and speed only, the distance is
integrated (trapezoidal rule). Any problem in a file raises :class:`olap.errors.ProblemError`
naming the file, the row and the column. ``MeasuredLap.gps_track`` builds the track the driver
took from the lap's GPS trace (``olap.track.Track.from_gps``).

``compare(sim_lap, measured)`` returns a :class:`Comparison`: lap time, average and top speed and
(when the measured lap has it) energy, each with its error (sim - real) / real in %, the paper's
"predicted real trajectory time" (sim time minus the extra distance driven in the simulation at
the simulation's average speed, Table 1 footnote) and the RMS speed difference over distance,
with the measured distance scaled to the simulated length. ``Comparison.to_text()`` prints the
paper's table layout.
"""
from __future__ import annotations

import csv
import math
import re
import textwrap
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import ProblemError, did_you_mean
from .lap import format_time
from .vehicle import G

PAPER_FUEL_ENERGY_DENSITY = 9.6111  # kWh per litre (seed paper ref. [9])

ROLES = ("distance", "time", "speed", "ax", "ay", "throttle", "fuel", "energy", "lat", "lon",
         "lap")

# names recognised for each role, after normalisation (lower case, no spaces/_/-/.)
COLUMN_NAMES = {
    "distance": ("distance", "dist", "s", "lapdist", "lapdistance", "distancem", "sm",
                 "distancekm", "odometer", "distanceongpsspeed", "gpsdistance"),
    "time": ("time", "t", "ts", "times", "timems", "elapsed", "elapsedtime", "laptime",
             "sessiontime"),
    "speed": ("speed", "v", "vel", "velocity", "vcar", "vmps", "vkmh", "speedkmh", "speedmps",
              "speedmph", "gpsspeed", "groundspeed", "vehiclespeed", "carspeed"),
    "ax": ("ax", "axmps2", "longacc", "longaccel", "accellong", "longitudinalacc",
           "longitudinalacceleration", "glong", "gx", "inlineacc", "lonacc", "gpslonacc",
           "gforcelong", "gforcelongitudinal"),
    "ay": ("ay", "aymps2", "latacc", "lataccel", "accellat", "lateralacc",
           "lateralacceleration", "glat", "gy", "gpslatacc", "gforcelat", "gforcelateral"),
    "throttle": ("throttle", "tps", "throttlepos", "throttleposition", "pedal", "aps",
                 "throttlepedal"),
    "fuel": ("fuel", "fuelused", "fuell", "fuellitres", "fuelliters", "fuelusedl", "fuellevel"),
    "energy": ("energy", "energykwh", "energyused", "batteryenergy", "energywh"),
    "lat": ("lat", "latitude", "gpslatitude", "gpslat"),
    "lon": ("lon", "lng", "longitude", "gpslongitude", "gpslon"),
    "lap": ("lap", "lapnumber", "lapno", "lapnum", "lap#", "lapcount"),
}

# unit name -> factor to SI (m, s, m/s, m/s^2, fraction, L, kWh; degrees for lat / lon)
UNITS = {
    "distance": {"m": 1.0, "km": 1000.0, "mi": 1609.344, "ft": 0.3048},
    "time": {"s": 1.0, "sec": 1.0, "ms": 1e-3, "min": 60.0},
    "speed": {"km/h": 1 / 3.6, "kph": 1 / 3.6, "kmh": 1 / 3.6, "km/hr": 1 / 3.6, "m/s": 1.0,
              "mps": 1.0, "mph": 0.44704, "ft/s": 0.3048},
    "ax": {"m/s^2": 1.0, "m/s2": 1.0, "mps2": 1.0, "m/s/s": 1.0, "g": G},
    "ay": {"m/s^2": 1.0, "m/s2": 1.0, "mps2": 1.0, "m/s/s": 1.0, "g": G},
    "throttle": {"%": 0.01, "percent": 0.01, "fraction": 1.0, "1": 1.0},
    "fuel": {"l": 1.0, "litre": 1.0, "liter": 1.0, "ml": 1e-3},
    "energy": {"kwh": 1.0, "wh": 1e-3, "mj": 1 / 3.6, "j": 1 / 3.6e6},
    "lat": {"deg": 1.0, "°": 1.0, "degrees": 1.0, "rad": 180.0 / math.pi},
    "lon": {"deg": 1.0, "°": 1.0, "degrees": 1.0, "rad": 180.0 / math.pi},
    "lap": {"#": 1.0},  # a counter: whatever its unit cell says
}
DEFAULT_UNITS = {"distance": "m", "time": "s", "speed": "km/h", "ax": "m/s^2", "ay": "m/s^2",
                 "throttle": "%", "fuel": "L", "energy": "kWh", "lat": "deg", "lon": "deg",
                 "lap": "#"}
# unit suffixes in column names: v_kmh, t_ms, s_m, ax_mps2 ...
_SUFFIX_UNITS = {"kmh": "km/h", "kph": "km/h", "mps": "m/s", "mph": "mph", "ms": "ms",
                 "s": "s", "m": "m", "km": "km", "mps2": "m/s^2", "g": "g", "pct": "%",
                 "l": "L", "kwh": "kWh", "wh": "Wh", "deg": "deg"}
_trapezoid = getattr(np, "trapezoid", None) or np.trapz  # numpy < 2 has only trapz
MAX_SPEED = 150.0  # m/s (540 km/h): a faster sample means the speed unit is wrong
LOG_FORMATS = {"aim csv file": "aim", "motec csv file": "motec"}  # first line's "Format"
FORMAT_NAMES = {"aim": "AiM Race Studio CSV", "motec": "MoTeC i2 CSV", "csv": "CSV",
                "arrays": "arrays"}
LAP_LENGTH_TOLERANCE = 0.05  # a lap this much longer or shorter than the median is flagged
RESET_FRACTION = 0.05  # a distance that drops to this fraction of its value has reset...
RESET_MIN_DISTANCE = 100.0  # m ... from at least this far
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def _norm(name: str) -> str:
    return re.sub(r"[\s_\-.]+", "", name.strip().lower())


def _stems(name: str) -> set:
    """Normalised forms a header name is recognised by: itself, and without a unit suffix
    ('t_ms' -> {'tms', 't'})."""
    out = {_norm(name)}
    parts = re.split(r"[_\s]+", name.strip().lower())
    if len(parts) > 1 and parts[-1] in _SUFFIX_UNITS:
        out.add(_norm("".join(parts[:-1])))
    return out


def _split_header(h: str):
    """'Speed [km/h]' -> ('speed', 'km/h'); 'v_kmh' -> ('v_kmh', None)."""
    m = re.match(r"^\s*(.*?)\s*[\[(]\s*([^\])]*)\s*[\])]\s*$", h)
    if m:
        return m.group(1), m.group(2)
    return h.strip(), None


def _unit_key(role, unit, where):
    table = UNITS[role]
    key = unit.strip().lower().replace(" ", "").replace("²", "^2")
    for name in table:
        if name.lower() == key:
            return name
    raise ProblemError(f"{where}: unknown {role} unit {unit!r}; allowed: "
                       f"{', '.join(table)}")


def _is_number(cell: str, decimal_comma: bool = False) -> bool:
    cell = cell.strip()
    return bool(_NUMBER.match(cell.replace(",", ".") if decimal_comma else cell))


# ---------------------------------------------------------------------- logs and their laps
@dataclass(frozen=True)
class LogLap:
    """One lap of a log: its number (Race Studio's: the out-lap 0), kind ("lap", "out-lap",
    "in-lap", "short" or "long": a lap of an odd distance), start and end in the log's time
    [s] and distance driven [m]."""

    number: int
    kind: str
    start: float
    end: float
    distance: float

    @property
    def time(self) -> float:
        """Lap time [s]."""
        return self.end - self.start

    @property
    def complete(self) -> bool:
        """From line to line, of the usual distance: a candidate for 'fastest'."""
        return self.kind == "lap"

    def label(self) -> str:
        """'2 1:38.295', 'out-lap 0 0:45.120', 'short 3 0:12.001 (880 m)'."""
        kind = "" if self.kind == "lap" else f"{self.kind} "
        odd = f" ({self.distance:.0f} m)" if self.kind in ("short", "long") else ""
        return f"{kind}{self.number} {format_time(self.time)}{odd}"


@dataclass(frozen=True)
class LogInfo:
    """What a logger file holds: its format ("aim", "motec", "csv"), path, metadata (the
    header's key / value lines, e.g. Venue, Vehicle, Racer or Driver, Date), laps (``LogLap``,
    in order) and how they were split ("lap channel 'Lap Number'", "beacon markers",
    "distance resets", or "" for a log of one lap)."""

    format: str
    path: str
    metadata: dict
    laps: tuple
    split_by: str

    @property
    def complete_laps(self) -> tuple:
        return tuple(lp for lp in self.laps if lp.complete)

    @property
    def fastest(self) -> LogLap | None:
        """The fastest complete lap (None when there is none)."""
        done = self.complete_laps
        return min(done, key=lambda lp: lp.time) if done else None

    def lap(self, number: int) -> LogLap:
        for lp in self.laps:
            if lp.number == number:
                return lp
        raise KeyError(number)

    def describe(self) -> str:
        """The laps on one line: '4 laps (split by beacon markers): out-lap 0 0:45.120, 1
        1:38.795, 2 1:38.295 (fastest), in-lap 3 0:30.000'."""
        fast = self.fastest
        items = [lp.label() + (" (fastest)" if lp is fast and len(self.laps) > 1 else "")
                 for lp in self.laps]
        how = f" (split by {self.split_by})" if self.split_by else ""
        word = "lap" if len(self.laps) == 1 else "laps"
        return f"{len(self.laps)} {word}{how}: " + ", ".join(items)


@dataclass
class _Log:
    """A parsed logger file before it is cut into laps (internal): the role columns over the
    whole log, in SI units, their file line numbers, and the header's information."""

    path: Path
    format: str
    metadata: dict
    beacons: list
    cols: dict
    rows: np.ndarray
    names: dict
    units: dict


@dataclass(frozen=True, eq=False)
class MeasuredLap:
    """A logged lap aligned by distance, in SI units (s [m] from 0, t [s] from 0, v [m/s],
    ax, ay [m/s^2] as logged, sign included (olap's laps have ay > 0 in left turns), throttle
    as a fraction), plus the lap's fuel [L] and/or energy [kWh] when known, and its GPS trace
    lat, lon [deg WGS84; NaN where there was no fix] when logged. A lap known only by its
    figures (``from_figures``) has no traces (s is None). A lap cut from a log of several
    has its ``lap_number`` and ``lap_kind`` ("lap", "out-lap", "in-lap", "short", "long"),
    and ``log`` describes the file and all its laps (``LogInfo``)."""

    s: np.ndarray | None
    v: np.ndarray | None
    t: np.ndarray | None
    ax: np.ndarray | None = None
    ay: np.ndarray | None = None
    throttle: np.ndarray | None = None
    fuel_litres: float | None = None
    energy_kwh: float | None = None
    name: str = "measured"
    source: str = ""
    figures: dict = field(default_factory=dict)
    columns: dict = field(default_factory=dict)  # role -> (column name, unit read)
    lat: np.ndarray | None = None
    lon: np.ndarray | None = None
    lap_number: int | None = None
    lap_kind: str = "lap"
    log: LogInfo | None = None
    method = "measured"
    track = None
    vehicle = None
    success = True

    @property
    def info(self):
        return {"line": "measured"}

    def describe_columns(self) -> str:
        """The columns recognised in the log and the units they were read in, one line."""
        if not self.columns:
            return "figures only (no trace)" if not self.has_trace else "arrays"
        return ", ".join(f"{role} = '{name}' [{unit or '-'}]"
                         for role, (name, unit) in self.columns.items())

    def describe_lap(self) -> str:
        """Which lap of which log this is, one line: 'lap 2 of aim_estoril.csv (AiM Race
        Studio CSV; 4 laps split by beacon markers; fastest of 2 complete)'."""
        if self.log is None:
            return f"{self.name}: {format_time(self.time)}"
        lg = self.log
        kind = "" if self.lap_kind == "lap" else f" ({self.lap_kind})"
        head = (f"lap {self.lap_number}{kind} of {Path(lg.path).name}" if self.lap_number
                is not None else Path(lg.path).name)
        parts = [FORMAT_NAMES.get(lg.format, lg.format)]
        if lg.split_by:
            parts.append(f"{len(lg.laps)} laps split by {lg.split_by}")
            fast = lg.fastest
            if fast is not None and fast.number == self.lap_number:
                parts.append(f"fastest of {len(lg.complete_laps)} complete")
        return f"{head}: {format_time(self.time)} ({'; '.join(parts)})"

    @property
    def complete(self) -> bool:
        """From line to line, of the log's usual lap distance."""
        return self.lap_kind == "lap"

    @property
    def has_gps(self) -> bool:
        return self.lat is not None and self.lon is not None

    # ------------------------------------------------------------------ summaries
    @property
    def has_trace(self) -> bool:
        return self.s is not None

    @property
    def time(self) -> float:
        """Lap time [s]."""
        if "time" in self.figures:
            return float(self.figures["time"])
        return float(self.t[-1] - self.t[0])

    @property
    def length(self) -> float:
        """Distance driven [m] (None for figures without a length)."""
        if "length" in self.figures or not self.has_trace:
            return self.figures.get("length")
        return float(self.s[-1] - self.s[0])

    distance = length

    @property
    def avg_speed(self) -> float:
        """Average speed [m/s]: length / time (or the stated figure)."""
        if "avg_speed" in self.figures:
            return float(self.figures["avg_speed"])
        if self.length is None:
            return None
        return self.length / self.time

    @property
    def distance_mean_speed(self) -> float:
        """Mean of the speed over distance [m/s] (the mean of distance-sampled speeds, as loggers
        and the paper's tables report it; >= length / time)."""
        if "avg_speed" in self.figures:
            return float(self.figures["avg_speed"])
        if not self.has_trace:
            return None
        return float(_trapezoid(self.v, self.s) / (self.s[-1] - self.s[0]))

    @property
    def top_speed(self) -> float:
        if "top_speed" in self.figures:
            return float(self.figures["top_speed"])
        return float(np.max(self.v)) if self.has_trace else None

    @property
    def min_speed(self) -> float:
        return float(np.min(self.v)) if self.has_trace else float("nan")

    def time_at(self, s):
        return np.interp(s, self.s, self.t)

    def __repr__(self):
        lap = "" if self.lap_number is None else f" lap {self.lap_number}"
        kind = "" if self.lap_kind == "lap" else f" ({self.lap_kind})"
        top = self.top_speed
        return (f"MeasuredLap({self.name!r}{lap}{kind}, {format_time(self.time)}"
                + ("" if top is None else f", top {top * 3.6:.1f} km/h")
                + (f", {len(self.s)} samples over {self.length:.0f} m" if self.has_trace else "")
                + (", GPS" if self.has_gps else "") + ")")

    def scaled(self, length: float) -> "MeasuredLap":
        """A copy whose distances are scaled to ``length`` [m] (times and speeds kept), to lay
        a lap driven on a different trajectory over a simulated one."""
        if not self.has_trace:
            return self
        return replace(self, s=self.s * (length / self.length))

    def gps_track(self, ds: float = 2.0, width=12.0, smoothing: float | None = None,
                  accel_noise: float | None = None, name: str | None = None,
                  allow_crossing: bool | None = None):
        """The track the driver took: ``olap.track.Track.from_gps`` on this lap's GPS trace
        (lat, lon and the sample times t), resampled at ``ds`` [m], ``width`` [m] wide (one
        number, or one per sample), with the GPS noise ``smoothing`` [m per axis] and
        ``accel_noise`` [m/s^2] (defaults: ``track.DEFAULT_GPS_NOISE`` = 1.5 m,
        ``track.DEFAULT_GPS_ACCEL_NOISE`` = 2 m/s^2). A lap from line to line closes on
        itself; an out- or in-lap does not and is an error. ProblemError without GPS."""
        from .errors import TrackError
        from .track import DEFAULT_GPS_ACCEL_NOISE, DEFAULT_GPS_NOISE, Track

        where = self.source or self.name
        if not self.has_trace or not self.has_gps:
            raise ProblemError(f"{where}: no GPS trace in this lap (looked for the columns "
                               f"{', '.join(COLUMN_NAMES['lat'][:3])} and "
                               f"{', '.join(COLUMN_NAMES['lon'][:3])}; map them with "
                               f"columns={{'lat': NAME, 'lon': NAME}})")
        if not self.complete:
            kind = {"out-lap": "an out-lap", "in-lap": "an in-lap"}.get(self.lap_kind,
                                                                     self.lap_kind)
            raise ProblemError(f"{where}: lap {self.lap_number} is {kind}, not a lap from line "
                               f"to line of the usual distance; a track needs a closed lap: "
                               f"choose a complete one ({self.log.describe()})")
        label = name or (f"{self.name} (GPS)")
        try:
            return Track.from_gps(self.lat, self.lon, self.t, width=width, ds=ds,
                                  smoothing=DEFAULT_GPS_NOISE if smoothing is None
                                  else smoothing,
                                  accel_noise=DEFAULT_GPS_ACCEL_NOISE if accel_noise is None
                                  else accel_noise,
                                  name=label, source=where, allow_crossing=allow_crossing)
        except TrackError as exc:
            msg = str(exc)
            raise ProblemError(msg if msg.startswith(where) else f"{where}: {msg}") from None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_figures(cls, time, avg_speed_kmh=None, top_speed_kmh=None, energy_kwh=None,
                     fuel_litres=None, length=None, name="real") -> "MeasuredLap":
        """A lap known only by its summary figures (lap time [s], average and top speed [km/h],
        energy [kWh] or fuel [L], length [m]), e.g. the paper's real lap: 98.295 s, 164.5 km/h,
        257 km/h, 19.22 kWh."""
        fig = {"time": float(time)}
        if avg_speed_kmh is not None:
            fig["avg_speed"] = float(avg_speed_kmh) / 3.6
        elif length is not None:
            fig["avg_speed"] = float(length) / float(time)
        if top_speed_kmh is not None:
            fig["top_speed"] = float(top_speed_kmh) / 3.6
        fig["length"] = None if length is None else float(length)
        return cls(s=None, v=None, t=None, fuel_litres=fuel_litres, energy_kwh=energy_kwh,
                   name=name, figures=fig)

    @classmethod
    def from_arrays(cls, speed, distance=None, time=None, ax=None, ay=None, throttle=None,
                    fuel_litres=None, energy_kwh=None, name="measured", units=None,
                    source="arrays", lat=None, lon=None) -> "MeasuredLap":
        """A lap from sample arrays (SI units unless ``units`` says otherwise, e.g.
        ``{"speed": "km/h"}``; lat, lon in degrees): speed and distance and/or time; see the
        module docstring."""
        units = {r: (units or {}).get(r, "m/s" if r == "speed" else
                                      "fraction" if r == "throttle" else DEFAULT_UNITS[r])
                 for r in ROLES}
        data = {"speed": speed, "distance": distance, "time": time, "ax": ax, "ay": ay,
                "throttle": throttle, "lat": lat, "lon": lon}
        cols = {}
        for role, arr in data.items():
            if arr is not None:
                factor = UNITS[role][_unit_key(role, units[role], source)]
                cols[role] = np.asarray(arr, float) * factor
        rows = np.arange(len(cols["speed"])) + 1
        return cls._build(cols, rows, {r: r for r in cols}, source, name, fuel_litres,
                          energy_kwh, row_word="sample")

    @classmethod
    def from_csv(cls, path, columns=None, units=None, name=None, fuel_litres=None,
                 energy_kwh=None, lap=None) -> "MeasuredLap":
        """Read a logged lap from a CSV: a plain one (comma, semicolon or tab separated; lines
        starting with '#' are comments), an AiM Race Studio or a MoTeC i2 CSV export (see the
        module docstring). ``columns`` maps roles (distance, time, speed, ax, ay, throttle,
        fuel, energy, lat, lon, lap) to header names; ``units`` maps roles to units (see
        ``UNITS``). ``lap``: which lap of a log of several: None (the log's only complete
        lap; an error listing the laps when there are several), "fastest" (the fastest
        complete lap) or a lap number (the out-lap is 0). ``fuel_litres`` / ``energy_kwh``
        give the lap's consumption when the file has no counter column. Errors name the
        file, the row and the column."""
        log = _read_log(path, columns, units)
        info, bounds = _split_log(log)
        k = _choose_lap(info, lap)
        return cls._lap_of(log, info, bounds, k, name, fuel_litres, energy_kwh)

    @classmethod
    def laps(cls, path, columns=None, units=None) -> tuple:
        """Every lap of a log, in order (out-lap, laps, in-lap), as MeasuredLaps; a file of one
        lap gives one. See ``from_csv``."""
        log = _read_log(path, columns, units)
        info, bounds = _split_log(log)
        return tuple(cls._lap_of(log, info, bounds, k, None, None, None)
                     for k in range(len(info.laps)))

    @classmethod
    def _lap_of(cls, log, info, bounds, k, name, fuel_litres, energy_kwh):
        where = str(log.path)
        if len(info.laps) == 1 and not info.split_by:
            cols, rows = log.cols, log.rows
            label, number = name or log.path.stem, None
        else:
            cols, rows = _lap_columns(log, *bounds[k])
            number = info.laps[k].number
            label = name or f"{log.path.stem} lap {number}"
        cols = {r: a for r, a in cols.items() if r != "lap"}
        m = cls._build(cols, rows, log.names, where, label, fuel_litres, energy_kwh,
                       units=log.units)
        return replace(m, lap_number=number, lap_kind=info.laps[k].kind, log=info)

    @classmethod
    def _build(cls, cols, rows, names, where, name, fuel_litres, energy_kwh, units=None,
               row_word="row"):
        def at(k, role):
            return f"{where}, {row_word} {rows[k]}, column '{names[role]}'"

        v = cols["speed"]
        n = len(v)
        for role, arr in cols.items():
            if len(arr) != n:
                raise ProblemError(f"{where}: {role} has {len(arr)} samples, speed has {n}")
        if n < 2:
            raise ProblemError(f"{where}: {n} sample(s); a lap needs at least 2")
        bad = np.nonzero(~np.isfinite(v) | (v < 0))[0]
        if len(bad):
            raise ProblemError(f"{at(bad[0], 'speed')}: speed {v[bad[0]]!r} must be a finite "
                               f"number >= 0")
        fast = np.nonzero(v > MAX_SPEED)[0]
        if len(fast):
            u = (units or {}).get("speed", "m/s")
            raise ProblemError(f"{at(fast[0], 'speed')}: speed {v[fast[0]] * 3.6:.0f} km/h "
                               f"(read in {u}) is not plausible; declare the unit, e.g. "
                               f"units={{'speed': 'km/h'}}")
        for role, limit in (("lat", 90.0), ("lon", 180.0)):
            if role in cols:
                arr = cols[role]
                bad = np.nonzero(np.isfinite(arr) & (np.abs(arr) > limit))[0]
                if len(bad):
                    raise ProblemError(f"{at(bad[0], role)}: {arr[bad[0]]:g} is not a WGS84 "
                                       f"{'latitude' if role == 'lat' else 'longitude'}; "
                                       f"allowed: [-{limit:g}, {limit:g}] deg")
        if "lat" in cols and "lon" in cols:  # (0, 0): a logger's "no fix"
            nofix = (cols["lat"] == 0.0) & (cols["lon"] == 0.0)
            if nofix.any():
                cols = dict(cols, lat=np.where(nofix, np.nan, cols["lat"]),
                            lon=np.where(nofix, np.nan, cols["lon"]))
        if "time" in cols:
            t = cols["time"]
            back = np.nonzero(np.diff(t) < 0)[0]
            if len(back):
                k = back[0] + 1
                raise ProblemError(f"{at(k, 'time')}: time goes back ({t[k - 1]:g} -> {t[k]:g} "
                                   f"s); a lap must be one run with increasing time")
        if "distance" in cols:
            s = cols["distance"]
            back = np.nonzero(np.diff(s) < -1e-6 * max(float(np.ptp(s)), 1.0))[0]
            if len(back):
                k = back[0] + 1
                raise ProblemError(f"{at(k, 'distance')}: distance goes back ({s[k - 1]:g} -> "
                                   f"{s[k]:g} m); a lap must be one run with increasing "
                                   f"distance")
        # keep the samples that move on: standing still or a logger repeating a sample adds
        # no distance (the time it takes is kept in the next sample's time stamp)
        axis = cols["distance"] if "distance" in cols else cols["time"]
        keep = np.zeros(n, bool)
        keep[0] = True
        last = axis[0]
        tlast = cols["time"][0] if "time" in cols else None
        for k in range(1, n):
            if axis[k] > last and (tlast is None or cols["time"][k] > tlast):
                keep[k] = True
                last = axis[k]
                if tlast is not None:
                    tlast = cols["time"][k]
        cols = {r: a[keep] for r, a in cols.items()}
        rows = rows[keep]
        v = cols["speed"]
        if len(v) < 2:
            raise ProblemError(f"{where}: the {'distance' if 'distance' in cols else 'time'} "
                               f"does not increase; a lap must cover some distance")
        if "distance" in cols:
            s = cols["distance"] - cols["distance"][0]
            if "time" in cols:
                t = cols["time"] - cols["time"][0]
            else:
                vm = v[:-1] + v[1:]
                stop = np.nonzero(vm <= 0)[0]
                if len(stop):
                    raise ProblemError(f"{at(stop[0] + 1, 'speed')}: the speed is 0 at both "
                                       f"ends of a distance step; the time cannot be "
                                       f"integrated without a time column")
                t = np.concatenate([[0.0], np.cumsum(2.0 * np.diff(s) / vm)])
        else:
            t = cols["time"] - cols["time"][0]
            s = np.concatenate([[0.0], np.cumsum(0.5 * (v[:-1] + v[1:]) * np.diff(t))])
            moved = np.concatenate([[True], np.diff(s) > 0])
            cols = {r: a[moved] for r, a in cols.items()}
            s, t, v = s[moved], t[moved], cols["speed"]
            if len(s) < 2:
                raise ProblemError(f"{where}: the speed is 0 throughout; no distance driven")

        def fill(role):
            arr = cols.get(role)
            if arr is None:
                return None
            ok = np.isfinite(arr)
            if not ok.any():
                return None
            return np.interp(s, s[ok], arr[ok]) if not ok.all() else arr

        def consumed(role):
            arr = fill(role)
            return None if arr is None else float(abs(arr[-1] - arr[0]))

        def gps(role):
            arr = cols.get(role)
            return None if arr is None or not np.isfinite(arr).any() else arr

        fuel = fuel_litres if fuel_litres is not None else consumed("fuel")
        energy = energy_kwh if energy_kwh is not None else consumed("energy")
        lat, lon = gps("lat"), gps("lon")
        if lat is None or lon is None:
            lat = lon = None
        return cls(s=s, v=v, t=t, ax=fill("ax"), ay=fill("ay"), throttle=fill("throttle"),
                   fuel_litres=fuel, energy_kwh=energy, name=name, source=where,
                   columns={r: (names.get(r, r), (units or {}).get(r)) for r in cols},
                   lat=lat, lon=lon)


# ---------------------------------------------------------------------- reading a log
def _read_text(path: Path) -> str:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ProblemError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise ProblemError(f"{path}: is a folder, not a CSV file") from None
    except OSError as exc:
        raise ProblemError(f"{path}: cannot read ({exc.strerror})") from None
    if b"\x00" in data:
        raise ProblemError(f"{path}: not a text CSV file (binary: a logger's own file, e.g. "
                           f"AiM .xrk/.drk or MoTeC .ld? export it as CSV from Race Studio or "
                           f"i2)")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:  # Race Studio writes the units row's degree sign in cp1252
        try:
            return data.decode("cp1252")
        except UnicodeDecodeError:
            raise ProblemError(f"{path}: not a text (UTF-8) CSV file") from None


def _metadata(rows, numbers, path, fmt):
    """Key / value lines of a logger header: {key: [values]} (MoTeC's lines hold two pairs,
    in columns 1-4 and 5-7); and the beacon marker times [s] (AiM lists them one per cell,
    MoTeC space separated in one; any separator is taken)."""
    meta, beacons = {}, []
    for row, lineno in zip(rows, numbers):
        cells = [c.strip() for c in row]
        pairs = [cells]
        if fmt == "motec" and len(cells) > 4:
            pairs = [cells[:4], cells[4:]]
        for pair in pairs:
            if not pair or not pair[0]:
                continue
            vals = [c for c in pair[1:] if c != ""]
            meta[pair[0]] = vals
            if pair[0].lower() == "beacon markers":
                for tok in re.split(r"[\s,;]+", " ".join(pair[1:]).strip()):
                    if not tok:
                        continue
                    if not _is_number(tok):
                        raise ProblemError(f"{path}, row {lineno}: Beacon Markers: {tok!r} is "
                                           f"not a time; allowed: times in s")
                    beacons.append(float(tok))
    return meta, sorted(beacons)


def _read_log(path, columns=None, units=None) -> _Log:
    """Parse a logger file into its role columns (SI units) over the whole log."""
    path = Path(path)
    text = _read_text(path)
    lines = [(k + 1, ln) for k, ln in enumerate(text.splitlines())
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ProblemError(f"{path}: empty file; expected a header row (e.g. "
                           f"'distance,speed') and data rows")
    head_line = lines[0][1]
    delim = max((",", ";", "\t"), key=head_line.count)
    decimal_comma = delim == ";"
    rows = list(csv.reader([ln for _, ln in lines], delimiter=delim))
    numbers = [n for n, _ in lines]
    first = [c.strip() for c in rows[0]]
    fmt, meta, beacons = "csv", {}, []
    unit_row = None
    if len(first) > 1 and first[0].lower() == "format" and "csv file" in first[1].lower():
        kind = first[1].lower()
        fmt = next((v for k, v in LOG_FORMATS.items() if k in kind), None)
        if fmt is None:
            raise ProblemError(f"{path}, row {numbers[0]}: unknown logger format "
                               f"{first[1]!r}; allowed: 'AiM CSV "
                               f"File' (Race Studio), 'MoTeC CSV File' (i2), or a plain CSV "
                               f"with a header row")
        data0 = next((k for k in range(1, len(rows))
                      if rows[k] and _is_number(rows[k][0], decimal_comma)), None)
        if data0 is None:
            raise ProblemError(f"{path}: no data rows (rows of numbers) below the "
                               f"{FORMAT_NAMES[fmt]} header")
        head = next((k for k in range(data0 - 1, 0, -1)
                     if rows[k] and rows[k][0].strip().lower() == "time"), None)
        if head is None:
            raise ProblemError(f"{path}, row {numbers[data0]}: no channel-name row (starting "
                               f"with \"Time\") above the data; a {FORMAT_NAMES[fmt]} export "
                               f"has one, then its units row")
        top = head
        while top > 1 and [c.strip() for c in rows[top - 1]] == [c.strip() for c in rows[head]]:
            top -= 1  # Race Studio 2 repeats the channel row
        meta, beacons = _metadata(rows[:top], numbers[:top], path, fmt)
        if head + 1 < data0:
            unit_row = head + 1
        header = [h.strip() for h in rows[head]]
        body, body_numbers = rows[data0:], numbers[data0:]
    else:
        header = first
        body, body_numbers = rows[1:], numbers[1:]
        # a units row: no number in it, numbers in the next
        if len(body) >= 2 and any(c.strip() for c in body[0]) and not any(
                _is_number(c, decimal_comma) for c in body[0] if c.strip()) and any(
                _is_number(c, decimal_comma) for c in body[1]):
            unit_row = 1
            body, body_numbers = body[1:], body_numbers[1:]
    units_cells = ([c.strip() for c in rows[unit_row]] if unit_row is not None else [])
    units_line = numbers[unit_row] if unit_row is not None else None
    if len(body) < 2:
        raise ProblemError(f"{path}: {len(body)} data row(s); a lap needs at least 2")
    bare = [_split_header(h) for h in header]
    # find the column of each role
    columns = dict(columns or {})
    units = dict(units or {})
    for role in list(columns) + list(units):
        if role not in ROLES:
            raise ProblemError(f"{path}: unknown column role '{role}'"
                               f"{did_you_mean(role, ROLES)}; allowed: {', '.join(ROLES)}")
    index = {}
    for role in ROLES:
        if role in columns:
            want = columns[role]
            hits = [i for i, h in enumerate(header)
                    if h == want or bare[i][0] == want or _norm(h) == _norm(want)
                    or _norm(bare[i][0]) == _norm(want)]
            if not hits:
                raise ProblemError(
                    f"{path}: no column '{want}' (for {role}){did_you_mean(want, header)}; "
                    f"the header has: {', '.join(header)}")
            index[role] = hits[0]
        else:
            for i, (b, _) in enumerate(bare):
                if i not in index.values() and _stems(b) & set(COLUMN_NAMES[role]):
                    index[role] = i
                    break
    if "speed" not in index:
        raise ProblemError(f"{path}: no speed column (looked for "
                           f"{', '.join(COLUMN_NAMES['speed'][:6])}, ...); the header has: "
                           f"{', '.join(header)}; map it with columns={{'speed': NAME}}")
    if "distance" not in index and "time" not in index:
        raise ProblemError(f"{path}: needs a distance or a time column besides speed "
                           f"(e.g. 'distance' in m or 'time' in s); the header has: "
                           f"{', '.join(header)}")
    # units: explicit, from the units row, from the header, from a name suffix, default
    unit_of = {}
    for role, i in index.items():
        if role == "lap":
            unit_of[role] = "#"
            continue
        where_col = f"{path}, column '{header[i]}'"
        row_unit = units_cells[i] if i < len(units_cells) else ""
        if role in units:
            unit = units[role]
        elif row_unit:
            unit = row_unit
            where_col = f"{path}, row {units_line} (units), column '{header[i]}'"
        elif bare[i][1]:
            unit = bare[i][1]
        else:
            parts = re.split(r"[_\s]+", bare[i][0].strip().lower())
            unit = _SUFFIX_UNITS.get(parts[-1]) if len(parts) > 1 else None
            if role == "speed" and len(parts) > 1 and parts[-1] == "ms":
                unit = "m/s"  # v_ms: metres per second, not milliseconds
            if unit is not None and unit.lower() not in [u.lower() for u in UNITS[role]]:
                unit = None
            unit = unit or DEFAULT_UNITS[role]
        unit_of[role] = _unit_key(role, unit, where_col)
    # parse
    cols = {}
    for role, i in index.items():
        vals = np.empty(len(body))
        for k, row in enumerate(body):
            cell = row[i].strip() if i < len(row) else ""
            if cell == "":
                if role in ("distance", "time", "speed"):
                    raise ProblemError(f"{path}, row {body_numbers[k]}, column '{header[i]}': "
                                       f"empty {role} value")
                vals[k] = np.nan
                continue
            try:
                vals[k] = float(cell.replace(",", ".") if decimal_comma else cell)
            except ValueError:
                raise ProblemError(f"{path}, row {body_numbers[k]}, column '{header[i]}': "
                                   f"{cell!r} is not a number") from None
            if not math.isfinite(vals[k]):
                raise ProblemError(f"{path}, row {body_numbers[k]}, column '{header[i]}': "
                                   f"{cell!r} is not a finite number")
        cols[role] = vals * UNITS[role][unit_of[role]]
    names = {role: header[i] for role, i in index.items()}
    return _Log(path=path, format=fmt, metadata=meta, beacons=beacons, cols=cols,
                rows=np.asarray(body_numbers), names=names, units=unit_of)


def read_log(path, columns=None, units=None) -> LogInfo:
    """The laps of a logger file without building them: its ``LogInfo`` (format, metadata,
    laps with their numbers, kinds and times, how they were split)."""
    return _split_log(_read_log(path, columns, units))[0]


def _split_log(log: _Log):
    """The laps of a log (module docstring, Laps): (LogInfo, [(start, end) per lap]). Also
    turns a resetting distance into one that runs on over the whole log."""
    cols, rows, where = log.cols, log.rows, str(log.path)
    lap_ch = cols.get("lap")
    if lap_ch is not None:
        ok = np.isfinite(lap_ch)
        if not ok.any() or np.ptp(lap_ch[ok]) == 0:
            lap_ch = None
    t = cols.get("time")
    s = cols.get("distance")
    resets = np.zeros(0, dtype=np.int64)
    if s is not None and len(s) > 1:
        prev, now = s[:-1], s[1:]
        resets = np.nonzero((now < prev) & (prev >= RESET_MIN_DISTANCE)
                            & (now <= RESET_FRACTION * prev))[0] + 1
    if t is None:
        if lap_ch is not None or len(resets) or log.beacons:
            what = ("a lap-number column" if lap_ch is not None else
                    "beacon markers" if log.beacons else
                    f"a distance reset at row {rows[resets[0]]}")
            raise ProblemError(f"{where}: the log has {what} but no time column: splitting a "
                               f"log into laps needs the sample times; allowed: a single lap, "
                               f"or a log with a time column")
        length = float(s[-1] - s[0])
        lap = LogLap(1, "lap", 0.0, float("nan"), length)
        return LogInfo(log.format, where, log.metadata, (lap,), ""), [(None, None)]
    back = np.nonzero(np.diff(t) < 0)[0]
    if len(back):
        k = back[0] + 1
        raise ProblemError(f"{where}, row {rows[k]}, column '{log.names['time']}': time goes "
                           f"back ({t[k - 1]:g} -> {t[k]:g} s); a log must be one run with "
                           f"increasing time")
    v = cols["speed"]
    step = np.concatenate([[0.0], 0.5 * (v[:-1] + v[1:]) * np.diff(t)])
    reset_time = {}
    if s is not None:
        if len(resets):  # run on across the resets: the distance of the step over each
            jump = np.zeros(len(s))
            jump[resets] = s[resets - 1] - s[resets] + step[resets]
            for k in resets:
                vm = 0.5 * (v[k - 1] + v[k])
                tc = t[k] - s[k] / vm if vm > 0 else 0.5 * (t[k - 1] + t[k])
                reset_time[int(k)] = float(min(max(tc, t[k - 1]), t[k]))
            s = s + np.cumsum(jump)
            log.cols = dict(cols, distance=s)
        dist = s
    else:
        dist = np.cumsum(step)
    t0, t1 = float(t[0]), float(t[-1])
    eps = 0.5 * float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    start_line = end_line = False
    split_by = ""
    if lap_ch is not None:
        filled = lap_ch.copy()
        for k in range(1, len(filled)):  # carry the last number over empty cells
            if not np.isfinite(filled[k]):
                filled[k] = filled[k - 1]
        if not np.isfinite(filled[0]):
            filled[0] = filled[np.isfinite(filled)][0]
        change = np.nonzero(np.round(filled[1:]) != np.round(filled[:-1]))[0] + 1
        beacons = np.asarray(log.beacons, float)
        cross = []
        for k in change:
            lo, hi = t[k - 1], t[k]
            near = beacons[(beacons >= lo - 1e-6) & (beacons <= hi + 1e-6)]
            if len(near):
                cross.append(float(near[0]))
            elif int(k) in reset_time:
                cross.append(reset_time[int(k)])
            else:
                cross.append(0.5 * (lo + hi))
        split_by = f"lap channel '{log.names['lap']}'"
    elif log.beacons:
        b = np.asarray(log.beacons, float)
        cross = [float(x) for x in b if t0 + eps < x < t1 - eps]
        start_line = bool(np.any(np.abs(b - t0) <= eps))
        end_line = bool(np.any(np.abs(b - t1) <= eps)) and log.format != "aim"
        split_by = "beacon markers" if cross else ""
    elif len(resets):
        cross = [reset_time[int(k)] for k in resets]
        raw0 = float(cols["distance"][0])
        start_line = raw0 <= max(1.0, v[0] * 2 * eps)
        split_by = "distance resets"
    else:
        cross = []
    if not cross:  # one lap: the whole log, as it is
        lap = LogLap(1, "lap", t0, t1, float(dist[-1] - dist[0]))
        return LogInfo(log.format, where, log.metadata, (lap,), ""), [(t0, t1)]
    edges = [t0] + cross + [t1]
    kinds = ["lap"] * (len(edges) - 1)
    if not start_line:
        kinds[0] = "out-lap"
    if not end_line:
        kinds[-1] = "in-lap"
    d_at = np.interp(edges, t, dist)
    dists = np.diff(d_at)
    full = [k for k, kind in enumerate(kinds) if kind == "lap"]
    if len(full) >= 2:  # the usual distance: the one most laps share (ties: the longer)
        d = dists[full]
        share = [(int(np.sum(np.abs(d / di - 1.0) <= LAP_LENGTH_TOLERANCE)), di) for di in d]
        usual = max(share)[1]
        ref = float(np.median(d[np.abs(d / usual - 1.0) <= LAP_LENGTH_TOLERANCE]))
        for k in full:
            if abs(dists[k] / ref - 1.0) > LAP_LENGTH_TOLERANCE:
                kinds[k] = "short" if dists[k] < ref else "long"
    first = 0 if kinds[0] == "out-lap" else 1
    laps = tuple(LogLap(first + k, kinds[k], float(edges[k]), float(edges[k + 1]),
                        float(dists[k])) for k in range(len(kinds)))
    return (LogInfo(log.format, where, log.metadata, laps, split_by),
            [(edges[k], edges[k + 1]) for k in range(len(kinds))])


def _lap_columns(log: _Log, start: float, end: float):
    """The columns of the samples from start to end [s], with samples interpolated at both
    ends (the line crossings), and their row numbers."""
    t = log.cols["time"]
    inside = np.nonzero((t > start + 1e-9) & (t < end - 1e-9))[0]
    ends = [float(start), float(end)]
    out = {}
    for role, arr in log.cols.items():
        edge = np.interp(ends, t, arr)
        out[role] = np.concatenate([[edge[0]], arr[inside], [edge[1]]])
    out["time"] = np.concatenate([[ends[0]], t[inside], [ends[1]]])
    ra = log.rows[min(int(np.searchsorted(t, start)), len(t) - 1)]
    rb = log.rows[min(int(np.searchsorted(t, end)), len(t) - 1)]
    return out, np.concatenate([[ra], log.rows[inside], [rb]])


def _choose_lap(info: LogInfo, lap) -> int:
    """The index of the lap ``from_csv(lap=...)`` asks for (module docstring)."""
    laps = info.laps
    if lap is None:
        if len(laps) == 1:
            return 0
        done = [k for k, lp in enumerate(laps) if lp.complete]
        if len(done) == 1:
            return done[0]
        what = "no complete lap" if not done else f"{len(done)} complete laps"
        raise ProblemError(f"{info.path}: {what} in the log ({info.describe()}); choose one: "
                           f"lap='fastest' or lap=N (olap: --lap fastest|N)")
    if isinstance(lap, str) and lap.strip().lower() == "fastest":
        fast = info.fastest
        if fast is None:
            raise ProblemError(f"{info.path}: no complete lap to be the fastest "
                               f"({info.describe()}); choose one by number: lap=N")
        return laps.index(fast)
    if isinstance(lap, (int, np.integer)) and not isinstance(lap, bool):
        for k, lp in enumerate(laps):
            if lp.number == lap:
                return k
        raise ProblemError(f"{info.path}: no lap {lap} in the log ({info.describe()}); "
                           f"allowed: {', '.join(str(lp.number) for lp in laps)} or "
                           f"'fastest'")
    raise ProblemError(f"{info.path}: lap = {lap!r}: allowed: None (the only complete lap), "
                       f"'fastest', or a lap number "
                       f"({', '.join(str(lp.number) for lp in laps)})")


# ---------------------------------------------------------------------- comparison
@dataclass(frozen=True)
class Row:
    """One line of a comparison table: the real and simulated values and the error in %."""

    name: str
    real: float | None
    sim: float | None
    unit: str
    fmt: str

    @property
    def error_pct(self) -> float | None:
        if self.real is None or self.sim is None or not self.real:
            return None
        return 100.0 * (self.sim - self.real) / self.real

    def text(self, value):
        if value is None:
            return "-"
        if self.fmt == "time":
            return format_time(value)
        return format(value, self.fmt)


@dataclass(frozen=True)
class Comparison:
    """A simulated lap against a measured one (``compare``), seed paper Tables 1-2.

    Speeds in km/h, times in s, energies in kWh, lengths in m. ``rms_speed_error`` [km/h] is
    the RMS of (sim - measured) speed over distance, at the measured samples' aligned places
    (``compare(alignment=...)``), else after scaling the measured distance to the simulated
    length (None without a measured trace); ``alignment``: the one used, or None."""

    sim_label: str
    real_label: str
    lap_time: Row
    predicted_time: Row
    avg_speed: Row
    top_speed: Row
    energy: Row | None
    rms_speed_error: float | None
    max_speed_error: float | None
    sim_length: float
    real_length: float | None
    avg_speed_kind: str
    alignment: object = None

    @property
    def rows(self):
        return [r for r in (self.lap_time, self.predicted_time, self.avg_speed, self.top_speed,
                            self.energy) if r is not None]

    @property
    def errors(self) -> dict:
        """{'lap_time': %, 'predicted_time': %, 'avg_speed': %, 'top_speed': %, 'energy': %}."""
        keys = ("lap_time", "predicted_time", "avg_speed", "top_speed", "energy")
        return {k: getattr(self, k).error_pct for k in keys if getattr(self, k) is not None}

    def as_dict(self) -> dict:
        out = {}
        for key in ("lap_time", "predicted_time", "avg_speed", "top_speed", "energy"):
            r = getattr(self, key)
            if r is not None:
                out[key] = {"real": r.real, "sim": r.sim, "unit": r.unit,
                            "error_pct": r.error_pct}
        out["rms_speed_error_kmh"] = self.rms_speed_error
        out["max_speed_error_kmh"] = self.max_speed_error
        out["sim_length_m"] = self.sim_length
        out["real_length_m"] = self.real_length
        if self.alignment is not None:
            out["alignment"] = self.alignment.as_dict()
        return out

    def to_text(self) -> str:
        """The comparison as a text table in the layout of the paper's Tables 1 and 2."""
        return table([self])

    def __str__(self):
        return self.to_text()


def table(comparisons) -> str:
    """Several comparisons against the same real lap as one text table: the real column, then
    each simulation with its error column (paper Tables 1-2 side by side)."""
    comps = list(comparisons)
    if not comps:
        return ""
    base = comps[0]
    head = ["", base.real_label]
    for c in comps:
        head += [c.sim_label, "Error (%)"]
    names = {"lap_time": "Lap time (min:sec)", "predicted_time": "Pred real trajec time ¹",
             "avg_speed": "Mean speed over distance (km/h) ²" if base.avg_speed_kind == "distance"
             else "Avg speed (km/h)",
             "top_speed": "Top speed (km/h)", "energy": "Energy cons (kWh)"}
    # the predicted real-trajectory time only says something when the lengths differ
    longer = [c for c in comps if c.predicted_time.sim is not None
              and abs(c.sim_length - c.real_length) > 0.5]
    lines = []
    for key, label in names.items():
        rows = [getattr(c, key) for c in comps]
        if all(r is None for r in rows) or (key == "predicted_time" and not longer):
            continue
        ref = next(r for r in rows if r is not None)
        line = [label, ref.text(ref.real) if key != "predicted_time" else "-"]
        for r in rows:
            if r is None:
                line += ["-", "-"]
            else:
                err = r.error_pct
                line += [r.text(r.sim), "-" if err is None else f"{err:.2f}"]
        lines.append(line)
    if any(c.rms_speed_error is not None for c in comps):
        line = ["RMS speed error (km/h)", "-"]
        for c in comps:
            line += ["-" if c.rms_speed_error is None else f"{c.rms_speed_error:.1f}", ""]
        lines.append(line)
    widths = [max(len(str(row[k])) for row in [head] + lines) for k in range(len(head))]
    out = ["  ".join(str(x).ljust(w) if k == 0 else str(x).rjust(w)
                     for k, (x, w) in enumerate(zip(row, widths))).rstrip()
           for row in [head] + lines]
    out.insert(1, "-" * max(len(x) for x in out))
    if longer:
        notes = "; ".join(f"{c.sim_label}: {c.sim_length:.0f} m simulated vs "
                          f"{c.real_length:.0f} m driven" for c in longer)
        foot = ("¹ Prediction for the real trajectory: the simulated lap time minus the time "
                "to travel the extra simulated distance at the simulation's average speed "
                f"({notes}).")
        out += textwrap.wrap(foot, 92, subsequent_indent="  ")
    if base.avg_speed_kind == "distance":
        out.append("² Mean of the speed over distance, as in the paper's tables; olap's "
                   "average speed is length / lap time.")
    return "\n".join(out)


def _summary(lap, vehicle, avg_speed, fuel_energy_density):
    """(time, length, avg, top, energy_kwh, s, v) of a simulated Lap or a MeasuredLap."""
    if isinstance(lap, MeasuredLap):
        e = lap.energy_kwh
        if e is None and lap.fuel_litres is not None:
            e = lap.fuel_litres * fuel_energy_density
        avg = lap.distance_mean_speed if avg_speed == "distance" else lap.avg_speed
        return lap.time, lap.length, avg, lap.top_speed, e, lap.s, lap.v
    from .lap.energy import energy

    veh = vehicle or lap.vehicle
    e = energy(lap, veh).store_kwh if veh is not None else None
    if avg_speed == "distance":
        avg = float(_trapezoid(lap.v, lap.s) / lap.length)
    else:
        avg = lap.avg_speed
    return lap.time, lap.distance, avg, lap.top_speed, e, np.asarray(lap.s), np.asarray(lap.v)


def compare(sim_lap, measured, vehicle=None, avg_speed="time", sim_label=None,
            real_label=None, fuel_energy_density=None, alignment=None) -> Comparison:
    """Compare a simulated lap (a ``Lap``, or a ``MeasuredLap.from_figures`` of another
    simulator's published result) with a measured one; see :class:`Comparison`.

    vehicle: for the simulated lap's energy (default the lap's own; its fuel or battery energy,
    ``Energy.store_kwh``, like the paper's 19.51 / 22.98 kWh). avg_speed: "time" (length /
    time) or "distance" (mean of the speed over distance, as the paper's tables). A measured
    fuel figure is turned into kWh with ``fuel_energy_density`` [kWh/L] (default: the vehicle's
    ``powertrain.fuel_energy_density``, else the paper's 9.6111). ``alignment``: an
    ``olap.alignment.Alignment`` of the measured trace to ``sim_lap`` (``olap.alignment.align``:
    the log's start offset, direction and distance scale): the speed difference is taken at
    each measured sample's aligned place; without it, the measured distance is scaled to the
    simulated length from the same start.
    """
    if avg_speed not in ("time", "distance"):
        raise ValueError(f"avg_speed = {avg_speed!r}: allowed: 'time', 'distance'")
    veh = vehicle or getattr(sim_lap, "vehicle", None)
    if fuel_energy_density is None:
        fuel_energy_density = getattr(getattr(veh, "powertrain", None), "fuel_energy_density",
                                      PAPER_FUEL_ENERGY_DENSITY)
    ts, ls, avs, tops, es, ss, vs = _summary(sim_lap, veh, avg_speed, fuel_energy_density)
    tr, lr, avr, topr, er, sr, vr = _summary(measured, veh, avg_speed, fuel_energy_density)
    if ls is not None and lr is not None and avs:
        pred = ts - (ls - lr) / avs
    else:
        pred = None
    rms = mx = None
    if alignment is not None and sr is not None and ss is not None:
        from .alignment import path_distance

        path = path_distance(sim_lap)
        diff = np.interp(alignment.positions(measured, float(path[-1])), path, vs) - vr
        w = np.gradient(sr)
        rms = float(np.sqrt(np.sum(w * diff * diff) / np.sum(w))) * 3.6
        mx = float(np.max(np.abs(diff))) * 3.6
    elif ss is not None and sr is not None:
        sm = sr * (ss[-1] / sr[-1])
        diff = vs - np.interp(ss, sm, vr)
        # mean over distance (node spacing may vary on a measured grid)
        w = np.gradient(ss)
        rms = float(np.sqrt(np.sum(w * diff * diff) / np.sum(w))) * 3.6
        mx = float(np.max(np.abs(diff))) * 3.6
    def kmh(x):
        return None if x is None else x * 3.6

    return Comparison(
        sim_label=sim_label or _label(sim_lap),
        real_label=real_label or getattr(measured, "name", "real") or "real",
        lap_time=Row("lap_time", tr, ts, "s", "time"),
        predicted_time=Row("predicted_time", tr, pred, "s", "time"),
        avg_speed=Row("avg_speed", kmh(avr), kmh(avs), "km/h", ".1f"),
        top_speed=Row("top_speed", kmh(topr), kmh(tops), "km/h", ".1f"),
        energy=None if er is None else Row("energy", er, es, "kWh", ".2f"),
        rms_speed_error=rms, max_speed_error=mx, sim_length=ls, real_length=lr,
        avg_speed_kind=avg_speed, alignment=alignment)


def _label(lap):
    """A comparison's name of a lap: a measured lap's name, a simulated lap's ``Lap.label``."""
    if isinstance(lap, MeasuredLap):
        return lap.name
    return f"olap {lap.label}"


__all__ = ["MeasuredLap", "LogInfo", "LogLap", "read_log", "Comparison", "Row", "compare",
           "table", "COLUMN_NAMES", "UNITS", "DEFAULT_UNITS"]
