"""Every gel the CLI offers (`imrax._components.GELS`) goes through the inversion with
nothing but its own declaration (`AbstractGel.parameters`): the histotripsy fit, the laser
fits' coarse grid start, the profile, the elastic pressure and the default priors.

Each check recovers a known truth: the records are made by the gel's own forward model
(noise-free, or with a fixed noise draw), so a table that lacked the gel's parameters, or
held the wrong ones, fails here. Slow (one fit and one grid per gel): `pytest -m slow`.
"""

import jax.numpy as jnp
import numpy as np
import pytest

import imrax
from imrax import _components
from imrax._declared import EXPERIMENT
from imrax.rheometry import from_arrays, simulate_record
from imrax.rheometry.transforms import ALIASES, LABELS, UNITS, declared

GELS = tuple(_components.GELS)

#: the truth of each fitted parameter of the synthetic records (SI)
TRUTH = {"shear_modulus": 3e3, "stiffening": 0.05, "viscosity": 0.08, "relaxation_time": 2e-7}


def test_every_declared_parameter_reaches_the_tables():
    """Labels, units, aliases and the laser start come from the declarations: every gel's
    parameters and the experiment's are in the tables, each alias resolves to its name."""
    for model in GELS:
        cls = _components.gel_class(model)
        assert cls.parameters, f"{model}: no parameters declared"
        assert cls.fitted == tuple(p.name for p in cls.parameters)
        for p in cls.parameters:
            assert LABELS[p.name] == p.label and UNITS[p.name] == p.unit
            assert all(ALIASES[a] == p.name for a in p.aliases)
            assert declared(p.label if p.aliases else p.name, cls) == p
            assert np.isfinite(p.start) and p.start > 0
            assert p.prior is not None and p.prior[1] < p.start < p.prior[2]
    for name in ("R0", "t_offset", "start_radius"):
        assert LABELS[name] == EXPERIMENT[name].label
    # one gel built from its declared starts, every value the declared one
    g = _components.gel_of("zener", viscosity=0.3)
    assert float(g.viscosity) == 0.3 and float(g.relaxation_time) == 1e-6


def _record(model, n=60, noise=0.005):
    """A histotripsy record of `model`'s gel at `TRUTH` (polytropic gas), with Gaussian
    noise of `noise` times R_max (a fixed draw)."""
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    gel = _components.gel_of(model, **TRUTH)
    b = imrax.with_parameters(b, R0=0.3e-6)
    import equinox as eqx

    b = eqx.tree_at(lambda x: x.gel, b, gel)
    t = np.linspace(0.0, 12e-6, n)
    R = simulate_record(b, t, offset=1.0e-6)
    R = R + noise * R.max() * np.random.default_rng(0).standard_normal(R.shape)
    return from_arrays(t, np.maximum(R, 1e-9), name=model), b


@pytest.mark.slow
@pytest.mark.parametrize("model", GELS)
def test_histotripsy_fit_profile_and_priors_of_every_gel(model):
    """The one-record fit from a start 20 % off converges, its 99.9 % Laplace intervals and
    the profile interval of mu contain the truth, p_E exists exactly for the gels with a
    shear modulus (from the gel's own J_E), and every fitted name has a default prior."""
    from imrax.rheometry import fit
    from imrax.rheometry.profile import ElasticPressure, _has_elastic_pressure, profile

    data, truth_bubble = _record(model)
    cls = _components.gel_class(model)
    init = {n: 1.2 * TRUTH[n] for n in cls.fitted} | {"R0": 0.33e-6}
    res = fit(data, truth_bubble, init=init, gas="polytropic", window="all", max_iterations=60)
    assert res.names == (*cls.fitted, "R0", "t_offset")
    assert res.converged, res.message
    unc = res.uncertainty(level=0.999)
    for n in cls.fitted:
        assert unc.contains(n, TRUTH[n]), (n, res.params[n])
    assert unc.contains("t_offset", 1.0e-6)
    labels = [r["label"] for r in res.table()]
    assert labels == [LABELS[n] for n in res.names]
    prof = profile(res, "mu", n=5, extend=0, level=0.999)
    assert prof.lower <= TRUTH["viscosity"] <= prof.upper
    has_G = "shear_modulus" in cls.fitted
    assert _has_elastic_pressure(res) is has_G
    if has_G:  # p_E from the gel's own J_E at the record's maximum radius
        R = float(res.misfit.R_scale)
        pe = float(ElasticPressure().value(res.params, R, gel=truth_bubble.gel))
        b = imrax.with_parameters(truth_bubble, **{k: res.params[k] for k in (*cls.fitted, "R0")})
        assert pe == pytest.approx(-float(b.gel.elastic_integral(jnp.asarray(R), b.R0)))
    pytest.importorskip("blackjax")
    from imrax.rheometry.posterior import default_priors

    priors = default_priors(res.names)
    assert set(priors) == set(res.names)


@pytest.mark.slow
@pytest.mark.parametrize("model", GELS)
def test_laser_grid_start_of_every_gel(model):
    """The coarse grid start runs on the axes the gel declares, and on a record made at one
    of its points (noise-free, R_eq known) it picks that point."""
    from imrax.rheometry.laser import grid_axes, grid_start, laser_template

    tmpl = laser_template(model, gas="polytropic")
    cls = _components.gel_class(model)
    axes = grid_axes(cls)
    assert set(axes) == set(cls.fitted)
    truth = {n: axes[n][len(axes[n]) // 2] for n in cls.fitted}
    b = imrax.with_parameters(tmpl, **truth, R0=40e-6, start_radius=300e-6)
    t = np.linspace(0.0, 60e-6, 40)
    data = from_arrays(t, simulate_record(b, t), name=model)
    (shared, local, (points, losses)) = grid_start(
        [data], tmpl, cls.fitted, R_eq_guess=40e-6, R_eq_factors=(1.0,)
    )
    assert len(points) == int(np.prod([len(v) for v in axes.values()]))
    assert shared == truth
    assert local[0]["R0"] == 40e-6 and local[0]["t_offset"] == 0.0
    assert float(np.min(losses)) < 1e-3
