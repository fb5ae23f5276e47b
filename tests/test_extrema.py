"""The extremum searches of `Trajectory` (R_max and the first collapse), which visit only the
accepted steps of the `max_steps`-long steps buffer in blocks, against a plain full-length
NumPy search, on edge cases: block boundaries, no collapse, non-finite entries, short arrays."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import imrax
from imrax._trajectory import _BLOCK, _first_argmax, _first_local_min_after


def _numpy_first_argmax(R):
    return int(np.argmax(np.where(np.isfinite(R), R, -np.inf)))


def _numpy_first_local_min(R_raw):
    R = np.where(np.isfinite(R_raw), R_raw, np.inf)
    n = R.size
    i_max = _numpy_first_argmax(R_raw)
    prev = np.concatenate([R[:1], R[:-1]])
    nxt = np.concatenate([R[1:], [np.inf]])
    idx = np.arange(n)
    hit = (idx > i_max) & (idx < n - 1) & (R <= prev) & (R < nxt)
    return bool(hit.any()), int(np.argmax(hit))


def _cases():
    rng = np.random.default_rng(11)
    n = 6 * _BLOCK + 37
    out = []
    for n_valid in (5, _BLOCK - 1, _BLOCK, _BLOCK + 1, 3 * _BLOCK + 7, n):
        R = np.full(n, np.inf)
        R[:n_valid] = np.cumsum(rng.normal(size=n_valid))
        out.append((R, n_valid))
    # A maximum, then a monotone fall with the minimum on a block boundary.
    R = np.full(n, np.nan)
    k = 3 * _BLOCK
    R[: k + 5] = np.concatenate(
        [np.linspace(0, 5, 100), np.linspace(5, -1, k - 100), np.linspace(-0.5, 1, 5)]
    )
    out.append((R, k + 5))
    # No collapse after the maximum (monotone rise), all non-finite, a plateau at the max.
    R = np.full(n, np.inf)
    R[:2000] = np.linspace(0, 1, 2000)
    out += [(R, 2000), (np.full(n, np.nan), 0)]
    R = np.full(n, np.inf)
    R[:1500] = np.minimum(np.sin(np.linspace(0, 9, 1500)), 0.9)
    out.append((R, 1500))
    # A short save grid (one block), with NaN after a failure.
    R = np.sin(np.linspace(0, 7, 301))
    R[250:] = np.nan
    out.append((R, 301))
    return out


@pytest.mark.parametrize("case", range(len(_cases())))
def test_blockwise_searches_equal_full_numpy_search(case):
    R, n_valid = _cases()[case]
    i = int(_first_argmax(jnp.asarray(R), n_valid + 1))
    assert i == _numpy_first_argmax(R)
    found, j = _first_local_min_after(jnp.asarray(R), i, n_valid + 1)
    ref_found, ref_j = _numpy_first_local_min(R)
    assert bool(found) == ref_found
    if ref_found:
        assert int(j) == ref_j


def test_vmapped_searches_with_per_member_bounds():
    cases = _cases()[:6]
    Rs = jnp.asarray(np.stack([c[0] for c in cases]))
    bounds = jnp.asarray([c[1] + 1 for c in cases])
    i = jax.vmap(_first_argmax)(Rs, bounds)
    found, j = jax.vmap(_first_local_min_after)(Rs, i, bounds)
    for k, (R, _) in enumerate(cases):
        assert int(i[k]) == _numpy_first_argmax(R)
        rf, rj = _numpy_first_local_min(R)
        assert bool(found[k]) == rf and (not rf or int(j[k]) == rj)


def test_trajectory_extrema_on_steps_equal_full_search():
    """On a solve: the R_max and collapse of the steps buffer are those of a full search of
    it (refined within one step of the sampled extremum)."""
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    tr = imrax.simulate(b, 40e-6, n_save=61, max_steps=20000)
    t, R, _ = (np.asarray(a) for a in tr.steps)
    assert int(tr.stats["num_accepted_steps"]) < 20000 // 4  # the buffer is mostly padding
    i_ref = _numpy_first_argmax(R)
    R_max, t_max = tr.max_radius()
    assert abs(float(t_max) - t[i_ref]) <= max(t[i_ref + 1] - t[i_ref], t[i_ref] - t[i_ref - 1])
    assert float(R_max) >= R[i_ref] * (1 - 1e-12)
    found, j_ref = _numpy_first_local_min(R)
    assert found
    R_c, t_c = tr.first_collapse()
    assert abs(float(t_c) - t[j_ref]) <= max(t[j_ref + 1] - t[j_ref], t[j_ref] - t[j_ref - 1])


# Both slow (~40 s each, reverse mode through a tight solve); the refinement's own values are
# checked in the default run, and derivatives of solves against finite differences in
# test_adjoint and test_rheometry_fit.
@pytest.mark.slow
@pytest.mark.parametrize("solver", ["Kvaerno5", "Rodas5P"])
def test_extremum_gradients_match_central_differences(solver):
    """d R_max / dG and d t_collapse / dG through the refined extrema of the steps buffer:
    finite and equal to central differences (a NaN from the refinement's unused branch once
    made the Kvaerno5 gradient fail in lineax and the Rodas5P one silently wrong)."""
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    kw = dict(
        n_save=61,
        max_steps=20000,
        rtol=1e-9,
        atol=1e-9,
        solver=imrax.Rodas5P() if solver == "Rodas5P" else None,
    )

    def both(G):
        tr = imrax.simulate(imrax.with_parameters(b, shear_modulus=G), 40e-6, **kw)
        return jnp.stack([tr.max_radius()[0] / 1e-6, tr.first_collapse()[1] / 1e-6])

    G0 = float(b.gel.shear_modulus)
    g = np.asarray(jax.jacrev(both)(G0))
    fd = (np.asarray(both(G0 * 1.001)) - np.asarray(both(G0 * 0.999))) / (0.002 * G0)
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g, fd, rtol=2e-3)


def test_a_bubble_released_at_rest_has_its_maximum_at_t_0():
    """A maximum at the first sample with zero velocity there (a laser bubble released at
    rest at R_max): the cubic of the first step has two stationary points, s = 0 (the
    maximum) and one inside the step; the refinement takes the maximum, t = 0 and R_max
    exactly. Analytic check on R = 1 - t^2 + t^3 (stationary at 0 and 2/3), then on the
    laser scene."""
    from imrax._trajectory import _refine_extremum

    t = jnp.array([0.0, 1.0, 2.0])
    R = 1 - t**2 + t**3
    Rd = -2 * t + 3 * t**2
    R_ref, t_ref = _refine_extremum(t, R, Rd, 0, 1)
    assert float(t_ref) == 0.0 and float(R_ref) == 1.0
    # and the minimum of the same step is the inner one, at t = 2/3
    R_min, t_min = _refine_extremum(t, R, Rd, 1, -1)
    assert float(t_min) == pytest.approx(2 / 3, rel=1e-12)
    assert float(R_min) == pytest.approx(1 - 4 / 9 + 8 / 27, rel=1e-12)
    b = imrax.scenes.laser_bubble(
        300e-6, 40e-6, imrax.NeoHookean(shear_modulus=5e3, viscosity=0.05), gas="polytropic"
    )
    tr = imrax.simulate(b, 60e-6, n_save=301)
    R_max, t_max = tr.max_radius()
    assert float(t_max) == 0.0
    assert float(R_max) == pytest.approx(300e-6, rel=1e-12)


def test_host_summary_equals_the_jittable_extrema():
    """`Trajectory.summary()` locates and refines the extrema in NumPy (no program to
    compile); on solves with a collapse, released at rest (maximum at t = 0), without a
    steps buffer, and with no collapse inside the run, it returns what the jittable
    `max_radius()` / `first_collapse()` return."""
    poly = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    laser = imrax.scenes.laser_bubble(
        300e-6, 40e-6, imrax.NeoHookean(shear_modulus=5e3, viscosity=0.05), gas="polytropic"
    )
    kw = dict(n_save=61, max_steps=20000)  # one structure: one program for three runs
    runs = [
        imrax.simulate(poly, 40e-6, **kw),
        imrax.simulate(poly, 40e-6, n_save=401, save_steps=False),
        imrax.simulate(poly, 8e-6, **kw),  # still growing: no collapse
        imrax.simulate(laser, 60e-6, **kw),
    ]
    for tr in runs:
        host = tr._extrema_host()
        jit = [float(x) for x in jax.jit(lambda tr: tr._extrema())(tr)]
        np.testing.assert_allclose(host, jit, rtol=1e-13, equal_nan=True)
        s = tr.summary()
        assert (s["R_max_m"], s["t_Rmax_s"], s["R_collapse_m"], s["t_collapse_s"]) == host
    assert np.isnan(runs[2]._extrema_host()[3]) and runs[3]._extrema_host()[1] == 0.0
