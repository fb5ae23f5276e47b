r"""What a fit needs to know of each parameter, declared once.

Every fitted parameter is a [`imrax.Parameter`][]: its flat name, label, unit, aliases,
default transform, start value, default prior and the axis of the laser fits' coarse grid. A
gel declares its own (`AbstractGel.parameters`, in the gel's file); the parameters of the
experiment (the nucleus or equilibrium radius $R_0$, the time offset, the laser bubble's
maximum radius, the pulse amplitude, the ambient pressure) are declared here. The fits, the
intervals, the tables, the grid start, the CLI and the default priors all read these.

Plain data (no jax), immutable.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import NamedTuple

__all__ = ["EXPERIMENT", "Parameter"]


class Parameter(NamedTuple):
    r"""The facts a fit needs of one fitted parameter.

    **Fields:**

    - `name`: the flat parameter name (the gel's field, or a name of
        [`imrax.parameter_names`][]), e.g. `"shear_modulus"`.
    - `label`: the short label of tables, JSON and the CLI (`"G"`).
    - `unit`: its SI unit (`"Pa"`; `"-"` for a dimensionless one).
    - `aliases`: other names accepted wherever a parameter is named (`("G",)`).
    - `transform`: the default transform of a fit: `"log"` (positive, fitted as
        $\ln x$) or `"affine"` (fitted on a linear scale).
    - `start`: a generic start of a fit [SI] (NaN where the fit sets it from the data).
    - `prior`: the default prior of a posterior as data: `("LogUniform", lo, hi)` or
        `("Uniform", lo, hi)` in SI units, or `None` for none
        (`imrax.rheometry.posterior` builds the prior).
    - `grid`: the values of the laser fits' coarse grid start [SI] (empty: not gridded).
    - `linear_scale`: the unit step of a laser fit that puts the parameter on a linear
        scale (so that its interval may reach 0), or `None` (a log scale).
    - `laser_start`: the start of a laser fit given no grid, where it differs from
        `start` (`None`: `start`).
    """

    name: str
    label: str
    unit: str
    aliases: tuple[str, ...] = ()
    transform: str = "log"
    start: float = math.nan
    prior: tuple[str, float, float] | None = None
    grid: tuple[float, ...] = ()
    linear_scale: float | None = None
    laser_start: float | None = None


#: The gels' shared parameters (each gel lists those it has).
SHEAR_MODULUS = Parameter(
    "shear_modulus",
    "G",
    "Pa",
    aliases=("G",),
    start=2e3,
    # soft solids, from a very soft hydrogel (~1 Pa) to a stiff elastomer (~1 MPa)
    prior=("LogUniform", 1.0, 1e6),
    grid=(300.0, 1e3, 3e3, 10e3, 30e3),
    linear_scale=1e3,
)
STIFFENING = Parameter(
    "stiffening",
    "alpha",
    "-",
    aliases=("alpha",),
    start=0.02,
    # Table I has 0.015-0.028 and published gel fits 0.01-0.5; alpha = 0 (neo-Hookean) is
    # a physical value, hence uniform from 0
    prior=("Uniform", 0.0, 1.0),
    grid=(0.01, 0.1, 1.0),
    linear_scale=0.1,
    laser_start=0.1,
)
VISCOSITY = Parameter(
    "viscosity",
    "mu",
    "Pa s",
    aliases=("mu",),
    start=0.1,
    # from below water (0.9 mPa s) to a very viscous gel
    prior=("LogUniform", 1e-4, 10.0),
    grid=(0.01, 0.03, 0.1, 0.3),
)
RELAXATION_TIME = Parameter(
    "relaxation_time",
    "lambda",
    "s",
    aliases=("lambda",),
    start=1e-6,
    # a Maxwell arm relaxing within a nanosecond (Kelvin-Voigt-like) to a millisecond
    # (longer than any record: the spring alone)
    prior=("LogUniform", 1e-9, 1e-3),
    grid=(1e-7, 1e-6, 1e-5),
)

#: The parameters of the experiment, by flat name (not the gel's).
EXPERIMENT: Mapping[str, Parameter] = MappingProxyType(
    {
        p.name: p
        for p in (
            # a cavitation nucleus: a few nm (the smallest stable gas pocket) to a few um; for
            # a laser bubble the equilibrium radius (its prior: `imrax.rheometry.posterior`)
            Parameter("R0", "R0", "m", start=0.5e-6, prior=("LogUniform", 2e-9, 5e-6)),
            # the time offset: +-1 ms, far longer than any record's first cycle (tens of us)
            Parameter(
                "t_offset",
                "t_offset",
                "s",
                aliases=("t0",),
                transform="affine",
                prior=("Uniform", -1e-3, 1e-3),
            ),  # fmt: skip
            # laser-nucleated bubble: R_max between 1 um and 1 cm
            Parameter("start_radius", "R_max", "m", prior=("LogUniform", 1e-6, 1e-2)),
            Parameter("amplitude", "p_A", "Pa", transform="affine"),
            Parameter("ambient_pressure", "p_inf", "Pa"),
        )
    }
)
