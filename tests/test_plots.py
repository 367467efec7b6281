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
from olap.problem import Problem
from olap.vehicle import G

from conftest import PAPER_PROBLEM

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def problem():
    return Problem.from_toml(PAPER_PROBLEM, ds=5.0)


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
    assert legend[0].startswith("point mass, QSS, centre line")
    assert legend[1].startswith("point mass, OCP, free line")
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
    assert names == ["accel.png", "delta.png", "energy.png", "energy_balance.png", "gg.png",
                     "map.png", "speed.png"]
    assert sorted(p.name for p in out.iterdir()) == names  # no temporary files left
    for p in paths:
        assert p.read_bytes()[:8] == PNG and p.stat().st_size > 10_000


def test_write_figures_one_lap_and_a_failed_one(tmp_path, qss, problem, monkeypatch):
    monkeypatch.setattr(plots.style, "DPI", 50)  # faster; the resolution is not under test here
    broken = replace(qss, v=np.full_like(qss.v, np.nan), success=False, status="failed")
    paths = plots.write_figures([qss, broken], problem, tmp_path)
    assert sorted(p.name for p in paths) == ["accel.png", "energy.png", "energy_balance.png",
                                             "gg.png", "map.png", "speed.png"]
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


# ---------------------------------------------------------------------- the figure issue items
from matplotlib.colors import to_rgba  # noqa: E402

LONG_NAME = "Autódromo Internacional do Estoril Fernanda Pires da Silva"


@pytest.fixture
def captured(monkeypatch):
    """write_figures / write_validation_figures without writing: {file name: Figure}."""
    figs = {}

    def keep(fig, path):
        figs[path.name] = fig
        return path

    monkeypatch.setattr(plots.style, "save", keep)
    return figs


@pytest.fixture(scope="module")
def models():
    """A two-track FS car and its equivalent point mass on the FS autocross (QSS, ds = 2 m)."""
    pb = Problem.from_toml("problems/fs_autocross_two_track.toml", ds=2.0)
    pm_car = pb.vehicle.to_point_mass()
    return pb, olap.solve_qss(pb.track, pm_car), olap.solve_qss(pb.track, pb.vehicle)


def legend_texts(legend):
    return [t.get_text() for t in legend.get_texts()] if legend is not None else []


def all_legend_texts(fig):
    out = legend_texts(fig.legends[0]) if fig.legends else []
    for ax in fig.axes:
        out += legend_texts(ax.get_legend())
    return out


def series(ax, label):
    """The artists of ``ax`` labelled ``label``."""
    return [a for a in ax.get_children() if getattr(a, "get_label", lambda: "")() == label]


def envelope_speeds(ax):
    """The speeds [km/h] of the g-g envelopes drawn in ``ax``, from their legend labels."""
    import re
    out = []
    for ln in labelled_lines(ax):
        m = re.match(r"envelope at (\d+) km/h", ln.get_label())
        if m:
            out.append(float(m.group(1)))
    return out


def test_one_colour_per_method_in_every_figure(qss, ocp, problem):
    blue, green = to_rgba(plots.METHOD_COLORS["qss"]), to_rgba(plots.METHOD_COLORS["ocp free"])
    assert blue != green
    for laps in ([qss, ocp], [ocp, qss], [ocp]):
        for fig in (plots.speed_profile(laps), plots.accel_traces(laps),
                    plots.aero_traces(laps)):
            seen = 0
            for ln in labelled_lines(fig.axes[0]):
                if ln.get_label().startswith("point mass, QSS, centre line"):
                    assert to_rgba(ln.get_color()) == blue
                    seen += 1
                elif ln.get_label().startswith("point mass, OCP, free line"):
                    assert to_rgba(ln.get_color()) == green
                    seen += 1
            assert seen == len(laps)  # every lap's line found by its label
    # an energy chart of the OCP lap alone is not in the QSS colour
    e = olap.energy(ocp, problem.vehicle)
    fig = plots.energy_split([e], [plots.lap_label(ocp)])
    assert to_rgba(fig.axes[0].patches[0].get_facecolor()) == green
    fig = plots.energy_split([olap.energy(qss, problem.vehicle), e],
                             [plots.lap_label(qss), plots.lap_label(ocp)])
    assert [to_rgba(c.patches[0].get_facecolor()) for c in fig.axes[0].containers] \
        == [blue, green]
    # labels naming a method take its colour; a measured lap is always the measured colour
    assert plots.method_key(qss, "point mass") == "point mass"
    assert plots.method_key(qss, "two-track") == "two-track"
    meas = MeasuredLap.from_arrays(speed=qss.v, distance=qss.s, name="qss export")
    assert plots.method_key(meas, plots.lap_label(meas)) == "measured"
    assert len(set(plots.METHOD_COLORS.values())) == len(plots.METHOD_COLORS)
    assert not set(plots.OTHER_COLORS) & set(plots.METHOD_COLORS.values())
    many = plots.speed_profile([qss] * 13, labels=[f"{k} kW" for k in range(13)])
    colours = [to_rgba(ln.get_color()) for ln in labelled_lines(many.axes[0])]
    assert len(colours) == 13 and len(set(colours[:11])) == 11


def test_compare_models_colours_and_labels_in_every_figure(models, captured):
    pb, pm, tt = models
    labels = ("point mass", "two-track")
    plots.write_figures([pm, tt], pb, "unused", labels=labels)
    assert set(captured) == {"speed.png", "accel.png", "map.png", "gg.png", "energy.png",
                             "energy_balance.png", "delta.png"}
    colour = {k: to_rgba(plots.METHOD_COLORS[k]) for k in labels}
    for name in ("speed.png", "accel.png"):
        ax = captured[name].axes[0]
        assert set(legend_texts(ax.get_legend())) == set(labels)
        for lab in labels:
            assert to_rgba(series(ax, lab)[0].get_color()) == colour[lab]
    trac = captured["energy.png"].axes[0]
    texts = legend_texts(trac.get_legend())
    assert [t.split(":")[0] for t in texts] == list(labels)
    assert [to_rgba(c.patches[0].get_facecolor()) for c in trac.containers] \
        == [colour[lab] for lab in labels]
    title = captured["delta.png"].axes[0].get_title()
    assert "point mass" in title and "two-track" in title


def test_compare_models_draws_each_cars_own_envelope_and_energy(models, captured):
    pb, pm, tt = models
    plots.write_figures([pm, tt], pb, "unused", labels=("point mass", "two-track"))
    fig = captured["gg.png"]
    panels = [ax for ax in fig.axes if envelope_speeds(ax)]
    assert len(panels) == 2
    assert "point mass" in panels[0].get_title() and "two-track" in panels[1].get_title()
    for ax, lap in zip(panels, (pm, tt)):
        sc = [c for c in ax.collections if isinstance(c, PathCollection)]
        assert len(sc) == 1
        np.testing.assert_allclose(sc[0].get_offsets()[:, 0], lap.ay / G)
        u = envelope_speeds(ax)[0] / 3.6
        ay, drive, brake = plots.gg_envelope(lap.vehicle, u)
        env = [ln for ln in labelled_lines(ax) if ln.get_label().startswith("envelope")][0]
        np.testing.assert_allclose(env.get_xdata()[:len(ay)], ay / G)
        np.testing.assert_allclose(env.get_ydata()[:len(ay)], drive / G)
    # the two cars' envelopes differ (the two-track has load transfer): not one car twice
    a, b = (labelled_lines(ax)[0].get_ydata() for ax in panels)
    assert not np.allclose(a, b)
    # energy: each lap with its own car
    trac = captured["energy.png"].axes[0]
    for cont, lap in zip(trac.containers, (pm, tt)):
        e = olap.energy(lap, lap.vehicle)
        np.testing.assert_allclose([p.get_height() for p in cont],
                                   [e.traction_split[k] / 3.6e6 for k in plots.TERM_NAMES])


def test_gg_png_has_envelopes_spanning_the_lap_speeds(qss, problem, captured):
    plots.write_figures(qss, problem, "unused")
    ax = captured["gg.png"].axes[0]
    speeds = envelope_speeds(ax)
    assert len(speeds) >= 3
    lo, hi = qss.v.min() * 3.6, qss.v.max() * 3.6
    assert min(speeds) <= lo + 0.1 * (hi - lo) and max(speeds) >= hi - 0.1 * (hi - lo)
    assert all(lo - 10 <= u <= hi + 10 for u in speeds)
    # the points are coloured by speed on the scale the envelopes are coloured on
    sc = [c for c in ax.collections if isinstance(c, PathCollection)][0]
    env = [ln for ln in labelled_lines(ax) if ln.get_label().startswith("envelope")]
    for ln, u in zip(env, speeds):
        assert to_rgba(ln.get_color()) == pytest.approx(sc.to_rgba(u), abs=1e-9)
    # gg_speeds: round, ordered, spanning; a standing start gives at least 10 km/h
    us = np.array(plots.gg_speeds(qss)) * 3.6
    np.testing.assert_allclose(us, np.round(us / 10) * 10, atol=1e-9)
    assert np.all(np.diff(us) > 0)
    sprint = replace(qss, v=np.linspace(0.0, 30.0, len(qss.v)))
    assert plots.gg_speeds(sprint)[0] * 3.6 >= 10 - 1e-9


def test_write_figures_of_one_lap_writes_accel(qss, problem, captured):
    plots.write_figures([qss], problem, "unused")
    assert "accel.png" in captured
    ax_long = captured["accel.png"].axes[0]
    assert len(labelled_lines(ax_long)) == 1
    np.testing.assert_allclose(labelled_lines(ax_long)[0].get_ydata(), qss.ax / G)
    assert "delta.png" not in captured


def _inside(inner, outer, tol=0.5):
    return (inner.x0 >= outer.x0 - tol and inner.x1 <= outer.x1 + tol
            and inner.y0 >= outer.y0 - tol and inner.y1 <= outer.y1 + tol)


def test_map_title_of_a_long_track_name_is_not_clipped(qss):
    lap = replace(qss, track=replace(qss.track, name=LONG_NAME))
    fig = plots.track_map(lap)
    fig.draw_without_rendering()
    title = fig.axes[0].title
    assert _inside(title.get_window_extent(), fig.bbox)
    text = " ".join(title.get_text().split())
    assert LONG_NAME in text and plots.lap_label(qss) in text  # wrapped, nothing cut


def test_no_title_of_the_standard_figures_is_clipped(qss, ocp, problem, captured):
    long = [replace(lap, track=replace(lap.track, name=LONG_NAME)) for lap in (qss, ocp)]
    plots.write_figures(long, problem, "unused")
    for name, fig in captured.items():
        fig.draw_without_rendering()
        for ax in fig.axes:
            if ax.get_title():
                assert _inside(ax.title.get_window_extent(), fig.bbox), name


def test_no_legend_entry_for_a_series_without_data(qss, problem):
    # no point of the lap is near 5 m/s: that speed's envelope is drawn, its points are not
    fig = plots.gg_diagram(problem.vehicle, [5.0, 30.0], lap=qss, near=1.0)
    texts = all_legend_texts(fig)
    assert not any("points at 5 " in t for t in texts)
    assert any("points at 30 " in t for t in texts)
    assert sum(t.startswith("envelope") for t in texts) == 2
    # a logged lap with ay only: one entry per lap that is drawn, none for an empty series
    meas = MeasuredLap.from_arrays(speed=qss.v[::2], distance=qss.s[::2], ay=qss.ay[::2],
                                   name="logger")
    fig = plots.accel_traces([qss, meas])
    texts = legend_texts(fig.axes[0].get_legend())
    assert texts == [plots.lap_label(qss), plots.lap_label(meas)]
    # every entry of every standard figure stands for something drawn
    for fig in (plots.speed_profile([qss, meas]), plots.time_delta(qss, qss),
                plots.gg_diagram(problem.vehicle, [5.0], lap=qss, near=0.5)):
        for ax in fig.axes:
            for lab in legend_texts(ax.get_legend()):
                assert any(plots.draws_data(a) for a in series(ax, lab)), lab
    assert plots.time_delta(qss, qss).axes[0].get_legend() is None  # no lap ahead or behind


def test_energy_labels_stay_inside_the_axes_clear_of_the_term_names(problem, qss):
    e = olap.energy(qss, problem.vehicle)
    kwh = 3.6e6
    # a closed lap: net inertia a hair below 0, grade exactly 0, the rest positive
    tiny = replace(e, net_split={"inertia": -2e-4 * kwh, "aero": 1.9 * kwh,
                                 "rolling": 0.2 * kwh, "grade": 0.0},
                   traction_split={"inertia": 2.9 * kwh, "aero": 1.7 * kwh,
                                   "rolling": 0.18 * kwh, "grade": 1e-5 * kwh})
    downhill = replace(e, net_split={"inertia": 0.3 * kwh, "aero": 0.1 * kwh,
                                     "rolling": 0.02 * kwh, "grade": -0.25 * kwh})
    for es in ([tiny], [tiny, e], [downhill]):
        fig = plots.energy_split(es, [f"lap {k}" for k in range(len(es))])
        fig.draw_without_rendering()
        for ax in fig.axes[:2]:
            box = ax.get_window_extent()
            ticks = [t.get_window_extent() for t in ax.get_xticklabels() if t.get_text()]
            assert len(ax.texts) == 4 * len(es)
            for t in ax.texts:
                bb = t.get_window_extent()
                assert _inside(bb, box), t.get_text()
                assert not any(bb.overlaps(tb) for tb in ticks), t.get_text()
        if es[0] is tiny:  # the ~0 terms are marked just above the zero line, never under it
            ax = fig.axes[1]
            zero = ax.transData.transform((0.0, 0.0))[1]
            marks = [t for t in ax.texts if t.get_text() == "≈0"]
            assert len(marks) >= 2
            assert all(t.get_window_extent().y0 >= zero for t in marks)


def test_ggv_surface_of_a_two_track_car_is_closed_and_finite(models):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    car = models[0].vehicle
    X, Y, Z = plots.ggv_grid(car, speeds=np.linspace(5.0, 0.98 * car.top_speed, 8), n=37)
    assert X.shape == Y.shape == Z.shape == (8, 2 * 37 + 1)
    assert np.all(np.isfinite(X)) and np.all(np.isfinite(Y)) and np.all(np.isfinite(Z))
    # each speed's outline returns to its first point: no slit where the two-track's drive
    # and brake limits do not meet at -ay_max
    np.testing.assert_array_equal(X[:, 0], X[:, -1])
    np.testing.assert_array_equal(Y[:, 0], Y[:, -1])
    _, drive, brake = plots.gg_envelope(car, 5.0, 37)
    assert abs(drive[0] - brake[0]) > 1e-3  # the case that tore: the ends do not meet
    fig = plots.ggv_surface(car, speeds=np.linspace(5.0, 30.0, 6), n=37)
    assert any(isinstance(c, Poly3DCollection) for c in fig.axes[0].collections)


def test_ggv_legend_is_clear_of_the_title(problem, qss):
    car = replace(problem.vehicle, name="Ligier JS P320 LMP3 (2021 spec, Michelin tyres)")
    fig = plots.ggv_surface(car, speeds=np.linspace(10, 70, 7), lap=qss)
    fig.draw_without_rendering()
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    titles = [ax.title for ax in fig.axes if ax.get_title()]
    sup = getattr(fig, "_suptitle", None)
    titles += [sup] if sup is not None and sup.get_text() else []
    assert len(legends) == 1 and len(titles) == 1
    lb, tb = legends[0].get_window_extent(), titles[0].get_window_extent()
    assert not lb.overlaps(tb)
    assert _inside(lb, fig.bbox) and _inside(tb, fig.bbox)


def synthetic_log(lap, name="logger"):
    """A logged lap 2 % longer and 3 % slower than ``lap``, at 10 Hz, with ax and ay."""
    t = np.arange(0.0, lap.time * 1.03, 0.1)
    tl = t / 1.03
    v = np.interp(tl, lap.t, lap.v) * 0.99
    return MeasuredLap.from_arrays(speed=v, time=t, ax=np.interp(tl, lap.t, lap.ax),
                                   ay=np.interp(tl, lap.t, lap.ay), name=name)


def test_validation_figure(qss, ocp):
    meas = synthetic_log(ocp)
    fig = plots.validation_figure([qss, ocp], meas)
    speed, slip = fig.axes[:2]
    lines = labelled_lines(speed)
    assert len(lines) == 3
    np.testing.assert_allclose(lines[0].get_ydata(), qss.v * 3.6)
    assert lines[2].get_label() == plots.lap_label(meas) and lines[2].get_linestyle() == "--"
    # the measured distance is scaled to the simulated length
    assert lines[2].get_xdata()[-1] == pytest.approx(qss.s[-1])
    assert "scaled" in slip.get_xlabel() and "[s]" in slip.get_ylabel()
    slips = labelled_lines(slip)
    assert len(slips) == 2
    for ln, lap in zip(slips, (qss, ocp)):
        y = ln.get_ydata()
        assert y[0] == pytest.approx(0.0, abs=1e-9)
        assert y[-1] == pytest.approx(lap.time - meas.time, abs=1e-6)
        assert f"{lap.time - meas.time:+.3f} s" in ln.get_label()
    # the same method colours as every other figure
    colours = [to_rgba(ln.get_color()) for ln in lines]
    assert colours == [to_rgba(plots.METHOD_COLORS[k]) for k in ("qss", "ocp free", "measured")]
    fig = plots.validation_figure(qss, meas, labels=["sim", "car 7"])
    assert legend_texts(fig.axes[0].get_legend())[1] == "car 7"
    assert "car 7" in fig.axes[0].get_title()
    with pytest.raises(ValueError, match="labels"):
        plots.validation_figure(qss, meas, labels=["sim"])
    with pytest.raises(ValueError, match="trace"):
        plots.validation_figure(qss, MeasuredLap.from_figures(98.3, 164.5, 257.0))


def test_write_validation_figures(tmp_path, qss, ocp, monkeypatch):
    monkeypatch.setattr(plots.style, "DPI", 50)
    meas = synthetic_log(ocp)
    paths = plots.write_validation_figures([qss, ocp], meas, tmp_path / "v")
    assert [p.name for p in paths] == ["validation.png", "validation_accel.png"]
    assert sorted(p.name for p in (tmp_path / "v").iterdir()) == sorted(p.name for p in paths)
    for p in paths:
        assert p.read_bytes()[:8] == PNG
    speed_only = MeasuredLap.from_arrays(speed=meas.v, distance=meas.s)
    paths = plots.write_validation_figures(qss, speed_only, tmp_path / "w")
    assert [p.name for p in paths] == ["validation.png"]
    broken = replace(qss, v=np.full_like(qss.v, np.nan), success=False)
    assert plots.write_validation_figures(broken, meas, tmp_path / "x") == []


# ---------------------------------------------------------------------- the CLI's figures
def _drawn(fig):
    """The renderer of ``fig`` drawn on an Agg canvas (as savefig draws it)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig).draw()
    return fig.canvas.get_renderer()


def _inside_figure(fig, artists, margin_px):
    """Whether every artist's drawn box lies inside the figure with ``margin_px`` to spare."""
    r = _drawn(fig)
    W, H = fig.bbox.width, fig.bbox.height
    for a in artists:
        b = a.get_window_extent(r)
        if b.width == 0:
            continue
        if not (b.x0 >= margin_px and b.y0 >= margin_px and b.x1 <= W - margin_px
                and b.y1 <= H - margin_px):
            return False
    return True


def test_tornado_keeps_its_longest_name_inside_and_names_the_lap(qss):
    """powertrain.torque_factor was cut at the figure's edge; the title names the lap's
    model, method and line."""
    from olap.plots import tornado_figure

    class G:
        parameters = ("mass", "powertrain.torque_factor", "aero.cda", "tyre.pdy1")
        lap = replace(qss, method="ocp", info={"line": "free"})

        def elasticity(self, name, of="time"):
            return {"mass": 0.16, "powertrain.torque_factor": -0.11, "aero.cda": 0.03,
                    "tyre.pdy1": -0.34}[name] * (1.5 if of == "energy" else 1.0)

    fig = tornado_figure(G())
    ticks = fig.axes[0].get_yticklabels()
    assert "powertrain.torque_factor" in [t.get_text() for t in ticks]
    assert _inside_figure(fig, ticks, margin_px=0.1 * fig.dpi)  # a tenth of an inch to spare
    assert fig.get_suptitle().endswith(": point mass, OCP, free line")


def test_pareto_figure_shows_both_plans(qss, problem):
    """The largest budget's force is a broad pale line under the smallest's thin one (it was
    hidden under it where the two plans agree), the annotations stay inside the axes, and the
    title names the lap."""
    from types import SimpleNamespace

    from olap.plots import pareto_figure

    e0 = olap.energy(qss, problem.vehicle).store
    lean = replace(qss, drive=np.where(qss.s < 300, 0.0, qss.drive))  # coasts at the start
    pts = [SimpleNamespace(budget=f * e0, store=f * e0, time=t, seconds_per_kwh=spk, lap=lap)
           for f, t, spk, lap in ((1.0, qss.time, 0.0, qss), (0.8, qss.time + 1, 0.7, lean))]
    front = SimpleNamespace(points=pts, energy_unconstrained=e0)
    fig = pareto_figure(front)
    ax1, ax2 = fig.axes
    big, small = [ln for ln in ax2.get_lines() if "budget" in ln.get_label()]
    assert big.get_label().startswith("100 %") and small.get_label().startswith("80 %")
    assert big.get_zorder() < small.get_zorder()
    assert big.get_linewidth() >= 3 * small.get_linewidth() and big.get_alpha() < 1
    assert any("coasts" in t.get_text() for t in ax2.get_legend().get_texts())
    r = _drawn(fig)
    box = ax1.get_window_extent(r)
    for t in ax1.texts:
        b = t.get_window_extent(r)
        assert box.x0 <= b.x0 and b.x1 <= box.x1 and box.y0 <= b.y0 and b.y1 <= box.y1, t
    assert ax1.get_title().endswith(": point mass, QSS, centre line")


def test_laps_of_one_method_and_two_models_take_the_models_colours(qss, ocp):
    """--compare-models: the labels name model, method and line alike; laps of one method
    differ by model and take the models' colours; laps of two methods the methods'."""
    two = olap.load_vehicle(PAPER_PROBLEM.parent / "vehicles" / "lmp3_two_track.toml")
    tt = replace(qss, vehicle=two)
    labels = [plots.lap_label(qss), plots.lap_label(tt)]
    assert labels[1].startswith("two-track, QSS, centre line")
    assert plots.lap_colors([qss, tt], labels) == [plots.METHOD_COLORS["point mass"],
                                                   plots.METHOD_COLORS["two-track"]]
    assert plots.lap_colors([qss, ocp], [plots.lap_label(qss), plots.lap_label(ocp)]) == \
        [plots.METHOD_COLORS["qss"], plots.METHOD_COLORS["ocp free"]]


def test_energy_balance_figure_stacks_to_the_store(qss, problem):
    from olap.lap.energy import energy

    e = energy(qss, problem.vehicle)
    fig = plots.energy_balance([e], ["qss"])
    ax = fig.axes[0]
    bars = [p for p in ax.patches]
    # the positive parts stack to the store energy (kWh) plus what the recovered braking
    # (a motored engine's, drawn below zero) gives back: the balance's closure
    top = max(p.get_y() + p.get_height() for p in bars)
    assert e.recovered > 0  # the LMP3's fuel-cut Willans engine is motored when it brakes
    assert top == pytest.approx(e.store_kwh + e.recovered / 3.6e6, rel=1e-9)
    with pytest.raises(ValueError, match="labels"):
        plots.energy_balance([e], ["a", "b"])
