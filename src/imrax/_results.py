"""Typed outcomes of a simulation.

A failed integration is never returned as a silent NaN trace: [`imrax.simulate`][] reports
one of these codes in `Trajectory.result`, and the samples after the failure are NaN.
"""

import equinox as eqx
import jax.numpy as jnp


class RESULTS(eqx.Enumeration):
    """Outcome of [`imrax.simulate`][]. `RESULTS[code]` gives the message."""

    successful = ""
    max_steps_reached = (
        "The solver reached `max_steps` before `t_end` (each violent collapse costs hundreds of "
        "steps; a long run with many rebounds can need more than the default). Increase "
        "`max_steps`, shorten `t_end`, or loosen `rtol`/`atol`."
    )
    step_size_collapse = (
        "The step size collapsed: the implicit solver did not converge even at tiny steps, or "
        "the step fell below the float64 spacing of time at `t_end` (a collapse faster than "
        "time can be resolved: typically an ideal gas with no hard core crushed at many times "
        "the sound speed). The trajectory up to `t_final` is valid. Stop before that collapse "
        "(shorter `t_end`), or soften it: the energy-equation gas, a more viscous or stiffer "
        "gel, a weaker pulse."
    )
    supersonic_wall = (
        "The wall reached the sound speed (Keller-Miksis: the denominator (1 - Rdot/c) R "
        "+ 4 mu/(rho c) fell below 1e-3 R; Rayleigh-Plesset: |Rdot| passed max_mach times "
        "the sound speed): the (weakly) compressible model is no longer valid for this scene. "
        "Use a weaker pulse, Keller-Miksis instead of Rayleigh-Plesset, or a fully "
        "compressible model (RayleighPlesset(max_mach=None) lifts the guard)."
    )
    temperature_invalid = (
        "The gas temperature left its valid range: the Kirchhoff inversion's square root would "
        "be negative, T <= 0, or T > `EnergyEquation.max_temperature` (default 1e6 K). This "
        "signals an under-resolved temperature field at a violent collapse: use more "
        "`n_points`, a tighter `rtol`, or a polytropic gas."
    )
    nonphysical_state = (
        "The state became non-physical: a non-finite radius, wall speed, pressure or gas "
        "temperature, or a radius below 1e-4 R0. Check the parameters (units are SI), then "
        "tighten `rtol`/`atol`."
    )
    other_failure = "The differential-equation solver failed for another reason."


#: The outcome names in code order (code 0 is success); `tests/test_bad_input.py` checks
#: that they are `RESULTS`'s items, in its order.
NAMES = (
    "successful",
    "max_steps_reached",
    "step_size_collapse",
    "supersonic_wall",
    "temperature_invalid",
    "nonphysical_state",
    "other_failure",
)


def code_of(result, names: tuple[str, ...] = NAMES, enumeration: type[eqx.Enumeration] = RESULTS):
    """The integer code of an outcome item (traceable; element-wise under `vmap`): its index
    in `names`, found by comparing it with each named item (equinox's public `==` of
    enumeration items); `len(names)` for an item not named there."""
    code = jnp.full(jnp.shape(result == getattr(enumeration, names[0])), len(names), jnp.int32)
    for i, name in enumerate(names):
        code = jnp.where(result == getattr(enumeration, name), jnp.int32(i), code)
    return code


def describe(code: int) -> str:
    """`"successful"`, or `"<name>: <message>"` of the outcome with this code."""
    name = NAMES[int(code)]
    message = RESULTS[getattr(RESULTS, name)]
    return "successful" if not message else f"{name}: {message}"
