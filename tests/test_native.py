"""Native code of the OCP's segment functions (olap.ocp.native): the same laps as CasADi's
virtual machine, a cache that survives damage, and a fallback with one warning when the
compiler fails."""
from pathlib import Path

import casadi as ca
import pytest

import olap
from olap.errors import OlapWarning
from olap.ocp import LapOCP, native
from olap.problem import Problem

ROOT = Path(__file__).resolve().parents[1]

needs_compiler = pytest.mark.skipif(native.compiler() is None, reason="no C compiler")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh cache folder and native code on (whatever the environment says)."""
    monkeypatch.setenv("OLAP_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv(native.NATIVE_ENV, raising=False)
    return tmp_path / "cache" / "native"


def _functions():
    x = ca.SX.sym("x", 3)
    return {"a": ca.Function("olap_test_a", [x], [ca.sin(x) * x[0]]),
            "b": ca.Function("olap_test_b", [x], [ca.dot(x, x)])}


@needs_compiler
@pytest.mark.parametrize("line", ["fixed", "free"])
def test_native_code_gives_the_virtual_machines_lap(cache, monkeypatch, line):
    # The compiled code performs the SX graph's operations in the same order (no fast-math),
    # so IPOPT sees the same numbers: the same iterations, and laps equal to rounding. 1e-12
    # relative leaves room for a libm that rounds a transcendental differently from the one
    # CasADi's virtual machine calls; any real difference in the functions moves a lap far more.
    prob = Problem.from_toml(ROOT / "problems" / "lmp3_estoril.toml", ds=10.0)
    tr, car = prob.track, prob.vehicle
    qss = olap.solve_qss(tr, car)
    laps = {}
    for flag in ("0", "1"):
        monkeypatch.setenv(native.NATIVE_ENV, flag)
        ocp = LapOCP(tr, car, line=line, regularisation=1.25e-3)  # a shape of this test only
        laps[flag] = ocp.solve(car, warm_start=qss)
    assert list(cache.glob("segment-*.so")), "no library was compiled"
    vm, nat = laps["0"], laps["1"]
    assert vm.success and nat.success
    assert nat.iterations == vm.iterations
    assert nat.time == pytest.approx(vm.time, rel=1e-12)


@needs_compiler
def test_library_is_compiled_once_and_again_when_damaged(cache):
    # (no library is loaded before it is damaged: a loaded one is mapped, and olap never
    # writes one in place, it renames a whole new file onto it)
    lib = native._library(_functions())
    stamp = lib.stat().st_mtime_ns
    assert native._library(_functions()) == lib  # the same source: not compiled again
    assert lib.stat().st_mtime_ns == stamp
    lib.write_bytes(b"not a shared library")
    out = native.functions(_functions())
    assert all(f.class_name() == "External" for f in out.values())
    assert float(out["b"]([1.0, 2.0, 3.0])) == pytest.approx(14.0, rel=1e-15)
    assert lib.stat().st_size > 1000


def test_failing_compiler_falls_back_with_one_warning(cache, monkeypatch, tmp_path):
    broken = tmp_path / "cc"
    broken.write_text("#!/bin/sh\necho 'cc: no such feature' >&2\nexit 1\n")
    broken.chmod(0o755)
    monkeypatch.setenv("CC", str(broken))
    fns = _functions()
    with pytest.warns(OlapWarning, match="native code .* unavailable.*no such feature"):
        out = native.functions(fns)
    assert out is fns  # the virtual machine's functions, which still evaluate
    assert float(out["b"]([1.0, 0.0, 0.0])) == 1.0


def test_native_code_off_uses_the_virtual_machine(cache, monkeypatch):
    monkeypatch.setenv(native.NATIVE_ENV, "0")
    fns = _functions()
    assert native.functions(fns) is fns
    assert not native.enabled()
