"""The rheometry-inversion API: measured data, losses, fits and uncertainty.

Names are imported on first use (PEP 562): `imrax.rheometry.cli_fit` (the `imrax fit`
options) loads without the inversion stack.
"""

import importlib

#: public name -> submodule that defines it.
_LAZY = {
    "crop_free_oscillation": "data",
    "find_collapses": "data",
    "from_arrays": "data",
    "load_bdt_yang_trial": "data",
    "load_collapse_table": "data",
    "load_csv": "data",
    "load_meta": "data",
    "load_nondimensional": "data",
    "RadiusData": "data",
    "real_data_dir": "data",
    "AbstractTransform": "transforms",
    "AffineTransform": "transforms",
    "LogTransform": "transforms",
    "ParameterSpace": "transforms",
    "SoftplusTransform": "transforms",
    "collapse_times": "losses",
    "counts": "losses",
    "loss": "losses",
    "make_misfit": "losses",
    "Misfit": "losses",
    "reset_counts": "losses",
    "residuals": "losses",
    "residuals_fwd": "losses",
    "simulate_record": "losses",
    "value_and_jacobian": "losses",
    "default_initial": "fit",
    "evaluate": "fit",
    "fit": "fit",
    "fit_lm": "fit",
    "fit_multistart": "fit",
    "fit_optax": "fit",
    "fit_schedule": "fit",
    "FitResult": "fit",
    "guess_offset": "fit",
    "lbfgs": "fit",
    "LevenbergMarquardt": "fit",
    "laplace": "uncertainty",
    "student_t_quantile": "uncertainty",
    "Uncertainty": "uncertainty",
    "compare_models": "compare",
    "format_comparison": "compare",
    "information_criteria": "compare",
    "model_curve": "compare",
    "plot_fit": "compare",
}

__all__ = sorted(_LAZY)


def __getattr__(name):
    try:
        module = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'imrax.rheometry' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
