r"""Parameter transforms: the fit works in unconstrained coordinates $z \in \mathbb{R}^p$.

A positive parameter such as $G$, $\mu$ or $R_0$ is fitted as $z = \ln x$, so that every
trial point of the optimiser is admissible and a step in $z$ is a relative change of $x$.
The strain-stiffening exponent $\alpha \ge 0$ is fitted through a log by default (it is
positive in every gel we fit); [`imrax.rheometry.SoftplusTransform`][] allows $\alpha = 0$
to be approached smoothly instead. The time offset (a nuisance parameter) is affine, scaled
by the interframe time, so that $\Delta z = 1$ is one frame.

The uncertainty of a fit is computed in $z$ and mapped back through the transform: a
95 % interval $[z - q\,s_z, z + q\,s_z]$ becomes $[x(z - q\,s_z), x(z + q\,s_z)]$
(asymmetric for a log parameter, and always inside the admissible set).
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .. import _components
from .._declared import EXPERIMENT, Parameter


class AbstractTransform(eqx.Module):
    """A smooth, strictly increasing map $x = f(z)$ from $\\mathbb{R}$ onto the admissible
    set of one parameter."""

    @abc.abstractmethod
    def forward(self, z: ArrayLike) -> jax.Array:
        """Physical value $x = f(z)$ of the unconstrained coordinate `z`."""

    @abc.abstractmethod
    def inverse(self, x: ArrayLike) -> jax.Array:
        """Unconstrained coordinate $z = f^{-1}(x)$ of the physical value `x`."""

    def derivative(self, z: Any) -> jax.Array:
        """$dx/dz$ at `z` (by forward-mode AD, so it never disagrees with `forward`)."""
        z = jnp.asarray(z, dtype=float)
        return jax.jvp(self.forward, (z,), (jnp.ones_like(z),))[1]

    def check(self, x: ArrayLike, name: str) -> None:
        """Host-side check that `x` is admissible (raises `ValueError` otherwise)."""
        if not np.all(np.isfinite(np.asarray(x, dtype=float))):
            raise ValueError(f"`{name}` must be finite, got {x!r}.")


class LogTransform(AbstractTransform):
    r"""$x = e^{z}$ for a strictly positive parameter ($G$, $\mu$, $R_0$, $\alpha$)."""

    def forward(self, z: ArrayLike) -> jax.Array:
        return jnp.exp(z)

    def inverse(self, x: ArrayLike) -> jax.Array:
        return jnp.log(x)

    def check(self, x: ArrayLike, name: str) -> None:
        super().check(x, name)
        if not np.all(np.asarray(x, dtype=float) > 0):
            raise ValueError(
                f"`{name}` = {x!r} must be positive: it is fitted through a log transform."
            )


class SoftplusTransform(AbstractTransform):
    r"""$x = s \ln(1 + e^{z})$ for a non-negative parameter that may approach 0 (e.g.
    $\alpha$ when the neo-Hookean limit is plausible). $s$ = `scale` sets where the map
    bends from exponential to linear.

    **Arguments:**

    - `scale`: $s > 0$, in the parameter's units (default 0.01, suited to $\alpha$).
    """

    scale: float = eqx.field(default=0.01, static=True)

    def forward(self, z: ArrayLike) -> jax.Array:
        return self.scale * jax.nn.softplus(z)

    def inverse(self, x: ArrayLike) -> jax.Array:
        u = jnp.asarray(x, dtype=float) / self.scale
        # log(expm1(u)), stable for large u.
        return jnp.where(u > 30, u + jnp.log1p(-jnp.exp(-u)), jnp.log(jnp.expm1(u)))

    def check(self, x: ArrayLike, name: str) -> None:
        super().check(x, name)
        if not np.all(np.asarray(x, dtype=float) > 0):
            raise ValueError(
                f"`{name}` = {x!r} must be > 0 to start a softplus-transformed fit (the "
                "optimiser can still approach 0); start from a small positive value."
            )


class AffineTransform(AbstractTransform):
    r"""$x = x_0 + s z$ for an unbounded parameter (the time offset).

    **Arguments:**

    - `shift`: $x_0$.
    - `scale`: $s > 0$ (for the time offset, the interframe time).
    """

    shift: jnp.ndarray = eqx.field(default=0.0, converter=jnp.asarray)
    scale: jnp.ndarray = eqx.field(default=1.0, converter=jnp.asarray)

    def forward(self, z: Any) -> Any:
        return self.shift + self.scale * z

    def inverse(self, x: Any) -> Any:
        return (x - self.shift) / self.scale


def _declared() -> dict[str, Parameter]:
    """Every declared parameter by flat name: the gels' of `imrax._components.GELS` (their
    `parameters`) and the experiment's (`imrax._declared.EXPERIMENT`)."""
    out: dict[str, Parameter] = {}
    for model in _components.GELS:
        for p in _components.gel_class(model).parameters:
            out.setdefault(p.name, p)
    out.update(EXPERIMENT)
    return out


#: The declared parameters by flat name (read-only; a gel declares its own in its file).
PARAMETERS: Mapping[str, Parameter] = MappingProxyType(_declared())

#: Short labels for the flat parameter names (tables, JSON, CLI), from the declarations.
LABELS: Mapping[str, str] = MappingProxyType({n: p.label for n, p in PARAMETERS.items()})

#: Aliases accepted wherever a parameter is named, from the declarations.
ALIASES: Mapping[str, str] = MappingProxyType(
    {a: n for n, p in PARAMETERS.items() for a in p.aliases}
)

#: SI units of the flat parameter names, from the declarations.
UNITS: Mapping[str, str] = MappingProxyType({n: p.unit for n, p in PARAMETERS.items()})


def declared(name: str, gel: object = None) -> Parameter | None:
    """The declaration of parameter `name` (flat name or alias): the gel's own where `gel`
    (a gel or its class) declares it, else the registry's; `None` when none declares it."""
    name = canonical_name(name)
    for p in getattr(gel, "parameters", ()):
        if p.name == name:
            return p
    return PARAMETERS.get(name)


def canonical_name(name: str) -> str:
    """The flat parameter name for `name` or its alias (`"G"` -> `"shear_modulus"`)."""
    return ALIASES.get(name, name)


class ParameterSpace(eqx.Module):
    """The fitted parameters, in order, and their transforms.

    **Arguments:**

    - `names`: flat parameter names (see [`imrax.parameter_names`][]) plus `"t_offset"`.
    - `transforms`: one [`imrax.rheometry.AbstractTransform`][] per name.
    """

    names: tuple[str, ...] = eqx.field(static=True)
    transforms: tuple[AbstractTransform, ...]

    def __check_init__(self):
        if len(self.names) != len(self.transforms):
            raise ValueError(
                f"`names` and `transforms` must have the same length, got {len(self.names)} "
                f"and {len(self.transforms)}."
            )
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"`names` must be distinct, got {self.names}.")

    @property
    def size(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        name = canonical_name(name)
        if name not in self.names:
            raise ValueError(f"{name!r} is not a fitted parameter; fitted: {self.names}.")
        return self.names.index(name)

    def to_physical(self, z: Any) -> dict:
        """`{name: x}` for an unconstrained vector `z` of shape `(..., p)`."""
        return {
            n: tr.forward(z[..., i]) for i, (n, tr) in enumerate(zip(self.names, self.transforms))
        }

    def to_unconstrained(self, values: dict) -> jax.Array:
        """The vector `z` for a dict of physical values (aliases accepted; every fitted
        name must be present). Broadcasts over batched values."""
        values = {canonical_name(k): v for k, v in values.items()}
        missing = [n for n in self.names if n not in values]
        if missing:
            raise ValueError(
                f"missing value(s) for {missing}; the fitted parameters are {self.names}."
            )
        extra = [k for k in values if k not in self.names]
        if extra:
            raise ValueError(
                f"{extra} are not fitted parameters; the fitted parameters are {self.names}."
            )
        for n, tr in zip(self.names, self.transforms):
            tr.check(values[n], n)
        cols = [
            jnp.asarray(tr.inverse(jnp.asarray(values[n], dtype=float)))
            for n, tr in zip(self.names, self.transforms)
        ]
        cols = jnp.broadcast_arrays(*cols)
        return jnp.stack(cols, axis=-1)

    def derivative(self, z: Any) -> jax.Array:
        """$dx_i/dz_i$ for each parameter, shape like `z`."""
        return jnp.stack(
            [tr.derivative(z[..., i]) for i, tr in enumerate(self.transforms)], axis=-1
        )
