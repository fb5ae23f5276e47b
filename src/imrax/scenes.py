r"""Scenes: ready-made bubbles for the two experiments imrax models.

- The histotripsy scene (a bubble at equilibrium driven by one negative pressure cycle) is
  [`imrax.preset`][] with the Table I names.
- The laser-induced cavitation (LIC) scene of `model.md` section 9 is
  [`imrax.scenes.laser_bubble`][]: a laser-nucleated bubble at rest at its maximum radius
  $R_\max$, in a gel whose stress-free radius is the equilibrium radius $R_{eq}$ the bubble
  settles to, holding the gas of a bubble at equilibrium at $R_{eq}$ expanded
  isothermally, with no far-field pulse. Named versions: [`imrax.scenes.preset`][]
  (`"laser-pa"`, ...), also reachable as `imrax.preset("laser-pa")`.

```python
import jax; jax.config.update("jax_enable_x64", True)
import imrax
bubble = imrax.scenes.laser_bubble(385e-6, 40e-6, imrax.NeoHookean(3e3, 0.2), vapor=True)
trajectory = imrax.simulate(bubble, 300e-6)
```

**Vapour.** With `vapor=True` the bubble holds, besides the gas, water vapour at its
saturation pressure at the wall temperature, $p_v = p_v(T_\infty)$ with
$p_v(T) = 1.17\times10^{11}\,e^{-5200/T}$ Pa (`model.md` section 1; 3.11 kPa at 25 C).
The wall stays at $T_\infty$ (the cold-wall condition of the energy equation), and
evaporation and condensation are taken as fast, so the vapour partial pressure is the
constant $p_v$ at all times: $p_b = p_g + p_v$, where only the gas part $p_g$ is compressed
(it follows the chosen gas model: polytropic, isothermal or the energy equation, which sees
$p_g$). This is [`imrax.scenes.WithVapor`][]. The initial state is that of `model.md`
section 9: $p_b(0) = (P_0 + 2S/R_{eq})(R_{eq}/R_\max)^3 + p_v$. No mass of vapour is
tracked (no diffusion-limited condensation as in the full IMR mass-transfer model);
`vapor="frozen"` is the opposite limit, vapour that cannot condense at all during the
collapse and is compressed with the gas. Real bubbles lie between the two. A consequence of the section 9 initial state: with vapour on, the
gas amount is that of an equilibrium bubble *without* vapour, so the bubble's final rest
radius is a little above $R_{eq}$ (about $p_v/(3P_0) \approx 1\%$ for a large $R_{eq}$).
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from ._bubble import Bubble
from ._checks import _concrete, check_nonnegative, check_positive
from ._components import gas_of, gel_of, wall_of
from ._initial import FreeOscillation
from ._medium import RAYLEIGH_CONSTANT as RAYLEIGH_CONSTANT
from ._medium import Medium
from ._medium import rayleigh_collapse_time as rayleigh_collapse_time
from ._parameters import with_parameters
from ._table1 import LASER_PRESETS as LASER_PRESETS
from .forcing import NoForcing
from .gas import VaporDiffusion
from .gas import WithVapor as WithVapor
from .gas import saturation_vapor_pressure as saturation_vapor_pressure
from .gel import AbstractGel

__all__ = [
    "LASER_PRESETS",
    "WithVapor",
    "laser_bubble",
    "preset",
    "rayleigh_collapse_time",
    "saturation_vapor_pressure",
]


def laser_bubble(
    R_max: float,
    R_eq: float,
    gel: AbstractGel,
    *,
    vapor: bool | float | str = False,
    medium: Medium = Medium(),
    gas: Any = "energy",
    n_points: int = 25,
    wall: Any = "km",
) -> Bubble:
    r"""The laser-induced cavitation scene (`model.md` section 9).

    At $t = 0$ the bubble is at rest at $R = R_\max$; the gel's stress-free radius is
    $R_0 = R_{eq}$ (so it starts stretched by $R_\max/R_{eq}$); the gas is that of a bubble
    at equilibrium at $R_{eq}$, expanded isothermally,
    $p_b(0) = (P_0 + 2S/R_{eq})(R_{eq}/R_\max)^3$ (+ $p_v$ with vapour); there is no
    far-field pulse ([`imrax.NoForcing`][]).

    In the fit, the parameters are the gel's, `R0` ($R_{eq}$) and `start_radius`
    ($R_\max$), all flat names of [`imrax.with_parameters`][].

    **Arguments:**

    - `R_max`: the radius at $t = 0$ [m] (> `R_eq`).
    - `R_eq`: the equilibrium (stress-free) radius [m].
    - `gel`: an `imrax.gel` model, e.g. `imrax.NeoHookean(3e3, 0.2)`.
    - `vapor`: `False` (default; impervious, gas only), `True` for the saturation pressure
      at the medium temperature, $p_v(T_\infty)$ of
      [`imrax.scenes.saturation_vapor_pressure`][], held constant ([`imrax.scenes.WithVapor`][]:
      evaporation and condensation infinitely fast), or a vapour pressure in Pa; or
      `"frozen"`: the opposite limit, the vapour at $R_\max$ ($p_v(T_\infty)$) cannot
      condense and is compressed with the gas, as part of it (same gas model); or
      `"diffusion"`: vapour that evaporates and condenses at the rate diffusion through the
      air allows ([`imrax.gas.VaporDiffusion`][] with `n_points`, replacing `gas`; saturated
      at $p_v(T_\infty)$ at $t = 0$), the IMR codes' bubble contents
      (`docs/mass_transfer.md`).
    - `medium`: [`imrax.Medium`][] (default: water-like, as `model.md` section 1).
    - `gas`: `"energy"` (default; `n_points` grid points), `"polytropic"` (adiabatic,
      $k = 1.4$), `"isothermal"`, or an `imrax.gas` model.
    - `n_points`: grid points of the energy equation.
    - `wall`: `"km"` (Keller-Miksis, default), `"km-imr"`, `"rp"`, `"km-enthalpy"`,
      `"gilmore"`, `"gilmore-imr"` (`imrax._components.WALLS`), or an `imrax.wall` model.
      With no pulse the two Keller-Miksis conventions coincide.

    **Returns:** an [`imrax.Bubble`][].

    !!! note

        With the adiabatic polytropic gas the isothermally expanded gas does not come to
        rest at $R_{eq}$ (compressing it adiabatically from $R_\max$ heats it for good), so
        its late-time radius is $R_{eq}(R_\max/R_{eq})^{1 - 1/k}$-ish, far above $R_{eq}$.
        Use the energy equation (or the isothermal gas) when the record's tail, and
        hence $R_{eq}$, matters.
    """
    check_positive(R_max, "R_max", " m")
    check_positive(R_eq, "R_eq", " m")
    R_max_c, R_eq_c = _concrete(R_max), _concrete(R_eq)
    if R_max_c is not None and R_eq_c is not None and not np.all(R_max_c > R_eq_c):
        raise ValueError(
            f"`R_max` ({R_max_c} m) must exceed `R_eq` ({R_eq_c} m): the laser scene "
            "starts from the maximum radius of a bubble that settles to R_eq."
        )
    if not isinstance(gel, AbstractGel):
        raise ValueError(
            f"`gel` must be an imrax.gel model (e.g. imrax.NeoHookean(G, mu)), got {gel!r}."
        )
    if not isinstance(medium, Medium):
        raise ValueError(f"`medium` must be an imrax.Medium, got {medium!r}.")
    the_gas = gas_of(gas, n_points)
    if isinstance(the_gas, WithVapor):
        raise ValueError("pass the bare gas model and `vapor=` instead of a WithVapor gas.")
    if isinstance(vapor, str) and vapor == "diffusion":
        if gas not in ("energy", None) and not isinstance(gas, VaporDiffusion):
            raise ValueError(
                f"`vapor='diffusion'` brings its own gas model (imrax.gas.VaporDiffusion); "
                f"leave `gas` at 'energy' or pass a VaporDiffusion, got gas={gas!r}."
            )
        the_gas = gas if isinstance(gas, VaporDiffusion) else VaporDiffusion(n_points=n_points)
        initial = FreeOscillation(R_max, vapor_pressure=the_gas.vapor_pressure_at_wall(medium))
    else:
        the_gas, initial = _vapor_limits(the_gas, vapor, R_max, medium)
    return Bubble(
        R0=R_eq,
        medium=medium,
        gel=gel,
        gas=the_gas,
        forcing=NoForcing(),
        wall=wall_of(wall),
        initial=initial,
    )


def _vapor_limits(the_gas, vapor, R_max, medium):
    """The gas and initial state of the laser scene without vapour diffusion: no vapour,
    a constant vapour pressure (instant condensation) or frozen vapour."""
    if isinstance(the_gas, VaporDiffusion):
        raise ValueError(
            "a VaporDiffusion gas carries its own vapour: pass `vapor='diffusion'` with it "
            f"(got vapor={vapor!r})."
        )
    frozen = isinstance(vapor, str)
    if frozen and vapor != "frozen":
        raise ValueError(
            f"`vapor` must be a bool, a pressure [Pa], 'frozen' or 'diffusion', got {vapor!r}."
        )
    if vapor is True or frozen:
        pv = saturation_vapor_pressure(medium.temperature)
    elif vapor is False or vapor is None:
        pv = None
    else:
        check_nonnegative(vapor, "vapor", " Pa")
        pv = jnp.asarray(vapor, dtype=float)
    if pv is None:
        return the_gas, FreeOscillation(R_max)
    return (the_gas if frozen else WithVapor(the_gas, pv)), FreeOscillation(
        R_max, vapor_pressure=pv
    )


def preset(
    name: str,
    *,
    gas: str = "energy",
    n_points: int = 25,
    wall: str = "km",
    vapor: bool | float | str = False,
    **overrides: Any,
) -> Bubble:
    """A named laser scene, e.g. `"laser-pa"` (also `imrax.preset("laser-pa")`).

    **Arguments:**

    - `name`: one of `imrax.scenes.LASER_PRESETS`.
    - `gas`, `n_points`, `wall`, `vapor`: as for [`imrax.scenes.laser_bubble`][].
    - `**overrides`: flat parameter names (see [`imrax.parameter_names`][]; `R0` is
      $R_{eq}$, `start_radius` is $R_\\max$) and values in SI units.

    **Returns:** an [`imrax.Bubble`][].
    """
    if name not in LASER_PRESETS:
        raise ValueError(f"unknown laser scene {name!r}; valid names: {', '.join(LASER_PRESETS)}.")
    model, G, a, mu, R_max, R_eq = LASER_PRESETS[name]
    gel = gel_of(model, shear_modulus=G, stiffening=a, viscosity=mu)
    bubble = laser_bubble(R_max, R_eq, gel, vapor=vapor, gas=gas, n_points=n_points, wall=wall)
    return with_parameters(bubble, **overrides) if overrides else bubble
