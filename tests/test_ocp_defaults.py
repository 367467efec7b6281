"""The OCP's IPOPT defaults per line (``olap.ocp.ipopt.LINE_IPOPT``): the NLP's solver is built
with them, a user's option overrides them (a variant solver, built once), and an option equal
to a default changes nothing."""
from __future__ import annotations

import sys

import numpy as np
import pytest

import olap
from olap.ocp import LapOCP
from olap.ocp import ipopt as ocp_ipopt

from conftest import ROOT


@pytest.fixture(scope="module")
def short_track():
    return olap.Track.from_toml(ROOT / "tracks" / "estoril.toml", ds=8.0)


@pytest.mark.parametrize("line", ["fixed", "free"])
def test_line_defaults_are_the_solvers_and_options_override_them(line, short_track, lmp3):
    ocp = LapOCP(short_track, lmp3, line=line)
    nlp = ocp.nlp
    assert nlp.ipopt_defaults == ocp_ipopt.LINE_IPOPT[line]
    qss = olap.solve_qss(short_track, lmp3)
    base = ocp.solve(lmp3, warm_start=qss, retry=False)
    assert base.success
    n_variants = len(nlp.variants)
    # the defaults spelled out: the same solver, the same iterates
    same = ocp.solve(lmp3, warm_start=qss, retry=False, ipopt=dict(nlp.ipopt_defaults))
    assert len(nlp.variants) == n_variants
    assert same.iterations == base.iterations
    np.testing.assert_array_equal(same.solution.x, base.solution.x)
    # another first barrier: a variant, built once, that IPOPT obeys (another path, the same
    # lap to the solver's tolerance)
    other = {"mu_init": 1e-1}
    a = ocp.solve(lmp3, warm_start=qss, retry=False, ipopt=other)
    b = ocp.solve(lmp3, warm_start=qss, retry=False, ipopt=other)
    assert len(nlp.variants) == n_variants + 1
    assert a.iterations == b.iterations and a.success
    assert a.iterations != base.iterations or not np.array_equal(a.solution.x, base.solution.x)
    assert a.time == pytest.approx(base.time, rel=1e-5)  # tol 1e-6 on a lap of ~100 s
    # an option IPOPT does not know is an error naming it, not ignored
    with pytest.raises(olap.OlapError, match="ipopt"):
        ocp.solve(lmp3, warm_start=qss, retry=False, ipopt={"no_such_option": 1})


def test_the_segment_functions_run_serially_by_default(short_track, lmp3):
    """MAP_THREADS = 1: the mapped segment functions are serial maps (no thread pool), and a
    NLP asked for two threads is another NLP with the same lap."""
    from olap.ocp import MAP_THREADS

    assert MAP_THREADS == 1
    one = LapOCP(short_track, lmp3, line="fixed")
    two = LapOCP(short_track, lmp3, line="fixed", threads=2)
    assert one.nlp is not two.nlp
    qss = olap.solve_qss(short_track, lmp3)
    l1 = one.solve(lmp3, warm_start=qss)
    l2 = two.solve(lmp3, warm_start=qss)
    assert l1.iterations == l2.iterations
    np.testing.assert_allclose(l1.solution.x, l2.solution.x, rtol=0, atol=1e-12)


def test_the_retry_keeps_ipopts_barrier_stop_test():
    """The fixed line leaves its barrier problems at 300 mu (LINE_IPOPT); the retry, an
    adaptive barrier, keeps IPOPT's own factor on both lines (the retry of before)."""
    assert ocp_ipopt.LINE_IPOPT["fixed"]["barrier_tol_factor"] == 300.0
    for line in ("fixed", "free"):
        retry = {**ocp_ipopt.LINE_IPOPT[line], **ocp_ipopt.RETRY_IPOPT}
        assert retry["barrier_tol_factor"] == 10.0 and retry["mu_strategy"] == "adaptive"


def test_planning_nlps_keep_ipopts_barrier_stop_test(short_track, lmp3):
    """A budget NLP solves with PLANNING_IPOPT over its line's defaults (a variant, built
    once): IPOPT's own barrier_tol_factor, the fixed line's 300 left to the minimum-time NLP,
    and the planning start (mu_init, bound pushes, alpha_for_y) over the line's."""
    ocp = LapOCP(short_track, lmp3, line="fixed", planning="budget")
    nlp = ocp.nlp
    qss = olap.solve_qss(short_track, lmp3)
    a = ocp.solve(lmp3, warm_start=qss, energy_budget=1e12)
    b = ocp.solve(lmp3, warm_start=qss, energy_budget=1e12)
    assert a.success and a.iterations == b.iterations
    keys = [dict(k) for k in nlp.variants]
    assert len(keys) == 1 and keys[0]["barrier_tol_factor"] == 10.0
    assert keys[0] == {**ocp_ipopt.LINE_IPOPT["fixed"], **ocp_ipopt.PLANNING_IPOPT}
    assert keys[0]["mu_init"] == ocp_ipopt.PLANNING_IPOPT["mu_init"] != \
        ocp_ipopt.LINE_IPOPT["fixed"]["mu_init"]


def _page_faults_of_a_reallocation(nbytes):
    """Minor page faults while C's malloc allocates and fills ``nbytes`` a second time, the
    first such block freed just before (as MUMPS does at every factorisation; numpy is no
    probe: it asks for huge pages)."""
    import ctypes
    import resource

    libc = ctypes.CDLL(None)
    libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, (ctypes.c_size_t,)
    libc.free.argtypes = (ctypes.c_void_p,)

    def fill_and_free():
        block = libc.malloc(nbytes)
        ctypes.memset(block, 1, nbytes)
        libc.free(block)

    fill_and_free()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    fill_and_free()
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc: Linux")
def test_freed_workspace_is_reused_by_the_next_factorisation(short_track, lmp3):
    """Building a solver lets glibc keep freed memory (``ipopt._reuse_freed_memory``): a
    48 MiB block (above glibc's own 32 MiB dynamic mmap threshold, as MUMPS's workspace of a
    two-track free line at Spa 2 m is) allocated again after its free costs no fresh pages.
    Without the setting every one of its 12,288 pages faults again (measured: 12,289)."""
    import ctypes

    try:
        ctypes.CDLL(None).gnu_get_libc_version
    except AttributeError:
        pytest.skip("not glibc")
    if not ocp_ipopt._reuse_freed_memory.__wrapped__():  # (no side effect: set it again)
        pytest.skip("malloc configured by the environment")
    LapOCP(short_track, lmp3, line="fixed")  # builds a solver: the setting applies
    assert ocp_ipopt._reuse_freed_memory() is True
    assert _page_faults_of_a_reallocation(48 << 20) < 1000  # a 12,288-page block


def test_a_users_malloc_settings_are_left_alone(monkeypatch):
    """With malloc configured by the user (an environment variable or a glibc.malloc tunable)
    olap does not touch it."""
    setting = ocp_ipopt._reuse_freed_memory.__wrapped__
    for name, value in (("MALLOC_MMAP_THRESHOLD_", "131072"), ("MALLOC_TRIM_THRESHOLD_", "0"),
                        ("GLIBC_TUNABLES", "glibc.malloc.trim_threshold=0")):
        with monkeypatch.context() as m:
            m.setenv(name, value)
            assert setting() is False
