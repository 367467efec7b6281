"""olap.plots: every figure function returns a Figure with the expected artists, for a QSS and
an OCP (free line) lap of the default problem at ds = 5 m; write_figures writes PNGs atomically."""
from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.figure import Figure

import olap
from olap import plots
from olap.measured import MeasuredLap
from olap.problem import Problem, default_problem_path
from olap.vehicle import G

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def problem():
    return Problem.from_toml(default_problem_path(), ds=5.0)


@pytest.fixture(scope="module")
def qss(problem):
    return olap.solve_qss(problem.track, problem.vehicle)


@pytest.fixture(scope="module")
def ocp(problem, qss):
    lap = olap.solve_ocp(problem.track, problem.vehicle, line="free", warm_start=qss,
                         print_level=0)
    assert lap.success, lap.status
    return lap


@pytest.fixture(scope="module", params=["qss", "ocp"])
def lap(request, qss, ocp):
    return {"qss": qss, "ocp": ocp}[request.param]


def labelled_lines(ax):
    return [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def texts(ax):
    return [t.get_text() for t in ax.texts]


def test_plots_never_import_pyplot():
    code = ("import sys, olap.plots, olap.measured; "
            "sys.exit(1 if 'matplotlib.pyplot' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_speed_profile(qss, ocp, problem):
    fig = plots.speed_profile([qss, ocp])
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    lines = labelled_lines(ax)
    assert len(lines) == 2
    np.testing.assert_allclose(lines[0].get_ydata(), qss.v * 3.6)
    np.testing.assert_allclose(lines[1].get_xdata(), ocp.s)
    assert "[km/h]" in ax.get_ylabel() and "[m]" in ax.get_xlabel()
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend[0].startswith("QSS") and legend[1].startswith("OCP free")
    n = len(problem.track.corners())
    assert n >= 10
    assert [f"T{k}" for k in range(1, n + 1)] == texts(ax)
    assert not texts(plots.speed_profile(qss, corners=False).axes[0])
    fig = plots.speed_profile([qss], labels=["mine"])
    assert fig.axes[0].get_legend().get_texts()[0].get_text() == "mine"
    with pytest.raises(ValueError):
        plots.speed_profile([qss, ocp], labels=["one"])


def test_track_map(lap):
    fig = plots.track_map(lap)
    ax = fig.axes[0]
    lcs = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert len(lcs) == 1
    assert lcs[0].colorbar is not None
    assert "Speed [km/h]" in lcs[0].colorbar.ax.get_ylabel()
    np.testing.assert_allclose(lcs[0].get_array(), 0.5 * (lap.v[:-1] + lap.v[1:]) * 3.6)
    assert ax.get_aspect() == 1.0
    tr = lap.track
    # the two edges are the centre line +- the widths along the normal
    left = tr.x - tr.w_left * np.sin(tr.heading)
    assert any(np.allclose(ln.get_xdata(), left) for ln in ax.get_lines())
    free = lap.method == "ocp"
    assert ("racing line" in ax.get_title()) == free
    assert (ax.get_legend() is not None) == free  # centre line drawn beside the racing line
    assert {str(k) for k in range(1, len(tr.corners()) + 1)} <= set(texts(ax))
    seg = lcs[0].get_segments()
    np.testing.assert_allclose(seg[0][0], [lap.x[0], lap.y[0]])


def test_track_map_other_channels(qss):
    fig = plots.track_map(qss, color="ax")
    lc = [c for c in fig.axes[0].collections if isinstance(c, LineCollection)][0]
    assert "[g]" in lc.colorbar.ax.get_ylabel()
    with pytest.raises(ValueError, match="allowed"):
        plots.track_map(qss, color="colour")


def test_gg_envelope_matches_the_vehicle(problem):
    car = problem.vehicle
    v = 40.0
    ay, drive, brake = plots.gg_envelope(car, v)
    m = car.mass_long
    fxm, fym = car.tyre_limits(v)
    res = car.resistance(v)
    mid = len(ay) // 2
    assert ay[mid] == pytest.approx(0.0, abs=1e-9)
    assert ay[-1] == pytest.approx(fym / car.mass)
    assert brake[mid] == pytest.approx(-(fxm + res) / m)
    assert drive[mid] == pytest.approx((min(car.drive_force(v), fxm) - res) / m)
    # at the lateral limit no tyre force is left: drive and brake meet at -resistance / m
    assert drive[-1] == pytest.approx(-res / m) and brake[0] == pytest.approx(-res / m)
    assert np.all(drive >= brake - 1e-12)


def test_gg_diagram(lap, problem):
    fig = plots.gg_diagram(problem.vehicle, 40.0, lap=lap)
    ax = fig.axes[0]
    env = labelled_lines(ax)
    assert len(env) == 1 and "40 m/s" in env[0].get_label()
    sc = [c for c in ax.collections if isinstance(c, PathCollection)]
    assert len(sc) == 1 and len(sc[0].get_offsets()) == len(lap.s)
    assert sc[0].colorbar is not None  # points coloured by speed
    np.testing.assert_allclose(sc[0].get_offsets()[:, 0], lap.ay / G)
    assert "[g]" in ax.get_xlabel() and "[g]" in ax.get_ylabel()
    # only the points near the speeds asked for
    fig = plots.gg_diagram(problem.vehicle, [30.0, 50.0], lap=lap, near=1.0)
    ax = fig.axes[0]
    assert len(labelled_lines(ax)) == 2
    sc = [c for c in ax.collections if isinstance(c, PathCollection)]
    n_near = sum(int(np.sum(np.abs(lap.v - u) <= 1.0)) for u in (30.0, 50.0))
    assert sum(len(c.get_offsets()) for c in sc) == n_near
    # the vehicle alone
    assert len(labelled_lines(plots.gg_diagram(problem.vehicle, 40.0).axes[0])) == 1


def test_qss_points_inside_their_own_envelope(qss, problem):
    """The QSS lap never asks for more lateral grip than the vehicle has at its speed."""
    car = problem.vehicle
    assert np.all(np.abs(qss.ay) <= car.ay_max(qss.v) * (1 + 1e-9))


def test_ggv_surface(problem, qss):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plots.ggv_surface(problem.vehicle, speeds=np.linspace(10, 70, 7), lap=qss)
    ax = fig.axes[0]
    assert ax.name == "3d"
    assert any(isinstance(c, Poly3DCollection) for c in ax.collections)
    assert "Speed" in ax.get_zlabel()
    assert isinstance(plots.ggv_surface(problem.vehicle), Figure)


def test_accel_traces(qss, ocp):
    fig = plots.accel_traces([qss, ocp])
    ax_long, ax_lat = fig.axes[:2]
    assert len(labelled_lines(ax_long)) == 2 and len(labelled_lines(ax_lat)) == 2
    np.testing.assert_allclose(labelled_lines(ax_long)[0].get_ydata(), qss.ax / G)
    np.testing.assert_allclose(labelled_lines(ax_lat)[1].get_ydata(), ocp.ay / G)
    assert "[g]" in ax_long.get_ylabel() and "[m]" in ax_lat.get_xlabel()


def test_aero_traces(qss, ocp, problem):
    fig = plots.aero_traces([qss, ocp])
    drag, down = fig.axes[:2]
    a = problem.vehicle.aero
    np.testing.assert_allclose(labelled_lines(drag)[0].get_ydata(),
                               0.5 * a.rho * a.cda * qss.v ** 2)
    np.testing.assert_allclose(labelled_lines(down)[1].get_ydata(),
                               0.5 * a.rho * a.cla * ocp.v ** 2)
    weight = [ln for ln in labelled_lines(down) if "static weight" in ln.get_label()]
    assert len(weight) == 1
    assert "[N]" in drag.get_ylabel() and "[N]" in down.get_ylabel()


def test_energy_split(qss, ocp, problem):
    es = [olap.energy(qss, problem.vehicle), olap.energy(ocp, problem.vehicle)]
    fig = plots.energy_split(es, ["QSS", "OCP"])
    trac, net = fig.axes[:2]
    assert len(trac.patches) == 8 and len(net.patches) == 8  # 4 terms x 2 laps
    heights = [p.get_height() for p in trac.containers[0]]
    np.testing.assert_allclose(heights, [es[0].traction_split[k] / 3.6e6
                                         for k in ("inertia", "aero", "rolling", "grade")])
    heights = [p.get_height() for p in net.containers[1]]
    np.testing.assert_allclose(heights, [es[1].net_split[k] / 3.6e6
                                         for k in ("inertia", "aero", "rolling", "grade")])
    assert "[kWh]" in trac.get_ylabel()
    assert [t.get_text() for t in trac.get_xticklabels()] == ["Inertia", "Aero", "Rolling",
                                                                "Grade"]
    assert len(plots.energy_split(es[0]).axes[0].patches) == 4


def test_time_delta(qss, ocp):
    fig = plots.time_delta(qss, ocp)
    ax = fig.axes[0]
    line = labelled_lines(ax)[0] if labelled_lines(ax) else ax.get_lines()[0]
    y = line.get_ydata()
    assert y[0] == pytest.approx(0.0, abs=1e-9)
    assert y[-1] == pytest.approx(ocp.time - qss.time)
    assert "[s]" in ax.get_ylabel()
    assert f"{ocp.time - qss.time:+.3f} s" in ax.get_title()


def test_measured_laps_plot_beside_simulated_ones(qss):
    meas = MeasuredLap.from_arrays(speed=0.95 * qss.v[::3], distance=qss.s[::3] * 0.98,
                                   ax=qss.ax[::3], name="logger")
    fig = plots.speed_profile([qss, meas])
    lines = labelled_lines(fig.axes[0])
    assert lines[1].get_label().startswith("logger") and lines[1].get_linestyle() == "--"
    fig = plots.time_delta(qss, meas)  # distances scaled to the simulated length
    y = fig.axes[0].get_lines()[0].get_ydata()
    assert y[-1] == pytest.approx(meas.time - qss.time, rel=1e-9)
    assert "scaled" in fig.axes[0].get_xlabel()
    fig = plots.accel_traces([qss, meas])  # no ay in the measured lap: left out there
    assert len(labelled_lines(fig.axes[0])) == 2 and len(labelled_lines(fig.axes[1])) == 1
    plots.aero_traces([qss, meas])  # the simulated lap's vehicle is used for both


def test_write_figures(tmp_path, qss, ocp, problem):
    out = tmp_path / "figs"
    paths = plots.write_figures([qss, ocp], problem, out)
    names = sorted(p.name for p in paths)
    assert names == ["accel.png", "delta.png", "energy.png", "gg.png", "map.png", "speed.png"]
    assert sorted(p.name for p in out.iterdir()) == names  # no temporary files left
    for p in paths:
        assert p.read_bytes()[:8] == PNG and p.stat().st_size > 10_000


def test_write_figures_one_lap_and_a_failed_one(tmp_path, qss, problem, monkeypatch):
    monkeypatch.setattr(plots, "DPI", 50)  # faster; the resolution is not under test here
    broken = replace(qss, v=np.full_like(qss.v, np.nan), success=False, status="failed")
    paths = plots.write_figures([qss, broken], problem, tmp_path)
    assert sorted(p.name for p in paths) == ["energy.png", "gg.png", "map.png", "speed.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths)
    assert plots.write_figures(broken, problem, tmp_path / "none") == []


def test_write_figures_replaces_old_files_atomically(tmp_path, qss, problem, monkeypatch):
    old = PNG + b"an older figure"
    (tmp_path / "speed.png").write_bytes(old)

    def boom(*args, **kw):
        raise RuntimeError("disk full")

    monkeypatch.setattr(Figure, "savefig", boom)
    with pytest.raises(RuntimeError):
        plots.write_figures(qss, problem, tmp_path)
    assert (tmp_path / "speed.png").read_bytes() == old
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
