"""Writing a fitted car: its vehicle (or problem) file's text with the fitted values put in
place, comments kept, the fit recorded at the top, and read back before it is written (it must
load as the fit's car)."""
from __future__ import annotations

import math
import re
from pathlib import Path

from ..errors import OlapError, ProblemError
from ..util import fileio
from ..vehicle import resolve_vehicle_file


FIT_MARKER = "# --- olap fit"


# ============================================================================ writing
_HEADER = re.compile(r"^\s*\[([^\[\]]+)\]\s*(#.*)?$")


def _fmt_value(x) -> str:
    """A TOML value: a float to 7 significant digits (the fit's precision, far below its
    standard errors), other values as TOML writes them."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, str):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'
    x = float(x)
    return repr(float(f"{x:.7g}")) if x else "0.0"


def set_toml_value(text: str, table: str, key: str, value: float) -> str:
    """``text`` (TOML) with ``key = value`` in table ``[table]``: the existing line's value
    replaced (its comment kept), else a line added at the end of the table, else the table
    appended."""
    lines = text.splitlines()
    start = end = None
    for i, line in enumerate(lines):
        m = _HEADER.match(line)
        if m:
            if start is not None and end is None:
                end = i
            if m.group(1).strip() == table:
                start, end = i, None
    val = _fmt_value(value)
    if start is None:
        add = ["", f"[{table}]", f"{key} = {val}  # fitted (olap fit)"]
        return "\n".join(lines + add) + "\n"
    end = len(lines) if end is None else end
    pat = re.compile(rf"^(\s*){re.escape(key)}(\s*=\s*)([^#]*?)(\s*#.*)?$")
    for i in range(start + 1, end):
        m = pat.match(lines[i])
        if m:
            comment = (m.group(4) or "").lstrip()
            head = f"{m.group(1)}{key}{m.group(2)}{val}"
            if comment:  # keep the comment where it was, if the new value leaves room
                col = len(lines[i]) - len(comment)
                head = head.ljust(col) if len(head) < col else head + "  "
            lines[i] = head + comment
            return "\n".join(lines) + "\n"
    last = start
    for i in range(start + 1, end):
        if lines[i].strip() and not lines[i].lstrip().startswith("#"):
            last = i
    lines.insert(last + 1, f"{key} = {val}  # fitted (olap fit)")
    return "\n".join(lines) + "\n"


def vehicle_source(source) -> Path:
    """The file a fitted car is written from: ``source`` itself when it holds the car's
    [vehicle] table (a vehicle file, or a problem file with the car inline), else the vehicle
    file a problem file's ``[vehicle] file = ...`` names (``resolve_vehicle_file``); a
    ``Problem`` (anything with a ``vehicle_path``): the file its car was read from."""
    if getattr(source, "vehicle_path", None) is not None:
        return Path(source.vehicle_path)
    path = Path(source)
    data = fileio.read_toml(path, ProblemError)
    veh = data.get("vehicle")
    if not isinstance(veh, dict):
        raise ProblemError(f"{path}: no [vehicle] table to write the fitted car from")
    if "file" in veh and len(veh) == 1:
        return vehicle_source(resolve_vehicle_file(veh["file"], path.parent))
    if "file" in veh:
        raise ProblemError(f"{path}: [vehicle] has file = ... and keys of its own; write the "
                           f"fit from the vehicle file itself")
    return path


def write_fitted_vehicle(result, source, path, overrides=None) -> Path:
    """See ``FitResult.to_toml``."""
    import tomllib

    from ..vehicle import load_vehicle

    src = vehicle_source(source)
    text = src.read_text(encoding="utf-8")
    car = load_vehicle(tomllib.loads(text)["vehicle"])
    for key, value in (overrides or {}).items():
        table, _, k = str(key).rpartition(".")
        if not table.startswith("vehicle"):
            raise OlapError(f"override {key}: not a vehicle key")
        text = set_toml_value(text, table, k, value)
    for shared_first in (True, False):
        out = text
        for name in result.parameters:
            out = _place(out, car, result, name, shared_first)
        out = _with_record(out, result.record())
        problem = _read_back_problem(out, result, src)
        if problem is None:
            break
    if problem is not None:
        raise OlapError(problem)
    text = out
    fileio.write_text_atomic(path, text)
    return Path(path)


def _place(text, car, result, name, shared_first):
    """``text`` with the fitted values of group ``name`` set: with ``shared_first``, members
    that differ only by axle and carry one value (a two-track car's front and rear
    lambda_muy) go to their one shared key ([vehicle.tyre] lambda_muy); the rest, and all
    without ``shared_first``, to each member's own key."""
    members = list(result.groups[name])
    keys = {m: car.file_key(m) for m in members}
    if shared_first:
        for shared, subset in _shared_keys(car, result, members, keys).items():
            table, _, key = shared.rpartition(".")
            text = set_toml_value(text, table, key, float(result.vehicle.get(subset[0])))
            members = [m for m in members if m not in subset]
    for m in members:
        table, _, key = keys[m].rpartition(".")
        text = set_toml_value(text, table, key, float(result.vehicle.get(m)))
    return text


def _read_back_problem(text, result, src):
    """None if ``text`` loads as a car with the fitted values, else what is wrong."""
    import tomllib

    from ..vehicle import load_vehicle

    try:
        back = load_vehicle(tomllib.loads(text)["vehicle"])
    except (tomllib.TOMLDecodeError, OlapError) as exc:
        return f"writing the fitted car from {src}: the result does not load: {exc}"
    for m in result.vehicle.parameter_names():
        want, got = float(result.vehicle.get(m)), float(back.get(m))
        if not math.isclose(got, want, rel_tol=1e-5, abs_tol=1e-12):
            return (f"writing the fitted car from {src}: {m} reads back as {got:g}, not "
                    f"{want:g} (a key the writer cannot place, or the car was changed after "
                    f"it was read; edit the file by hand)")
    return None


def _shared_keys(car, result, members, keys) -> dict:
    """shared file key -> the members it stands for: members whose keys differ only by an axle
    table ('vehicle.tyre.front.x', 'vehicle.tyre.rear.x' -> 'vehicle.tyre.x') and whose fitted
    values are equal."""
    by = {}
    for m in members:
        parts = keys[m].split(".")
        if len(parts) >= 3 and parts[-2] in ("front", "rear"):
            by.setdefault(".".join(parts[:-2] + parts[-1:]), []).append(m)
    return {k: v for k, v in by.items()
            if len(v) == 2 and len({float(result.vehicle.get(m)) for m in v}) == 1}


def _with_record(text, record):
    """``text`` with a previous fit record removed and ``record`` at the top."""
    lines = text.splitlines()
    out, skip = [], False
    for line in lines:
        if line.startswith(FIT_MARKER):
            skip = not line.startswith(f"{FIT_MARKER} end")
            continue
        if not skip:
            out.append(line)
    return record + "\n".join(out) + "\n"
