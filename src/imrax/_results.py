"""Typed outcomes of a simulation.

A failed integration is never returned as a silent NaN trace: [`imrax.simulate`][] reports
one of these codes in `Trajectory.result`, and the samples after the failure are NaN.
"""

import equinox as eqx


class RESULTS(eqx.Enumeration):
    """Outcome of [`imrax.simulate`][]. `RESULTS[code]` gives the message."""

    successful = ""
    max_steps_reached = (
        "The solver reached `max_steps` before `t_end`. Increase `max_steps`, loosen `rtol`/"
        "`atol`, or shorten `t_end`."
    )
    step_size_collapse = (
        "The implicit solver could not converge even at tiny steps (step-size collapse). "
        "Tighten `rtol`/`atol`, use more thermal points, or a cheaper gas model."
    )
    supersonic_wall = (
        "The wall speed reached the sound speed (Keller-Miksis denominator (1 - Rdot/c) R + "
        "4 mu/(rho c) vanished): the weakly compressible model is no longer valid for this scene."
    )
    temperature_invalid = (
        "The gas temperature left its valid range (Kirchhoff inversion square root would be "
        "negative, or T outside `EnergyEquation.valid_temperature`): the collapse is too "
        "violent for the resolved-gas model at this resolution; use more `n_points` or a "
        "polytropic gas."
    )
    nonphysical_state = (
        "The state became non-physical (non-finite radius, wall speed or pressure, or radius "
        "below `min_radius`)."
    )
    other_failure = "The differential-equation solver failed for another reason."
