"""The notebooks in notebooks/ are committed executed, and re-run here at smoke size
(``WDOPT_NOTEBOOK_SMOKE=1``: each notebook reads it and shrinks its sample counts), so they
cannot rot: a cell that raises fails the test with the cell's source and error."""

import os
from pathlib import Path

import nbformat
import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def test_there_are_three_executed_notebooks():
    assert len(NOTEBOOKS) >= 3, [p.name for p in NOTEBOOKS]
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        code = [c for c in nb.cells if c.cell_type == "code"]
        assert code and all(c.execution_count is not None for c in code), f"{path.name}: not run"
        assert not [o for c in code for o in c.outputs if o.output_type == "error"], path.name


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_at_smoke_size(path, tmp_path, monkeypatch):
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    monkeypatch.setenv("WDOPT_NOTEBOOK_SMOKE", "1")
    monkeypatch.setenv("WDOPT_NOTEBOOK_OUT", str(tmp_path))
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}})  # fmt: skip
    try:
        client.execute()
    except CellExecutionError as exc:  # the failing cell's source and traceback
        pytest.fail(f"{path.name}: {exc}", pytrace=False)
    assert os.listdir(tmp_path), f"{path.name} wrote nothing to WDOPT_NOTEBOOK_OUT"
