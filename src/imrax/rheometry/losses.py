"""Deprecated: the names of `imrax.rheometry.problem` (kept until every caller has moved;
see /work/notes/api.md)."""

from .problem import Misfit as Misfit
from .problem import counts as counts
from .problem import default_parameters as default_parameters
from .problem import gel_class as gel_class
from .problem import gel_parameters as gel_parameters
from .problem import loss as loss
from .problem import make_misfit as make_misfit
from .problem import reset_counts as reset_counts
from .problem import residuals as residuals
from .problem import simulate_record as simulate_record
from .problem import unreached_frames as unreached_frames
from .problem import value_and_jacobian as value_and_jacobian
