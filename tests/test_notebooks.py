"""Every notebook in notebooks/ runs top to bottom in a fresh kernel (nbclient); the committed
copies are executed, error-free and small.

Marked ``notebooks``: deselect with ``-m "not notebooks"`` (or ``-k "not notebook"``). The
executed copies are not written back; regenerate the committed outputs by running a notebook
and saving it. Needs the ``test`` extra (nbclient, nbformat, ipykernel, matplotlib).
"""

from __future__ import annotations

import pathlib

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("matplotlib")

ROOT = pathlib.Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
#: Committed notebooks stay small (outputs are low-dpi, palette PNGs).
MAX_BYTES = 150_000

pytestmark = pytest.mark.notebooks


def _outputs(book):
    for cell in book.cells:
        if cell.cell_type == "code":
            yield from cell.get("outputs", [])


def _images(book) -> int:
    return sum(
        1
        for o in _outputs(book)
        if o.get("output_type") in ("display_data", "execute_result")
        and "image/png" in o.get("data", {})
    )


def test_the_six_notebooks_exist():
    names = [p.name for p in NOTEBOOKS]
    assert names == [
        "01_euclidean.ipynb",
        "02_rigid_body.ipynb",
        "03_sphere.ipynb",
        "04_tuning.ipynb",
        "05_batched_trajectories.ipynb",
        "06_fitting_and_retiming.ipynb",
    ]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_committed_notebook_is_executed_and_small(path):
    assert path.stat().st_size < MAX_BYTES
    book = nbformat.read(path, as_version=4)
    code = [c for c in book.cells if c.cell_type == "code"]
    assert code and all(c.get("execution_count") for c in code), "not executed top to bottom"
    counts = [c.execution_count for c in code]
    assert counts == list(range(1, len(code) + 1)), "cells ran out of order"
    assert not [o for o in _outputs(book) if o.get("output_type") == "error"]
    assert _images(book) >= 1


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_top_to_bottom(path):
    book = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        book,
        timeout=600,
        kernel_name="python3",
        record_timing=False,
        resources={"metadata": {"path": str(path.parent)}},
    )
    client.execute()  # raises CellExecutionError at the first failing cell
    assert not [o for o in _outputs(book) if o.get("output_type") == "error"]
    assert _images(book) >= 1
