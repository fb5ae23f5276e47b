"""The memory gels (gels with state, issues 15 and 33): imrax's spring beside a Maxwell arm
(`QuadraticMaxwellArm`, formerly "Zener") and the IMR codes' standard linear solid and
Oldroyd-B. Each against an independent SciPy reference, its Kelvin-Voigt / Newtonian limits,
the analytic small-amplitude (linear viscoelastic) response, its fields, its sparsity pattern;
the Maxwell-arm gel also through the inversion engine."""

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


def _maxwell_arm(lam, mu=None, kind="qlkv"):
    G, a, mu0, R0 = TABLE_I[("agarose-0.3", "qlkv")]
    mu = mu0 if mu is None else mu
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    gel = (
        imrax.QuadraticMaxwellArm(G, a, mu, lam)
        if kind == "qlkv"
        else imrax.NeoHookeanMaxwellArm(G, mu, lam)
    )
    return _with_gel(b, gel), (G, a if kind == "qlkv" else 0.0, mu, R0)


# The memory gels on the 0.3 % agarose histotripsy scene (QLKV spring where there is one):
# name -> (gel, the reference's `gel=` and parameters).
_LAM, _SOLVENT = 1e-7, 0.2


def _memory_gel(name, lam=_LAM, solvent=_SOLVENT):
    G, a, mu, R0 = TABLE_I[("agarose-0.3", "qlkv")]
    if name == "maxwell-arm":
        return imrax.QuadraticMaxwellArm(G, a, mu, lam), dict(G=G, alpha=a, mu=mu, lam=lam)
    if name == "sls":
        gel = imrax.QuadraticStandardLinearSolid(G, a, mu, lam, solvent)
        return gel, dict(G=G, alpha=a, mu=mu, lam=lam, LAM=solvent)
    return imrax.OldroydB(mu, lam, solvent), dict(mu=mu, lam=lam, LAM=solvent)


@pytest.mark.parametrize("name", ["maxwell-arm", "sls", "oldroyd-b"])
def test_memory_gels_match_the_scipy_reference(name):
    """0.3 % agarose, lambda = 0.1 us (SLS and Oldroyd-B: solvent fraction 0.2), polytropic
    gas, Keller-Miksis, the paper's pulse: R_max, its time and the collapse time against the
    SciPy Radau solve of the same equations (tests/scipy_reference, which integrates the
    IMR codes' R^3-weighted Z as IMRv2 writes them, where imrax holds S = Z/R^3), the state
    during growth, and the memory visibly changes the answer (R_max 1 % or more from the
    Kelvin-Voigt gel of the same spring and viscosity)."""
    gel, params = _memory_gel(name)
    G, a, mu, R0 = TABLE_I[("agarose-0.3", "qlkv")]
    b = _with_gel(imrax.preset("agarose-0.3-qlkv", gas="polytropic"), gel)
    ref = solve_reference(
        40e-6,
        gas="polytropic",
        gel=name,
        method="Radau",
        rtol=1e-9,
        atol=1e-11,
        R0=R0,
        **params,
    )
    assert ref["success"], ref["message"]
    tr = imrax.simulate(b, 40e-6, n_save=401, rtol=1e-8, atol=1e-8)
    assert bool(tr.ok), tr.message
    s = tr.summary()
    assert abs(s["R_max_m"] / ref["R_max"] - 1) < 1e-6
    assert abs(s["t_Rmax_s"] / ref["t_Rmax"] - 1) < 1e-5
    assert abs(s["t_collapse_s"] / ref["t_collapse"] - 1) < 1e-6
    t = np.asarray(tr.t)
    grow = t < s["t_Rmax_s"]
    arm = ref["arm"] if name == "maxwell-arm" else ref["arm"] / ref["R"][:, None] ** 3
    for j in range(arm.shape[1]):
        S_ref = np.interp(t[grow], ref["t"], arm[:, j])
        S = np.asarray(tr.gel_state)[grow, j]
        assert np.max(np.abs(S - S_ref)) < 1e-4 * np.max(np.abs(S_ref)), j
    kv = imrax.simulate(
        imrax.preset("agarose-0.3-qlkv", gas="polytropic"), 40e-6, n_save=401, rtol=1e-8, atol=1e-8
    )
    assert abs(s["R_max_m"] / kv.summary()["R_max_m"] - 1) > 0.01


def _growth(b, t_end=20e-6):
    tr = imrax.simulate(b, t_end, n_save=201, rtol=1e-10, atol=1e-10)
    assert bool(tr.ok), tr.message
    return np.asarray(tr.R)


@pytest.mark.parametrize("name", ["maxwell-arm", "sls"])
def test_relaxation_time_to_zero_is_kelvin_voigt(name):
    """lambda -> 0: the Maxwell arm's stress integral follows -4 mu Rdot/R, the SLS's
    relaxing integral J_E - 4 (1 - LAM) mu Rdot/R, and the radius the Kelvin-Voigt gel's of
    the same spring and (total) viscosity, at first order in lambda (growth and the start of
    the collapse, 20 us)."""
    R_kv = _growth(imrax.preset("agarose-0.3-qlkv", gas="polytropic"))
    base = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    errs = [
        np.max(np.abs(_growth(_with_gel(base, _memory_gel(name, lam)[0])) - R_kv)) / np.max(R_kv)
        for lam in (1e-10, 1e-11)
    ]
    # measured 2.0e-4 for the SLS: its whole stress (the spring's included) lags by lambda
    assert errs[1] < {"maxwell-arm": 2e-5, "sls": 3e-4}[name]
    assert 5 < errs[0] / errs[1] < 20  # first order


def test_oldroyd_b_newtonian_limits():
    """Oldroyd-B is the Newtonian liquid of its total viscosity as lambda -> 0 (first order)
    and at solvent fraction 1 (the polymer carries nothing)."""
    base = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    mu = TABLE_I[("agarose-0.3", "qlkv")][2]
    R_n = _growth(_with_gel(base, imrax.Newtonian(mu)))
    errs = [
        np.max(np.abs(_growth(_with_gel(base, imrax.OldroydB(mu, lam, 0.2))) - R_n)) / R_n.max()
        for lam in (1e-10, 1e-11)
    ]
    assert errs[1] < 2e-4  # 1.5e-4 measured: a larger constant than the springs', same order
    assert 5 < errs[0] / errs[1] < 20  # first order
    R_solvent = _growth(_with_gel(base, imrax.OldroydB(mu, 1e-6, 1.0)))
    assert np.max(np.abs(R_solvent - R_n)) / R_n.max() < 1e-8


def test_relaxation_time_to_infinity_is_the_spring_alone():
    """lambda -> infinity at fixed mu: the arm never loads (S -> 0); the gel is its spring,
    the Kelvin-Voigt gel with mu = 0."""
    b, (G, a, mu, R0) = _maxwell_arm(1e3)
    spring = _with_gel(b, imrax.QuadraticKelvinVoigt(G, a, 0.0))
    R_z, R_s = _growth(b), _growth(spring)
    assert np.max(np.abs(R_z - R_s)) / np.max(R_s) < 1e-7


def _linear_system(name, G, mu, lam, solvent, w0sq, k):
    r"""The linearised system $\dot y = Ay$, $y = (x, \dot x, s)$ with $s$ the relaxing
    stress integral (for Oldroyd-B the sum $S_1 + S_2$, whose two parts obey the same law),
    $x = R/R_0 - 1$, $k = 1/(\rho R_0^2)$, $\omega_g^2 = (3p_{b0} - 2\sigma/R_0)k$ (the gas
    and surface tension; the Maxwell-arm gel's spring adds $4Gk$, outside the memory).

    - Maxwell arm: $\ddot x = -(\omega_g^2 + 4Gk)x + ks$, $\lambda\dot s = -s - 4\mu\dot x$.
    - IMR SLS: $\ddot x = -\omega_g^2x - 4k\Lambda\mu\dot x + ks$,
      $\lambda\dot s = -s - 4Gx - 4(1-\Lambda)\mu\dot x$ ($J_E \approx -4Gx$).
    - Oldroyd-B: the SLS at $G = 0$.
    """
    eta = (1 - solvent) * mu
    if name == "maxwell-arm":
        return np.array(
            [[0.0, 1.0, 0.0], [-(w0sq + 4 * G * k), 0.0, k], [0.0, -4 * mu / lam, -1.0 / lam]]
        )
    G = 0.0 if name == "oldroyd-b" else G
    return np.array(
        [
            [0.0, 1.0, 0.0],
            [-w0sq, -4 * k * solvent * mu, k],
            [-4 * G / lam, -4 * eta / lam, -1.0 / lam],
        ]
    )


@pytest.mark.parametrize("name", ["maxwell-arm", "sls", "oldroyd-b"])
def test_small_amplitude_oscillation_is_the_linear_theory(name):
    r"""A bubble released at rest 1e-4 above R0 (Rayleigh-Plesset, isothermal gas, surface
    tension, no forcing) in each memory gel. The linearised system (`_linear_system`) has the
    characteristic polynomial $\det(sI - A)$, e.g. for the IMR SLS
    $(s^2 + 4k\Lambda\mu s + \omega_g^2)(1 + \lambda s) + 4k(G + (1-\Lambda)\mu s) = 0$:
    its complex pair gives the natural frequency and damping, and the matrix exponential the
    whole response. The nonlinear solve agrees with both to O(amplitude)."""
    G, mu, lam, solvent, R0, eps = 5e3, 0.05, 1e-6, 0.1, 50e-6, 1e-4
    gel = {
        "maxwell-arm": imrax.NeoHookeanMaxwellArm(G, mu, lam),
        "sls": imrax.StandardLinearSolid(G, mu, lam, solvent),
        "oldroyd-b": imrax.OldroydB(mu, lam, solvent),
    }[name]
    if name == "maxwell-arm":
        solvent = 0.0
    med = imrax.Medium()
    b = imrax.Bubble(
        R0=R0,
        medium=med,
        gel=gel,
        gas=imrax.Isothermal(),
        forcing=imrax.NoForcing(),
        wall=imrax.RayleighPlesset(),
        initial=imrax.FreeOscillation(start_radius=R0 * (1 + eps)),
    )
    rho, sig, P0 = float(med.density), float(med.surface_tension), float(med.ambient_pressure)
    k = 1.0 / (rho * R0**2)
    w0sq = (3 * (P0 + 2 * sig / R0) - 2 * sig / R0) * k
    A = _linear_system(name, G, mu, lam, solvent, w0sq, k)
    # the characteristic polynomial, written out, has the eigenvalues of A as its roots
    if name == "maxwell-arm":
        poly = np.polyadd(np.polymul([1.0, 0.0, w0sq + 4 * G * k], [lam, 1.0]), [4 * mu * k, 0])
    else:
        Gs = 0.0 if name == "oldroyd-b" else G
        poly = np.polyadd(
            np.polymul([1.0, 4 * k * solvent * mu, w0sq], [lam, 1.0]),
            [4 * k * (1 - solvent) * mu, 4 * k * Gs],
        )
    roots = np.roots(poly)
    np.testing.assert_allclose(np.sort_complex(roots), np.sort_complex(np.linalg.eigvals(A)))
    pair = roots[np.abs(roots.imag) > 0][0]
    omega_d, decay = abs(pair.imag), -pair.real
    assert decay > 0 and 0.1 < lam * omega_d < 1  # damped, and memory matters
    period = 2 * np.pi / omega_d
    tr = imrax.simulate(b, 4 * period, n_save=801, rtol=1e-10, atol=1e-12)
    assert bool(tr.ok), tr.message
    t = np.asarray(tr.t)
    x = np.asarray(tr.R) / R0 - 1
    x_lin = np.array([(scipy.linalg.expm(A * ti) @ [eps, 0.0, 0.0])[0] for ti in t])
    assert np.max(np.abs(x - x_lin)) < 2e-3 * eps
    # the natural frequency from the solve: successive maxima, one damped period apart
    # (the real root's slow mode removed by the linear solution's own decomposition)
    w, V = np.linalg.eig(A)
    coef = np.linalg.solve(V, [eps, 0.0, 0.0])
    real = np.abs(w.imag) == 0
    slow = np.real(V[0, real][0] * coef[real][0] * np.exp(w[real][0].real * t))
    osc = x - slow
    i = np.flatnonzero((osc[1:-1] > osc[:-2]) & (osc[1:-1] >= osc[2:])) + 1
    assert len(i) >= 3
    assert abs(np.mean(np.diff(t[i])) / period - 1) < 1e-2
    ratio = osc[i[1]] / osc[i[0]]
    assert abs(np.log(ratio) / (t[i[1]] - t[i[0]]) + decay) < 0.02 * decay


@pytest.mark.parametrize("kind", ["kv", "maxwell-arm", "sls", "oldroyd-b"])
def test_fields_integrate_to_the_wall_stress(kind):
    r"""The gel's radial stress field along the particles, integrated as
    $\int 3\tau_{rr}/r\,dr = \int 3\tau_{rr} r_0^2/r^3\,dr_0$ from the wall outwards, gives
    the stress integral the wall equation used (every gel; the memory gels' from their
    state, the SLS's spring from the stretch)."""
    b = imrax.preset("agarose-0.3-qlkv", gas="polytropic")
    if kind != "kv":
        b = _with_gel(b, _memory_gel(kind)[0])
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


@pytest.mark.parametrize("name", ["maxwell-arm", "sls", "oldroyd-b"])
def test_sparsity_pattern_with_gel_state(name):
    """Energy-equation gas and a memory gel: the composed pattern holds every nonzero of the
    dense Jacobian (the wall acceleration depends on the gel state, the gel state on R,
    Rdot and its own components only; Oldroyd-B's two parts on themselves alone)."""
    b = _with_gel(imrax.preset("agarose-0.3-qlkv", gas="energy", n_points=8), _memory_gel(name)[0])
    y = b.initial_state() + 0.01 * jnp.arange(b.initial_state().shape[0], dtype=float)
    J = np.asarray(jax.jacfwd(lambda y: b.vector_field(0.1, y, None))(y))
    pat = np.zeros_like(J, dtype=bool)
    for i, cols in enumerate(b.jacobian_sparsity()):
        pat[i, list(cols)] = True
    assert not np.any((J != 0) & ~pat)
    gel = b.slices["gel"]
    assert pat[1, gel].all() and pat[gel, 0].all() and pat[gel, 1].all()
    assert not pat[gel, 3 : gel.start].any()
    if name == "oldroyd-b":
        assert not pat[-1, -2] and not pat[-2, -1]
    # and the pattern is tight where it matters: the wall acceleration does see the state
    assert np.all(J[1, gel] != 0)


def test_memory_gels_declare_what_a_fit_estimates():
    """The fit's default parameters of a memory-gel bubble are its declared ones plus R0 and
    the time offset (the solvent fraction is held); invalid values are refused
    by name."""
    from imrax.rheometry.problem import default_parameters

    b = _maxwell_arm(1e-7, kind="nh")[0]
    assert default_parameters(b) == (
        "shear_modulus",
        "viscosity",
        "relaxation_time",
        "R0",
        "t_offset",
    )
    b_sls = _with_gel(b, imrax.StandardLinearSolid(1e3, 0.1, 1e-7, 0.3))
    assert default_parameters(b_sls) == default_parameters(b)
    b_ob = _with_gel(b, imrax.OldroydB(0.1, 1e-7))
    assert default_parameters(b_ob) == ("viscosity", "relaxation_time", "R0", "t_offset")
    with pytest.raises(ValueError, match="relaxation_time"):
        imrax.NeoHookeanMaxwellArm(1e3, 0.1, 0.0)
    with pytest.raises(ValueError, match="solvent_fraction"):
        imrax.StandardLinearSolid(1e3, 0.1, 1e-7, 1.5)
    with pytest.raises(ValueError, match="solvent_fraction"):
        imrax.OldroydB(0.1, 1e-7, -0.1)
    assert imrax.with_parameters(b, relaxation_time=2e-7).gel.relaxation_time == 2e-7
    assert imrax.with_parameters(b_sls, solvent_fraction=0.5).gel.solvent_fraction == 0.5


def test_sls_conventions_differ_in_the_instant_viscosity_only():
    """The SLS's wall pressure: `"consistent"` gives the wall the solvent's 4 LAM mu (the
    R-dot-dependent part of its J, by forward differences of J in Rdot), `"imr"` IMRv2's
    whole 4 mu; the value and the rate at Rddot = 0 are the same."""
    import dataclasses

    gel = imrax.QuadraticStandardLinearSolid(3e3, 0.1, 0.2, 1e-7, 0.25)
    imr = dataclasses.replace(gel, convention="imr")
    R, Rdot, R0, S = jnp.asarray(2e-6), jnp.asarray(-30.0), jnp.asarray(1e-6), jnp.array([-5e4])
    rate = gel.state_rates(R, Rdot, R0, S)
    a = gel.wall_pressure(1e5, 2e9, R, Rdot, R0, S, rate)
    b = imr.wall_pressure(1e5, 2e9, R, Rdot, R0, S, rate)
    h = 1e-3
    dJ = (gel.stress_integral(R, Rdot + h, R0, S) - gel.stress_integral(R, Rdot - h, R0, S)) / (
        2 * h
    )
    assert float(a.instant_viscosity) == pytest.approx(-float(R * dJ), rel=1e-9)
    assert float(a.instant_viscosity) == pytest.approx(4 * 0.25 * 0.2, rel=1e-12)
    assert float(b.instant_viscosity) == pytest.approx(4 * 0.2, rel=1e-12)
    assert float(a.value) == float(b.value) and float(a.rate) == float(b.rate)
    with pytest.raises(ValueError, match="convention"):
        imrax.StandardLinearSolid(3e3, 0.2, 1e-7, convention="advanced")


def test_the_old_zener_names_are_deprecated_aliases():
    """`imrax.QuadraticZener` / `NeoHookeanZener` and the model names `zener` / `nh-zener`
    still build the spring-plus-Maxwell-arm gels, with a DeprecationWarning naming the new
    ones (the IMR codes' standard linear solid is another law: `sls`)."""
    from imrax._components import gel_class, gel_of

    with pytest.warns(DeprecationWarning, match="QuadraticMaxwellArm"):
        assert imrax.gel.QuadraticZener is imrax.QuadraticMaxwellArm
    with pytest.warns(DeprecationWarning, match="NeoHookeanMaxwellArm"):
        assert imrax.gel.NeoHookeanZener is imrax.NeoHookeanMaxwellArm
    assert gel_class("zener") is imrax.QuadraticMaxwellArm  # listing the names: silent
    assert gel_class("nh-zener") is imrax.NeoHookeanMaxwellArm
    with pytest.warns(DeprecationWarning, match="'maxwell-arm'"):
        assert type(gel_of("zener")) is imrax.QuadraticMaxwellArm
    with pytest.warns(DeprecationWarning, match="'nh-maxwell-arm'"):
        assert type(gel_of("nh-zener", viscosity=0.2)) is imrax.NeoHookeanMaxwellArm


_MODELS = {
    "maxwell-arm": "QuadraticMaxwellArm",
    "nh-maxwell-arm": "NeoHookeanMaxwellArm",
    "sls": "StandardLinearSolid",
    "quadratic-sls": "QuadraticStandardLinearSolid",
    "oldroyd-b": "OldroydB",
}


def test_memory_gels_are_model_names_of_the_fit_and_the_cli():
    """`--model maxwell-arm / nh-maxwell-arm / sls / quadratic-sls / oldroyd-b`
    (`imrax._components.GELS`): the fit's template carries the gel, its declared parameters
    are fitted, and the CLI's parser accepts them."""
    from imrax.cli import build_parser
    from imrax.rheometry import from_arrays, make_misfit
    from imrax.rheometry.fit import default_initial

    d = from_arrays(np.linspace(0.0, 5e-6, 20), np.linspace(1e-6, 3e-6, 20))
    for name, cls_name in _MODELS.items():
        cls = getattr(imrax.gel, cls_name)
        m = make_misfit(d, name, gas="polytropic", window="all")
        assert type(m.bubble.gel) is cls
        assert set(m.space.names) == set(cls.fitted) | {"R0", "t_offset"}
        assert set(default_initial(name)) == set(cls.fitted) | {"R0"}
        args = build_parser().parse_args(["fit", "r.csv", "--model", name])
        assert args.model == name
    with pytest.raises(ValueError, match="'sls'"):
        make_misfit(d, "maxwell")


@pytest.mark.slow  # ~25 s: a 5-parameter fit; the default run checks the declared parameters
def test_a_maxwell_arm_fit_recovers_its_relaxation_time():
    """A synthetic record of a neo-Hookean spring beside a Maxwell arm (1 % agarose spring
    and viscosity, lambda = 0.2 us, 0.2 % noise) fitted through the same engine as the Kelvin-Voigt gels,
    from a start 30-50 % off: G, mu and lambda inside their 95 % Laplace intervals."""
    from imrax import rheometry as rh

    G, _, mu, R0 = TABLE_I[("agarose-1.0", "nh")]
    b = _with_gel(
        imrax.preset("agarose-1.0-nh", gas="polytropic"), imrax.NeoHookeanMaxwellArm(G, mu, 2e-7)
    )
    t = 0.2e-6 * np.arange(128)
    R = rh.simulate_record(b, t, offset=-0.5e-6, rtol=1e-10, atol=1e-12, solver="Tsit5")
    Rn = R + 0.002 * R.max() * np.random.default_rng(0).standard_normal(128)
    keep = R > 0.01 * R.max()
    d = rh.from_arrays(t[keep], Rn[keep], name="maxwell-arm")
    init = {
        "shear_modulus": 1.3 * G,
        "viscosity": 0.8 * mu,
        "relaxation_time": 3e-7,
        "R0": 1.05 * R0,
        "t_offset": -0.4e-6,
    }
    res = rh.fit(
        d,
        _with_gel(b, imrax.NeoHookeanMaxwellArm(1.3 * G, 0.8 * mu, 3e-7)),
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
