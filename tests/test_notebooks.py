"""Every notebook in ``notebooks/`` runs from a clean state without an error (notebooks
import the library rather than paste it, and they run in CI), and is committed with the outputs of
its current code, so that its figures show on the repository page.

Each notebook runs in a fresh kernel of *this* interpreter (the venv's python, whatever kernels
Jupyter knows about elsewhere), in an empty temporary working directory, on the CPU
(``JAX_PLATFORMS=cpu``). The committed notebook records a digest of the code it ran
(``metadata.jaxloco.code_sha256``); after editing a notebook's code, re-run and rewrite it with

    JAX_PLATFORMS=cpu .venv/bin/python tests/test_notebooks.py notebooks/NAME.ipynb
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path

import nbclient
import nbformat
import pytest
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import KernelManager

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
CELL_TIMEOUT_S = 600
KERNEL_NAME = "jaxloco-test"


def code_digest(nb) -> str:
    """sha256 of the notebook's code cells' sources, in order."""
    sources = [c.source for c in nb.cells if c.cell_type == "code"]
    return hashlib.sha256(json.dumps(sources).encode()).hexdigest()


def kernel_spec_manager(spec_root: Path) -> KernelSpecManager:
    """A kernel spec under ``spec_root`` that starts ``sys.executable``: the notebooks import
    this jaxloco."""
    spec_dir = spec_root / KERNEL_NAME
    spec_dir.mkdir(parents=True, exist_ok=True)
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "jaxloco tests",
        "language": "python",
    }
    (spec_dir / "kernel.json").write_text(json.dumps(spec))
    return KernelSpecManager(kernel_dirs=[str(spec_root)])


def execute(nb, workdir: Path, specs: KernelSpecManager):
    """Run ``nb`` (in place) top to bottom in a fresh kernel, on the CPU, in ``workdir``."""
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}  # inline figures
    env["JAX_PLATFORMS"] = "cpu"
    km = KernelManager(kernel_name=KERNEL_NAME, kernel_spec_manager=specs)
    client = nbclient.NotebookClient(
        nb, km=km, timeout=CELL_TIMEOUT_S, startup_timeout=120,
        resources={"metadata": {"path": str(workdir)}},
    )
    client.execute(cwd=str(workdir), env=env)
    return nb


def figures(nb) -> int:
    """How many PNG figures the notebook's outputs hold."""
    return sum(1 for c in nb.cells if c.cell_type == "code" for o in c.outputs
               if "image/png" in o.get("data", {}))


def shows(cell) -> bool:
    """Whether a code cell shows anything but stderr."""
    return any(o.output_type != "stream" or o.name == "stdout" for o in cell.outputs)


def errors(nb) -> list:
    return [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
            if o.output_type == "error"]


@pytest.fixture(scope="module")
def kernel_specs(tmp_path_factory) -> KernelSpecManager:
    return kernel_spec_manager(tmp_path_factory.mktemp("kernels"))


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 5, NOTEBOOKS


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_committed_with_the_outputs_of_its_code(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    assert nb.metadata.get("kernelspec", {}).get("name") == "python3"
    rerun = f"re-run it: JAX_PLATFORMS=cpu python tests/test_notebooks.py notebooks/{path.name}"
    recorded = nb.metadata.get("jaxloco", {}).get("code_sha256")
    assert recorded == code_digest(nb), f"{path.name}: its code changed since it ran; {rerun}"
    code = [c for c in nb.cells if c.cell_type == "code"]
    counts = [c.execution_count for c in code]
    assert counts == list(range(1, len(code) + 1)), \
        f"{path.name}: cells ran out of order or not at all ({counts}); {rerun}"
    assert not errors(nb), f"{path.name} was committed with an error output"
    assert figures(nb) > 0, f"{path.name} was committed without a figure"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, kernel_specs):
    committed = nbformat.read(path, as_version=4)
    nb = execute(copy.deepcopy(committed), tmp_path, kernel_specs)
    assert not errors(nb)  # execute() raises CellExecutionError first; this guards allow_errors
    assert figures(nb) > 0, f"{path.name} drew no figure"
    # the run is the committed notebook's: the same code, and a cell shows something in the
    # commit where it does when run (values differ between machines: timings; warnings on
    # stderr come and go with library versions, so they are not counted)
    assert code_digest(nb) == code_digest(committed)
    ran = [shows(c) for c in nb.cells if c.cell_type == "code"]
    kept = [shows(c) for c in committed.cells if c.cell_type == "code"]
    assert ran == kept, f"{path.name}: cells that show outputs, run {ran}, committed {kept}"


def write_with_outputs(path: Path) -> None:
    """Execute ``path`` as the test does and write it back with its outputs and code digest."""
    nb = nbformat.read(path, as_version=4)
    for c in nb.cells:
        if c.cell_type == "code":
            c.outputs, c.execution_count = [], None
    with tempfile.TemporaryDirectory() as work, tempfile.TemporaryDirectory() as specs:
        execute(nb, Path(work), kernel_spec_manager(Path(specs)))
    for c in nb.cells:
        c.metadata.pop("execution", None)  # nbclient's timestamps: noise in the diff
    nb.metadata.setdefault("jaxloco", {})["code_sha256"] = code_digest(nb)
    nbformat.validate(nb)
    nbformat.write(nb, path)


if __name__ == "__main__":
    for name in sys.argv[1:] or [str(p) for p in NOTEBOOKS]:
        write_with_outputs(Path(name))
        print("wrote", name)
