"""Shared fixtures and helpers of the olap test suite.

The real circuits live in ``../shared`` (beside the repository, where CI puts a copy too); tests
that use them are marked ``requires_shared`` and skip cleanly when that folder is absent.

A test run writes nothing outside temporary folders: before anything imports olap, this file
points olap's array cache and native code (OLAP_CACHE_DIR), the track catalogue
(OLAP_DATA_DIR) and, where numba would write under the user's home, numba's cache
(NUMBA_CACHE_DIR) at a temporary folder of the run (``ISOLATED_ENV``), and ``isolated_folders``
(autouse) holds every test to it whatever ran before. Tests that interrupt themselves or a child
with SIGINT use ``default_sigint`` / ``sigint_default_in_child``, so that they also pass when
pytest runs with SIGINT ignored (a background job of a non-interactive shell:
``bash -c 'pytest & wait'``).
"""
from __future__ import annotations

import atexit
import math
import os
import shutil
import signal
import tempfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
# the paper's point mass by the QSS on the centre line (the default problem before issue 31: a
# bare `olap solve` now drives the two-track car, problems/lmp3_estoril_two_track.toml)
PAPER_PROBLEM = ROOT / "problems" / "lmp3_estoril.toml"


# the environment variables naming the folders olap writes to (olap.util.diskcache.CACHE_ENV: the
# computed arrays and the native code; olap.tracks.DIR_ENV: the track catalogue)
ISOLATED = {"OLAP_CACHE_DIR": "olap_cache", "OLAP_DATA_DIR": "olap_data"}


def _numba_writes_home() -> bool:
    """Whether numba's cache of the QSS kernels (``cache=True``) would go under the user's
    home: numba keeps it beside the source, in olap's ``__pycache__``, when that folder can be
    written, else in the user's cache folder (~/.cache/numba) unless NUMBA_CACHE_DIR says
    where (numba reads it when it is imported)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return False
    import importlib.util

    spec = importlib.util.find_spec("olap")
    package = Path(spec.origin).parent if spec and spec.origin else ROOT / "olap"
    pycache = package / "__pycache__"
    return not os.access(pycache if pycache.is_dir() else package, os.W_OK)


ISOLATION_MARK = "OLAP_TESTS_ISOLATED"  # the run's temporary folder, for its worker processes


def _isolate() -> dict:
    """Point olap's folders (``ISOLATED``), and numba's where it would write under the home,
    at a new temporary folder of this run (removed at exit), in os.environ: the processes and
    notebook kernels the tests start inherit them. A worker process of the run that imports
    this file (a process pool unpickling a test module's function) keeps the run's folders.
    Returns the variables set."""
    mark = os.environ.get(ISOLATION_MARK)
    if mark and Path(mark).is_dir():
        return {name: os.environ[name] for name in ISOLATED if name in os.environ}
    base = Path(tempfile.mkdtemp(prefix="olap-tests-"))
    atexit.register(shutil.rmtree, base, True)
    os.environ[ISOLATION_MARK] = str(base)
    env = {name: str(base / sub) for name, sub in ISOLATED.items()}
    if _numba_writes_home():
        env["NUMBA_CACHE_DIR"] = str(base / "numba")
    os.environ.update(env)
    return env


# before olap is imported (by this file or at the collection of any test module): the user's
# ~/.cache/olap is never written, whatever the environment says
ISOLATED_ENV = _isolate()

import olap  # noqa: E402 (after the isolation)
from olap.vehicle import G  # noqa: E402


@pytest.fixture(autouse=True)
def isolated_folders():
    """Every test in the run's isolated folders (``ISOLATED_ENV``), and in the environment the
    test before it found: what a test leaves in os.environ is undone after it (a test of the
    cache itself, tests/test_cache.py, or of the catalogue sets its own folder for its duration
    with monkeypatch). A dask LocalCluster, for one, sets OMP_NUM_THREADS, PYTHONHASHSEED and
    MALLOC_TRIM_THRESHOLD_ in its parent's environment and leaves them: every later test would
    see them, and one skips when malloc is configured (tests/test_ocp_defaults.py), so that
    the order of the tests would decide."""
    from olap import tracks
    from olap.util import diskcache

    assert (diskcache.CACHE_ENV, tracks.DIR_ENV) == tuple(ISOLATED)
    for name, value in ISOLATED_ENV.items():
        if os.environ.get(name) != value:
            os.environ[name] = value
    before = dict(os.environ)
    yield ISOLATED_ENV
    for name in set(os.environ) - set(before):
        del os.environ[name]
    for name, value in before.items():
        if os.environ.get(name) != value:
            os.environ[name] = value


@pytest.fixture
def default_sigint():
    """Python's own Ctrl-C handler (KeyboardInterrupt) for the test, whatever this process
    inherited (a background job of a non-interactive shell ignores SIGINT, which olap rightly
    leaves alone), restored afterwards."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def sigint_default_in_child():
    """``preexec_fn`` of a child process a test interrupts: SIGINT with its default
    disposition, as a terminal gives it (an ignored SIGINT would be inherited)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def read_terminal(master, seen=None) -> bytes:
    """What a child process wrote to the pseudo-terminal ``master`` until it closed it (EOF or
    EIO); ``seen(everything so far)`` is called after each read."""
    shown = b""
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        shown += data
        if seen is not None:
            seen(shown)
    return shown


def shared_dir() -> Path:
    """The read-only ``shared/`` folder beside the repository (may be absent)."""
    return Path(__file__).resolve().parents[1].parent / "shared"


def shared_file(rel: str) -> Path:
    """A file under ``shared/``; skips the calling test when it is missing."""
    path = shared_dir() / rel
    if not path.is_file():
        pytest.skip(f"{path} not present")
    return path


@pytest.fixture
def catalogue_from_shared(tmp_path_factory, monkeypatch):
    """A track catalogue cache (OLAP_DATA_DIR) seeded from ../shared/tracks with
    ``olap.tracks.seed`` (no network: the files are checked by digest), for problems that name
    catalogue tracks (``[track] catalogue = "berlin_2018"``); skips when ../shared is absent."""
    from olap import tracks

    src = shared_dir() / "tracks"
    if not src.is_dir():
        pytest.skip("../shared/tracks not present")
    cache = tmp_path_factory.getbasetemp() / "olap_catalogue"
    monkeypatch.setenv(tracks.DIR_ENV, str(cache))
    if not (cache / "tracks").is_dir():
        tracks.seed(src)
    return cache


requires_shared = pytest.mark.skipif(not (shared_dir() / "tracks").is_dir(),
                                     reason="../shared/tracks not present")


@pytest.fixture(scope="session", name="shared_dir")
def shared_dir_fixture() -> Path:
    """Fixture form of ``shared_dir()``; skips when the folder is absent."""
    path = shared_dir()
    if not (path / "tracks").is_dir():
        pytest.skip("../shared/tracks not present")
    return path


@pytest.fixture(scope="session")
def lmp3() -> olap.Vehicle:
    """The bundled LMP3 (ICE) of the default problem."""
    return olap.Vehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3.toml")


@pytest.fixture(scope="session")
def electric_car() -> olap.Vehicle:
    return olap.Vehicle.from_toml(ROOT / "problems" / "vehicles" / "electric_prototype.toml")


@pytest.fixture(scope="session")
def estoril() -> olap.Track:
    """The bundled Estoril segment table at the default step."""
    return olap.Track.from_toml(ROOT / "tracks" / "estoril.toml")


@pytest.fixture(scope="session")
def estoril_lap(estoril, lmp3) -> olap.Lap:
    return olap.solve_qss(estoril, lmp3)


@pytest.fixture(scope="session")
def spa5() -> olap.Track:
    return olap.Track.from_csv(shared_file("tracks/Spa.csv"), ds=5.0)


# an LMP3-like engine for property tests of ICE cars (5 points of the curve in
# problems/vehicles/lmp3.toml)
LMP3_ICE = dict(rpm=(1000.0, 3000.0, 5000.0, 6800.0, 7500.0),
                torque=(300.0, 480.0, 550.0, 440.0, 350.0),
                gear_ratios=(2.92, 2.18, 1.74, 1.45, 1.24, 1.08), final_drive=3.25,
                wheel_radius=0.345, rpm_limit=7400.0)


# ---------------------------------------------------------------------- independent physics
# Written out again from the conventions (not calling olap's own formulas), so that tests
# comparing against them check olap rather than olap against itself.
def fz_total(m, rho, cla, v):
    """Car normal load m g + 1/2 rho cla v^2 [N]."""
    return m * G + 0.5 * rho * cla * v * v


def mu_y_ref(tyre, fz):
    dfz = (fz / 4.0 - tyre.fz0) / tyre.fz0
    return (tyre.pdy1 + tyre.pdy2 * dfz) / (1.0 + tyre.pdy3 * tyre.gamma ** 2) * tyre.lambda_muy


def mu_x_ref(tyre, fz):
    dfz = (fz / 4.0 - tyre.fz0) / tyre.fz0
    return (tyre.pdx1 + tyre.pdx2 * dfz) * tyre.lambda_mux


def resistance_ref(car, v, grade=0.0):
    """1/2 rho cda v^2 + frr (m g cos + F_L) + m g sin [N]."""
    a = car.aero
    fl = 0.5 * a.rho * a.cla * v * v
    return (0.5 * a.rho * a.cda * v * v + car.tyre.frr * (car.mass * G * math.cos(grade) + fl)
            + car.mass * G * math.sin(grade))


# ---------------------------------------------------------------------- the scheme's limits
# how far a lap may go beyond them: round-off of the force its speeds imply (the QSS's tables
# lie below the vehicle's limits, olap.util.numeric.table_from_below), in units of m g
LIMIT_TOL = 1e-9


def segment_usage(lap, track, vehicle, drive_grip=None, brake_grip=None):
    """Per segment of a lap on a fixed line, its tyre force F = M (v1^2 - v0^2) / (2 ds) +
    kd mean(v^2) + c (``olap.lap.make_lap``'s, the OCP's dynamics row) against the limits of
    the discretisation (the OCP's rows): returns (usage, drive) with
    usage = 1 + (|F| - the trapezoidal mean of the two nodes' grip for driving (F > 0) or
    braking) / (m g), and drive = F / (powertrain envelope at the mean v^2) where F > 0 (else
    0). Node grip: the vehicle's own, Fx_max sqrt(1 - (m v^2 kappa / Fy_max)^2), unless given
    (a two-track car: its envelope's drive and braking grip)."""
    from olap.lap import segment_grade

    v = lap.v
    w = v * v
    wm = 0.5 * (w[:-1] + w[1:])
    kd, c = vehicle.resistance_coeffs(segment_grade(track))
    force = vehicle.mass_long * (w[1:] - w[:-1]) / (2.0 * np.diff(track.s)) + kd * wm + c
    if drive_grip is None:
        drive_grip = brake_grip = vehicle.longitudinal_limit(v, vehicle.mass * w * track.kappa)
    grip = np.where(force > 0.0, 0.5 * (drive_grip[:-1] + drive_grip[1:]),
                    0.5 * (brake_grip[:-1] + brake_grip[1:]))
    usage = 1.0 + (np.abs(force) - grip) / (vehicle.mass * G)
    with np.errstate(divide="ignore", invalid="ignore"):  # no envelope: inf if driven
        drive = np.where(force > 0.0, force / vehicle.drive_force(np.sqrt(wm)), 0.0)
    return usage, drive
