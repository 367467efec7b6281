"""The disk cache of computed arrays (``olap.util.diskcache``) and the two-track QSS tables it holds:
an entry is found again by the same inputs only, a damaged entry is recomputed (never
trusted), entries are whole files, and the cached tables are the computed ones bit for bit."""
from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

import olap
from olap.util import diskcache
from olap.qss import tables as tt

from conftest import ROOT

TWO_TRACK = ROOT / "problems" / "vehicles" / "formula_student_two_track.toml"


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv(diskcache.CACHE_ENV, str(folder))
    tt.kernel_tables.cache_clear()
    yield folder
    tt.kernel_tables.cache_clear()


def test_cache_folder_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(diskcache.CACHE_ENV, str(tmp_path / "x"))
    assert diskcache.cache_dir() == tmp_path / "x"
    for off in ("", "0", "off", "OFF"):
        monkeypatch.setenv(diskcache.CACHE_ENV, off)
        assert diskcache.cache_dir() is None and diskcache.entry_path("k", "0") is None
    monkeypatch.delenv(diskcache.CACHE_ENV)
    assert diskcache.cache_dir().name == "arrays"  # under the user's cache folder for olap


def test_keys_tell_inputs_apart():
    car = olap.load_vehicle(TWO_TRACK)
    k = diskcache.key("t", car, 30.0)
    assert k == diskcache.key("t", olap.load_vehicle(TWO_TRACK), 30.0)  # the same figures
    assert k != diskcache.key("t", car, 30.0 + 1e-12)  # every bit of a float counts
    assert k != diskcache.key("t", car.with_params({"chassis.cog_height": 0.2501}), 30.0)
    assert k != diskcache.key("t", car.with_params({"mass": car.mass + 1.0}), 30.0)
    assert k != diskcache.key("u", car, 30.0)
    assert diskcache.canonical(np.arange(3.0)) != diskcache.canonical(np.arange(3))  # dtype counts


def test_store_load_and_damaged_entries(cache_dir):
    arrays = {"a": np.arange(6.0).reshape(2, 3), "b": np.array(0.25)}
    calls = []

    def compute():
        calls.append(1)
        return arrays

    got = diskcache.cached("kind", "k1", ("a", "b"), compute)
    assert len(calls) == 1 and np.array_equal(got["a"], arrays["a"])
    path = diskcache.entry_path("kind", "k1")
    assert path.is_file() and [p.name for p in cache_dir.iterdir()] == [path.name]  # no temp
    again = diskcache.cached("kind", "k1", ("a", "b"), compute)
    assert len(calls) == 1 and np.array_equal(again["a"], arrays["a"])  # read, not computed
    # a damaged entry: recomputed and written again, never trusted
    raw = bytearray(path.read_bytes())
    for damage in (lambda r: r[: len(r) // 2], lambda r: r[:-40] + bytes(40), lambda r: b"x"):
        path.write_bytes(bytes(damage(raw)))
        assert diskcache.load("kind", "k1", ("a", "b")) is None
        diskcache.cached("kind", "k1", ("a", "b"), compute)
        assert diskcache.load("kind", "k1", ("a", "b")) is not None
    assert len(calls) == 4
    # the values changed on disk but with a valid zip: the checksum tells
    with np.load(path) as z:
        parts = {n: z[n] for n in z.files}
    parts["a"] = parts["a"] + 1.0
    with open(path, "wb") as f:
        np.savez(f, **parts)
    assert diskcache.load("kind", "k1", ("a", "b")) is None
    # an entry missing an array asked for is no entry
    assert diskcache.load("kind", "k1", ("a", "b", "c")) is None


def test_an_unwritable_cache_warns_once_and_computes(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(diskcache.CACHE_ENV, str(blocker / "cache"))
    monkeypatch.setattr(diskcache, "_warned", set())
    with pytest.warns(olap.errors.OlapWarning, match="not written"):
        out = diskcache.cached("kind", "k", ("a",), lambda: {"a": np.ones(2)})
    assert np.array_equal(out["a"], np.ones(2))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        diskcache.cached("kind", "k", ("a",), lambda: {"a": np.ones(2)})  # warned once only


def test_two_track_tables_come_back_from_disk_bit_for_bit(cache_dir, monkeypatch):
    car = olap.load_vehicle(TWO_TRACK)
    vmax = float(car.speed_cap)
    first = tt.kernel_tables(car, vmax)
    files = list(cache_dir.iterdir())
    assert len(files) == 1 and files[0].name.startswith("qss_tables-")
    tt.kernel_tables.cache_clear()  # a new process: only the disk remains

    def fail(*args, **kwargs):
        raise AssertionError("recomputed although cached")

    monkeypatch.setattr(tt, "qss_tables", fail)
    second = tt.kernel_tables(car, vmax)
    for a, b in zip(first, second):
        assert np.array_equal(a, b)
    # another car, or another speed range: another entry
    monkeypatch.undo()
    monkeypatch.setenv(diskcache.CACHE_ENV, str(cache_dir))
    tt.kernel_tables(car.with_params({"chassis.cog_height": 0.9 * car.chassis.cog_height}),
                     vmax)
    tt.kernel_tables(car, vmax + 1.0)
    assert len(list(cache_dir.iterdir())) == 3


def test_table_force_is_the_force_solve_to_the_last_bit():
    """``table_force`` (points still scanning only, one side of the envelope) returns the same
    numbers as ``_max_force`` on the tables' grid, for fixed and ideal brakes."""
    from olap.vehicle.two_track.envelope import s_of_t
    from olap.vehicle.two_track.solve import force_capacity as table_force
    from olap.vehicle.two_track.solve import max_force as _max_force

    base = olap.load_vehicle(TWO_TRACK)
    for brakes in (base.brake_front_fraction, "ideal"):
        car = dataclasses.replace(base, brake_front_fraction=brakes)
        v = np.arange(0.0, 0.9 * car.speed_cap, 3.0)
        t = np.linspace(0.0, 1.0, 21)
        V = np.repeat(v[:, None], t.size, axis=1)
        AY = s_of_t(t)[None, :] * car.lateral_limit(v)[:, None]
        for sign in (1.0, -1.0):
            assert np.array_equal(table_force(car, V, AY, sign),
                                  _max_force(car, V, AY, sign))


def test_the_qss_reads_the_cache_in_a_new_process(cache_dir, tmp_path):
    """A second process finds the first one's tables (its QSS lap the same to the bit)."""
    import subprocess
    import sys

    code = ("import olap, numpy as np, sys; car = olap.load_vehicle(sys.argv[1]); "
            "tr = olap.Track.from_toml(sys.argv[2]); lap = olap.solve_qss(tr, car, "
            "use_numba=False); np.save(sys.argv[3], lap.v)")
    env = dict(os.environ, **{diskcache.CACHE_ENV: str(cache_dir)})
    track = ROOT / "tracks" / "estoril.toml"
    for k in (1, 2):
        subprocess.run([sys.executable, "-c", code, str(TWO_TRACK), str(track),
                        str(tmp_path / f"v{k}.npy")], check=True, env=env)
        assert len(list(cache_dir.iterdir())) == 1
    assert np.array_equal(np.load(tmp_path / "v1.npy"), np.load(tmp_path / "v2.npy"))
