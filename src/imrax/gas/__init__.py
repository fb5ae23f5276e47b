"""Gas models for the bubble contents."""

from ._base import AbstractGas as AbstractGas
from ._energy import EnergyEquation as EnergyEquation
from ._polytropic import Isothermal as Isothermal
from ._polytropic import Polytropic as Polytropic
