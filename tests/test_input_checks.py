"""Issue 29, deliverables 5 and 6: results that say what they are, and bad input completed.

* files that are not UTF-8 (binary, UTF-16/32, Latin-1): one line naming the file and the
  encoding, exit 2, nothing written;
* an open track is an error naming the gap and how to declare a sprint, never a silent
  closure; a closure gap above the tolerance is an error; every real circuit still closes;
* figures that parse but are no car (a mass in tonnes, a power in kW, ...): an error naming
  the key, the value and the plausible range;
* a lap that is not finite is an error before anything is printed or written;
* every output path is checked before the solve;
* the catalogue's offline error names the track, its file's URL and the cache, and how to
  seed it; errors of --track, --vehicle, --set and --ds name the option;
* every table column, lap CSV, summary.json, legend and report name carries the lap's
  model, method and line (``Lap.label``).
"""
from __future__ import annotations

import dataclasses
import json
import math
import socket
import warnings
from pathlib import Path

import numpy as np
import pytest

import olap
from olap import Track, TrackError, VehicleError
from olap.cli import main
from olap.errors import SolverError
from olap.lap import describe
from olap.problem import Problem, default_problem_path

from conftest import PAPER_PROBLEM, ROOT, requires_shared, shared_dir

HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m"
FS = ROOT / "problems" / "fs_autocross.toml"
LMP3 = ROOT / "problems" / "vehicles" / "lmp3.toml"
GOOD_VEHICLE = f'[vehicle]\nfile = "{LMP3}"\n'


def _one_line_error(capsys, *needles):
    """The one stderr line of a failed command, holding every needle."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("olap: error: "), err[0]
    for n in needles:
        assert n in err[0], (n, err[0])
    return err[0]


def _files(folder: Path) -> list:
    return sorted(p.name for p in folder.rglob("*") if p.is_file()) if folder.exists() else []


# ====================================================================== encodings
ENCODINGS = [
    ("utf-16 with BOM", lambda t: t.encode("utf-16"), "UTF-16 (little-endian) text, not UTF-8"),
    ("utf-16-be, no BOM", lambda t: t.encode("utf-16-be"),
     "UTF-16 (big-endian, no byte-order mark) text, not UTF-8"),
    ("utf-32", lambda t: t.encode("utf-32"), "UTF-32 (little-endian) text, not UTF-8"),
    ("binary", lambda t: b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)),
     "not a text file (binary data: a zero byte at offset 8)"),
    ("latin-1", lambda t: t.replace("LMP3", "Citroën").encode("latin-1"),
     "not UTF-8 text (byte 0xeb on line"),
]


@pytest.mark.parametrize("case, encode, needle", ENCODINGS, ids=[c[0] for c in ENCODINGS])
@pytest.mark.parametrize("kind", ["problem", "vehicle", "segment track", "csv track",
                                  "geojson track"])
def test_a_file_that_is_not_utf8_is_one_line(tmp_path, capsys, case, encode, needle, kind):
    ring = np.linspace(0, 2 * math.pi, 40, endpoint=False)
    texts = {
        "problem": ('name = "LMP3"\n[track]\nfile = "' + str(ROOT / "tracks" / "estoril.toml")
                    + '"\n' + GOOD_VEHICLE),
        "vehicle": LMP3.read_text(encoding="utf-8"),
        "segment track": (ROOT / "tracks" / "fs_autocross.toml").read_text(encoding="utf-8")
        + "\n# LMP3 ring\n",
        "csv track": "\n".join([HEADER + " LMP3"] + [f"{200 * math.cos(a):.3f},"
                                                      f"{200 * math.sin(a):.3f},6,6"
                                                      for a in ring]) + "\n",
        "geojson track": json.dumps({"type": "LineString", "name": "LMP3", "coordinates": [
            [-9.39 + 0.003 * math.cos(a), 38.75 + 0.003 * math.sin(a)]
            for a in np.append(ring, 0.0)]}),
    }
    suffix = {"problem": ".toml", "vehicle": ".toml", "segment track": ".toml",
              "csv track": ".csv", "geojson track": ".geojson"}[kind]
    bad = tmp_path / f"bad{suffix}"
    bad.write_bytes(encode(texts[kind]))
    out = tmp_path / "out"
    args = {"problem": [str(bad)], "vehicle": ["--vehicle", str(bad)]}.get(kind,
                                                                        ["--track", str(bad)])
    assert main(["solve", *args, "--out", str(out)]) == 2
    _one_line_error(capsys, str(bad), needle)
    assert _files(out) == []


def test_utf8_with_a_byte_order_mark_is_read():
    """Windows' 'UTF-8 with BOM' is UTF-8: read as such."""
    from olap.util.fileio import read_toml

    path = ROOT / "problems" / "vehicles" / "lmp3.toml"
    data = read_toml(path)
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "bom.toml"
        p.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
        assert read_toml(p) == data


# ====================================================================== open tracks
def _arc_csv(tmp_path, degrees=270.0, radius=300.0, step=5.0, width=6.0, name="arc.csv"):
    """An arc of ``degrees`` of radius ``radius`` as racetrack-database points ``step`` m
    apart: its ends are 2 r sin(pi - theta/2) apart (270 deg, 300 m: 424 m)."""
    theta = math.radians(degrees)
    n = int(round(theta * radius / step))
    a = np.linspace(0.0, theta, n + 1)
    rows = [f"{radius * math.sin(t):.4f},{radius * (1 - math.cos(t)):.4f},{width},{width}"
            for t in a]
    path = tmp_path / name
    path.write_text("\n".join([HEADER] + rows) + "\n", encoding="utf-8")
    return path


def test_an_open_track_is_an_error_that_names_the_gap(tmp_path):
    path = _arc_csv(tmp_path)
    gap = 2 * 300.0 * math.sin(math.radians(45.0))  # 424.3 m between the ends
    with pytest.raises(TrackError) as err:
        Track.from_csv(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: the track is open: its ends are {gap:.0f} m apart")
    assert "[track] closed = false" in msg and "12.0 m" in msg  # the tolerance: the width
    with pytest.raises(TrackError, match="closed = true, but its ends are 424 m apart.*"
                                         "closing it would invent 424 m of track"):
        Track.from_csv(path, closed=True)
    # declared: a sprint of the arc's length (interpolated: the points are exact)
    sprint = Track.from_csv(path, closed=False, smoothing=0.0)
    assert not sprint.closed
    assert sprint.length == pytest.approx(1.5 * math.pi * 300.0, rel=1e-6)


def test_an_open_track_in_a_problem_file_and_on_the_command_line(tmp_path, capsys):
    path = _arc_csv(tmp_path)
    out = tmp_path / "out"
    assert main(["solve", "--track", str(path), "--out", str(out)]) == 2
    _one_line_error(capsys, "--track", "the track is open: its ends are 424 m apart",
                    "[track] closed = false")
    problem = tmp_path / "p.toml"
    problem.write_text(f'[track]\nfile = "{path}"\n' + GOOD_VEHICLE)
    assert main(["solve", str(problem), "--out", str(out)]) == 2
    _one_line_error(capsys, str(problem), "its ends are 424 m apart")
    assert _files(out) == []
    problem.write_text(f'[track]\nfile = "{path}"\nclosed = false\n' + GOOD_VEHICLE)
    assert main(["solve", str(problem), "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["closed"] is False


@pytest.mark.parametrize("track, key, needle", [
    ('segment = [{ type = "straight", length = 100.0 }, { type = "arc", length = 157.0796, '
     'radius = 50.0, direction = "left" }, { type = "straight", length = 100.0 }, '
     '{ type = "arc", length = 157.0796, radius = 50.0, direction = "left" }]\nsmoothing = 0.5',
     "smoothing = 0.5",
     "segments are exact geometry"),
    (f'file = "{ROOT / "tracks" / "estoril.toml"}"\nsmoothing = 0.5', "smoothing = 0.5",
     "a segment file is exact geometry"),
    ("file = \"{csv}\"\nwidth = 9.0", "width = 9.0", "a racetrack CSV has its own widths"),
    ("file = \"{csv}\"\nflatten = true", "flatten = True", "only a 3D road can be flattened"),
])
def test_a_track_option_its_kind_cannot_honour_is_an_error(tmp_path, capsys, track, key,
                                                               needle):
    """Every [track] option does what it says or is an error naming it: smoothing on exact
    geometry (segments), a width on a racetrack CSV (whose columns hold the widths)."""
    csv = tmp_path / "t.csv"
    theta = np.linspace(0.0, 2 * np.pi, 200, endpoint=False)
    np.savetxt(csv, np.c_[300 * np.cos(theta), 200 * np.sin(theta), np.full((200, 2), 6.0)],
               delimiter=",", header=HEADER[2:], fmt="%.4f")
    problem = tmp_path / "p.toml"
    problem.write_text("[track]\n" + track.replace("{csv}", str(csv)) + "\n" + GOOD_VEHICLE)
    out = tmp_path / "out"
    assert main(["solve", str(problem), "--method", "qss", "--out", str(out)]) == 2
    _one_line_error(capsys, str(problem), f"[track] {key}", needle, "allowed:")
    assert _files(out) == []
    problem.write_text("[track]\n" + track.replace("{csv}", str(csv)).rpartition("\n")[0]
                       + "\n" + GOOD_VEHICLE)  # without the option: solves
    assert main(["solve", str(problem), "--method", "qss", "--out", str(out)]) == 0


def test_the_closure_tolerance_is_the_width_or_two_spacings():
    """A loop whose last point is a width short of its first closes; past the larger of the
    width and two spacings it is open."""
    from olap.track import closure_tolerance

    r, step = 200.0, 5.0
    for gap, closed in ((11.5, True), (12.5, False)):  # width 12 m > 2 spacings (10 m)
        theta = 2 * math.pi - gap / r
        a = np.linspace(0.0, theta, int(round(theta * r / step)) + 1)
        x, y = r * np.cos(a), r * np.sin(a)
        w = np.full(len(a), 6.0)
        assert closure_tolerance(x, y, w, w) == pytest.approx(12.0)
        if closed:
            assert Track.from_points(x, y, w, w, ds=5.0).closed
        else:
            with pytest.raises(TrackError, match="the track is open"):
                Track.from_points(x, y, w, w, ds=5.0)
    # sparse points (GeoJSON outlines: 12-38 m apart): two spacings rule, the width not
    a = np.linspace(0.0, 2 * math.pi, 41)[:-1]  # 31.4 m apart, the loop not repeated
    x, y = r * np.cos(a), r * np.sin(a)
    w = np.full(len(a), 6.0)
    assert closure_tolerance(x, y, w, w) == pytest.approx(2 * 2 * r * math.sin(math.pi / 40))
    assert Track.from_points(x, y, w, w, ds=5.0).closed


@requires_shared
def test_every_real_circuit_still_closes():
    """The 25 circuits, TUM's four tracks and the 40 GeoJSON outlines close as before, each
    with its gap well inside the tolerance (racetrack-database: 5 m of 10-15 m)."""
    from olap.track import closure_tolerance

    root = shared_dir() / "tracks"
    files = (sorted(root.glob("*.csv")) + sorted((root / "extra").glob("*.csv"))
             + sorted((root / "geojson").glob("*.geojson")))
    assert len(files) == 25 + 4 + 40
    worst = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Suzuka's bridge, the outlines' rings
        for path in files:
            tr = Track.from_file(path, ds=5.0, allow_crossing=True)
            assert tr.closed, path
            if path.suffix == ".csv":
                d = np.loadtxt(path, delimiter=",", comments="#")
                gap = math.hypot(d[-1, 0] - d[0, 0], d[-1, 1] - d[0, 1])
                worst = max(worst, gap / closure_tolerance(d[:, 0], d[:, 1], d[:, 3], d[:, 2]))
    assert worst < 0.7


# ====================================================================== plausibility
PLAUSIBILITY = [
    ("vehicle.mass=1.05", "vehicle.mass = 1.05 kg: implausible; allowed: 50 to 50000 kg",
     "tonnes for kg?"),
    ("vehicle.mass=10", "vehicle.mass = 10 kg: implausible", "a kart with its driver"),
    ("vehicle.mass=80000", "vehicle.mass = 80000 kg: implausible", "50000 kg"),
    ("vehicle.aero.cda=12", "vehicle.aero.cda = 12 m^2: implausible; allowed: 0 to 10 m^2",
     "drag area"),
    ("vehicle.aero.rho=1225", "vehicle.aero.rho = 1225 kg/m^3: implausible", "0.5 to 2"),
    ("vehicle.powertrain.wheel_radius=345", "vehicle.powertrain.wheel_radius = 345 m",
     "mm for m?"),
    ("vehicle.powertrain.fuel_energy_density=34.2",
     "vehicle.powertrain.fuel_energy_density = 34.2 kWh/L", "MJ/L for kWh/L?"),
    ("vehicle.tyre.fz0=2.5", "vehicle.tyre.fz0 = 2.5 N: implausible", "kN for N?"),
    ("vehicle.width=1890", "vehicle.width = 1890 m: implausible", "mm for m?"),
    ("vehicle.tyre.lambda_muy=4", "vehicle.tyre.mu_y = 6.8: implausible", "peak friction"),
]


@pytest.mark.parametrize("setting, needle, hint", PLAUSIBILITY, ids=[p[0] for p in PLAUSIBILITY])
def test_implausible_figures_are_one_line_naming_the_option(tmp_path, capsys, setting, needle,
                                                            hint):
    out = tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no numpy warning on the way
        assert main(["solve", str(PAPER_PROBLEM), "--set", setting, "--out", str(out)]) == 2
    _one_line_error(capsys, f"--set {setting}: ", needle, hint)
    assert capsys.readouterr().out == ""  # no table of NaN before the error
    assert _files(out) == []


def test_implausible_figures_in_a_file_name_the_file(tmp_path, capsys):
    car = tmp_path / "car.toml"
    car.write_text(LMP3.read_text(encoding="utf-8").replace("mass = 1025.0", "mass = 1.025"))
    with pytest.raises(VehicleError, match=r"car.toml: vehicle.mass = 1.025 kg: implausible"):
        olap.load_vehicle(car)
    assert main(["solve", "--vehicle", str(car), "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, f"--vehicle {car}: {car}: vehicle.mass = 1.025 kg")
    power = tmp_path / "power.toml"
    power.write_text('[vehicle]\nmass = 900.0\n[vehicle.powertrain]\ntype = "power"\n'
                     'max_power = 310.0\n')  # kW typed for W
    with pytest.raises(VehicleError, match=r"max_power = 310 W: implausible; allowed: 1000 "
                                           r"to 1e\+07 W .*kW for W\?"):
        olap.load_vehicle(power)


def test_every_shipped_vehicle_is_plausible():
    for path in sorted((ROOT / "problems" / "vehicles").glob("*.toml")):
        olap.load_vehicle(path)  # raises if a figure is out of its range
    olap.load_vehicle(ROOT / "tests" / "data" / "fixture_lmp3.toml")


def test_the_constructors_keep_their_own_limits(tmp_path):
    """A value no car can have (<= 0) is named by its constructor's rule, not as implausible;
    Python code building cars (sweeps, fits) is free of the ranges."""
    with pytest.raises(VehicleError, match="vehicle.mass = -5.0: must be a finite number > 0"):
        olap.load_vehicle({"mass": -5.0})
    assert olap.Vehicle(mass=10.0).mass == 10.0


# ====================================================================== no NaN written
def _nan_lap(lap, k=100):
    v = lap.v.copy()
    v[k:k + 3] = np.nan
    return dataclasses.replace(lap, v=v, t=np.full_like(lap.t, np.nan))


def test_a_lap_that_is_not_finite_is_never_written(tmp_path):
    problem = Problem.from_toml(FS)
    lap = olap.solve_qss(problem.track, problem.vehicle)
    bad = _nan_lap(lap)
    with pytest.raises(SolverError, match=r"point mass, QSS, centre line: the lap is not "
                                          r"finite \(t_s = nan from s = 0 m"):
        bad.to_csv(tmp_path / "lap.csv")
    assert not (tmp_path / "lap.csv").exists() and list(tmp_path.iterdir()) == []
    from olap.cli import lap_summary

    with pytest.raises(SolverError, match="not finite"):
        lap_summary(bad, problem)
    lap.check_finite()  # a good lap passes
    power = olap.solve_qss(problem.track, olap.Vehicle())  # type = "power": no gears
    assert np.isnan(power.rpm).all()
    power.check_finite()  # its gear and rpm are none, not a fault


def test_cli_stops_on_a_lap_that_is_not_finite_before_anything_is_written(tmp_path, capsys,
                                                                         monkeypatch):
    import olap.qss

    real = olap.qss.solve_qss
    monkeypatch.setattr(olap.qss, "solve_qss", lambda tr, car, **kw: _nan_lap(real(tr, car)))
    out = tmp_path / "out"
    assert main(["solve", str(FS), "--out", str(out), "--plot"]) == 2
    got = capsys.readouterr()
    assert got.out == ""  # not even the header: no table of NaN
    err = got.err.strip().splitlines()
    assert len(err) == 1 and "the lap is not finite" in err[0] and "nothing written" in err[0]
    assert _files(out) == []


# ====================================================================== output paths
def _no_solve(monkeypatch):
    import olap.planning  # noqa: F401  (binds solve_qss at its import: before the patch)
    import olap.qss

    def refuse(*a, **kw):
        raise AssertionError("solved before the output path was checked")

    monkeypatch.setattr(olap.qss, "solve_qss", refuse)


UNWRITABLE = [
    ["solve", str(FS), "--out", "/proc/olap_x"],
    ["solve", str(FS), "--out", "{tmp}/out", "--report", "/proc/olap_x.html"],
    ["solve", str(FS), "--out", "{tmp}/out", "--report", "{tmp}"],  # a folder in the way
    ["sweep", str(FS), "--param", "mass=250", "--out", "/proc/olap_x.csv"],
    ["gradients", str(FS), "--plot", "/proc/olap_x.png"],
    ["pareto", str(FS), "--out", "/proc/olap_x"],
    ["stint", str(ROOT / "problems" / "lmp3_estoril_stint.toml"), "--out", "/proc/olap_x"],
    ["report", str(FS), "-o", "/proc/olap_x.html"],  # before the CSV is read
]


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="needs Linux's /proc")
@pytest.mark.parametrize("argv", UNWRITABLE, ids=[" ".join(a[:1] + a[2:])[:50]
                                                  for a in UNWRITABLE])
def test_every_output_path_is_checked_before_the_solve(tmp_path, capsys, monkeypatch, argv):
    """/proc is no place for files, even for root (whose permission bits pass everything)."""
    _no_solve(monkeypatch)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    _one_line_error(capsys, "cannot write")
    assert _files(tmp_path) == []


# ====================================================================== options named
def _closed_port_url() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"http://127.0.0.1:{s.getsockname()[1]}"


def test_offline_catalogue_error_names_the_track_its_url_the_cache_and_the_cure(
        tmp_path, capsys, monkeypatch):
    from olap import tracks

    monkeypatch.setenv(tracks.URL_ENV, _closed_port_url())
    monkeypatch.setenv(tracks.DIR_ENV, str(tmp_path / "data"))
    out = tmp_path / "out"
    assert main(["solve", "--track", "Spa", "--out", str(out)]) == 2
    e = tracks.entry("Spa")
    msg = _one_line_error(capsys, "olap: error: --track Spa: track 'Spa': cannot download",
                          e.url(), str(e.cache_path()), "olap tracks seed DIR",
                          "olap tracks get --all", str(tmp_path / "data" / "tracks"))
    assert "[track] catalogue" not in msg  # the user typed --track, not a problem file
    problem = tmp_path / "p.toml"
    problem.write_text('[track]\ncatalogue = "Spa"\n' + GOOD_VEHICLE)
    assert main(["solve", str(problem), "--out", str(out)]) == 2
    _one_line_error(capsys, f"{problem}: [track] catalogue = 'Spa': track 'Spa'", e.url())
    assert _files(tmp_path / "data") == [] and _files(out) == []


@pytest.mark.parametrize("argv, start", [
    (["--vehicle", "{bad}"], "--vehicle {bad}: {bad}: vehicle.mass = -1.0: must be"),
    (["--set", "vehicle.mass=abc"], "--set vehicle.mass=abc: vehicle.mass = 'abc': must be a "
                                     "number"),
    (["--set", "vehicle.aero.cda=-1"], "--set vehicle.aero.cda=-1: vehicle.aero.cda = -1"),
    (["--set", "track.ds=-1"], "--set track.ds=-1: "),
    (["--set", "solver.tol=-1"], "--set solver.tol=-1: [solver] tol = -1: must be"),
    (["--ds", "-1"], "--ds: ds = -1.0: must be a step in [0.05, 50] m"),
    (["--track", "Spaa"], "--track Spaa: no such file, and 'Spaa' is not a track"),
])
def test_errors_of_options_name_the_option_not_the_problem_file(tmp_path, capsys, argv, start):
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nmass = -1.0\n")
    argv = [a.replace("{bad}", str(bad)) for a in argv]
    assert main(["solve", *argv, "--out", str(tmp_path / "out")]) == 2
    msg = _one_line_error(capsys)
    assert msg.removeprefix("olap: error: ").startswith(start.replace("{bad}", str(bad))), msg
    assert str(default_problem_path()) not in msg


# ====================================================================== labels
def test_lap_label_names_model_method_line_and_budget():
    problem = Problem.from_toml(FS)
    qss = olap.solve_qss(problem.track, problem.vehicle)
    assert qss.label == "point mass, QSS, centre line"
    budget = dataclasses.replace(qss, method="ocp", info={"line": "free",
                                                          "energy_budget": 0.3 * 3.6e6})
    assert budget.label == "point mass, OCP, free line, budget 0.3 kWh"
    two = olap.load_vehicle(ROOT / "problems" / "vehicles" / "formula_student_two_track.toml")
    assert dataclasses.replace(qss, vehicle=two).label == "two-track, QSS, centre line"
    gps = dataclasses.replace(problem.track, info={"gps": {}})
    assert dataclasses.replace(qss, track=gps).label == "point mass, QSS, GPS line"
    assert describe("dynamic", "ocp", "free") == "dynamic, OCP, free line"
    from olap.planning import capped_power_lap

    e = olap.energy(qss, problem.vehicle).store
    capped = capped_power_lap(problem.track, problem.vehicle, 0.9 * e)
    assert capped.label.startswith("point mass, QSS, centre line, power capped at ")


@pytest.fixture(scope="module")
def both_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("both")
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["solve", str(FS), "--method", "both", "--line", "free", "--out", str(out),
                     "--plot", "--quiet"]) == 0
    return out, buf.getvalue()


def test_both_methods_say_what_they_are_everywhere(both_run):
    out, text = both_run
    qss, ocp = "point mass, QSS, centre line", "point mass, OCP, free line"
    head = text.splitlines()[1]  # the table's head: one column per lap
    assert qss in head and ocp in head and head.index(qss) < head.index(ocp)
    assert "OCP, free line vs QSS, centre line (point mass): " in text  # per corner
    for name, label, status in (("lap_qss.csv", qss, "ok"), ("lap_ocp.csv", ocp,
                                                              "Solve_Succeeded")):
        first = (out / name).read_text().splitlines()[0]
        assert first.startswith(f"# olap lap: {label}; status {status} (converged")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["label"] == ocp and summary["model"] == "point_mass"
    assert summary["laps"]["qss"]["label"] == qss and summary["laps"]["qss"]["line"] == "fixed"
    assert summary["laps"]["ocp"]["line"] == "free"
    assert "next:" not in text  # a free line was asked for: nothing to suggest


def test_the_pngs_legends_name_the_laps():
    from olap import plots

    problem = Problem.from_toml(FS)
    qss = olap.solve_qss(problem.track, problem.vehicle)
    fig = plots.speed_profile([qss])
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == [plots.lap_label(qss)]
    assert legend[0].startswith("point mass, QSS, centre line ")  # and the lap time


def test_a_centre_line_solve_says_what_to_try_next(tmp_path, capsys):
    """After a centre-line run, one line of what to try next; the default problem (the free
    line beside the QSS, issue 31) needs none."""
    assert main(["solve", str(PAPER_PROBLEM), "--ds", "5", "--out", str(tmp_path)]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("next: this is the centre line, no racing line")
    for tip in ("olap solve --line free", "--method both", "python bench/paper_table.py",
                "--report lap.html"):
        assert tip in last
    assert main(["solve", str(FS), "--out", str(tmp_path)]) == 0  # not the paper's problem
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("next:") and "paper_table" not in last
    assert main(["solve", "--ds", "5", "--out", str(tmp_path)]) == 0  # the racing line already
    assert not capsys.readouterr().out.strip().splitlines()[-1].startswith("next:")


def test_report_names_laps_from_their_csv_even_beside_another_runs_summary(tmp_path):
    pytest.importorskip("bokeh")
    from olap.report import read_lap_csv

    problem = Problem.from_toml(FS)
    lap = olap.solve_qss(problem.track, problem.vehicle)
    lap.to_csv(tmp_path / "lap.csv")
    got = read_lap_csv(tmp_path / "lap.csv")  # no summary.json: the CSV's own first line
    assert got.label == "point mass, QSS, centre line" and got.status == "ok"
    # a later run of another method left its summary.json beside the older lap.csv
    (tmp_path / "summary.json").write_text(json.dumps({
        "label": "point mass, OCP, free line", "method": "ocp", "line": "free",
        "status": "Solve_Succeeded", "laps": {}}))
    assert read_lap_csv(tmp_path / "lap.csv").label == "point mass, QSS, centre line"


def test_the_report_never_draws_a_lap_that_is_not_finite():
    pytest.importorskip("bokeh")
    from olap import report

    problem = Problem.from_toml(FS)
    lap = olap.solve_qss(problem.track, problem.vehicle)
    with pytest.raises(SolverError, match="the lap is not finite"):
        report.build([lap, _nan_lap(lap)])
    # a failed lap is named with its status, not drawn: its numbers do not matter
    failed = dataclasses.replace(_nan_lap(lap), success=False, status="stalled")
    layout, shown = report.build([lap, failed])
    assert len(shown) == 1 and "stalled" in layout.select_one({"name": "header"}).text
