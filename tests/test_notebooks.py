"""The notebooks in notebooks/ run top to bottom without an error, with notebooks/ as the
working directory; and they are stored without outputs.

Executing needs nbclient, nbformat and ipykernel (the [test] extra); without them those tests
skip. The real-circuit notebook is also run with the shared track folder pointed elsewhere, to
check that it skips with a message instead of failing.

The notebooks run one at a time (kernels side by side starve each other on a 2-core machine)
and no test carries a wall-clock limit: how long they take is a benchmark's business, not a
test's. A cell that never ends would hang the run; nbclient's per-cell timeout is set only
high enough to catch such a hang (HANG_GUARD), never the speed of a loaded machine.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NB_DIR.glob("*.ipynb"))
HANG_GUARD = 3600  # s per cell: a hang, not a slow machine


def _need_jupyter():
    for mod in ("nbclient", "nbformat", "ipykernel"):
        pytest.importorskip(mod, reason=f"{mod} is not installed (pip install -e '.[test]')")


SKIP_RUN = "03-without-shared"  # the real-circuit notebook with no track folder
SKIP_3D = "08-without-shared"  # the 3D roads' notebook with no track folder (its KML part runs)
FASTF1 = NB_DIR / "07_fastf1_qualifying.ipynb"
FASTF1_SKIP = "07-without-cache"  # the FastF1 notebook with no FastF1 cache folder
FASTF1_DEMO = "07-demo"  # ... on its synthetic FastF1 lap (OLAP_FASTF1_DEMO=1)


def _run(path: Path, env: dict):
    """Execute one notebook in a fresh kernel: (notebook, error or None)."""
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, kernel_name="python3", timeout=HANG_GUARD,
                            startup_timeout=HANG_GUARD,
                            resources={"metadata": {"path": str(NB_DIR)}}, allow_errors=False)
    try:
        client.execute(env=env)
        error = None
    except Exception as exc:  # CellExecutionError, DeadKernelError
        error = exc
    return nb, error


def run_notebooks(jobs: dict) -> dict:
    """Execute notebooks one after the other, each in a fresh kernel with cwd notebooks/ and
    its own environment: {name: (path, extra_env)} -> {name: (notebook, error or None)}."""
    return {name: _run(path, {**os.environ, **extra}) for name, (path, extra) in jobs.items()}


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """All notebooks, plus the real-circuit one without the shared folder, one at a time."""
    _need_jupyter()
    absent = tmp_path_factory.mktemp("no_shared") / "absent"
    jobs = {p.stem: (p, {}) for p in NOTEBOOKS}
    jobs[SKIP_RUN] = (NB_DIR / "03_qss_vs_ocp_real_circuit.ipynb",
                      {"OLAP_SHARED_TRACKS": str(absent)})
    jobs[SKIP_3D] = (NB_DIR / "08_3d_roads.ipynb", {"OLAP_SHARED_TRACKS": str(absent)})
    jobs[FASTF1_SKIP] = (FASTF1, {"FASTF1_CACHE": str(absent)})
    jobs[FASTF1_DEMO] = (FASTF1, {"FASTF1_CACHE": str(absent), "OLAP_FASTF1_DEMO": "1"})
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
                     "05_two_track.ipynb", "06_model_complexity.ipynb",
                     "07_fastf1_qualifying.ipynb", "08_3d_roads.ipynb"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_is_stored_without_outputs(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    for k, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code":
            assert cell.get("outputs") == [], f"{path.name} cell {k} has outputs"
            assert cell.get("execution_count") is None, f"{path.name} cell {k} was executed"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path, executed):
    nb, error = executed[path.stem]
    if error is not None:
        raise AssertionError(f"{path.name} failed:\n{error}")
    text = outputs_text(nb)
    assert "Traceback" not in text
    skipped = [line for line in text.splitlines() if line.startswith("SKIPPED")]
    if skipped:  # its data are missing (../shared): ran cleanly, but checked nothing
        pytest.skip(f"{path.name}: {skipped[0]}")
    images = sum(1 for cell in nb.cells for out in cell.get("outputs", [])
                 if "image/png" in out.get("data", {}))
    assert images >= 2, f"{path.name} displayed {images} figures"


def test_real_circuit_notebook_skips_without_shared(executed):
    nb, error = executed[SKIP_RUN]
    assert error is None, str(error)
    text = outputs_text(nb)
    assert "SKIPPED: Monza.csv not found" in text
    assert not any("image/png" in out.get("data", {}) for cell in nb.cells
                   for out in cell.get("outputs", []))


def test_3d_roads_notebook_without_shared_draws_the_kml_oval(executed):
    """Without ../shared the 3D circuits' cells say so; the banked KML oval still runs."""
    nb, error = executed[SKIP_3D]
    assert error is None, str(error)
    text = outputs_text(nb)
    assert "SKIPPED: fastest-lap/arezzo_3d.xml not found" in text
    assert "Track('banked_oval'" in text
    assert sum(1 for cell in nb.cells for out in cell.get("outputs", [])
               if "image/png" in out.get("data", {})) == 1


def test_fastf1_notebook_skips_without_a_cache(executed):
    """Without FastF1's cache (CI, any machine that never loaded the session) the notebook
    says so and draws nothing; it opens the cache offline, so it never downloads."""
    nb, error = executed[FASTF1_SKIP]
    assert error is None, str(error)
    text = outputs_text(nb)
    assert "SKIPPED: " in text and "FastF1" in text
    assert not any("image/png" in out.get("data", {}) for cell in nb.cells
                   for out in cell.get("outputs", []))


def test_fastf1_notebook_demo_draws_the_calibrated_car(executed):
    """On its synthetic FastF1 lap the notebook runs every step: the lap, the driven line,
    the fit's table and the speed traces."""
    pytest.importorskip("pandas")
    nb, error = executed[FASTF1_DEMO]
    assert error is None, str(error)
    text = outputs_text(nb)
    assert "synthetic demo lap" in text and "fit: " in text and "Traceback" not in text
    images = sum(1 for cell in nb.cells for out in cell.get("outputs", [])
                 if "image/png" in out.get("data", {}))
    assert images == 2, images
