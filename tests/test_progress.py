"""Progress on long work (olap.progress): the live IPOPT line through the intermediate
callback (the same solve with or without it; Ctrl-C still stops it), bars with ETA, and the
rule: only on a terminal, never with --quiet or when stderr is not one (CLI runs in a pty)."""
from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from olap import progress
from olap.ocp import LapOCP
from olap.problem import Problem
from olap.qss import solve_qss

from conftest import PAPER_PROBLEM, read_terminal

ROOT = Path(__file__).resolve().parent.parent


class Tty(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self):
        return True


@pytest.fixture(scope="module")
def problem():
    return Problem.from_toml(PAPER_PROBLEM, ds=5.0)


def test_wanted_only_on_a_terminal_and_never_when_quiet():
    assert progress.wanted(stream=Tty())
    assert not progress.wanted(stream=io.StringIO())
    with progress.quiet():
        assert not progress.wanted(stream=Tty())
        with progress.quiet(False):  # an inner block cannot undo an outer --quiet
            assert not progress.wanted(stream=Tty())
    assert progress.wanted(True, stream=io.StringIO())
    assert not progress.wanted(False, stream=Tty())


def test_ipopt_line_shows_iterations_and_changes_nothing_of_the_solve(problem):
    qss = solve_qss(problem.track, problem.vehicle)
    ocp = LapOCP(problem.track, problem.vehicle, line="fixed")
    plain = ocp.solve(problem.vehicle, warm_start=qss)
    out = Tty()
    with progress.ipopt_lines("OCP fixed line", stream=out, interval=0.0) as mon:
        shown = ocp.solve(problem.vehicle, warm_start=qss)
    text = out.getvalue()
    assert plain.success and shown.success
    # the callback only reads: the same iterates, so the same iterations and lap, bit for bit
    assert shown.iterations == plain.iterations
    assert shown.time == plain.time
    assert mon.iteration == plain.iterations + 1  # IPOPT calls back at iteration 0 too
    lines = [x for x in text.split("\r") if x.strip()]
    assert len(lines) == mon.iteration  # interval 0: one update per iteration
    assert lines[0].startswith("OCP fixed line: iteration   1, objective ")
    assert "infeasibility" in lines[-1] and lines[-1].rstrip().endswith(" s")
    # the last update's violation is the converged one: below IPOPT's tolerance (1e-6 on the
    # scaled rows; the rows here are those, unscaled only by their bounds)
    assert mon.violation < 1e-5
    assert text.endswith("\r")  # the line is cleared when the block ends
    assert text.rsplit("\r", 2)[-2].strip() == ""


def test_no_line_when_not_a_terminal(problem):
    qss = solve_qss(problem.track, problem.vehicle)
    out = io.StringIO()
    with progress.ipopt_lines(stream=out) as mon:
        lap = LapOCP(problem.track, problem.vehicle).solve(problem.vehicle, warm_start=qss)
    assert mon is None and out.getvalue() == "" and lap.success


def test_ctrl_c_during_a_monitored_solve_stops_it_at_once(problem, default_sigint):
    """A SIGINT while the callback runs: IPOPT stops at that iteration and the caller gets
    the KeyboardInterrupt (not a failed lap, and no retry)."""
    qss = solve_qss(problem.track, problem.vehicle)
    ocp = LapOCP(problem.track, problem.vehicle, line="free")
    full = ocp.solve(problem.vehicle, warm_start=qss).iterations

    class Slow(Tty):  # every update takes 50 ms: the signal lands inside the callback
        def write(self, text):
            time.sleep(0.05)
            return super().write(text)

    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    with pytest.raises(KeyboardInterrupt):
        with progress.ipopt_lines(stream=Slow(), interval=0.0) as mon:
            timer.start()
            ocp.solve(problem.vehicle, warm_start=qss)
    timer.join()
    assert mon.solves == 1  # not retried
    assert mon.iteration < full  # stopped before the end


def test_bar_counts_to_stderr_and_takes_the_ipopt_line(problem, capsys):
    qss = solve_qss(problem.track, problem.vehicle)
    with progress.bar(2, "demo", unit="step", enabled=True) as bar:
        with progress.ipopt_lines(enabled=True):
            LapOCP(problem.track, problem.vehicle).solve(problem.vehicle, warm_start=qss)
        bar.update()
        bar.write("between")
        bar.update()
    cap = capsys.readouterr()
    assert "between" in cap.out and "demo" not in cap.out  # the bar stays off stdout
    assert "demo: 1/2" in cap.err and "iteration" in cap.err
    with progress.bar(2, "quiet", enabled=False) as bar:
        bar.update(2)
        bar.write("line")
    cap = capsys.readouterr()
    assert cap.err == "" and cap.out == "line\n"


def test_sweep_bar(problem, capsys):

    with ThreadPoolExecutor(2) as pool:
        table = problem.sweep({"vehicle.mass": [950.0, 1050.0]}, executor=pool, progress=True)
    assert len(table) == 2
    err = capsys.readouterr().err
    assert "sweep: 0/2" in err  # shown at once (then at most ten updates a second)
    assert err.endswith("\r") and err.rsplit("\r", 2)[-2].strip() == ""  # cleared at the end
    with ThreadPoolExecutor(2) as pool, progress.quiet():
        problem.sweep({"vehicle.mass": [950.0, 1050.0]}, executor=pool)
    assert capsys.readouterr().err == ""


def _run_in_pty(args, cwd):
    """Run the CLI with stderr on a pseudo-terminal: (exit code, stdout, what the terminal
    showed)."""
    import pty

    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "olap.cli", *args], cwd=cwd,
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave)
    os.close(slave)
    shown = read_terminal(master)
    out = proc.stdout.read()
    proc.wait(timeout=300)
    os.close(master)
    return proc.returncode, out.decode(), shown.decode(errors="replace")


@pytest.mark.skipif(sys.platform == "win32", reason="needs a pseudo-terminal")
def test_cli_shows_the_line_on_a_terminal_only(tmp_path):
    args = ["solve", str(PAPER_PROBLEM), "--method", "ocp", "--ds", "5", "--out",
            str(tmp_path / "a")]
    rc, out, tty = _run_in_pty(args, tmp_path)
    assert rc == 0 and "OCP fixed line: iteration" in tty and "infeasibility" in tty
    assert "iteration" not in out  # stdout (the tables) is the same as without
    rc, out_q, tty_q = _run_in_pty(args + ["--quiet"], tmp_path)
    assert rc == 0 and "iteration" not in tty_q
    run = subprocess.run([sys.executable, "-m", "olap.cli", *args], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and run.stderr == ""  # a pipe: nothing
    strip = (lambda text: [x for x in text.splitlines() if "solve" not in x.lower()])
    assert strip(out) == strip(out_q) == strip(run.stdout)


@pytest.mark.skipif(sys.platform == "win32", reason="needs a pseudo-terminal")
def test_cli_gradients_bar_on_a_terminal(tmp_path):
    rc, out, tty = _run_in_pty(["gradients", "--ds", "5", "--param", "mass"], tmp_path)
    assert rc == 0, out
    assert "gradients: 0/2" in tty and "gradients: 1/2" in tty and "iteration" in tty
    assert "mass" in out and "gradients:" not in out  # the table on stdout, the bar not
