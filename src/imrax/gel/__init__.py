"""Constitutive models of the gel around the bubble."""

import warnings

from ._base import AbstractGel as AbstractGel
from ._base import AbstractKelvinVoigt as AbstractKelvinVoigt
from ._base import StressIntegral as StressIntegral
from ._maxwell_arm import NeoHookeanMaxwellArm as NeoHookeanMaxwellArm
from ._maxwell_arm import QuadraticMaxwellArm as QuadraticMaxwellArm
from ._newtonian import Newtonian as Newtonian
from ._oldroyd_b import OldroydB as OldroydB
from ._qlkv import NeoHookean as NeoHookean
from ._qlkv import QuadraticKelvinVoigt as QuadraticKelvinVoigt
from ._sls import QuadraticStandardLinearSolid as QuadraticStandardLinearSolid
from ._sls import StandardLinearSolid as StandardLinearSolid

#: Deprecated names: the spring-plus-Maxwell-arm gels were called "Zener", a name that
#: belongs to the IMR codes' standard linear solid ([`imrax.StandardLinearSolid`][]).
_RENAMED = {"QuadraticZener": "QuadraticMaxwellArm", "NeoHookeanZener": "NeoHookeanMaxwellArm"}


def __getattr__(name):
    if name in _RENAMED:
        new = _RENAMED[name]
        warnings.warn(
            f"imrax.{name} is deprecated: it is imrax's spring-plus-Maxwell-arm gel, now "
            f"imrax.{new} (the IMR codes' standard linear solid is imrax.StandardLinearSolid).",
            DeprecationWarning,
            stacklevel=2,
        )
        return globals()[new]
    raise AttributeError(f"module 'imrax.gel' has no attribute {name!r}")
