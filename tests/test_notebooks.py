"""The notebooks in notebooks/ run top to bottom without an error, each within its time budget,
with notebooks/ as the working directory; and they are stored without outputs.

Executing needs nbclient, nbformat and ipykernel (the [test] extra); without them those tests
skip. The real-circuit notebook is also run with the shared track folder pointed elsewhere, to
check that it skips with a message instead of failing.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NB_DIR.glob("*.ipynb"))
BUDGET = 60.0  # s per notebook (each runs in well under 30 s on a 2-core machine)


def _need_jupyter():
    for mod in ("nbclient", "nbformat", "ipykernel"):
        pytest.importorskip(mod, reason=f"{mod} is not installed (pip install -e '.[test]')")


SKIP_RUN = "03-without-shared"  # the real-circuit notebook with no track folder


async def _run(path: Path, budget: float, env: dict):
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    start = time.monotonic()
    deadline = start + budget
    client = NotebookClient(
        nb, kernel_name="python3", resources={"metadata": {"path": str(NB_DIR)}},
        timeout=int(budget), timeout_func=lambda cell: max(1, int(deadline - time.monotonic())),
        startup_timeout=int(budget), allow_errors=False)
    try:
        await client.async_execute(env=env)
        error = None
    except Exception as exc:  # CellExecutionError, CellTimeoutError, DeadKernelError
        error = exc
    return nb, time.monotonic() - start, error


def run_notebooks(jobs: dict, budget: float = BUDGET) -> dict:
    """Execute notebooks concurrently, each in a fresh kernel with cwd notebooks/ and its own
    environment: {name: (path, extra_env)} -> {name: (notebook, seconds, error or None)}.
    The budget is a deadline for each whole notebook: every cell gets what is left of it."""
    import asyncio

    async def main():
        names = list(jobs)
        runs = [_run(path, budget, {**os.environ, **extra}) for path, extra in jobs.values()]
        return dict(zip(names, await asyncio.gather(*runs)))

    return asyncio.run(main())


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """All notebooks, plus the real-circuit one without the shared folder, run at once (the
    kernels start and import in parallel, which halves the wall time on two cores)."""
    _need_jupyter()
    absent = tmp_path_factory.mktemp("no_shared") / "absent"
    jobs = {p.stem: (p, {}) for p in NOTEBOOKS}
    jobs[SKIP_RUN] = (NB_DIR / "03_qss_vs_ocp_real_circuit.ipynb",
                      {"OLAP_SHARED_TRACKS": str(absent)})
    return run_notebooks(jobs)


def outputs_text(nb) -> str:
    chunks = []
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream":
                chunks.append(out.get("text", ""))
            elif "data" in out:
                chunks.append(out["data"].get("text/plain", ""))
    return "".join(chunks)


def test_there_are_notebooks():
    names = [p.name for p in NOTEBOOKS]
    assert names == ["01_quickstart.ipynb", "02_paper_study.ipynb",
                     "03_qss_vs_ocp_real_circuit.ipynb", "04_energy_planning.ipynb",
                     "05_two_track.ipynb"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_is_stored_without_outputs(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    for k, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code":
            assert cell.get("outputs") == [], f"{path.name} cell {k} has outputs"
            assert cell.get("execution_count") is None, f"{path.name} cell {k} was executed"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path, executed):
    nb, seconds, error = executed[path.stem]
    if error is not None:
        raise AssertionError(f"{path.name} failed after {seconds:.1f} s:\n{error}")
    assert seconds < BUDGET
    text = outputs_text(nb)
    assert "Traceback" not in text
    images = sum(1 for cell in nb.cells for out in cell.get("outputs", [])
                 if "image/png" in out.get("data", {}))
    if "SKIPPED" not in text:
        assert images >= 2, f"{path.name} displayed {images} figures"


def test_real_circuit_notebook_skips_without_shared(executed):
    nb, _, error = executed[SKIP_RUN]
    assert error is None, str(error)
    text = outputs_text(nb)
    assert "SKIPPED: Monza.csv not found" in text
    assert not any("image/png" in out.get("data", {}) for cell in nb.cells
                   for out in cell.get("outputs", []))
