"""No output half-written (issue 7): every file olap writes goes to a temporary file beside the
target and is renamed onto it at the end; an interruption (Ctrl-C, an error, a full disk) leaves
the old file, or none, and no temporary file."""
from __future__ import annotations

import csv
import errno
import json
from pathlib import Path

import pytest

import olap
import olap.qss
from olap import OlapError
from olap.util.fileio import atomic_path, write_text_atomic
from olap.cli import main
from olap.lap import Lap

from conftest import PAPER_PROBLEM

OLD = "s_m,t_s\n0,0\n"


def _listing(folder: Path) -> list:
    return sorted(p.name for p in folder.iterdir())


@pytest.fixture(scope="module")
def small_lap():
    return olap.solve_qss(olap.Track.circle(40.0, ds=2.0), olap.Vehicle())


def test_atomic_path_interrupted(tmp_path):
    target = tmp_path / "lap.csv"
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            assert tmp.parent == tmp_path and tmp.name.startswith(".lap.csv.")
            tmp.write_text("s_m,t_s\n0,0\n1,")  # half a file
            raise KeyboardInterrupt
    assert _listing(tmp_path) == []  # neither the target nor the temporary file


def test_atomic_path_keeps_the_old_file(tmp_path):
    target = tmp_path / "lap.csv"
    target.write_text(OLD)
    for exc in (KeyboardInterrupt, RuntimeError, SystemExit):
        with pytest.raises(exc):
            with atomic_path(target) as tmp:
                tmp.write_text("new, but only half")
                raise exc
        assert target.read_text() == OLD
        assert _listing(tmp_path) == ["lap.csv"]
    with atomic_path(target) as tmp:  # and a complete write replaces it
        tmp.write_text("s_m,t_s\n0,0\n1,2\n")
    assert target.read_text() == "s_m,t_s\n0,0\n1,2\n" and _listing(tmp_path) == ["lap.csv"]
    assert (target.stat().st_mode & 0o777) != 0o600  # the usual mode, not mkstemp's


def test_full_disk_is_an_olap_error(tmp_path, monkeypatch):
    target = tmp_path / "summary.json"
    target.write_text("{}\n")
    real = Path.write_text

    def half_then_full(self, data, *a, **kw):
        real(self, data[: len(data) // 2], *a, **kw)
        raise OSError(errno.ENOSPC, "No space left on device", str(self))

    monkeypatch.setattr(Path, "write_text", half_then_full)
    with pytest.raises(OlapError, match=r"summary.json: cannot write \(No space left on device"):
        write_text_atomic(target, json.dumps({"lap_time_s": 91.5}))
    monkeypatch.undo()
    assert target.read_text() == "{}\n" and _listing(tmp_path) == ["summary.json"]


def test_lap_csv_writer_interrupted_half_way(tmp_path, monkeypatch, small_lap):
    target = tmp_path / "lap.csv"
    target.write_text(OLD)
    real_writer = csv.writer

    class Dying:
        def __init__(self, *a, **kw):
            self.w, self.rows = real_writer(*a, **kw), 0

        def writerow(self, row):
            self.rows += 1
            if self.rows > len(small_lap.s) // 2:
                raise KeyboardInterrupt
            return self.w.writerow(row)

    monkeypatch.setattr(csv, "writer", Dying)
    with pytest.raises(KeyboardInterrupt):
        small_lap.to_csv(target)
    assert target.read_text() == OLD and _listing(tmp_path) == ["lap.csv"]


def test_lap_csv_interrupted_while_on_disk(tmp_path, monkeypatch, small_lap):
    """Ctrl-C with half the text in the temporary file: it goes, the old file stays."""
    target = tmp_path / "lap.csv"
    target.write_text(OLD)
    real = Path.write_text
    seen = []

    def half_then_interrupt(self, data, *a, **kw):
        real(self, data[: len(data) // 2], *a, **kw)
        seen.append(self.read_text())
        raise KeyboardInterrupt

    monkeypatch.setattr(Path, "write_text", half_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        small_lap.to_csv(target)
    monkeypatch.undo()
    # the temporary file did hold half a lap (after its label line)
    assert seen and seen[0].split("\n", 1)[1].startswith("s_m,t_s,")
    assert target.read_text() == OLD and _listing(tmp_path) == ["lap.csv"]


def test_cli_interrupted_in_the_solver(tmp_path, monkeypatch, capsys):
    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(olap.qss, "solve_qss", interrupted)
    out = tmp_path / "out"
    assert main(["solve", str(PAPER_PROBLEM), "--ds", "5", "--out", str(out)]) == 130
    assert "olap: interrupted" in capsys.readouterr().err
    assert not out.exists() or _listing(out) == []


def test_cli_interrupted_while_writing_the_lap(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "lap.csv").write_text(OLD)  # from an earlier run
    real = Lap.to_csv

    def half_written(self, path):
        with atomic_path(path) as tmp:
            real(self, tmp)  # the whole lap, to the temporary name
            text = tmp.read_text()
            tmp.write_text(text[: len(text) // 2])
            raise KeyboardInterrupt

    monkeypatch.setattr(Lap, "to_csv", half_written)
    assert main(["solve", str(PAPER_PROBLEM), "--ds", "5", "--out", str(out)]) == 130
    assert "olap: interrupted" in capsys.readouterr().err
    # the old lap is intact, no summary.json for a lap that was never written, no temp files
    assert _listing(out) == ["lap.csv"] and (out / "lap.csv").read_text() == OLD


def test_cli_completes_after_an_interrupted_run(tmp_path):
    out = tmp_path / "out"
    assert main(["solve", str(PAPER_PROBLEM), "--ds", "5", "--out", str(out)]) == 0
    assert _listing(out) == ["lap.csv", "summary.json"]
    rows = list(csv.reader((out / "lap.csv").open()))
    # the label line, the header, 837 nodes
    assert rows[1][:2] == ["s_m", "t_s"] and len(rows) == 839
