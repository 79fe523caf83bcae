"""Execute the notebooks in place at full size (``make notebooks``), outputs kept for committing.

Usage: ``python notebooks/execute.py [NOTEBOOK.ipynb ...]`` (default: every notebooks/*.ipynb).
Each runs with kernel python3 in notebooks/, as tests/test_notebooks.py runs them at smoke size;
the kernel imports the ``wdopt`` that ``PYTHONPATH`` or the environment points at.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

HERE = Path(__file__).resolve().parent


def execute(path: Path) -> float:
    """Execute ``path`` in place; return the wall seconds it took."""
    nb = nbformat.read(path, as_version=4)
    t0 = time.perf_counter()
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()  # fmt: skip
    nbformat.write(nb, path)
    return time.perf_counter() - t0


def main(argv: list[str]) -> int:
    paths = [Path(a).resolve() for a in argv] or sorted(HERE.glob("*.ipynb"))
    for path in paths:
        print(f"{path.name}: {execute(path):.1f} s, {path.stat().st_size / 1e3:.0f} kB", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
