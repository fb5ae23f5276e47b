"""The Zener (standard linear solid) gel, a gel with state (issue 15): the independent SciPy
reference, its two Kelvin-Voigt limits, the analytic small-amplitude (linear) response, its
fields, its sparsity pattern and a fit through the inversion engine."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from scipy_reference import solve_reference

import imrax
from imrax.presets import TABLE_I


def _with_gel(bubble, gel):
    return eqx.tree_at(lambda b: b.gel, bubble, gel)


def _zener(lam, mu=None, kind="qlkv"):
    G, a, mu0, R0 = TABLE_I[("agarose-0.3", "qlkv")]
    mu = mu0 if mu is None else mu
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    gel = (
        imrax.QuadraticZener(G, a, mu, lam) if kind == "qlkv" else imrax.NeoHookeanZener(G, mu, lam)
    )
    return _with_gel(b, gel), (G, a if kind == "qlkv" else 0.0, mu, R0)


def test_zener_matches_the_scipy_reference():
    """0.3 % agarose (QLKV spring) with a Maxwell arm of lambda = 0.1 us, polytropic gas,
    Keller-Miksis, the paper's pulse: R_max, its time and the collapse time against the
    SciPy Radau solve of the same equations (written independently, tests/scipy_reference),
    and the memory visibly changes the answer (R_max 1.3 % above Kelvin-Voigt's)."""
    lam = 1e-7
    b, (G, a, mu, R0) = _zener(lam)
    ref = solve_reference(
        40e-6,
        gas="polytropic",
        method="Radau",
        rtol=1e-9,
        atol=1e-11,
        G=G,
        alpha=a,
        mu=mu,
        R0=R0,
        lam=lam,
    )
    assert ref["success"], ref["message"]
    tr = imrax.simulate(b, 40e-6, n_save=401, rtol=1e-8, atol=1e-8)
    assert bool(tr.ok), tr.message
    s = tr.summary()
    assert abs(s["R_max_m"] / ref["R_max"] - 1) < 1e-6
    assert abs(s["t_Rmax_s"] / ref["t_Rmax"] - 1) < 1e-5
    assert abs(s["t_collapse_s"] / ref["t_collapse"] - 1) < 1e-6
    grow = np.asarray(tr.t) < s["t_Rmax_s"]
    S_ref = np.interp(np.asarray(tr.t)[grow], ref["t"], ref["S_arm"])
    S = np.asarray(tr.gel_state)[grow, 0]
    assert np.max(np.abs(S - S_ref)) < 1e-4 * np.max(np.abs(S_ref))
    kv = imrax.simulate(
        imrax.preset("agarose-0.3-qlkv", gas="polytropic"), 40e-6, n_save=401, rtol=1e-8, atol=1e-8
    )
    assert s["R_max_m"] / kv.summary()["R_max_m"] - 1 > 0.01


def _growth(b, t_end=20e-6):
    tr = imrax.simulate(b, t_end, n_save=201, rtol=1e-10, atol=1e-10)
    assert bool(tr.ok), tr.message
    return np.asarray(tr.R)


def test_relaxation_time_to_zero_is_kelvin_voigt():
    """lambda -> 0: the arm's stress integral follows -4 mu Rdot/R and the radius the
    Kelvin-Voigt gel's of the same spring and viscosity, at first order in lambda (growth
    and the start of the collapse, 20 us)."""
    R_kv = _growth(imrax.preset("agarose-0.3-qlkv", gas="polytropic"))
    errs = [np.max(np.abs(_growth(_zener(lam)[0]) - R_kv)) / np.max(R_kv) for lam in (1e-10, 1e-11)]
    assert errs[1] < 2e-5
    assert 5 < errs[0] / errs[1] < 20  # first order


def test_relaxation_time_to_infinity_is_the_spring_alone():
    """lambda -> infinity at fixed mu: the arm never loads (S -> 0); the gel is its spring,
    the Kelvin-Voigt gel with mu = 0."""
    b, (G, a, mu, R0) = _zener(1e3)
    spring = _with_gel(b, imrax.QuadraticKelvinVoigt(G, a, 0.0))
    R_z, R_s = _growth(b), _growth(spring)
    assert np.max(np.abs(R_z - R_s)) / np.max(R_s) < 1e-7


def test_small_amplitude_oscillation_is_the_linear_theory():
    r"""A bubble released at rest 1e-4 above R0 in a neo-Hookean Zener gel (Rayleigh-Plesset,
    isothermal gas, surface tension, no forcing). Linearised, x = R/R0 - 1 obeys
    $\ddot x = -\omega_0^2 x + S/(\rho R_0^2)$, $\lambda\dot S = -S - 4\mu\dot x$ with
    $\omega_0^2 = (3p_{b0} - 2\sigma/R_0 + 4G)/(\rho R_0^2)$: the characteristic equation
    $(s^2 + \omega_0^2)(1 + \lambda s) + 4\mu s/(\rho R_0^2) = 0$ gives the natural frequency
    and damping (its complex pair), and the matrix exponential the whole response. The
    nonlinear solve agrees with both to O(amplitude)."""
    G, mu, lam, R0, eps = 5e3, 0.05, 1e-6, 50e-6, 1e-4
    med = imrax.Medium()
    b = imrax.Bubble(
        R0=R0,
        medium=med,
        gel=imrax.NeoHookeanZener(G, mu, lam),
        gas=imrax.Isothermal(),
        forcing=imrax.NoForcing(),
        wall=imrax.RayleighPlesset(),
        initial=imrax.FreeOscillation(start_radius=R0 * (1 + eps)),
    )
    rho, sig, P0 = float(med.density), float(med.surface_tension), float(med.ambient_pressure)
    p_b0 = P0 + 2 * sig / R0
    w0sq = (3 * p_b0 - 2 * sig / R0 + 4 * G) / (rho * R0**2)
    k = 4 * mu / (rho * R0**2)
    roots = np.roots([lam, 1.0, w0sq * lam + k, w0sq])
    pair = roots[np.abs(roots.imag) > 0][0]
    omega_d, decay = abs(pair.imag), -pair.real
    assert decay > 0 and 0.1 < lam * omega_d < 1  # damped, and memory matters
    period = 2 * np.pi / omega_d
    t_end = 4 * period
    tr = imrax.simulate(b, t_end, n_save=801, rtol=1e-10, atol=1e-12)
    assert bool(tr.ok), tr.message
    t = np.asarray(tr.t)
    x = np.asarray(tr.R) / R0 - 1
    A = np.array(
        [[0.0, 1.0, 0.0], [-w0sq, 0.0, 1.0 / (rho * R0**2)], [0.0, -4 * mu / lam, -1.0 / lam]]
    )
    x_lin = np.array([(scipy.linalg.expm(A * ti) @ [eps, 0.0, 0.0])[0] for ti in t])
    assert np.max(np.abs(x - x_lin)) < 2e-3 * eps
    # the natural frequency from the solve: successive maxima, one damped period apart
    # (the real root's slow mode is removed by the linear solution's own decomposition)
    w, V = np.linalg.eig(A)
    coef = np.linalg.solve(V, [eps, 0.0, 0.0])
    slow = np.real(
        V[0, np.abs(w.imag) == 0][0]
        * coef[np.abs(w.imag) == 0][0]
        * np.exp(w[np.abs(w.imag) == 0][0].real * t)
    )
    osc = x - slow
    i = np.flatnonzero((osc[1:-1] > osc[:-2]) & (osc[1:-1] >= osc[2:])) + 1
    assert len(i) >= 3
    measured = np.mean(np.diff(t[i]))
    assert abs(measured / period - 1) < 1e-2
    ratio = osc[i[1]] / osc[i[0]]
    assert abs(np.log(ratio) / (t[i[1]] - t[i[0]]) + decay) < 0.02 * decay


@pytest.mark.parametrize("kind", ["kv", "zener"])
def test_fields_integrate_to_the_wall_stress(kind):
    r"""The gel's radial stress field along the particles, integrated as
    $\int 3\tau_{rr}/r\,dr = \int 3\tau_{rr} r_0^2/r^3\,dr_0$ from the wall outwards, gives
    the stress integral the wall equation used (both gels; the Zener's from its state)."""
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    if kind == "zener":
        b = _zener(1e-7)[0]
    tr = imrax.simulate(b, 20e-6, n_save=41)
    R0 = float(b.R0)
    r0 = R0 + np.concatenate([[0.0], np.geomspace(1e-13, 1.0, 6000)])
    f = imrax.fields.lagrangian(tr, r0)
    r, tau = np.asarray(f.r), np.asarray(f.radial_stress)
    for k in (8, 25, 35):  # growing, near R_max, collapsing
        J_fields = np.trapezoid(3 * tau[k] * r0**2 / r[k] ** 3, r0)
        state = tr.gel_state[k] if tr.gel_state is not None else jnp.zeros((0,))
        J = float(b.gel.stress_integral(tr.R[k], tr.Rdot[k], b.R0, state))
        assert abs(J_fields / J - 1) < 1e-3, (k, J_fields, J)


def test_sparsity_pattern_with_gel_state():
    """Energy-equation gas and a Zener gel: the composed pattern holds every nonzero of the
    dense Jacobian (the wall acceleration depends on the arm, the arm on R and Rdot only)."""
    b = imrax.preset("agarose-0.3-qlkv", gas="energy", n_points=8)
    G, a, mu, _ = TABLE_I[("agarose-0.3", "qlkv")]
    b = _with_gel(b, imrax.QuadraticZener(G, a, mu, 1e-7))
    y = b.initial_state() + 0.01 * jnp.arange(b.initial_state().shape[0], dtype=float)
    J = np.asarray(jax.jacfwd(lambda y: b.vector_field(0.1, y, None))(y))
    pat = np.zeros_like(J, dtype=bool)
    for i, cols in enumerate(b.jacobian_sparsity()):
        pat[i, list(cols)] = True
    assert not np.any((J != 0) & ~pat)
    assert pat[1, -1] and pat[-1, 0] and pat[-1, 1] and not pat[-1, 3:-1].any()


def test_zener_declares_what_a_fit_estimates():
    """The fit's default parameters of a Zener bubble are its declared ones plus R0 and the
    time offset; an invalid relaxation time is refused by name."""
    from imrax.rheometry.problem import default_parameters

    b = _zener(1e-7, kind="nh")[0]
    assert default_parameters(b) == (
        "shear_modulus",
        "viscosity",
        "relaxation_time",
        "R0",
        "t_offset",
    )
    with pytest.raises(ValueError, match="relaxation_time"):
        imrax.NeoHookeanZener(1e3, 0.1, 0.0)
    assert imrax.with_parameters(b, relaxation_time=2e-7).gel.relaxation_time == 2e-7


def test_zener_is_a_model_name_of_the_fit_and_the_cli():
    """`--model zener` / `nh-zener` (`imrax._components.GELS`): the fit's template carries
    the Zener gel, its declared parameters are fitted, and the CLI's parser accepts them."""
    from imrax.cli import build_parser
    from imrax.rheometry import from_arrays, make_misfit
    from imrax.rheometry.fit import default_initial

    d = from_arrays(np.linspace(0.0, 5e-6, 20), np.linspace(1e-6, 3e-6, 20))
    for name, cls in (("zener", imrax.QuadraticZener), ("nh-zener", imrax.NeoHookeanZener)):
        m = make_misfit(d, name, gas="polytropic", window="all")
        assert type(m.bubble.gel) is cls
        assert set(m.space.names) == set(cls.fitted) | {"R0", "t_offset"}
        assert set(default_initial(name)) == set(cls.fitted) | {"R0"}
        args = build_parser().parse_args(["fit", "r.csv", "--model", name])
        assert args.model == name
    with pytest.raises(ValueError, match="'zener'"):
        make_misfit(d, "maxwell")


@pytest.mark.slow  # ~25 s: a 5-parameter fit; the default run checks the declared parameters
def test_a_zener_fit_recovers_its_relaxation_time():
    """A synthetic record of a neo-Hookean Zener gel (1 % agarose spring and viscosity,
    lambda = 0.2 us, 0.2 % noise) fitted through the same engine as the Kelvin-Voigt gels,
    from a start 30-50 % off: G, mu and lambda inside their 95 % Laplace intervals."""
    from imrax import rheometry as rh

    G, _, mu, R0 = TABLE_I[("agarose-1.0", "nh")]
    b = _with_gel(
        imrax.preset("agarose-1.0-nh", gas="polytropic"), imrax.NeoHookeanZener(G, mu, 2e-7)
    )
    t = 0.2e-6 * np.arange(128)
    R = rh.simulate_record(b, t, offset=-0.5e-6, rtol=1e-10, atol=1e-12, solver="Tsit5")
    Rn = R + 0.002 * R.max() * np.random.default_rng(0).standard_normal(128)
    keep = R > 0.01 * R.max()
    d = rh.from_arrays(t[keep], Rn[keep], name="zener")
    init = {
        "shear_modulus": 1.3 * G,
        "viscosity": 0.8 * mu,
        "relaxation_time": 3e-7,
        "R0": 1.05 * R0,
        "t_offset": -0.4e-6,
    }
    res = rh.fit(
        d,
        _with_gel(b, imrax.NeoHookeanZener(1.3 * G, 0.8 * mu, 3e-7)),
        init=init,
        gas="polytropic",
        solver="Tsit5",
        rtol=1e-9,
        atol=1e-11,
        pad_to=128,
    )
    rows = {r["name"]: r for r in res.uncertainty().table()}
    for name, truth in (("shear_modulus", G), ("viscosity", mu), ("relaxation_time", 2e-7)):
        assert rows[name]["lower"] <= truth <= rows[name]["upper"], rows[name]
    assert rows["relaxation_time"]["unit"] == "s"
