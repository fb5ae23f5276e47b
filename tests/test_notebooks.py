"""Execute the example notebooks (`notebooks/NN_*.py`, jupytext percent scripts) top to bottom.

Each script is converted with jupytext and run with nbclient in a fresh kernel of *this*
interpreter (a private kernelspec pointing at `sys.executable`, so it works in a fresh
`.venv` whatever kernels are installed elsewhere), with `IMRAX_NOTEBOOK_SMALL=1` so that the
notebooks use their small sizes. A cell that raises fails the test. The checks beyond "runs":
every notebook shows figures, imports only imrax's public API, switches float64 on in its
first code cell, and has no error outputs.

Environment switches:

- `IMRAX_SKIP_NOTEBOOKS=1`: skip these tests (e.g. while iterating on other tests).
- `IMRAX_NOTEBOOK_SMALL=0`: run the notebooks at full size instead.
- `IMRAX_NOTEBOOK_OUT=DIR`: also write the executed notebooks, with outputs, to `DIR`.
"""

from __future__ import annotations

import json
import os
import pathlib
import re
import sys
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
NB_DIR = ROOT / "notebooks"
NOTEBOOKS = sorted(NB_DIR.glob("[0-9][0-9]_*.py"))
KERNEL_NAME = "imrax-notebook-test"
#: Per-cell limit [s]; the whole set is meant to take a few minutes on 2 cores.
CELL_TIMEOUT = 900

pytestmark = pytest.mark.skipif(
    os.environ.get("IMRAX_SKIP_NOTEBOOKS", "0") == "1", reason="IMRAX_SKIP_NOTEBOOKS=1"
)


def _source(nb_path):
    return nb_path.read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def kernel_dir(tmp_path_factory):
    """A private kernelspec that runs ipykernel in the interpreter running the tests."""
    d = tmp_path_factory.mktemp("kernels")
    spec = d / KERNEL_NAME
    spec.mkdir()
    env = {
        "IMRAX_NOTEBOOK_SMALL": os.environ.get("IMRAX_NOTEBOOK_SMALL", "1"),
        "MPLBACKEND": "module://matplotlib_inline.backend_inline",
        "PYTHONWARNINGS": "ignore::DeprecationWarning",
    }
    (spec / "kernel.json").write_text(
        json.dumps(
            {
                "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
                "display_name": "imrax notebook tests",
                "language": "python",
                "env": env,
            }
        )
    )
    return d


def _execute(nb_path, kernel_dir):
    jupytext = pytest.importorskip("jupytext")
    pytest.importorskip("ipykernel")
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import KernelManager
    from nbclient import NotebookClient

    nb = jupytext.read(nb_path)
    ksm = KernelSpecManager(kernel_dirs=[str(kernel_dir)])
    # IPC sockets in a private folder: no TCP ports to pick, nothing listening on the network.
    km = KernelManager(
        kernel_name=KERNEL_NAME,
        kernel_spec_manager=ksm,
        transport="ipc",
        ip=str(kernel_dir / f"{nb_path.stem}-ipc"),
    )
    client = NotebookClient(
        nb,
        km=km,
        kernel_name=KERNEL_NAME,
        timeout=CELL_TIMEOUT,
        allow_errors=False,
        resources={"metadata": {"path": str(NB_DIR)}},
    )
    t0 = time.perf_counter()
    client.execute(cleanup_kc=True)  # shut the kernel down (we own the manager), even on failure
    elapsed = time.perf_counter() - t0
    out = os.environ.get("IMRAX_NOTEBOOK_OUT")
    if out:
        import nbformat

        os.makedirs(out, exist_ok=True)
        nbformat.write(nb, os.path.join(out, nb_path.stem + ".ipynb"))
    return nb, elapsed


def test_notebooks_exist():
    names = [p.stem for p in NOTEBOOKS]
    assert names[:2] == ["01_forward_model", "02_fields"], names
    assert (NB_DIR / "README.md").exists()
    readme = (NB_DIR / "README.md").read_text(encoding="utf-8")
    for p in NOTEBOOKS:
        assert p.name in readme, f"notebooks/README.md does not mention {p.name}"


@pytest.mark.parametrize("nb_path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_uses_public_api(nb_path):
    src = _source(nb_path)
    # No private modules (imrax._solve, imrax.gel._qlkv, ...) and no test helpers.
    assert not re.search(r"\bimrax(\.\w+)*\._(?!_)\w+", src), "imports a private imrax module"
    assert "scipy_reference" not in src and "conftest" not in src
    jupytext = pytest.importorskip("jupytext")
    first = next(c for c in jupytext.read(nb_path).cells if c.cell_type == "code")
    assert 'jax.config.update("jax_enable_x64", True)' in first.source, (
        "the first code cell must switch float64 on"
    )
    assert "IMRAX_NOTEBOOK_SMALL" in src, "the notebook must honour the small-size switch"


#: Executed by the default run; the others (40-60 s each) are `slow` (`pytest -m slow`).
DEFAULT_RUN = ("04_ensembles",)


@pytest.mark.parametrize(
    "nb_path",
    [p if p.stem in DEFAULT_RUN else pytest.param(p, marks=pytest.mark.slow) for p in NOTEBOOKS],
    ids=[p.stem for p in NOTEBOOKS],
)
def test_notebook_runs(nb_path, kernel_dir):
    nb, elapsed = _execute(nb_path, kernel_dir)
    print(f"{nb_path.name}: executed in {elapsed:.1f} s")
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.get("execution_count") for c in code), "a code cell did not run"
    outputs = [o for c in code for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 2, f"expected figures, got {len(images)} PNG outputs"
