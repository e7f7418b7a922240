"""The quickstart notebook runs top to bottom (at tiny scale) and shows its figures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "quickstart.ipynb"


def test_quickstart_notebook_executes(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCHQUAD_NB_ITERATIONS", "2")
    monkeypatch.setenv("TORCHQUAD_NB_EPISODES", "16")
    monkeypatch.setenv("TORCHQUAD_NB_RUN_DIR", str(tmp_path / "run"))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 3, "the notebook should display the evaluation figures"
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "held-goal success" in text and "distance to goal after 5 s" in text
    assert (tmp_path / "run" / "eval" / "metrics.json").is_file()
