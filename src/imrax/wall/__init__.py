"""Bubble-wall equations of motion."""

from ._base import AbstractWall as AbstractWall
from ._base import WallPressure as WallPressure
from ._gilmore import Gilmore as Gilmore
from ._keller_miksis import KellerMiksis as KellerMiksis
from ._keller_miksis_enthalpy import KellerMiksisEnthalpy as KellerMiksisEnthalpy
from ._rayleigh_plesset import RayleighPlesset as RayleighPlesset
from ._tait import AbstractTaitWall as AbstractTaitWall
