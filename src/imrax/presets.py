"""Named scenes: the four Table I cases of Mancia et al. (2021), and the laser scenes.

Every physical parameter of a [`imrax.Bubble`][] has a flat name (`shear_modulus`, `amplitude`,
`R0`, ...; [`imrax.parameter_names`][]) so that the CLI and scripts can override it in one line:

```python
bubble = imrax.preset("agarose-0.3-qlkv", shear_modulus=500.0, amplitude=-30e6)
```
"""

from __future__ import annotations

from typing import Any

from . import scenes
from ._bubble import Bubble
from ._components import gas_of, gel_of, wall_of
from ._medium import Medium
from ._parameters import parameter_names as parameter_names
from ._parameters import with_parameters as with_parameters
from ._table1 import PRESETS as PRESETS
from ._table1 import TABLE_I as TABLE_I
from .forcing import HistotripsyPulse


def preset(
    name: str, *, gas: str = "energy", n_points: int = 25, wall: str = "km", **overrides: Any
) -> Bubble:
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
    if isinstance(name, str) and name.startswith("laser"):  # the laser-induced cavitation scenes
        return scenes.preset(name, gas=gas, n_points=n_points, wall=wall, **overrides)
    key = None
    for g, m in TABLE_I:
        if name == f"{g}-{m}":
            key = (g, m)
    if key is None:
        raise ValueError(
            f"unknown preset {name!r}; valid presets: {', '.join(PRESETS)} "
            "(laser scenes: see imrax.scenes.LASER_PRESETS)."
        )
    G, a, mu, R0 = TABLE_I[key]
    bubble = Bubble(
        R0=R0,
        medium=Medium(),
        gel=gel_of(key[1], shear_modulus=G, stiffening=a, viscosity=mu),
        gas=gas_of(gas, n_points),
        forcing=HistotripsyPulse(),
        wall=wall_of(wall),
    )
    return with_parameters(bubble, **overrides) if overrides else bubble
