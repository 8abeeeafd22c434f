"""Every ``examples/*.ipynb`` executes top to bottom, headless, in a kernel of this interpreter.

The notebooks are run with nbclient (a dependency of nbmake, in the ``dev`` extra) in an
ipykernel started by *this* Python (``sys.executable``), through a kernelspec written to a
temporary directory, so a user-level ``python3`` kernelspec pointing at another interpreter
cannot make the test pass or fail by accident.  A failing cell fails the test with that cell's
source and traceback.  Plotting is headless (``MPLBACKEND=Agg``).

The stored notebooks must have their outputs cleared (``test_notebook_stored_without_outputs``).
"""

from __future__ import annotations

import importlib
import re
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
NOTEBOOKS = sorted(EXAMPLES.glob("*.ipynb"))
#: Per-cell limit (s): generous, because the first run compiles and caches the numba kernels.
CELL_TIMEOUT = 600
_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


def _need(module: str) -> ModuleType:
    """Import ``module`` or fail naming the missing development dependency."""
    try:
        return importlib.import_module(module)
    except ImportError:
        pytest.fail(
            f"{module} is not installed: the notebook tests need nbclient, nbformat and ipykernel "
            "(pip install -e '.[dev]'; nbmake in the dev extra brings them)",
            pytrace=False,
        )


def _kernel_manager(tmp_path: Path) -> Any:
    """A KernelManager for an ipykernel of ``sys.executable`` (kernelspec in ``tmp_path``)."""
    _need("ipykernel")
    from ipykernel.kernelspec import write_kernel_spec
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import KernelManager

    name = "trajopt-tests"
    write_kernel_spec(path=tmp_path / "kernels" / name, overrides={"display_name": name})
    spec_manager = KernelSpecManager(kernel_dirs=[str(tmp_path / "kernels")])
    argv = spec_manager.get_kernel_spec(name).argv
    assert argv[0] == sys.executable, argv
    return KernelManager(kernel_name=name, kernel_spec_manager=spec_manager)


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes(notebook: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    nbformat = _need("nbformat")
    nbclient = _need("nbclient")
    from nbclient.exceptions import CellExecutionError

    monkeypatch.setenv("MPLBACKEND", "Agg")  # inherited by the kernel: never open a window
    nb = nbformat.read(notebook, as_version=4)
    client = nbclient.NotebookClient(
        nb,
        km=_kernel_manager(tmp_path),
        timeout=CELL_TIMEOUT,
        allow_errors=False,
        resources={"metadata": {"path": str(notebook.parent)}},  # run next to the notebook
    )
    try:
        client.execute()
    except CellExecutionError as exc:
        pytest.fail(f"{notebook.name}: a cell failed\n{_ANSI.sub('', str(exc))}", pytrace=False)
    ran = [c for c in nb.cells if c.cell_type == "code" and c.source.strip()]
    assert ran, f"{notebook.name} has no code cells"
    assert all(c.get("execution_count") for c in ran), "some code cells did not run"


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_stored_without_outputs(notebook: Path) -> None:
    nbformat = _need("nbformat")
    nb = nbformat.read(notebook, as_version=4)
    nbformat.validate(nb)
    dirty = [
        i
        for i, c in enumerate(nb.cells)
        if c.cell_type == "code" and (c.get("outputs") or c.get("execution_count") is not None)
    ]
    assert not dirty, f"{notebook.name}: clear the outputs of cells {dirty} before committing"
