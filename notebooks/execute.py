"""Execute notebooks in place and keep their committed outputs small.

    python notebooks/execute.py                 # every notebook here
    python notebooks/execute.py 03_sphere.ipynb

Runs each notebook top to bottom in a fresh ``python3`` kernel (nbclient), merges consecutive
stream outputs, re-encodes figures as palette PNGs (about a third of the size; needs Pillow,
which matplotlib installs) and saves it. tests/test_notebooks.py checks the saved copies
(executed in order, no errors, under 150 kB) and runs every notebook again.
"""

from __future__ import annotations

import base64
import io
import pathlib
import sys
import time

import nbformat
from nbclient import NotebookClient

HERE = pathlib.Path(__file__).resolve().parent


def _small_png(data: str) -> str:
    from PIL import Image

    image = Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB")
    image = image.quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    buffer = io.BytesIO()
    image.save(buffer, format="PNG", optimize=True)
    return base64.b64encode(buffer.getvalue()).decode()


def _compact(book) -> None:
    for cell in book.cells:
        if cell.cell_type != "code":
            continue
        merged = []
        for out in cell.outputs:
            if out.output_type == "display_data" and "image/png" in out.data:
                out.data["image/png"] = _small_png(out.data["image/png"])
            last = merged[-1] if merged else None
            if (
                last is not None
                and out.output_type == "stream"
                and last.output_type == "stream"
                and last.name == out.name
            ):
                last.text += out.text
            else:
                merged.append(out)
        cell.outputs = merged


def execute(path: pathlib.Path) -> float:
    """Execute ``path`` in place; returns the wall time in seconds."""
    book = nbformat.read(path, as_version=4)
    client = NotebookClient(
        book,
        timeout=600,
        kernel_name="python3",
        record_timing=False,
        resources={"metadata": {"path": str(path.parent)}},
    )
    start = time.perf_counter()
    client.execute()
    elapsed = time.perf_counter() - start
    _compact(book)
    nbformat.write(book, path)
    return elapsed


def main(names) -> int:
    paths = [HERE / n for n in names] if names else sorted(HERE.glob("*.ipynb"))
    for path in paths:
        elapsed = execute(path)
        print(f"{path.name}: {elapsed:.1f} s, {path.stat().st_size / 1024:.0f} kB")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
