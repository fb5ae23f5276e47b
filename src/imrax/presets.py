"""Named scenes: the four Table I cases of Mancia et al. (2021), and flat parameter names.

Every physical parameter of a [`imrax.Bubble`][] has a flat name (`shear_modulus`, `amplitude`,
`R0`, ...) so that the CLI and scripts can override it in one line:

```python
bubble = imrax.preset("agarose-0.3-qlkv", shear_modulus=500.0, amplitude=-30e6)
```
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp

from ._bubble import Bubble
from ._medium import Medium
from .forcing import HistotripsyPulse
from .gas import EnergyEquation, Isothermal, Polytropic, ReducedHeatTransfer
from .gel import NeoHookean, Newtonian, QuadraticKelvinVoigt
from .wall import KellerMiksis, RayleighPlesset

from ._table1 import PRESETS as PRESETS  # noqa: E402
from ._table1 import TABLE_I as TABLE_I  # noqa: E402


def _gas(name: str, n_points: int):
    if name == "energy":
        return EnergyEquation(n_points=n_points)
    if name == "polytropic":
        return Polytropic()
    if name == "isothermal":
        return Isothermal()
    if name == "reduced":
        return ReducedHeatTransfer()
    raise ValueError(
        f"`gas` must be 'energy', 'polytropic', 'isothermal' or 'reduced', got {name!r}.")


def _wall(name: str):
    if name in ("km", "km-advanced"):
        return KellerMiksis()
    if name == "km-imr":
        return KellerMiksis(convention="imr")
    if name == "rp":
        return RayleighPlesset()
    raise ValueError(f"`wall` must be 'km', 'km-imr' or 'rp', got {name!r}.")


def preset(name: str, *, gas: str = "energy", n_points: int = 25, wall: str = "km",
           **overrides) -> Bubble:
    """The bubble of a Table I case, e.g. `"agarose-0.3-qlkv"` or `"agarose-1.0-nh"`.

    **Arguments:**

    - `name`: one of `imrax.presets.PRESETS`, or a laser scene of
      `imrax.scenes.LASER_PRESETS` (e.g. `"laser-pa"`, see [`imrax.scenes.preset`][]).
    - `gas`: `"energy"` (default), `"polytropic"`, `"isothermal"` or `"reduced"`
      ([`imrax.ReducedHeatTransfer`][]).
    - `n_points`: grid points of the energy equation.
    - `wall`: `"km"` (Keller-Miksis, advanced time; default), `"km-imr"` or `"rp"`.
    - `**overrides`: flat parameter names (see `parameter_names`) and values in SI units.

    **Returns:** an [`imrax.Bubble`][] with the paper's pulse and medium defaults.
    """
    if isinstance(name, str) and name.startswith("laser"):  # the laser-induced cavitation scenes (imrax.scenes)
        from . import scenes

        return scenes.preset(name, gas=gas, n_points=n_points, wall=wall, **overrides)
    key = None
    for (g, m) in TABLE_I:
        if name == f"{g}-{m}":
            key = (g, m)
    if key is None:
        raise ValueError(f"unknown preset {name!r}; valid presets: {', '.join(PRESETS)} "
                         "(laser scenes: see imrax.scenes.LASER_PRESETS).")
    G, a, mu, R0 = TABLE_I[key]
    gel = QuadraticKelvinVoigt(G, a, mu) if key[1] == "qlkv" else NeoHookean(G, mu)
    bubble = Bubble(R0=R0, medium=Medium(), gel=gel, gas=_gas(gas, n_points),
                    forcing=HistotripsyPulse(), wall=_wall(wall))
    return with_parameters(bubble, **overrides) if overrides else bubble


_COMPONENTS = ("medium", "gel", "gas", "forcing", "wall", "initial")


def parameter_names(bubble: Bubble) -> dict:
    """Map each flat parameter name of `bubble` to `(component, field)`; `R0` maps to
    `(None, "R0")`. Only array-valued (differentiable) fields are listed."""
    names = {"R0": (None, "R0")}
    for comp in _COMPONENTS:
        obj = getattr(bubble, comp)
        for f in dataclasses.fields(obj):
            if f.metadata.get("static", False):
                continue
            val = getattr(obj, f.name)
            if val is None or isinstance(val, eqx.Module):
                continue
            if f.name in names:  # keep the first; the later one is reachable as comp.field
                names[f"{comp}.{f.name}"] = (comp, f.name)
            else:
                names[f.name] = (comp, f.name)
    return names


def with_parameters(bubble: Bubble, **values) -> Bubble:
    """A copy of `bubble` with flat-named parameters replaced (SI units).

    Unknown names raise `ValueError` listing the valid ones. Values pass the same checks as
    the constructors (a negative modulus is rejected).

    `vapor_pressure` (the initial state's vapour pressure of a laser scene,
    [`imrax.scenes.laser_bubble`][]) also sets the condensing vapour's partial pressure
    (`vapor_partial_pressure` of [`imrax.scenes.WithVapor`][]) when the gas has one: one
    physical vapour pressure, so that it can be fitted as one parameter.
    """
    if ("vapor_pressure" in values and "vapor_partial_pressure" not in values
            and hasattr(bubble.gas, "vapor_partial_pressure")):
        values = {**values, "vapor_partial_pressure": values["vapor_pressure"]}
    names = parameter_names(bubble)
    unknown = [k for k in values if k not in names]
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {', '.join(unknown)}; valid names: {', '.join(sorted(names))}."
        )
    for key, val in values.items():
        comp, field = names[key]
        if comp is None:
            bubble = Bubble(R0=val, medium=bubble.medium, gel=bubble.gel, gas=bubble.gas,
                            forcing=bubble.forcing, wall=bubble.wall, initial=bubble.initial)
        else:
            obj = getattr(bubble, comp)
            kwargs = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)
                      if f.init}
            kwargs[field] = val
            new = type(obj)(**kwargs)  # re-runs validation
            bubble = eqx.tree_at(lambda b, c=comp: getattr(b, c), bubble, new)
    return bubble



