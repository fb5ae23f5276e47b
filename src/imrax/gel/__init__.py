"""Constitutive models of the gel around the bubble."""

from ._base import AbstractGel as AbstractGel
from ._base import AbstractKelvinVoigt as AbstractKelvinVoigt
from ._base import StressIntegral as StressIntegral
from ._newtonian import Newtonian as Newtonian
from ._qlkv import NeoHookean as NeoHookean
from ._qlkv import QuadraticKelvinVoigt as QuadraticKelvinVoigt
from ._zener import NeoHookeanZener as NeoHookeanZener
from ._zener import QuadraticZener as QuadraticZener
