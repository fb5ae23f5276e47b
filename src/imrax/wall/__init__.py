"""Bubble-wall equations of motion."""

from ._base import AbstractWall as AbstractWall
from ._base import WallPressure as WallPressure
from ._keller_miksis import KellerMiksis as KellerMiksis
from ._rayleigh_plesset import RayleighPlesset as RayleighPlesset
