"""The data layer of the inversion API, by concept (this module gathers their public
names):

- `imrax.rheometry.records`: the record type `RadiusData`, validation, `from_arrays`;
- `imrax.rheometry.readers`: `load_csv`, `load_nondimensional`;
- `imrax.rheometry.datasets`: the real records (`real_data_dir`, `load_meta`,
  `load_collapse_table`, `load_bdt_yang_trial`) and the one
  record-file entry point `load_record`;
- `imrax.rheometry.events`: collapses, windows, padding (`find_collapses`,
  `crop_free_oscillation`, `collapse_times`, `pad_record`, ...).
"""

from .datasets import load_bdt_yang_trial as load_bdt_yang_trial
from .datasets import load_collapse_table as load_collapse_table
from .datasets import load_meta as load_meta
from .datasets import load_record as load_record
from .datasets import real_data_dir as real_data_dir
from .events import collapse_times as collapse_times
from .events import crop_free_oscillation as crop_free_oscillation
from .events import find_collapses as find_collapses
from .readers import load_csv as load_csv
from .readers import load_nondimensional as load_nondimensional
from .records import RadiusData as RadiusData
from .records import from_arrays as from_arrays

__all__ = [
    "RadiusData",
    "collapse_times",
    "crop_free_oscillation",
    "find_collapses",
    "from_arrays",
    "load_bdt_yang_trial",
    "load_collapse_table",
    "load_csv",
    "load_meta",
    "load_nondimensional",
    "load_record",
    "real_data_dir",
]
