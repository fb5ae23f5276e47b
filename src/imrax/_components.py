"""The one name-to-component table: the names the CLI, presets, scenes and fits accept for a
gas, a wall and a gel model, and the component each name builds.

```python
imrax.preset("agarose-0.3-qlkv", gas="reduced")   # a Table I case, reduced gas
imrax.preset("laser-pa", gas="reduced")           # a laser scene, same names
```


The names are plain data (the CLI builds its parser from them without importing jax); the
components are imported when one is built.
"""

from __future__ import annotations

import importlib

__all__ = ["DEPRECATED_GELS", "GASES", "GELS", "WALLS", "gas_of", "gel_class", "gel_of", "wall_of"]

#: Gas model names: `"energy"` (the energy equation, `n_points` grid points), `"reduced"`
#: ([`imrax.ReducedHeatTransfer`][]), `"polytropic"` (adiabatic, k = 1.4), `"isothermal"`.
GASES = ("energy", "reduced", "polytropic", "isothermal")

#: Wall equation names: `"km"` (Keller-Miksis, the paper's advanced-time far field),
#: `"km-imr"` (Keller-Miksis, the IMR codes' convention), `"rp"` (Rayleigh-Plesset),
#: `"km-enthalpy"` / `"km-enthalpy-imr"` (Keller-Miksis in a Tait liquid's enthalpy,
#: [`imrax.wall.KellerMiksisEnthalpy`][], advanced time / IMRv2's far field), `"gilmore"` /
#: `"gilmore-imr"` (Gilmore 1952 with a Tait liquid, [`imrax.wall.Gilmore`][] / IMRv2's
#: form). `"km-advanced"` is accepted as an alias of `"km"`.
WALLS = ("km", "km-imr", "rp", "km-enthalpy", "km-enthalpy-imr", "gilmore", "gilmore-imr")

#: Gel model names and their classes in `imrax.gel`. Each class declares its fitted
#: parameters (`fitted`). `"sls"` / `"quadratic-sls"` and `"oldroyd-b"` are the IMR codes'
#: standard linear solid and Oldroyd-B (UCM at solvent fraction 0); `"maxwell-arm"` /
#: `"nh-maxwell-arm"` imrax's spring beside a Maxwell arm, of which `"zener"` / `"nh-zener"`
#: are deprecated aliases (`DEPRECATED_GELS`).
GELS = {
    "qlkv": "QuadraticKelvinVoigt",
    "nh": "NeoHookean",
    "sls": "StandardLinearSolid",
    "quadratic-sls": "QuadraticStandardLinearSolid",
    "oldroyd-b": "OldroydB",
    "maxwell-arm": "QuadraticMaxwellArm",
    "nh-maxwell-arm": "NeoHookeanMaxwellArm",
    "zener": "QuadraticMaxwellArm",
    "nh-zener": "NeoHookeanMaxwellArm",
    "newtonian": "Newtonian",
}

#: Deprecated gel names and the names that replace them (`gel_of` warns).
DEPRECATED_GELS = {"zener": "maxwell-arm", "nh-zener": "nh-maxwell-arm"}


def gas_of(gas, n_points: int = 25):
    """The gas model named `gas` (one of `GASES`), or `gas` itself if it is a gas model."""
    from .gas import AbstractGas, EnergyEquation, Isothermal, Polytropic, ReducedHeatTransfer

    if isinstance(gas, AbstractGas):
        return gas
    if gas == "energy":
        return EnergyEquation(n_points=n_points)
    if gas == "reduced":
        return ReducedHeatTransfer()
    if gas == "polytropic":
        return Polytropic()
    if gas == "isothermal":
        return Isothermal()
    raise ValueError(
        f"`gas` must be one of {', '.join(map(repr, GASES))} or an imrax.gas model, got {gas!r}."
    )


def wall_of(wall):
    """The wall equation named `wall` (one of `WALLS`), or `wall` itself if it is one."""
    from .wall import AbstractWall, Gilmore, KellerMiksis, KellerMiksisEnthalpy, RayleighPlesset

    if isinstance(wall, AbstractWall):
        return wall
    if wall in ("km", "km-advanced"):
        return KellerMiksis()
    if wall == "km-imr":
        return KellerMiksis(convention="imr")
    if wall == "rp":
        return RayleighPlesset()
    if wall == "km-enthalpy":
        return KellerMiksisEnthalpy()
    if wall == "km-enthalpy-imr":
        return KellerMiksisEnthalpy(convention="imr")
    if wall == "gilmore":
        return Gilmore()
    if wall == "gilmore-imr":
        return Gilmore(convention="imr")
    raise ValueError(
        f"`wall` must be one of {', '.join(map(repr, WALLS))} or an imrax.wall model, got {wall!r}."
    )


def gel_class(model) -> type:
    """The gel class named `model` (one of `GELS`)."""
    try:
        name = GELS[model]
    except (KeyError, TypeError):
        raise ValueError(
            f"`model` must be one of {', '.join(map(repr, GELS))}, got {model!r}."
        ) from None
    return getattr(importlib.import_module(".gel", __package__), name)


def gel_of(model, **values):
    """The gel named `model` (one of `GELS`) with the given values of its parameters (flat
    names, SI units); a parameter not given takes its declared start
    (`AbstractGel.parameters`), and a value the gel has no parameter for is ignored (a
    Newtonian gel takes only the viscosity of `shear_modulus=, stiffening=, viscosity=`)."""
    if model in DEPRECATED_GELS:  # warned where a gel is built, not where names are listed
        import warnings

        warnings.warn(
            f"gel model {model!r} is deprecated: it is imrax's spring-plus-Maxwell-arm gel, "
            f"now {DEPRECATED_GELS[model]!r} (the IMR codes' standard linear solid is 'sls').",
            DeprecationWarning,
            stacklevel=2,
        )
    cls = gel_class(model)
    start = dict(cls.initial)
    return cls(**{k: values.get(k, start[k]) for k in cls.fitted})
