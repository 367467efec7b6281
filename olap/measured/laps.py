"""Measured laps (see ``olap.measured``): a log cut into its laps at the line crossings
(``read_log``: ``LogInfo``, ``LogLap``), and one lap of it aligned by distance in SI units
(``MeasuredLap``), or a lap known by its figures only."""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import ProblemError
from ..lap import format_time
from .loggers import (COLUMN_NAMES, DEFAULT_UNITS, FORMAT_NAMES, ROLES, UNITS, ParsedLog,
                      parse_log, unit_key)


trapezoid = getattr(np, "trapezoid", None) or np.trapz  # numpy < 2 has only trapz
MAX_SPEED = 150.0  # m/s (540 km/h): a faster sample means the speed unit is wrong


LAP_LENGTH_TOLERANCE = 0.05  # a lap this much longer or shorter than the median is flagged
RESET_FRACTION = 0.05  # a distance that drops to this fraction of its value has reset...
RESET_MIN_DISTANCE = 100.0  # m ... from at least this far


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


@dataclass(frozen=True, eq=False)
class MeasuredLap:
    """A logged lap aligned by distance, in SI units (s [m] from 0, t [s] from 0, v [m/s],
    ax, ay [m/s^2] as logged, sign included (olap's laps have ay > 0 in left turns), throttle
    as a fraction), plus the lap's fuel [L] and/or energy [kWh] when known, and its GPS trace
    lat, lon [deg WGS84; NaN where there was no fix] when logged. A lap known only by its
    figures (``from_figures``) has no traces (s is None). A lap cut from a log of several
    has its ``lap_number`` and ``lap_kind`` ("lap", "out-lap", "in-lap", "short", "long"),
    and ``log`` describes the file and all its laps (``LogInfo``). ``channels``: the other
    channels of a DataFrame or a FastF1 lap (name -> values on the samples, as logged)."""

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
    channels: dict = field(default_factory=dict)  # other logged channels on the samples
    #                          (a DataFrame's other columns; FastF1: gear, rpm, brake, drs, x_m..)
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
        return float(trapezoid(self.v, self.s) / (self.s[-1] - self.s[0]))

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
        ``track.DEFAULT_GPS_ACCEL_NOISE`` = 1.5 m/s^2). A lap from line to line closes on
        itself; an out- or in-lap does not and is an error. ProblemError without GPS."""
        from ..errors import TrackError
        from ..track import DEFAULT_GPS_ACCEL_NOISE, DEFAULT_GPS_NOISE, Track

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
                factor = UNITS[role][unit_key(role, units[role], source)]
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
        log = parse_log(path, columns, units)
        info, bounds = _split_log(log)
        k = _choose_lap(info, lap)
        return cls._lap_of(log, info, bounds, k, name, fuel_litres, energy_kwh)

    @classmethod
    def from_dataframe(cls, df, distance=None, speed=None, time=None, units=None, columns=None,
                       lap=None, name=None, fuel_litres=None,
                       energy_kwh=None) -> "MeasuredLap":
        """A logged lap from a pandas DataFrame a user has loaded (any logger's export), read
        as ``from_csv`` reads a file (``olap.measured.frames.frame_log``): the same
        validation, lap splitting (``lap``) and alignment by distance. distance, speed, time:
        the names of those columns (default: found by name, as in a file; ``columns`` maps
        the other roles); units: role -> unit (default: from the column name, else
        ``DEFAULT_UNITS``: speed in km/h); a timedelta or timestamp time column is in
        seconds. The frame's other columns of numbers are the lap's ``channels``."""
        from .frames import frame_log

        given = {"distance": distance, "speed": speed, "time": time}
        columns = {**dict(columns or {}), **{r: c for r, c in given.items() if c is not None}}
        log, extra = frame_log(df, columns, units, name)
        return cls._from_log(log, extra, lap, name, fuel_litres, energy_kwh)

    @classmethod
    def from_fastf1(cls, lap, name=None, fuel_litres=None, energy_kwh=None,
                    distance: bool = False) -> "MeasuredLap":
        """A lap of FastF1 (a ``fastf1.core.Lap``: one row of ``session.laps``, its telemetry
        by ``get_telemetry()``; or a ``fastf1.core.Telemetry``): Speed [km/h], Time (a
        timedelta), the distance integrated from them (FastF1's Distance with ``distance=True``:
        it runs half a sample ahead, see ``olap.measured.fastf1``), Throttle [0-100 %, 104 "no data": missing]
        and the channels gear, rpm, brake (0 / 1), drs, x_m, y_m, z_m (X, Y, Z from 1/10 m);
        see ``olap.measured.fastf1``. Its track: ``Track.from_fastf1(lap)``."""
        from .fastf1 import fastf1_log

        log, extra, label = fastf1_log(lap, name, distance)
        return cls._from_log(log, extra, None, label, fuel_litres, energy_kwh)

    @classmethod
    def _from_log(cls, log, extra, lap, name, fuel_litres, energy_kwh):
        from .frames import lap_channels

        info, bounds = _split_log(log)
        k = _choose_lap(info, lap)
        m = cls._lap_of(log, info, bounds, k, name, fuel_litres, energy_kwh)
        return replace(m, channels=lap_channels(extra, log, bounds[k][0], m.t, m.s))

    def to_dataframe(self):
        """The lap's samples as a pandas DataFrame (``olap.measured.frames.measured_frame``):
        s_m, t_s, v_mps, v_kmh, the accelerations, throttle, lat / lon and the channels it
        has; what it is in ``attrs``."""
        from .frames import measured_frame

        return measured_frame(self)

    @classmethod
    def laps(cls, path, columns=None, units=None) -> tuple:
        """Every lap of a log, in order (out-lap, laps, in-lap), as MeasuredLaps; a file of one
        lap gives one. See ``from_csv``."""
        log = parse_log(path, columns, units)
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


def read_log(path, columns=None, units=None) -> LogInfo:
    """The laps of a logger file without building them: its ``LogInfo`` (format, metadata,
    laps with their numbers, kinds and times, how they were split)."""
    return _split_log(parse_log(path, columns, units))[0]


def _split_log(log: ParsedLog):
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


def _lap_columns(log: ParsedLog, start: float, end: float):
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
