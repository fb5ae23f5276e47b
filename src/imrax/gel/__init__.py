"""Constitutive models of the gel around the bubble."""

from ._base import AbstractGel as AbstractGel
from ._newtonian import Newtonian as Newtonian
from ._qlkv import NeoHookean as NeoHookean
from ._qlkv import QuadraticKelvinVoigt as QuadraticKelvinVoigt
