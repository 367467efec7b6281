"""Sweeps in Parquet (``olap sweep --out runs.parquet``, pyarrow): the same guarantees as the
CSV (rows written as they finish, a whole file after any interruption, --resume losing
nothing), and ``olap.read_sweep`` giving the same DataFrame from either file.

The kill test is a real one: the command line's process group gets SIGKILL (no Ctrl-C
handler runs, nothing is flushed) once the file holds some rows; the file left must read, and
--resume must end with every variant once, each with the value a run without a kill gives."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import olap
import olap.sweeps as sens
from olap.cli import main
from olap.frames import MissingDependency
from olap.problem import Problem
from olap.sweeps import SweepTable, read_sweep

from conftest import ROOT

pytest.importorskip("pyarrow", reason="pyarrow is not installed (pip install -e '.[test]')")
pytest.importorskip("pandas", reason="pandas is not installed (pip install -e '.[test]')")

FS = ROOT / "problems" / "fs_autocross.toml"
OLAP = [sys.executable, "-m", "olap.cli"]
real_run_chunk = sens._run_chunk


@pytest.fixture(scope="module")
def fs():
    return Problem.from_toml(FS)


def test_parquet_rows_stream_and_read_back_exactly(fs, tmp_path, monkeypatch):
    out = tmp_path / "s.parquet"
    seen = []

    def run(job, variants):  # while the sweep runs: the file already holds finished rows
        if out.exists():
            seen.append(len(SweepTable.from_csv(out)))
        return real_run_chunk(job, variants)

    monkeypatch.setattr(sens, "_run_chunk", run)
    cda = np.linspace(0.7, 0.9, 7)
    table = fs.sweep({"aero.cda": cda}, executor=ThreadPoolExecutor(1), chunk_size=1, out=out)
    assert seen and max(seen) >= 1
    back = SweepTable.from_csv(out)
    assert back.columns == table.columns and back.rows == table.rows  # every cell, exactly
    assert np.array_equal(back.column("aero.cda"), cda)
    assert not list(tmp_path.glob(".s.parquet*"))
    import pyarrow.parquet as pq

    assert pq.read_schema(out).metadata[b"olap"] == b"sweep"


def test_read_sweep_gives_the_same_frame_from_csv_and_parquet(fs, tmp_path):
    params = {"mass": [200.0, 210.0], "aero.cda": [0.8, 0.9]}
    a = fs.sweep(params, executor=ThreadPoolExecutor(2), out=tmp_path / "s.parquet")
    a.to_csv(tmp_path / "s.csv")
    pq_df, csv_df = olap.read_sweep(tmp_path / "s.parquet"), read_sweep(tmp_path / "s.csv")
    assert list(pq_df.columns) == list(a.columns) and len(pq_df) == 4
    assert pq_df.equals(csv_df)
    assert pq_df["variant"].tolist() == [0, 1, 2, 3] and pq_df["success"].all()


def test_parquet_resume_runs_only_what_is_missing_or_lost(fs, tmp_path, monkeypatch):
    out = tmp_path / "s.parquet"
    params = {"mass": [200.0 + 10 * k for k in range(6)]}
    full = fs.sweep(params, executor=ThreadPoolExecutor(2), out=out)
    kept = [dict(full.rows[0]), dict(full.rows[2]), dict(full.rows[3], status="lost",
                                                         success=False)]
    SweepTable(full.columns, kept).to_parquet(out)
    ran = []

    def run(job, variants):
        ran.extend(v["mass"] for v in variants)
        return real_run_chunk(job, variants)

    monkeypatch.setattr(sens, "_run_chunk", run)
    again = fs.sweep(params, executor=ThreadPoolExecutor(2), out=out, resume=True)
    assert sorted(ran) == [210.0, 230.0, 240.0, 250.0]
    assert [r["lap_time_s"] for r in again.rows] == [r["lap_time_s"] for r in full.rows]
    assert [r["variant"] for r in SweepTable.from_csv(out).rows] == list(range(6))


def test_parquet_sweep_killed_halfway_and_resumed_has_every_variant_once(fs, tmp_path):
    out = tmp_path / "runs.parquet"
    n = 400
    args = ["sweep", str(FS), "--param", f"mass=200:300:{n}", "--chunk-size", "4", "--quiet"]
    proc = subprocess.Popen(OLAP + args + ["--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        # no deadline: the sweep either writes its first rows or ends (then nothing is killed
        # halfway and the assertion below says so)
        while not out.exists():
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its pool: nothing runs a handler
        proc.communicate()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    done = SweepTable.from_csv(out).rows  # a whole Parquet file
    assert 0 < len(done) < n, len(done)
    assert main(args + ["--resume", str(out)]) == 0
    rows = SweepTable.from_csv(out).rows
    assert [r["variant"] for r in rows] == list(range(n))  # every variant, once, in order
    assert all(r["success"] for r in rows)
    reference = fs.sweep({"mass": np.linspace(200.0, 300.0, n)},
                         executor=ThreadPoolExecutor(2))
    assert [r["lap_time_s"] for r in rows] == [r["lap_time_s"] for r in reference.rows]
    kept = {r["variant"]: r for r in done}
    assert all(rows[k] == kept[k] for k in kept)  # the rows before the kill were not re-run


def test_without_pyarrow_a_parquet_sweep_is_one_line_before_it_runs(fs, tmp_path, monkeypatch,
                                                                   capsys):
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    ran = []
    monkeypatch.setattr(sens, "_run_chunk", lambda job, variants: ran.append(1))
    with pytest.raises(MissingDependency, match=r"pip install 'olap\[parquet\]'"):
        fs.sweep({"mass": [200.0]}, executor=ThreadPoolExecutor(1), out=tmp_path / "s.parquet")
    assert ran == []
    assert main(["sweep", str(FS), "--param", "mass=200,210", "--out",
                 str(tmp_path / "s.parquet")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'olap[parquet]'" in err[0], err


def test_a_file_that_is_not_parquet_is_one_error(tmp_path):
    bad = tmp_path / "x.parquet"
    bad.write_text("status,variant\n")
    with pytest.raises(olap.ProblemError, match="cannot read it as a Parquet sweep file"):
        SweepTable.from_csv(bad)
