"""Gas models for the bubble contents."""

from ._base import AbstractGas as AbstractGas
from ._energy import EnergyEquation as EnergyEquation
from ._liquid_heat import LiquidHeat as LiquidHeat
from ._mass_transfer import VaporDiffusion as VaporDiffusion
from ._polytropic import Isothermal as Isothermal
from ._polytropic import Polytropic as Polytropic
from ._reduced import ReducedHeatTransfer as ReducedHeatTransfer
from ._reduced import transfer_coefficient as transfer_coefficient
from ._vapor import WithVapor as WithVapor
from ._vapor import saturation_vapor_pressure as saturation_vapor_pressure
