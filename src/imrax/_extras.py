"""Optional extras of the install: what needs one asks for it here, before any work.

- `plot` (`pip install 'imrax[plot]'`): matplotlib, for `--plot`, `imrax reproduce`, the
  corner and profile plots.
- `posterior` (`pip install 'imrax[posterior]'`): blackjax and ArviZ, for
  `imrax.rheometry.posterior.sample` and `imrax fit --uncertainty posterior`.
- `mat` (`pip install 'imrax[mat]'`): SciPy and h5py, for MATLAB records
  (`imrax.rheometry.matfiles`; v7.3 files are HDF5).
"""

from __future__ import annotations

import importlib
import warnings


def require(what: str, extra: str, *modules: str) -> None:
    """Import `modules`, or raise an `ImportError` saying that `what` needs them and which
    extra installs them."""
    missing = []
    for name in modules:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # ArviZ 0.x announces its 1.0 refactor
                importlib.import_module(name)
        except ImportError:
            missing.append(name)
    if missing:
        raise ImportError(
            f"{what} needs {' and '.join(missing)}, which {'is' if len(missing) == 1 else 'are'} "
            f"not installed: pip install 'imrax[{extra}]' (or pip install {' '.join(missing)})."
        )


def require_matplotlib(what: str):
    """`matplotlib`, imported; or an `ImportError` saying that `what` needs the `plot` extra."""
    require(what, "plot", "matplotlib")
    import matplotlib

    return matplotlib


def require_sampler(what: str) -> None:
    """blackjax and ArviZ importable, or an `ImportError` naming the `posterior` extra."""
    require(what, "posterior", "blackjax", "arviz")
