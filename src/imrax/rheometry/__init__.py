"""The rheometry-inversion API: measured data, losses, fits and uncertainty."""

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
