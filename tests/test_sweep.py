"""Long sweeps: rows streamed to the file, --resume, dead workers, Ctrl-C, the CLI's failure
report and scheduler errors, and OCP chunks whose vehicle structure changes.

Worker deaths are injected without any hook in olap: the tests put a picklable wrapper of this
module (``Killer``) in the place of ``olap.sweeps._run_chunk``; the sweep submits whatever
is there, so the worker processes (forked, spawned or dask's) unpickle it from this module."""
from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest

import olap
import olap.sweeps as sens
from olap.cli import main
from olap.errors import ProblemError
from olap.problem import Problem
from olap.sweeps import SweepTable

from conftest import ROOT, sigint_default_in_child

FS = ROOT / "problems" / "fs_autocross.toml"
OLAP = [sys.executable, "-m", "olap.cli"]
real_run_chunk = sens._run_chunk


@pytest.fixture(scope="module")
def fs():
    return Problem.from_toml(FS)


class Killer:
    """``_run_chunk`` whose worker process dies (``os._exit(17)``) on a chunk holding the
    variant ``name = value``: every time, or only the first time (``marker``: a file it creates
    as it dies, so that the retry lives)."""

    def __init__(self, name, value, marker=None):
        self.name, self.value, self.marker = name, value, marker

    def __call__(self, job, variants):
        if any(v.get(self.name) == self.value for v in variants):
            if self.marker is None:
                os._exit(17)
            try:
                os.close(os.open(self.marker, os.O_CREAT | os.O_EXCL))
            except FileExistsError:
                pass
            else:
                os._exit(17)
        return real_run_chunk(job, variants)


class Recorder:
    """``_run_chunk`` (in-process executors) that records the variants it runs and can call
    ``hook(variants)`` first."""

    def __init__(self, hook=None):
        self.ran, self.hook = [], hook

    def __call__(self, job, variants):
        self.ran.extend(variants)
        if self.hook:
            self.hook(variants)
        return real_run_chunk(job, variants)


MASSES = [200.0 + 10 * k for k in range(8)]


def _times(table):
    return [r.get("lap_time_s") for r in table.rows]


# ---------------------------------------------------------------------- the output file
def test_rows_stream_to_the_file_and_read_back_exactly(fs, tmp_path, monkeypatch):
    out = tmp_path / "s.csv"
    seen = []

    def look(variants):  # while the sweep runs: the file already holds the finished rows
        if out.exists():
            seen.append(len(SweepTable.from_csv(out)))

    monkeypatch.setattr(sens, "_run_chunk", Recorder(look))
    cda = np.linspace(0.7, 0.9, 7)  # values with no short decimal form
    table = fs.sweep({"aero.cda": cda}, executor=ThreadPoolExecutor(1), chunk_size=1,
                  out=out)
    assert seen and max(seen) >= 1  # rows were on disk before the sweep ended
    assert out.read_text() == table.to_csv()  # the final file is the whole table
    back = SweepTable.from_csv(out)
    assert back.columns == table.columns
    assert [r["variant"] for r in back.rows] == list(range(7))
    assert np.array_equal(back.column("aero.cda"), cda)  # exact float round trip
    assert np.array_equal(back.column("lap_time_s"), table.column("lap_time_s"))
    assert all(r["success"] is True for r in back.rows)
    assert not list(tmp_path.glob(".s.csv*"))  # no temporary file left


def test_resume_runs_only_what_is_missing_or_lost(fs, tmp_path, monkeypatch):
    out = tmp_path / "s.csv"
    params = {"mass": MASSES[:6]}
    full = fs.sweep(params, executor=ThreadPoolExecutor(2), out=out)
    lines = out.read_text().splitlines()
    # keep variants 0, 2 and 3, the last of them lost with its worker
    kept = [lines[0], lines[1], lines[3], lines[4].replace(",ok,True,", ",lost,False,")]
    out.write_text("\n".join(kept) + "\n")
    rec = Recorder()
    monkeypatch.setattr(sens, "_run_chunk", rec)
    again = fs.sweep(params, executor=ThreadPoolExecutor(2), out=out, resume=True)
    assert sorted(v["mass"] for v in rec.ran) == [MASSES[1], MASSES[3], MASSES[4], MASSES[5]]
    assert _times(again) == _times(full)
    assert [r["variant"] for r in SweepTable.from_csv(out).rows] == list(range(6))
    # nothing left to do: nothing runs, the file stays
    rec.ran.clear()
    before = out.read_text()
    fs.sweep(params, executor=ThreadPoolExecutor(2), out=out, resume=True)
    assert rec.ran == [] and out.read_text() == before
    # a missing file starts a new sweep
    new = fs.sweep(params, executor=ThreadPoolExecutor(2), out=tmp_path / "new.csv",
                resume=True)
    assert _times(new) == _times(full)


def test_resume_refuses_another_sweep(fs, tmp_path):
    out = tmp_path / "s.csv"
    fs.sweep({"mass": [200.0, 210.0]}, executor=ThreadPoolExecutor(1), out=out)
    ex = ThreadPoolExecutor(1)
    with pytest.raises(ProblemError, match="another design"):
        fs.sweep({"mass": [200.0, 210.000001]}, executor=ex, out=out, resume=True)
    with pytest.raises(ProblemError, match="other parameters"):
        fs.sweep({"aero.cda": [1.0, 1.1]}, executor=ex, out=out, resume=True)
    heavier = fs.with_vehicle(fs.vehicle.with_params({"aero.cla": 3.0}))
    with pytest.raises(ProblemError, match="another problem"):
        heavier.sweep({"mass": [200.0, 210.0]}, executor=ex, out=out, resume=True)
    with pytest.raises(ProblemError, match="another problem"):
        fs.sweep({"mass": [200.0, 210.0]}, method="ocp", executor=ex, out=out, resume=True)
    with pytest.raises(ProblemError, match="needs out="):
        fs.sweep({"mass": [200.0]}, executor=ex, resume=True)
    other = tmp_path / "other.csv"
    other.write_text("mass,lap_time_s\n200,40\n")
    with pytest.raises(ProblemError, match="not a sweep file"):
        fs.sweep({"mass": [200.0]}, executor=ex, out=other, resume=True)
    assert main(["sweep", str(FS), "--param", "mass=200,220", "--resume", str(out)]) == 2


# ---------------------------------------------------------------------- dead workers
def test_process_pool_worker_death_costs_only_its_variants(fs, tmp_path, monkeypatch):
    plain = fs.sweep({"mass": MASSES}, chunk_size=3)
    # a worker dies once (its chunk holds 230 kg): the default pool is replaced, the chunk's
    # variants (and those of the chunk that died with the pool) run again, nothing is lost
    monkeypatch.setattr(sens, "_run_chunk", Killer("mass", 230.0, tmp_path / "died"))
    once = fs.sweep({"mass": MASSES}, chunk_size=3, out=tmp_path / "once.csv")
    assert (tmp_path / "died").exists()
    assert _times(once) == _times(plain)
    # it dies every time: after its retry, alone, that variant is a lost row with the reason
    monkeypatch.setattr(sens, "_run_chunk", Killer("mass", 230.0))
    with ProcessPoolExecutor(2) as pool:
        table = fs.sweep({"mass": MASSES}, executor=pool, chunk_size=3)
    bad = [r for r in table.rows if not r["success"]]
    assert [r["mass"] for r in bad] == [230.0]
    assert bad[0]["status"] == "lost"
    assert "BrokenProcessPool" in bad[0]["message"] and "code 17" in bad[0]["message"]
    good = [r["lap_time_s"] for r in table.rows if r["success"]]
    assert good == [t for t, m in zip(_times(plain), MASSES) if m != 230.0]


def test_dask_worker_death_costs_only_its_variants(fs, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    import dask

    plain = fs.sweep({"mass": MASSES}, executor=ThreadPoolExecutor(2))
    # no re-runs by the scheduler itself: its KilledWorker comes at the first death
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     host="127.0.0.1", dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as client:
        monkeypatch.setattr(sens, "_run_chunk", Killer("mass", 230.0, tmp_path / "died"))
        once = fs.sweep({"mass": MASSES}, executor=client, chunk_size=2)
        assert (tmp_path / "died").exists()
        assert _times(once) == _times(plain)
        monkeypatch.setattr(sens, "_run_chunk", Killer("mass", 230.0))
        table = fs.sweep({"mass": MASSES}, executor=client, chunk_size=2)
    bad = [r for r in table.rows if not r["success"]]
    assert [r["mass"] for r in bad] == [230.0]
    assert bad[0]["status"] == "lost" and "KilledWorker" in bad[0]["message"]
    assert [r.get("lap_time_s") for r in table.rows if r["success"]] == \
        [t for t, m in zip(_times(plain), MASSES) if m != 230.0]


# ---------------------------------------------------------------------- interrupts
def test_keyboard_interrupt_propagates_and_keeps_the_finished_rows(fs, tmp_path, monkeypatch,
                                                                   default_sigint):
    out = tmp_path / "s.csv"

    def ctrl_c(variants):  # Ctrl-C while the fourth variant runs
        if variants[0]["mass"] == MASSES[3]:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)

    rec = Recorder(ctrl_c)
    monkeypatch.setattr(sens, "_run_chunk", rec)
    with pytest.raises(KeyboardInterrupt):
        fs.sweep({"mass": MASSES}, executor=ThreadPoolExecutor(1), chunk_size=1, out=out)
    assert len(rec.ran) == 4  # nothing after it started
    rows = SweepTable.from_csv(out).rows
    assert [r["variant"] for r in rows] == [0, 1, 2]
    assert not list(tmp_path.glob(".s.csv*"))


def test_cli_ctrl_c_exits_130_at_once(tmp_path):
    out = tmp_path / "s.csv"
    proc = subprocess.Popen(OLAP + ["sweep", str(FS), "--param", "mass=200:400:20000",
                                    "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=sigint_default_in_child)
    try:
        # no deadline (no test times the machine): the sweep either writes its first rows or
        # ends; an ignored interrupt would let it run all 20000 variants and exit 0
        while not out.exists():  # the first rows are in: the sweep runs
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate()
    finally:
        proc.kill()
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines() == ["olap: interrupted"]
    rows = SweepTable.from_csv(out).rows  # a whole CSV of the rows finished before
    assert 0 < len(rows) < 20000
    assert not list(tmp_path.glob(".s.csv*"))


# ---------------------------------------------------------------------- the CLI
def test_cli_reports_failed_variants(tmp_path, capsys):
    out = tmp_path / "s.csv"
    assert main(["sweep", str(FS), "--param", "mass=200,-5", "--out", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("olap: warning: variant 1 (mass=-5) error: vehicle.mass")
    assert main(["sweep", str(FS), "--param", "mass=-5,-6", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and err[-1].startswith("olap: error: all 2 variants failed")
    assert len(SweepTable.from_csv(out)) == 2  # the rows are written all the same


def test_cli_resume(tmp_path, capsys):
    out = tmp_path / "s.csv"
    args = ["sweep", str(FS), "--param", "mass=200:300:6", "--param", "aero.cda=1.0,1.2"]
    assert main(args + ["--out", str(out)]) == 0
    full = out.read_text().splitlines()
    out.write_text("\n".join(full[:5]) + "\n")
    assert main(args + ["--resume", str(out)]) == 0
    again = out.read_text().splitlines()
    wall = full[0].split(",").index("wall_s")

    def cells(lines):  # the re-run rows differ in their run time only
        return [[c for k, c in enumerate(row) if k != wall] for row in csv.reader(lines)]

    assert again[:5] == full[:5]  # the rows kept are rewritten as they were
    assert cells(again) == cells(full)
    assert main(args + ["--resume", str(out), "--out", str(tmp_path / "x.csv")]) == 2
    assert "give --resume alone" in capsys.readouterr().err


def test_cli_unreachable_scheduler_is_one_line(tmp_path):
    res = subprocess.run(OLAP + ["sweep", str(FS), "--param", "mass=200", "--out",
                                 str(tmp_path / "s.csv"), "--scheduler", "tcp://127.0.0.1:1",
                                 "--connect-timeout", "1"],
                         capture_output=True, text=True, timeout=600)  # a hang guard
    assert res.returncode == 2
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("olap: error: --scheduler tcp://127.0.0.1:1: "
                                               "cannot connect")
    assert not (tmp_path / "s.csv").exists()


# ---------------------------------------------------------------------- OCP structure
def test_ocp_chunk_builds_a_new_nlp_when_the_structure_changes():
    """A CoG height step that lets an inner wheel lift changes the two-track NLP's rows: the
    chunk builds an NLP for that car instead of failing the variant."""
    car = olap.vehicle.load_vehicle(ROOT / "problems" / "vehicles"
                                    / "formula_student_two_track.toml")
    low, tall = 0.25, 0.40
    assert car.with_params({"chassis.cog_height": low}).slides_before_lift
    assert not car.with_params({"chassis.cog_height": tall}).slides_before_lift
    problem = Problem(name="skidpad", track=olap.Track.circle(30.0, ds=2.0), vehicle=car)
    table = problem.sweep({"chassis.cog_height": [low, tall]}, method="ocp",
                  executor=ThreadPoolExecutor(1), chunks=1)
    assert all(r["success"] for r in table.rows), [r["message"] for r in table.rows]
    for r in table.rows:
        v = car.with_params({"chassis.cog_height": r["chassis.cog_height"]})
        fresh = olap.solve_ocp(problem.track, v)
        assert r["lap_time_s"] == pytest.approx(fresh.time, rel=1e-6)
    assert table.rows[1]["lap_time_s"] > table.rows[0]["lap_time_s"]


# ---------------------------------------------------------------------- designs (issue 29)
def test_grid_of_two_parameters_writes_both_columns(fs, tmp_path):
    out = tmp_path / "grid.csv"
    table = fs.sweep({"aero.cda": [1.0, 1.2], "mass": [250.0, 280.0, 310.0]},
                  executor=ThreadPoolExecutor(2), out=out)
    back = SweepTable.from_csv(out)
    assert back.columns[:3] == ("aero.cda", "mass", "status") and "varies" not in back.columns
    # the full grid, the last parameter fastest, every cell of both columns filled
    assert [(r["aero.cda"], r["mass"]) for r in back.rows] == \
        [(c, m) for c in (1.0, 1.2) for m in (250.0, 280.0, 310.0)]
    assert all(r["success"] and r["label"] == "point mass, QSS, centre line" for r in back.rows)
    assert _times(back) == _times(table)


def test_one_at_a_time_rows_hold_every_parameter(fs, tmp_path):
    """Each row of a one-at-a-time design says which parameter it varies and holds the car's
    own value of the others; its lap is that of the car with only that parameter changed."""
    out = tmp_path / "oat.csv"
    params = {"aero.cda": [1.0, 1.6], "mass": [250.0, 330.0], "powertrain.max_power": [6e4]}
    table = fs.sweep(params, design_kind="oat", executor=ThreadPoolExecutor(2), out=out)
    back = SweepTable.from_csv(out)
    names = list(params)
    assert list(back.columns[:4]) == names + ["varies"]
    base = {n: float(fs.vehicle.get(n)) for n in names}
    assert [r["varies"] for r in back.rows] == ["aero.cda", "aero.cda", "mass", "mass",
                                                "powertrain.max_power"]
    c, m, p = (base[n] for n in names)
    # every cell filled: the varied value, or the car's own
    assert [tuple(r[n] for n in names) for r in back.rows] == \
        [(1.0, m, p), (1.6, m, p), (c, 250.0, p), (c, 330.0, p), (c, m, 6e4)]
    fresh = olap.solve_qss(fs.track, fs.vehicle.with_params({"mass": 330.0}))
    assert back.rows[3]["lap_time_s"] == fresh.time
    assert _times(back) == _times(table)


def test_cli_one_at_a_time_writes_every_column_and_resumes(tmp_path, capsys):
    """The issue's command: two parameters one at a time; --resume of its file then runs
    nothing and exits 0."""
    out = tmp_path / "s.csv"
    args = ["sweep", str(FS), "--param", "vehicle.aero.cda=0.6:1.2:2", "--param",
            "vehicle.mass=200:300:2", "--design", "oat"]
    assert main(args + ["--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "nan" not in text and "one at a time" in text
    rows = SweepTable.from_csv(out).rows
    assert len(rows) == 4 and all(r.get("aero.cda") is not None and r.get("mass") is not None
                                  for r in rows)
    before = out.read_text()
    assert main(args + ["--resume", str(out)]) == 0
    assert out.read_text() == before
    # half of it gone: --resume runs the rest and gives the same rows
    lines = before.splitlines()
    out.write_text("\n".join(lines[:3]) + "\n")
    assert main(args + ["--resume", str(out)]) == 0
    wall = lines[0].split(",").index("wall_s")

    def cells(text):
        return [[c for j, c in enumerate(r) if j != wall] for r in csv.reader(text.splitlines())]

    assert cells(out.read_text()) == cells(before)
    # a grid run cannot resume it (nor the other way round): one line, exit 2
    assert main(args[:-2] + ["--resume", str(out)]) == 2
    assert "its sweep is one-at-a-time, this run's a grid" in capsys.readouterr().err


def test_resume_of_one_at_a_time_runs_only_what_is_missing(fs, tmp_path, monkeypatch):
    out = tmp_path / "s.csv"
    params = {"mass": MASSES[:3], "aero.cda": [1.0, 1.2]}
    full = fs.sweep(params, design_kind="oat", executor=ThreadPoolExecutor(2), out=out)
    lines = out.read_text().splitlines()
    out.write_text("\n".join([lines[0], lines[1], lines[4]]) + "\n")  # variants 0 and 3 kept
    rec = Recorder()
    monkeypatch.setattr(sens, "_run_chunk", rec)
    again = fs.sweep(params, design_kind="oat", executor=ThreadPoolExecutor(2), out=out,
                  resume=True)
    assert sorted((v["varies"], v[v["varies"]]) for v in rec.ran) == \
        [("aero.cda", 1.2), ("mass", MASSES[1]), ("mass", MASSES[2])]
    assert _times(again) == _times(full)
    with pytest.raises(ProblemError, match="its sweep is one-at-a-time"):
        fs.sweep(params, executor=ThreadPoolExecutor(1), out=out, resume=True)
    # a row whose varies cell was edited is no row of this design
    text = out.read_text().splitlines()
    text[1] = text[1].replace(",mass,", ",aero.cda,", 1)
    out.write_text("\n".join(text) + "\n")
    with pytest.raises(ProblemError, match="line 2: varies = 'aero.cda' is not variant 0's "
                                           "'mass'"):
        fs.sweep(params, design_kind="oat", executor=ThreadPoolExecutor(1), out=out,
              resume=True)


# ---------------------------------------------------------------------- powertrain states
MINTIME_CAR = ROOT / "problems" / "vehicles" / "mintime_car_powertrain.toml"


def _close(a, b, path=""):
    """Dataclasses (or values) ``a`` and ``b`` equal, floats to 1e-12 relative."""
    import dataclasses

    if dataclasses.is_dataclass(a):
        assert type(a) is type(b), path
        for f in dataclasses.fields(a):
            if f.compare:
                _close(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif isinstance(a, tuple):
        assert len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{k}]")
    elif isinstance(a, float):
        assert a == pytest.approx(b, rel=1e-12), path
    else:
        assert a == b, path


@pytest.mark.parametrize("key, value, edit", [
    ("powertrain.battery.soc_min", 0.1, lambda b, t: b.update(soc_min=0.1)),
    ("powertrain.battery.max_current", 800.0, lambda b, t: b.update(max_current=800.0)),
    ("powertrain.battery.voltage", 720.0, lambda b, t: b.update(voltage=720.0)),
    ("powertrain.battery.resistance", 0.1, lambda b, t: b.update(resistance=0.1)),
    # the same cells: V_oc ~ Ns, R ~ Ns / Np, Q ~ Np, the cells' heat capacity ~ Ns Np
    ("powertrain.battery.cells_series", 150, lambda b, t: b.update(
        cells_series=150, voltage=700.0 * (150 / 176), resistance=0.125 * (150 / 176),
        capacity_kwh=41.0 * (150 / 176))),
    ("powertrain.battery.cells_parallel", 4, lambda b, t: b.update(
        cells_parallel=4, resistance=0.125 / (4 / 3), capacity_kwh=41.0 * (4 / 3))),
    ("powertrain.thermal.ambient_c", 35.0, lambda b, t: t.update(ambient_c=35.0)),
    ("powertrain.thermal.machine.t_max_c", 150.0, lambda b, t: t["machine"].update(t_max_c=150.0)),
    ("powertrain.thermal.inverter.heat_capacity", 5000.0,
     lambda b, t: t["inverter"].update(heat_capacity=5000.0)),
    ("powertrain.thermal.battery.heat_capacity", 4e5, lambda b, t: (
        t["battery"].pop("cell_heat_capacity"), t["battery"].update(heat_capacity=4e5))),
    ("powertrain.thermal.battery.conductance", 400.0,
     lambda b, t: t["battery"].update(conductance=400.0)),
    ("powertrain.thermal.loops.drive.flow", 0.1, lambda b, t: t["loops"]["drive"].update(flow=0.1)),
    ("powertrain.thermal.loops.battery.radiator_conductance", 300.0,
     lambda b, t: t["loops"]["battery"].update(radiator_conductance=300.0)),
    ("powertrain.thermal.loops.drive.t_max_c", 80.0,
     lambda b, t: t["loops"]["drive"].update(t_max_c=80.0)),
])
def test_a_state_figure_is_its_file_key(key, value, edit):
    """Each powertrain state figure a sweep sets (``olap.vehicle.state_figures``, the file's
    units) gives the car the vehicle file gives with that key so (the states, the chain's
    battery stage)."""
    import tomllib

    from olap.vehicle import load_vehicle
    from olap.vehicle.state_figures import figure_value, with_figures

    table = tomllib.loads(MINTIME_CAR.read_text())["vehicle"]
    car = load_vehicle(table)
    edit(table["powertrain"]["battery"], table["powertrain"]["thermal"])
    want = load_vehicle(table)
    got = with_figures(car, {key: value})
    _close(got.powertrain_states(), want.powertrain_states())
    _close(got.powertrain.battery, want.powertrain.battery)
    assert figure_value(got, key) == pytest.approx(value, rel=1e-12)
    assert got.structure_key() != car.structure_key()  # structure: an NLP of its own


def test_start_values_are_bounds_of_the_same_nlp():
    """A start temperature or SOC is the built NLP's bound (``with_state_start``): the same
    structure; beyond its limit it is an error naming the state."""
    from olap.errors import VehicleError
    from olap.vehicle import load_vehicle
    from olap.vehicle.state_figures import figure_value, with_figures

    car = load_vehicle(MINTIME_CAR)
    got = with_figures(car, {"powertrain.thermal.machine.t_start_c": 60.0,
                             "powertrain.battery.soc_start": 0.8})
    assert got.structure_key() == car.structure_key()
    assert got.powertrain_states().start()["T_machine"] == pytest.approx(333.15)
    assert figure_value(got, "powertrain.battery.soc_start") == 0.8
    with pytest.raises(VehicleError, match="T_machine"):
        with_figures(car, {"powertrain.thermal.machine.t_start_c": 180.0})


def test_ocp_sweep_over_state_figures_says_which_variant_built_its_nlp():
    """An OCP sweep over a limit (structure: each value its own NLP, ``nlp`` "built") and a
    start value (a bound: the NLP "shared"); every row is the car's own solve, with the states'
    columns: the final SOC, the machine's peak at most its limit (the bound's relaxation,
    1e-5 K) and the time at it."""
    from olap.vehicle import load_vehicle
    from olap.vehicle.state_figures import with_figures
    from test_powertrain_states import proto_table

    car = load_vehicle(proto_table())
    problem = Problem(name="estoril", track=olap.Track.from_file(
        ROOT / "tracks" / "estoril.toml", ds=10.0), vehicle=car)
    params = {"powertrain.thermal.machine.t_max_c": [150.0, 170.0],
              "powertrain.battery.soc_start": [0.9, 0.85]}
    table = problem.sweep(params, method="ocp", executor=ThreadPoolExecutor(1), chunks=1)
    assert [r["nlp"] for r in table.rows] == ["built", "shared", "built", "shared"]
    assert {"final_soc", "peak_T_machine_degC", "at_limit_s"} <= set(table.columns)
    for r in table.rows:
        assert r["success"], r["message"]
        limit = r["powertrain.thermal.machine.t_max_c"]
        assert r["peak_T_machine_degC"] <= limit + 1e-5
        fresh = olap.solve_ocp(problem.track, with_figures(car, {k: r[k] for k in params}))
        assert r["lap_time_s"] == pytest.approx(fresh.time, rel=1e-6)
        assert r["final_soc"] == pytest.approx(fresh.channels["soc"][-1], abs=1e-6)
    assert table.rows[0]["at_limit_s"] > 1.0  # the machine derates at its 150 degC
    assert table.rows[0]["lap_time_s"] > table.rows[2]["lap_time_s"]


@pytest.mark.parametrize("key, value", [("deploy_power_max_kw", 40.0),
                                        ("deploy_energy_per_lap_mj", 0.5),
                                        ("harvest_power_max_kw", 150.0)])
def test_a_hybrid_rule_is_its_file_key(key, value):
    """A hybrid's rule in the file's unit (kW, MJ) gives the car its file gives (the rules and
    the energy counters' caps); a value the file refuses is an error naming the key."""
    import tomllib

    from olap.errors import VehicleError
    from olap.vehicle import load_vehicle
    from olap.vehicle.state_figures import with_figures

    path = ROOT / "problems" / "vehicles" / "lmdh_hybrid.toml"
    table = tomllib.loads(path.read_text())["vehicle"]
    car = load_vehicle(table)
    table["powertrain"]["hybrid"][key] = value
    got, want = with_figures(car, {f"powertrain.hybrid.{key}": value}), load_vehicle(table)
    _close(got.powertrain.rules, want.powertrain.rules)
    _close(got.powertrain_states(), want.powertrain_states())
    with pytest.raises(VehicleError, match="deploy_power_max_kw .*> 0"):
        with_figures(car, {"powertrain.hybrid.deploy_power_max_kw": 0.0})
