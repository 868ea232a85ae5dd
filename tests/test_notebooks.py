"""Every notebook in notebooks/ executes (nbclient) on a small toy-task results directory."""

import json
from pathlib import Path

import numpy as np
import pytest

from fogpr_jax.sweep import run_sweep

from toy_task import KIND_OFFSET, ToyBuilder, toy_config, toy_reference

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


@pytest.fixture(scope="module")
def results_dir(tmp_path_factory):
    cfg = toy_config(seeds=2)
    cfg["axes"]["model.capacity"] = [100, 200]
    out = tmp_path_factory.mktemp("nb") / "r"
    run_sweep(cfg, ToyBuilder(), out, progress=False)
    return out


def _execute(path: Path, results: Path | None, monkeypatch) -> "nbformat.NotebookNode":
    if results is None:
        monkeypatch.delenv("FOGPR_RESULTS", raising=False)
    else:
        monkeypatch.setenv("FOGPR_RESULTS", str(results))
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    return nb


@pytest.mark.slow
def test_analysis_notebook_draws_the_sweeps_figures_and_matches_the_closed_form(results_dir,
                                                                                monkeypatch):
    nb = _execute(NOTEBOOKS / "analysis.ipynb", results_dir, monkeypatch)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    pngs = [o for o in outputs if "image/png" in o.get("data", {})]
    # heatmaps: (success, conv_steps) x model.kind in {fogpr, linear}; curves: error_trace
    assert len(pngs) == 2 * 2 + 1
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    got = json.loads([l for l in text.splitlines() if l.startswith("{")][-1])
    refs = [toy_reference(s, e, m, 0.0, sd, 12, KIND_OFFSET[k])
            for k in ("fogpr", "linear") for s in (0.3, 0.6, 0.9) for e in (0.25, 0.5)
            for m in (100, 200) for sd in (0, 1)]
    assert got["rows"] == len(refs) == 48
    assert got["success"] == pytest.approx(np.mean([r["success"] for r in refs]))
    assert got["final_error"] == pytest.approx(np.mean([r["final_error"] for r in refs]), rel=1e-12)
    legend = "".join(o["data"].get("text/markdown", "") for o in outputs if "data" in o)
    assert "- `final_error` [m (positions of two rope points)]:" in legend


@pytest.mark.slow
def test_the_notebook_reads_what_fogpr_run_writes_by_default(tmp_path, monkeypatch):
    """The quick start, then the notebook with no FOGPR_RESULTS: one layout, no path to edit."""
    import shutil

    from fogpr_jax import cli

    (tmp_path / "notebooks").mkdir()
    book = shutil.copy(NOTEBOOKS / "analysis.ipynb", tmp_path / "notebooks")
    monkeypatch.chdir(tmp_path)  # a checkout: results/ beside notebooks/
    assert cli.main(["run", "--no-progress"], build_fn=ToyBuilder()) == 0
    nb = _execute(Path(book), None, monkeypatch)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert json.loads([l for l in text.splitlines() if l.startswith("{")][-1])["rows"] == 16


def test_every_notebook_imports_the_package_and_executes(results_dir, monkeypatch):
    books = sorted(NOTEBOOKS.glob("*.ipynb"))
    assert books, "notebooks/ has no notebooks"
    for path in books:
        src = path.read_text()
        assert "fogpr_jax" in src and "def " not in src, f"{path.name}: import, don't copy code"
        if path.name != "analysis.ipynb":  # executed above
            _execute(path, results_dir, monkeypatch)
