"""Reading a data-logger export (see ``olap.measured``): a plain CSV, an AiM Race Studio or a
MoTeC i2 CSV export, into the columns of its roles (distance, time, speed, ...) in SI units over
the whole log (``parse_log``), the columns found by name (``COLUMN_NAMES``) and their units
(``UNITS``) from the units row, the header or the defaults."""
from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ProblemError, did_you_mean
from ..vehicle import G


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


LOG_FORMATS = {"aim csv file": "aim", "motec csv file": "motec"}  # first line's "Format"
FORMAT_NAMES = {"aim": "AiM Race Studio CSV", "motec": "MoTeC i2 CSV", "csv": "CSV",
                "arrays": "arrays", "dataframe": "DataFrame", "fastf1": "FastF1 telemetry"}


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


def split_header(h: str):
    """'Speed [km/h]' -> ('speed', 'km/h'); 'v_kmh' -> ('v_kmh', None)."""
    m = re.match(r"^\s*(.*?)\s*[\[(]\s*([^\])]*)\s*[\])]\s*$", h)
    if m:
        return m.group(1), m.group(2)
    return h.strip(), None


def unit_key(role, unit, where):
    """The key of ``unit`` in ``UNITS[role]`` (case and spaces ignored); a ProblemError at
    ``where`` for an unknown one."""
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


@dataclass
class ParsedLog:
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


def parse_log(path, columns=None, units=None) -> ParsedLog:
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
    fmt, meta, beacons, header, body, body_numbers, unit_row = _layout(rows, numbers, path,
                                                                         decimal_comma)
    units_cells = ([c.strip() for c in rows[unit_row]] if unit_row is not None else [])
    units_line = numbers[unit_row] if unit_row is not None else None
    if len(body) < 2:
        raise ProblemError(f"{path}: {len(body)} data row(s); a lap needs at least 2")
    bare = [split_header(h) for h in header]
    columns = dict(columns or {})
    units = dict(units or {})
    index = role_index(header, bare, columns, units, path)
    return _parse_columns(path, fmt, meta, beacons, header, bare, index, units, units_cells,
                          units_line, body, body_numbers, decimal_comma)


def _layout(rows, numbers, path, decimal_comma):
    """(format, metadata, beacon times, header, data rows, their line numbers, the units
    row's index or None) of a logger file's rows: an AiM or MoTeC export's header block, or a
    plain CSV's header row and optional units row."""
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
    return fmt, meta, beacons, header, body, body_numbers, unit_row


def role_index(header, bare, columns, units, path) -> dict:
    """{role: column index} of a log's header: ``columns`` (role -> header name) as given,
    the other roles by ``COLUMN_NAMES``; speed and a distance or a time are required."""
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
    return index


def column_unit(role, bare, units, row_unit, where) -> str:
    """The unit (a key of ``UNITS[role]``) of a log's column for ``role``: ``units[role]`` if
    given, else its units row's cell ``row_unit``, else the header's ("Speed [km/h]": ``bare``
    = (name, unit) of ``split_header``), else a name suffix ("v_kmh"), else the default
    (``DEFAULT_UNITS``); a ProblemError at ``where`` for an unknown one."""
    if role == "lap":
        return "#"
    if role in units:
        unit = units[role]
    elif row_unit:
        unit = row_unit
    elif bare[1]:
        unit = bare[1]
    else:
        parts = re.split(r"[_\s]+", bare[0].strip().lower())
        unit = _SUFFIX_UNITS.get(parts[-1]) if len(parts) > 1 else None
        if role == "speed" and len(parts) > 1 and parts[-1] == "ms":
            unit = "m/s"  # v_ms: metres per second, not milliseconds
        if unit is not None and unit.lower() not in [u.lower() for u in UNITS[role]]:
            unit = None
        unit = unit or DEFAULT_UNITS[role]
    return unit_key(role, unit, where)


def _parse_columns(path, fmt, meta, beacons, header, bare, index, units, units_cells,
                   units_line, body, body_numbers, decimal_comma) -> ParsedLog:
    """The ``ParsedLog`` of a logger file's rows: each role's column (``index``) in SI
    units, its unit given (``units``), from the units row, from the header, from a name
    suffix, else the default (``DEFAULT_UNITS``); every cell a finite number (an empty one
    NaN, except a distance, time or speed)."""
    # units: explicit, from the units row, from the header, from a name suffix, default
    unit_of = {}
    for role, i in index.items():
        row_unit = units_cells[i] if i < len(units_cells) else ""
        where_col = (f"{path}, row {units_line} (units), column '{header[i]}'"
                     if row_unit and role not in units else f"{path}, column '{header[i]}'")
        unit_of[role] = column_unit(role, bare[i], units, row_unit, where_col)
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
    return ParsedLog(path=path, format=fmt, metadata=meta, beacons=beacons, cols=cols,
                rows=np.asarray(body_numbers), names=names, units=unit_of)
