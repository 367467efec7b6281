"""Measured (logged) laps and their comparison with a simulated one, seed paper Tables 1-2.

``MeasuredLap.from_csv`` reads a data-logger export: a header row, then one row per sample, with
distance and/or time, speed, and optionally longitudinal / lateral acceleration, throttle, and a
fuel or energy counter. Columns are found by name (``COLUMN_NAMES`` lists the names recognised for
each role, case-insensitive, ignoring spaces, dashes and dots) or mapped explicitly with
``columns={"speed": "GPS Speed", ...}``. Units come from ``units={"speed": "mph", ...}``, else from
the header itself ("Speed [km/h]", "speed (mph)", "v_kmh", "t_ms"), else the defaults in
``DEFAULT_UNITS`` (speed in km/h, as loggers show it). The samples are aligned by distance: with
distance and speed the time is integrated at constant acceleration per interval (as olap's own
laps are); with time and speed only, the distance is integrated (trapezoidal rule). Any problem in
a file raises :class:`olap.errors.ProblemError` naming the file, the row and the column.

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

ROLES = ("distance", "time", "speed", "ax", "ay", "throttle", "fuel", "energy")

# names recognised for each role, after normalisation (lower case, no spaces/_/-/.)
COLUMN_NAMES = {
    "distance": ("distance", "dist", "s", "lapdist", "lapdistance", "distancem", "sm",
                 "distancekm", "odometer"),
    "time": ("time", "t", "ts", "times", "timems", "elapsed", "elapsedtime", "laptime",
             "sessiontime"),
    "speed": ("speed", "v", "vel", "velocity", "vcar", "vmps", "vkmh", "speedkmh", "speedmps",
              "speedmph", "gpsspeed", "groundspeed", "vehiclespeed", "carspeed"),
    "ax": ("ax", "axmps2", "longacc", "longaccel", "accellong", "longitudinalacc",
           "longitudinalacceleration", "glong", "gx", "inlineacc"),
    "ay": ("ay", "aymps2", "latacc", "lataccel", "accellat", "lateralacc",
           "lateralacceleration", "glat", "gy"),
    "throttle": ("throttle", "tps", "throttlepos", "throttleposition", "pedal", "aps",
                 "throttlepedal"),
    "fuel": ("fuel", "fuelused", "fuell", "fuellitres", "fuelliters", "fuelusedl", "fuellevel"),
    "energy": ("energy", "energykwh", "energyused", "batteryenergy", "energywh"),
}

# unit name -> factor to SI (m, s, m/s, m/s^2, fraction, L, kWh)
UNITS = {
    "distance": {"m": 1.0, "km": 1000.0, "mi": 1609.344},
    "time": {"s": 1.0, "ms": 1e-3, "min": 60.0},
    "speed": {"km/h": 1 / 3.6, "kph": 1 / 3.6, "kmh": 1 / 3.6, "m/s": 1.0, "mps": 1.0,
              "mph": 0.44704},
    "ax": {"m/s^2": 1.0, "m/s2": 1.0, "mps2": 1.0, "g": G},
    "ay": {"m/s^2": 1.0, "m/s2": 1.0, "mps2": 1.0, "g": G},
    "throttle": {"%": 0.01, "percent": 0.01, "fraction": 1.0, "1": 1.0},
    "fuel": {"l": 1.0, "litre": 1.0, "liter": 1.0, "ml": 1e-3},
    "energy": {"kwh": 1.0, "wh": 1e-3, "mj": 1 / 3.6, "j": 1 / 3.6e6},
}
DEFAULT_UNITS = {"distance": "m", "time": "s", "speed": "km/h", "ax": "m/s^2", "ay": "m/s^2",
                 "throttle": "%", "fuel": "L", "energy": "kWh"}
# unit suffixes in column names: v_kmh, t_ms, s_m, ax_mps2 ...
_SUFFIX_UNITS = {"kmh": "km/h", "kph": "km/h", "mps": "m/s", "mph": "mph", "ms": "ms",
                 "s": "s", "m": "m", "km": "km", "mps2": "m/s^2", "g": "g", "pct": "%",
                 "l": "L", "kwh": "kWh", "wh": "Wh"}
_trapezoid = getattr(np, "trapezoid", None) or np.trapz  # numpy < 2 has only trapz
MAX_SPEED = 150.0  # m/s (540 km/h): a faster sample means the speed unit is wrong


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


@dataclass(frozen=True, eq=False)
class MeasuredLap:
    """A logged lap aligned by distance, in SI units (s [m] from 0, t [s] from 0, v [m/s],
    ax, ay [m/s^2], throttle as a fraction), plus the lap's fuel [L] and/or energy [kWh] when
    known. A lap known only by its figures (``from_figures``) has no traces (s is None)."""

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
        return (f"MeasuredLap({self.name!r}, {format_time(self.time)}, top "
                f"{self.top_speed * 3.6:.1f} km/h"
                + (f", {len(self.s)} samples over {self.length:.0f} m" if self.has_trace else "")
                + ")")

    def scaled(self, length: float) -> "MeasuredLap":
        """A copy whose distances are scaled to ``length`` [m] (times and speeds kept), to lay
        a lap driven on a different trajectory over a simulated one."""
        if not self.has_trace:
            return self
        return replace(self, s=self.s * (length / self.length))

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
                    source="arrays") -> "MeasuredLap":
        """A lap from sample arrays (SI units unless ``units`` says otherwise, e.g.
        ``{"speed": "km/h"}``): speed and distance and/or time; see the module docstring."""
        units = {r: (units or {}).get(r, "m/s" if r == "speed" else
                                      "fraction" if r == "throttle" else DEFAULT_UNITS[r])
                 for r in ROLES}
        data = {"speed": speed, "distance": distance, "time": time, "ax": ax, "ay": ay,
                "throttle": throttle}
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
                 energy_kwh=None) -> "MeasuredLap":
        """Read a logged lap from a CSV (comma, semicolon or tab separated; lines starting with
        '#' are comments). ``columns`` maps roles (distance, time, speed, ax, ay, throttle,
        fuel, energy) to header names; ``units`` maps roles to units (see ``UNITS``).
        ``fuel_litres`` / ``energy_kwh`` give the lap's consumption when the file has no
        counter column. Errors name the file, the row and the column."""
        path = Path(path)
        where = str(path)
        try:
            text = path.read_text(encoding="utf-8-sig")
        except FileNotFoundError:
            raise ProblemError(f"{path}: file not found") from None
        except UnicodeDecodeError:
            raise ProblemError(f"{path}: not a text (UTF-8) CSV file") from None
        except OSError as exc:
            raise ProblemError(f"{path}: cannot read ({exc.strerror})") from None
        lines = [(k + 1, ln) for k, ln in enumerate(text.splitlines())
                 if ln.strip() and not ln.lstrip().startswith("#")]
        if not lines:
            raise ProblemError(f"{path}: empty file; expected a header row (e.g. "
                               f"'distance,speed') and data rows")
        head_line = lines[0][1]
        delim = max((",", ";", "\t"), key=head_line.count)
        reader = csv.reader([ln for _, ln in lines], delimiter=delim)
        rows = list(reader)
        header = [h.strip() for h in rows[0]]
        body, numbers = rows[1:], [n for n, _ in lines[1:]]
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
        # units: explicit, from the header, from a name suffix, default
        unit_of = {}
        for role, i in index.items():
            where_col = f"{path}, column '{header[i]}'"
            if role in units:
                unit = units[role]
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
                        raise ProblemError(f"{path}, row {numbers[k]}, column '{header[i]}': "
                                           f"empty {role} value")
                    vals[k] = np.nan
                    continue
                try:
                    vals[k] = float(cell.replace(",", ".") if delim == ";" else cell)
                except ValueError:
                    raise ProblemError(f"{path}, row {numbers[k]}, column '{header[i]}': "
                                       f"{cell!r} is not a number") from None
                if not math.isfinite(vals[k]):
                    raise ProblemError(f"{path}, row {numbers[k]}, column '{header[i]}': "
                                       f"{cell!r} is not a finite number")
            cols[role] = vals * UNITS[role][unit_of[role]]
        names = {role: header[i] for role, i in index.items()}
        return cls._build(cols, np.asarray(numbers), names, where, name or path.stem,
                          fuel_litres, energy_kwh, units=unit_of)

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

        fuel = fuel_litres if fuel_litres is not None else consumed("fuel")
        energy = energy_kwh if energy_kwh is not None else consumed("energy")
        return cls(s=s, v=v, t=t, ax=fill("ax"), ay=fill("ay"), throttle=fill("throttle"),
                   fuel_litres=fuel, energy_kwh=energy, name=name, source=where,
                   columns={r: (names.get(r, r), (units or {}).get(r)) for r in cols})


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
    the RMS of (sim - measured) speed over distance, after scaling the measured distance to the
    simulated length (None without a measured trace)."""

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
    from .energy import energy

    veh = vehicle or lap.vehicle
    e = energy(lap, veh).store_kwh if veh is not None else None
    if avg_speed == "distance":
        avg = float(_trapezoid(lap.v, lap.s) / lap.length)
    else:
        avg = lap.avg_speed
    return lap.time, lap.distance, avg, lap.top_speed, e, np.asarray(lap.s), np.asarray(lap.v)


def compare(sim_lap, measured, vehicle=None, avg_speed="time", sim_label=None,
            real_label=None, fuel_energy_density=None) -> Comparison:
    """Compare a simulated lap (a ``Lap``, or a ``MeasuredLap.from_figures`` of another
    simulator's published result) with a measured one; see :class:`Comparison`.

    vehicle: for the simulated lap's energy (default the lap's own; its fuel or battery energy,
    ``Energy.store_kwh``, like the paper's 19.51 / 22.98 kWh). avg_speed: "time" (length /
    time) or "distance" (mean of the speed over distance, as the paper's tables). A measured
    fuel figure is turned into kWh with ``fuel_energy_density`` [kWh/L] (default: the vehicle's
    ``powertrain.fuel_energy_density``, else the paper's 9.6111).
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
    if ss is not None and sr is not None:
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
        avg_speed_kind=avg_speed)


def _label(lap):
    if isinstance(lap, MeasuredLap):
        return lap.name
    name = lap.method.upper()
    if lap.method == "ocp":
        name += f" {lap.info.get('line', 'fixed')}"
    return f"olap {name}"


__all__ = ["MeasuredLap", "Comparison", "Row", "compare", "table", "COLUMN_NAMES", "UNITS",
           "DEFAULT_UNITS"]
