"""imrax against an independent scipy Radau solve of the same equations (issue 2)."""

import numpy as np
import pytest
from scipy_reference import solve_reference

import imrax
from imrax.presets import TABLE_I


# Two cases in the default run (one per gel, both models); the other two are `slow`.
@pytest.mark.parametrize(
    "name",
    [
        n
        if n in ("agarose-0.3-qlkv", "agarose-1.0-nh")
        else pytest.param(n, marks=pytest.mark.slow)
        for n in imrax.presets.PRESETS
    ],
)
def test_table1_cases_match_scipy_radau(name):
    gel, model = name.rsplit("-", 1)
    G, a, mu, R0 = TABLE_I[(gel, model)]
    ref = solve_reference(
        40e-6,
        gas="energy",
        n_points=25,
        method="Radau",
        rtol=1e-9,
        atol=1e-11,
        G=G,
        alpha=a,
        mu=mu,
        R0=R0,
    )
    assert ref["success"], ref["message"]
    tr = imrax.simulate(imrax.preset(name), 40e-6)
    assert bool(tr.ok), tr.message
    Rmax, tmax = (float(x) for x in tr.max_radius())
    _, tc = (float(x) for x in tr.first_collapse())
    assert abs(Rmax / ref["R_max"] - 1) < 1e-4
    assert abs(tmax / ref["t_Rmax"] - 1) < 1e-3
    assert abs(tc / ref["t_collapse"] - 1) < 1e-3
    # The whole growth phase agrees too, not only the extrema.
    grow = np.asarray(tr.t) < tmax
    R_ref = np.interp(np.asarray(tr.t)[grow], ref["t"], ref["R"])
    assert np.max(np.abs(np.asarray(tr.R)[grow] - R_ref)) / Rmax < 1e-4
