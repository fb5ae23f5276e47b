"""The rheometry-inversion API: measured data, losses, fits and uncertainty."""

from .events import (
    collapse_times as collapse_times,
    free_oscillation_record as free_oscillation_record,
    guess_equilibrium_radius as guess_equilibrium_radius,
    pad_record as pad_record,
)
from .data import (
    crop_free_oscillation as crop_free_oscillation,
    find_collapses as find_collapses,
    from_arrays as from_arrays,
    load_bdt_yang_trial as load_bdt_yang_trial,
    load_collapse_table as load_collapse_table,
    load_csv as load_csv,
    load_meta as load_meta,
    load_nondimensional as load_nondimensional,
    RadiusData as RadiusData,
    real_data_dir as real_data_dir,
)
from .transforms import (
    AbstractTransform as AbstractTransform,
    AffineTransform as AffineTransform,
    LogTransform as LogTransform,
    ParameterSpace as ParameterSpace,
    SoftplusTransform as SoftplusTransform,
)
from .losses import (
    counts as counts,
    loss as loss,
    make_misfit as make_misfit,
    Misfit as Misfit,
    reset_counts as reset_counts,
    residuals as residuals,
    residuals_fwd as residuals_fwd,
    simulate_record as simulate_record,
    value_and_jacobian as value_and_jacobian,
)
from .fit import (
    default_initial as default_initial,
    evaluate as evaluate,
    fit as fit,
    fit_lm as fit_lm,
    fit_multistart as fit_multistart,
    fit_optax as fit_optax,
    fit_schedule as fit_schedule,
    FitResult as FitResult,
    guess_offset as guess_offset,
    lbfgs as lbfgs,
    LevenbergMarquardt as LevenbergMarquardt,
)
from .uncertainty import (
    laplace as laplace,
    student_t_quantile as student_t_quantile,
    Uncertainty as Uncertainty,
)
from .compare import (
    compare_models as compare_models,
    format_comparison as format_comparison,
    information_criteria as information_criteria,
    model_curve as model_curve,
    plot_fit as plot_fit,
)
from .series import (
    check_amplitudes as check_amplitudes,
    failed_records as failed_records,
    fit_series as fit_series,
    is_manifest as is_manifest,
    load_manifest as load_manifest,
    series_start as series_start,
    SeriesRecord as SeriesRecord,
)
from . import posterior as posterior, profile as profile
