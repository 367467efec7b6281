"""The interactive lap report (olap.report): what it reads (lap CSVs of olap solve, laps,
measured laps), what it computes (energy traces against eq. 1), that it is one self-contained
HTML file under 5 MB for the default problem, and the CLI (olap solve --report, olap report).
The browser side (rendering, the linked cursor) is tests/test_report_browser.py."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from olap.cli import main
from olap.lap.energy import energy
from olap.errors import OlapError
from olap.measured import MeasuredLap
from olap.problem import Problem

from conftest import PAPER_PROBLEM

ROOT = Path(__file__).resolve().parent.parent


def test_import_olap_loads_no_plotting_or_browser_library():
    code = ("import sys, olap; olap.tracks; olap.progress; "
            "print([m for m in ('bokeh', 'matplotlib', 'playwright', 'tqdm', 'pooch', 'casadi') "
            "if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"


def test_missing_extra_is_a_one_line_error(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "bokeh", None)  # import bokeh -> ImportError
    from olap import report

    with pytest.raises(OlapError, match=r"pip install 'olap\[report\]'"):
        report.require()
    lap = tmp_path / "lap.csv"
    lap.write_text("s_m,t_s,v_mps\n0,0,10\n1,0.1,10\n")
    assert main(["report", str(lap), "-o", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err
    assert err == "olap: error: olap report needs the report extra (Bokeh): pip install " \
                  "'olap[report]'\n"
    # olap solve --report says so before it solves anything
    assert main(["solve", "--report", str(tmp_path / "r.html"), "--out", str(tmp_path / "o")]) == 2
    assert "--report needs the report extra" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


bokeh = pytest.importorskip("bokeh")  # the rest needs the extra  # noqa: E402

from olap import report  # noqa: E402


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """olap solve of the paper's point-mass problem, --method both --line free, with --report."""
    out = tmp_path_factory.mktemp("default")
    rc = main(["solve", str(PAPER_PROBLEM), "--method", "both", "--line", "free", "--out", str(out),
               "--report", str(out / "lap.html"), "--quiet"])
    assert rc == 0
    return out


def test_default_report_is_self_contained_and_small(default_run):
    path = default_run / "lap.html"
    size = path.stat().st_size
    assert size < report.MAX_BYTES, size  # the budget: under 5 MB
    text = path.read_text(encoding="utf-8")
    # no script, style or font from the network: no tag of the page has a src or href
    # (BokehJS's own code names a CDN for MathJax, used only by math text, which the report
    # has none of: the browser test checks that the page makes no request at all)
    tags = re.sub(r"(<script[^>]*>).*?(</script>)", r"\1\2", text, flags=re.S)
    assert re.findall(r"""(?:src|href)\s*=\s*["'](?:https?:|//)""", tags) == []
    assert "cdn.bokeh.org" not in text
    assert text.count("<script") >= 2  # BokehJS inlined, and the document
    for name in ("speed", "map", "gg", "cursor_0", "cursor_1", "readout", "energy_split"):
        assert f'"{name}"' in text
    # the problem's [reference]: the real lap's column of the summary, and each lap's deltas
    assert "real lap: ADESS-03 LMP3" in text and "&lt;th&gt;real lap&lt;/th&gt;" in text
    assert text.count("vs real lap") >= 3  # lap time, top and average speed


def test_csv_round_trip(default_run):
    """read_lap_csv gives back Lap.to_csv's columns and takes the label and status from
    summary.json beside the file. The CSV keeps 6 significant digits ('%.6g'): a relative
    error of at most 5e-6 (half a unit of the 6th digit), the tolerance here."""
    problem = Problem.from_toml(PAPER_PROBLEM)
    from olap.qss import solve_qss

    lap = solve_qss(problem.track, problem.vehicle)
    got = report.read_lap_csv(default_run / "lap_qss.csv", vehicle=problem.vehicle)
    assert got.label == "point mass, QSS, centre line" and got.status == "ok"
    assert got.method == "qss"
    np.testing.assert_allclose(got.s, lap.s, rtol=5e-6, atol=1e-9)
    np.testing.assert_allclose(got.v, lap.v, rtol=5e-6)
    np.testing.assert_allclose(got.channels["drive"], lap.drive, rtol=5e-6, atol=1e-9)
    # the energy of the profile read back: that of the lap, to the CSV's 6 digits
    assert got.energy.traction == pytest.approx(energy(lap, problem.vehicle).traction, rel=1e-5)
    ocp = report.read_lap_csv(default_run / "lap_ocp.csv")
    assert ocp.label == "point mass, OCP, free line" and ocp.status == "Solve_Succeeded"
    assert ocp.iterations


def test_cumulative_drive_work_is_the_traction_energy():
    """The energy trace: sum of drive_i L_i over the segments. For a QSS lap the drive force
    is max(F, 0) of eq. 1 per segment (olap.lap.make_lap), so its total is the traction
    energy of olap.lap.energy exactly (round-off only)."""
    from olap.qss import solve_qss

    problem = Problem.from_toml(PAPER_PROBLEM)
    lap = solve_qss(problem.track, problem.vehicle)
    rl = report.from_lap(lap)
    w = report._cumulative_work(rl, "drive")
    assert np.all(np.diff(w) >= 0)
    assert w[-1] == pytest.approx(energy(lap).traction, rel=1e-12)
    wb = report._cumulative_work(rl, "brake")
    assert wb[-1] == pytest.approx(energy(lap).braking, rel=1e-12)


@pytest.mark.parametrize("text, match", [
    ("", "empty file"),
    ("x,y\n1,2\n3,4\n", "no column s_m, t_s, v_mps"),
    ("s_m,t_s,v_mps\n0,0,10\n1,abc,10\n", "row 3, column t_s: 'abc' is not a number"),
    ("s_m,t_s,v_mps\n0,0,10\n0,0.1,10\n", "row 3, column s_m: distance must increase"),
    ("s_m,t_s,v_mps\n0,0,10\n", "1 data rows"),
    ("s_m,t_s,v_mps\n0,0,10\n1,,10\n", "row 3, column t_s: empty"),
])
def test_bad_lap_csv_names_file_row_and_column(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(OlapError, match=match) as err:
        report.read_lap_csv(path)
    assert str(path) in str(err.value)


def test_failed_lap_is_named_not_drawn_and_measured_is_scaled():
    from dataclasses import replace

    from olap.qss import solve_qss

    problem = Problem.from_toml(PAPER_PROBLEM, ds=5.0)
    lap = solve_qss(problem.track, problem.vehicle)
    failed = replace(lap, success=False, status="Maximum_Iterations_Exceeded",
                     message="stopped", method="ocp", info={"line": "free"})
    n = 300
    measured = MeasuredLap.from_arrays(np.full(n, 40.0), distance=np.linspace(0, 4000, n))
    # laid on the reference lap by olap.calibration.alignment (the fit's alignment;
    # align="scale": from the track's start, the distance scaled to the lap's): it spans the lap
    # to one sample's spacing
    layout, shown = report.build([lap, failed], track=problem.track, measured=measured,
                                 align="scale")
    assert [x.label for x in shown] == ["point mass, QSS, centre line", "measured"]
    assert shown[1].length == pytest.approx(lap.length, abs=lap.length / n + 1e-6)
    assert "aligned to point mass, QSS, centre line: start 0.0 m, distance x1.04" in shown[1].note
    head = layout.select_one({"name": "header"}).text
    assert "not shown" in head and "Maximum_Iterations_Exceeded" in head
    with pytest.raises(OlapError, match="no lap to report"):
        report.build([failed])


def test_long_laps_are_thinned_for_display_only():
    n = report.MAX_POINTS * 2 + 7
    s = np.linspace(0, 20000, n)
    lap = report.ReportLap(label="long", s=s, t=s / 50.0, v=np.full(n, 50.0), x=s, y=0 * s)
    cols = report._columns(lap, lap)
    assert len(cols["s"]) == report.MAX_POINTS
    assert cols["s"][0] == 0 and cols["s"][-1] == np.float32(20000)
    layout, _ = report.build([lap])
    assert "drawn at" in layout.select_one({"name": "header"}).text


def test_labels_must_be_unique_and_one_per_lap():
    s = np.linspace(0, 100, 11)
    lap = report.ReportLap(label="a", s=s, t=s / 10, v=np.full(11, 10.0))
    with pytest.raises(OlapError, match="two laps labelled 'a'"):
        report.build([lap, lap])
    with pytest.raises(OlapError, match="1 labels for 2 laps"):
        report.build([lap, lap], labels=["x"])


def test_cli_report_of_lap_csvs(default_run, tmp_path, capsys):
    out = tmp_path / "r.html"
    assert main(["report", str(default_run / "lap_qss.csv"), str(default_run / "lap_ocp.csv"),
                 "-o", str(out), "--problem", str(PAPER_PROBLEM)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    text = out.read_text(encoding="utf-8")
    assert "point mass, OCP, free line" in text and '"energy_split"' in text
    assert "Estoril" in text
    # without the car there is no energy split, and the report says why
    assert main(["report", str(default_run / "lap_qss.csv"), "-o", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    assert '"energy_split"' not in text and "needs the car" in text
    assert main(["report", str(default_run / "lap_qss.csv"), "--label", "a", "--label", "b",
                 "-o", str(out)]) == 2
    assert "--label given 2 times for 1 lap CSVs" in capsys.readouterr().err


def test_summary_json_of_the_default_run_matches_the_report(default_run):
    summary = json.loads((default_run / "summary.json").read_text())
    text = (default_run / "lap.html").read_text(encoding="utf-8")
    for rec in summary["laps"].values():
        assert rec["lap_time"] in text  # the summary table's lap times are the run's


def test_cli_report_overlays_a_measured_lap(default_run, tmp_path):
    # a log 0.8 % short of the track, not the track's (a sine): laid on it by the alignment
    # (olap.calibration.alignment, as olap fit and olap validate do), which says how, and that
    # it is poor
    s = np.linspace(0.0, 4150.0, 500)
    log = tmp_path / "log.csv"
    log.write_text("distance_m,speed_kmh\n" + "\n".join(f"{a:.2f},{150 + 50 * np.sin(a / 300):.2f}"
                                                       for a in s))
    out = tmp_path / "m.html"
    assert main(["report", str(default_run / "lap_qss.csv"), "--measured", str(log),
                 "-o", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    assert "aligned to" in text and "distance x" in text and "measured" in text
    assert "matches the simulated lap poorly" in text


def test_rpm_trace_breaks_at_every_gear_change(default_run):
    """Drawn joined, a braking zone's downshifts (one every 20-30 m) are a saw of vertical
    lines; the trace drawn is broken where the gear changes and is the rpm everywhere else."""
    lap = report.read_lap_csv(default_run / "lap_qss.csv")
    col = report._columns(lap, lap)
    gear, rpm, drawn = col["gear"], col["rpm"], col["rpm_drawn"]
    shifts = np.nonzero(np.diff(gear) != 0)[0] + 1
    assert len(shifts) > 20  # Estoril: 13 corners, several shifts each
    assert np.all(np.isnan(drawn[shifts]))
    keep = np.ones(len(rpm), bool)
    keep[shifts] = False
    assert np.array_equal(drawn[keep], rpm[keep])


def test_the_readout_is_laid_out_before_the_first_hover(default_run):
    """The readout's table is there from the start, a row per lap and every column, so that
    filling it in moves nothing (tests/test_report_browser.py checks the pixels)."""
    laps = [report.read_lap_csv(default_run / n) for n in ("lap_qss.csv", "lap_ocp.csv")]
    layout, shown = report.build(laps)
    div = layout.select_one({"name": "readout"})
    rows = re.findall(r"<tr>", div.text)
    cells = re.findall(r"<t[dh][ >]", div.text)
    assert len(rows) == 1 + len(shown) and len(cells) == 9 * (1 + len(shown))
    assert div.height >= report.READOUT_ROW_PX * (1 + len(shown))
    # the table the cursor writes has the same columns
    assert report._CURSOR_JS.count("<th>") == 9


# ---------------------------------------------------------------------- powertrain states
def _states_car():
    from olap.vehicle import load_vehicle
    from test_powertrain_states import proto_table

    return load_vehicle(proto_table())


def _named(layout, name):
    return [m for m in layout.select({"name": name})]


def test_a_car_with_states_gets_the_states_section(tmp_path):
    """SOC and every temperature against distance with their limits (Spans at the window and
    at each limit), on the traces' distance axis and cursor (a span each), and the table of the
    final SOC and the peaks against their limits: a QSS lap of the small-pack car empties it
    below its window and overheats the machine (EXCEEDED), as olap.lap.states counts it; the
    same from its lap CSV read with the car. A car without states has no such section."""
    import olap
    from bokeh.models import Span

    from olap.lap.states import state_summary
    from olap.report import build, read_lap_csv

    car = _states_car()
    track = olap.Track.from_file(ROOT / "tracks" / "estoril.toml", ds=10.0)
    q = olap.solve_qss(track, car)
    layout, shown = build([q], track=track)
    soc, temps = _named(layout, "soc")[0], _named(layout, "temperatures")[0]
    spans = lambda p: sorted(round(s.location, 6) for s in p.select({"type": Span})  # noqa: E731
                             if s.dimension == "width")
    assert spans(soc) == [0.2, 0.95]
    assert spans(temps) == [50.0, 90.0, 170.0]  # cells, the loop, the machine (degC)
    assert _named(layout, "span_soc") and _named(layout, "span_temperatures")
    assert soc.x_range is _named(layout, "speed")[0].x_range
    table = _named(layout, "states")[0].text
    rows = state_summary(q)
    assert [r[0] for r in rows] == ["final SOC", "peak T_machine", "peak T_battery",
                                    "peak T_coolant_drive"]
    assert table.count("EXCEEDED") == sum(not r[-1] for r in rows) >= 2
    assert f"{rows[0][1]:.4f}" in table
    path = tmp_path / "lap.csv"
    q.to_csv(path)
    back = read_lap_csv(path, vehicle=car)
    assert [r[0] for r in back.states.rows] == [r[0] for r in rows]
    for (_, a, *_), (_, b, *_) in zip(back.states.rows, rows):
        assert a == pytest.approx(b, rel=1e-6)  # the CSV's printed digits
    plain, _ = build([olap.solve_qss(track, olap.load_vehicle(
        ROOT / "problems" / "vehicles" / "electric_prototype.toml"))], track=track)
    assert not _named(plain, "soc") and not _named(plain, "states")


def test_a_hybrid_report_has_its_power_split():
    """The LMDh's OCP lap: the engine's and the machine's drive force against distance, and
    its energies per lap against their caps in the table (held)."""
    import olap
    from olap.report import build

    pb = Problem.from_toml(ROOT / "problems" / "lmdh_estoril.toml", ds=10.0,
                           overrides=["track.check_mesh=false"])
    lap = olap.solve_ocp(pb.track, pb.vehicle)
    assert lap.success
    layout, _ = build([lap], track=pb.track)
    split = _named(layout, "power_split")[0]
    fields = {r.glyph.y for r in split.renderers}
    assert fields == {"ice_N", "deploy_N"}
    src = _named(layout, "states_0")[0]
    assert np.nanmax(src.data["deploy_N"]) == pytest.approx(
        np.max(lap.channels["deploy_N"]) / 1e3, rel=1e-6)
    table = _named(layout, "states")[0].text
    assert "deploy energy" in table and "EXCEEDED" not in table
