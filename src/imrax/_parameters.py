"""Flat parameter names: every differentiable parameter of a [`imrax.Bubble`][] by one name.

Every physical parameter of a bubble has a flat name (`shear_modulus`, `amplitude`, `R0`, ...)
so that the CLI, sweeps and fits can read and replace it in one line:

```python
bubble = imrax.with_parameters(imrax.preset("agarose-0.3-qlkv"), shear_modulus=500.0)
```
"""

from __future__ import annotations

import dataclasses

import equinox as eqx

from ._bubble import Bubble

__all__ = ["parameter_names", "with_parameters"]

_COMPONENTS = ("medium", "gel", "gas", "forcing", "wall", "initial")


def parameter_names(bubble: Bubble) -> dict:
    """Map each flat parameter name of `bubble` to `(component, field)`; `R0` maps to
    `(None, "R0")`. Only array-valued (differentiable) fields are listed."""
    names: dict[str, tuple[str | None, str]] = {"R0": (None, "R0")}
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
    (`vapor_partial_pressure` of [`imrax.gas.WithVapor`][]) when the gas has one: one
    physical vapour pressure, so that it can be fitted as one parameter.
    """
    if (
        "vapor_pressure" in values
        and "vapor_partial_pressure" not in values
        and hasattr(bubble.gas, "vapor_partial_pressure")
    ):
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
            bubble = Bubble(
                R0=val,
                medium=bubble.medium,
                gel=bubble.gel,
                gas=bubble.gas,
                forcing=bubble.forcing,
                wall=bubble.wall,
                initial=bubble.initial,
            )
        else:
            obj = getattr(bubble, comp)
            kwargs = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.init}
            kwargs[field] = val
            new = type(obj)(**kwargs)  # re-runs validation
            bubble = eqx.tree_at(lambda b, c=comp: getattr(b, c), bubble, new)
    return bubble
