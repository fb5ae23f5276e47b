"""Deprecated: the names of `imrax.rheometry.problem`, `engine`, `laser` and `events`
(kept until every caller has moved; see /work/notes/api.md)."""

from .engine import fit_joint as fit_joint
from .events import free_oscillation_record as free_oscillation_record
from .events import guess_equilibrium_radius as guess_equilibrium_radius
from .events import pad_record as pad_record
from .events import tail_radius as tail_radius
from .laser import fit_laser as fit_laser
from .laser import fit_laser_qlkv as fit_laser_qlkv
from .laser import grid_losses as grid_losses
from .laser import grid_start as grid_start
from .laser import laser_template as laser_template
from .problem import JointMisfit as JointMisfit
from .problem import make_joint_misfit as make_joint_misfit
