"""The mesh: second-order convergence of segment tables, non-uniform meshes in the QSS and the
OCP, and the lap-time check of the step (olap.mesh)."""
from __future__ import annotations

import glob
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.ocp.lap_ocp import BUDGET_TOL
from olap import Track, TrackError, solve_qss
from olap.errors import OlapWarning
from olap.lap.energy import energy
from olap.mesh import MESH_TOL, MeshEstimate, check_mesh, discretisation_error
from olap.ocp import solve_ocp
from olap.planning import minimum_energy, solve_with_budget
from olap.problem import Problem

from conftest import ROOT, requires_shared, shared_dir, shared_file

ESTORIL = ROOT / "tracks" / "estoril.toml"
STADIUM = [{"type": "straight", "length": 300.0},
           {"type": "arc", "length": math.pi * 40.0, "radius": 40.0, "direction": "left"},
           {"type": "straight", "length": 300.0},
           {"type": "arc", "length": math.pi * 40.0, "radius": 40.0, "direction": "left"}]


def refine_every_other(tr: Track) -> Track:
    """The same geometry on a strongly non-uniform mesh: a node added in the middle of every
    other cell whose two nodes carry the same curvature and grade (a cell inside one table
    segment), so the steps alternate h/2, h/2, h. Hand-made: no source geometry."""
    s, idx = [], []
    for i in range(tr.n_segments):
        s.append(tr.s[i])
        idx.append(i)
        if i % 2 == 0 and tr.kappa[i] == tr.kappa[i + 1] and tr.grade[i] == tr.grade[i + 1]:
            s.append(0.5 * (tr.s[i] + tr.s[i + 1]))
            idx.append(i)
    s.append(tr.s[-1])
    idx.append(tr.n_segments)
    s, idx = np.asarray(s), np.asarray(idx)

    def lin(a):
        return np.interp(s, tr.s, a)

    return Track(name=f"{tr.name} refined", s=s, x=lin(tr.x), y=lin(tr.y),
                 heading=lin(tr.heading), kappa=tr.kappa[idx], z=lin(tr.z),
                 grade=tr.grade[idx], w_left=tr.w_left[idx], w_right=tr.w_right[idx],
                 closed=tr.closed, start_speed=tr.start_speed, smoothing=tr.smoothing)


# ---------------------------------------------------------------------- convergence
@pytest.fixture(scope="module")
def estoril_times(lmp3):
    return {ds: solve_qss(Track.from_toml(ESTORIL, ds=ds), lmp3).time
            for ds in (5.0, 2.0, 1.0, 0.5, 0.1)}


def test_segment_track_converges_like_point_tracks(estoril_times, lmp3):
    t = estoril_times
    # 0.05 % (spec) between the default 2 m and the converged lap (0.1 m; 0.5 m and 0.1 m
    # agree to 1e-5); measured 0.018 % with nodes at the joints, 0.32 % before (uniform nodes
    # with cell-averaged curvature: first order)
    assert t[2.0] == pytest.approx(t[0.1], rel=5e-4)
    # second order: halving the step from 2 m quarters the error (measured 4.4; 2 for a
    # first-order scheme); 3 leaves room for the mesh-phase noise of the few joints
    assert (t[2.0] - t[0.1]) / (t[1.0] - t[0.1]) > 3.0
    # and the estimate at 5 m (laps at 5, 2.5, 1.25 m) is the actual error within 30 %
    # (measured: 0.098 % both)
    est = discretisation_error(Track.from_toml(ESTORIL, ds=5.0), lmp3, find_ds_max=False)
    assert est.time == t[5.0]
    assert est.error == pytest.approx(abs(t[5.0] - t[0.1]) / t[0.1], rel=0.3)


def test_fixed_line_ocp_converges_on_the_segment_track(lmp3):
    laps = {}
    for ds in (2.0, 0.5):
        tr = Track.from_toml(ESTORIL, ds=ds)
        qss = solve_qss(tr, lmp3)
        laps[ds] = solve_ocp(tr, lmp3, line="fixed", warm_start=qss)
        assert laps[ds].success, laps[ds].message
        # the same discretisation as the QSS: its lap is feasible, the optimum no slower
        assert laps[ds].time <= qss.time * (1 + 1e-6)
    # 0.05 % (spec) between 2 m and 0.5 m, which is within 0.003 % of the converged lap
    # (QSS: 0.5 m vs 0.1 m); measured 0.016 %, 0.25 % before nodes at the joints
    assert laps[2.0].time == pytest.approx(laps[0.5].time, rel=5e-4)


# ---------------------------------------------------------------------- non-uniform meshes
@pytest.fixture(scope="module")
def stadium():
    uniform = Track.from_segments(STADIUM, ds=5.0, name="stadium")
    return uniform, refine_every_other(uniform)


def test_refined_mesh_is_strongly_non_uniform(stadium):
    uniform, fine = stadium
    steps = np.diff(fine.s)
    assert steps.max() > 1.9 * np.median(steps[steps < 3.0])  # h and h/2 alternate
    assert fine.ds == pytest.approx(fine.length / fine.n_segments)  # the nominal step
    assert fine.length == uniform.length


@pytest.mark.parametrize("vehicle", ["lmp3", "electric_car"])
def test_non_uniform_mesh_gives_the_same_laps(stadium, vehicle, request):
    car = request.getfixturevalue(vehicle)
    uniform, fine = stadium
    # the same geometry, half the step on half the cells: the laps agree to the mesh error; a
    # kernel using one step for every segment is 4 % off. The mesh error: second order for a
    # smooth car (the electric one: 2e-5 measured, 1e-4 allowed); the LMP3's drive force
    # steps down at each upshift (power flat to the rev limiter, eq. 5), which is first order
    # near the shifts: its 5 m lap is 1.3e-3 off the 0.3 m one, the two meshes 2.7e-4 apart
    tol = 5e-4 if vehicle == "lmp3" else 1e-4
    q_u, q_f = solve_qss(uniform, car), solve_qss(fine, car)
    assert q_f.time == pytest.approx(q_u.time, rel=tol)
    o_u, o_f = solve_ocp(uniform, car, warm_start=q_u), solve_ocp(fine, car, warm_start=q_f)
    assert o_u.success and o_f.success, (o_u.message, o_f.message)
    assert o_f.time == pytest.approx(o_u.time, rel=tol)
    assert o_f.time <= q_f.time * (1 + 1e-6)


@pytest.mark.parametrize("vehicle", ["lmp3", "electric_car"])
def test_energy_budget_and_time_cap_on_a_non_uniform_mesh(stadium, vehicle, request):
    """The NLP's energy and time rows count every segment at its own length: the lap meets
    the budget and the time cap as olap.lap.energy and make_lap measure them (before, the rows
    took every segment as one nominal step: 76 % of the budget used, the cap missed)."""
    car = request.getfixturevalue(vehicle)
    _, fine = stadium
    free = solve_ocp(fine, car)
    e0 = energy(free, car).store
    lap = solve_with_budget(fine, car, 0.9 * e0)
    assert lap.success, lap.message
    # binding budget met as the lap's energy counts it: BUDGET_TOL (as tests/test_planning.py)
    assert 0.9 * e0 * (1 - BUDGET_TOL) <= energy(lap, car).store <= 0.9 * e0 * (1 + 1e-9)
    cap = 1.02 * free.time
    slow = minimum_energy(fine, car, cap)
    assert slow.success, slow.message
    assert slow.time == pytest.approx(cap, rel=1e-6)  # the cap binds: least energy is slowest
    assert energy(slow, car).store < e0


# ---------------------------------------------------------------------- resampling
def test_resampled_needs_source_geometry(stadium):
    with pytest.raises(TrackError, match="cannot resample this track"):
        stadium[1].resampled(2.0)


# ---------------------------------------------------------------------- the lap-time check
def test_estimate_fields_are_richardson(lmp3):
    tr = Track.from_toml(ESTORIL, ds=4.0)
    est = discretisation_error(tr, lmp3)
    assert isinstance(est, MeshEstimate) and est.ok
    h = tr.ds
    times = [solve_qss(t, lmp3).time for t in (tr, tr.resampled(h / 2), tr.resampled(h / 4))]
    assert est.ds == h and est.steps == (h, h / 2, h / 4)
    assert est.times == tuple(times) and est.time == times[0]
    # second order: error(h/2) = error(h) / 4, T(0) = T(h/2) + (T(h/2) - T(h)) / 3, from
    # (h, h/2) and from (h/2, h/4); the error of h is the larger of the two
    t0a = times[1] + (times[1] - times[0]) / 3.0
    t0b = times[2] + (times[2] - times[1]) / 3.0
    assert est.time_extrapolated == pytest.approx(t0b, rel=1e-14)
    assert est.error == pytest.approx(max(abs(times[0] - t0a) / t0a,
                                          abs(times[0] - t0b) / t0b), rel=1e-12)
    assert est.tol == MESH_TOL and est.ds_max >= tr.ds
    # the largest step reported meets the tolerance itself
    assert discretisation_error(tr.resampled(est.ds_max), lmp3, find_ds_max=False).ok
    # below ds = 0.1 m, ds / 2 is not a step: the error of ds from 2 ds and ds instead
    fine = Track.from_toml(ROOT / "tracks" / "fs_autocross.toml", ds=0.08)
    car = olap.Vehicle.from_toml(ROOT / "problems" / "vehicles" / "formula_student.toml")
    est = discretisation_error(fine, car, find_ds_max=False)
    assert est.steps == (fine.ds, 2 * fine.ds) and est.error < 1e-4
    assert math.isnan(est.ds_max)


def _message_numbers(msg):
    err = float(msg.split("off by about ", 1)[1].split(" %")[0])
    ds_max = float(msg.rsplit("ds <= ", 1)[1].split(" m")[0])
    return err, ds_max


def test_coarse_segment_track_is_an_error(lmp3):
    tr = Track.from_toml(ESTORIL, ds=20.0)
    with pytest.raises(TrackError) as exc:
        check_mesh(tr, lmp3)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(f"{ESTORIL}: ds = 20.01 m is too coarse for Estoril: its lap time is "
                          f"off by about ")
    assert "allowed: an error of at most 0.5 %, here ds <= " in msg
    err, ds_max = _message_numbers(msg)
    # estimated 1.03 %, the true error (against 0.1 m) 1.03 % with the bundled LMP3: flagged
    # (> 0.5 %), and an estimate within half of the truth
    assert 0.5 < err < 1.5
    assert 5.0 < ds_max < 20.0
    assert check_mesh(tr.resampled(ds_max), lmp3).ok  # the suggested step passes
    # at 50 m one step of Curva 1 (segment 2) would turn by 121 deg: an error of the table
    with pytest.raises(TrackError) as exc:
        Track.from_toml(ESTORIL, ds=50.0)
    msg = str(exc.value)
    assert msg.startswith(f"{ESTORIL}: ds = 50 m is too coarse for segment 2 (an arc of radius "
                          f"21.8 m, 46.0 m long): one 46.01 m step turns by 121 deg there")
    ok = float(msg.rsplit("ds <= ", 1)[1].split(" m")[0])
    with pytest.raises(TrackError):  # and at that step the lap time is off too
        check_mesh(Track.from_toml(ESTORIL, ds=ok), lmp3)


def _stadium_points(straight=84.0, r=5.0, step=1.0):
    """A ~200 m oval of points: two straights joined by 5 m-radius hairpins."""
    per = 2 * straight + 2 * math.pi * r
    pts = []
    for q in np.arange(0.0, per, step):
        if q < straight:
            pts.append((q, -r))
        elif q < straight + math.pi * r:
            th = (q - straight) / r
            pts.append((straight + r * math.sin(th), -r * math.cos(th)))
        elif q < 2 * straight + math.pi * r:
            pts.append((2 * straight + math.pi * r - q, r))
        else:
            th = (q - 2 * straight - math.pi * r) / r
            pts.append((-r * math.sin(th), r * math.cos(th)))
    return np.array(pts).T


def test_coarse_point_track_is_an_error_by_lap_time():
    """The oval's 5 m hairpins at ds = 50 m (4 nodes): no longer a turn-per-step error of the
    track, but a lap-time error of the check. The laps at 50 m and 25 m both skip the hairpins
    (56 % fast, 0.25 % apart): the third lap, at 12.5 m, shows it."""
    x, y = _stadium_points()
    w = np.full(x.size, 3.0)
    kw = dict(name="oval")
    car = olap.Vehicle.from_toml(ROOT / "problems" / "vehicles" / "formula_student.toml")
    coarse = Track.from_points(x, y, w, w, ds=50.0, **kw)
    assert coarse.n_segments == 4
    with pytest.raises(TrackError) as exc:
        check_mesh(coarse, car)
    msg = str(exc.value)
    assert msg.startswith(f"oval: ds = {coarse.ds:.4g} m is too coarse: its lap time is off "
                          f"by about ")
    err, ds_max = _message_numbers(msg)
    assert err > 20.0 and 0.5 < ds_max < 5.0
    assert check_mesh(coarse.resampled(ds_max), car).ok
    assert check_mesh(Track.from_points(x, y, w, w, ds=0.5, **kw), car).ok


@pytest.mark.parametrize("path", sorted(glob.glob(str(ROOT / "problems" / "*.toml"))))
def test_shipped_problems_pass(path, request):
    if "catalogue" in Path(path).read_text():  # a catalogue track: from ../shared, no network
        request.getfixturevalue("catalogue_from_shared")
    pb = Problem.from_toml(path)
    est = check_mesh(pb.track, pb.vehicle)
    assert est.ok
    # measured <= 0.11 % (electric_estoril_limited at 5 m), 0.02 % at the 2 m default; 0.15 %
    # would catch segment tables falling back to first order (0.32 % at 2 m)
    assert est.error < 1.5e-3


@requires_shared
@pytest.mark.parametrize("ds", [2.0, 5.0])
def test_real_circuits_pass_at_usual_steps(lmp3, ds):
    paths = sorted((shared_dir() / "tracks").glob("*.csv"))
    assert len(paths) >= 20
    worst = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OlapWarning)  # Suzuka's bridge
        for path in paths:
            est = check_mesh(Track.from_csv(path, ds=ds), lmp3)
            worst = max(worst, est.error)
    # measured worst: 0.11 % at 2 m, 0.39 % at 5 m (both Sochi)
    assert worst < MESH_TOL


@requires_shared
@pytest.mark.parametrize("name, ds, err_min", [("Monza", 50.0, 5.0), ("Norisring", 20.0, 1.0)])
def test_coarse_real_circuits_fail(lmp3, name, ds, err_min):
    path = shared_file(f"tracks/{name}.csv")
    tr = Track.from_csv(path, ds=ds)
    with pytest.raises(TrackError) as exc:
        check_mesh(tr, lmp3)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: ds = {tr.ds:.4g} m is too coarse for {name}: ")
    err, ds_max = _message_numbers(msg)
    # Monza at 50 m: 10.5 % estimated (9.4 % against a 0.25 m lap); Norisring at 20 m: 2.6 %
    # (2.3 %)
    assert err > err_min
    assert 2.0 < ds_max < ds
    assert check_mesh(tr.resampled(ds_max), lmp3).ok
