"""imrax: inertial microcavitation rheometry and histotripsy bubble mechanics in JAX.

float64 is the caller's choice: call `jax.config.update("jax_enable_x64", True)` first.
"""

import importlib.metadata

from . import forcing as forcing
from . import gas as gas
from . import gel as gel
from . import wall as wall
from ._bubble import Bubble as Bubble
from ._bubble import Scales as Scales
from ._initial import AbstractInitialState as AbstractInitialState
from ._initial import Equilibrium as Equilibrium
from ._initial import FreeOscillation as FreeOscillation
from ._medium import Medium as Medium
from ._results import RESULTS as RESULTS
from ._adjoint import RodasAdjoint as RodasAdjoint
from ._rosenbrock import Rodas5P as Rodas5P
from ._solve import simulate as simulate
from ._trajectory import Trajectory as Trajectory
from .forcing import HistotripsyPulse as HistotripsyPulse
from .forcing import NoForcing as NoForcing
from .forcing import TabulatedForcing as TabulatedForcing
from .gas import EnergyEquation as EnergyEquation
from .gas import Isothermal as Isothermal
from .gas import Polytropic as Polytropic
from .gas import ReducedHeatTransfer as ReducedHeatTransfer
from .gel import NeoHookean as NeoHookean
from .gel import Newtonian as Newtonian
from .gel import QuadraticKelvinVoigt as QuadraticKelvinVoigt
from .wall import KellerMiksis as KellerMiksis
from .wall import RayleighPlesset as RayleighPlesset

try:
    __version__ = importlib.metadata.version("imrax")
except importlib.metadata.PackageNotFoundError:  # pragma: no cover
    __version__ = "0.0.0"

from . import presets as presets
from .presets import parameter_names as parameter_names
from .presets import preset as preset
from .presets import with_parameters as with_parameters

from . import sweep as sweep
from . import scenes as scenes
from . import fields as fields
