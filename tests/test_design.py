"""The experiment-design tool (`imrax.rheometry.design`): its Cramer-Rao standard errors from
an independent derivative (central finite differences of the residuals on frames built here
from the documented definition), the algebra of independent records, and bad input."""

import math
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest

import imrax
from imrax import rheometry
from imrax.rheometry import design

GAS = "polytropic"  # the cheapest scene: the algebra does not depend on the gas model
KW = dict(frame_rate=2e6, noise=0.02, rtol=1e-10, atol=1e-12)
AMPS = [-24e6]


@pytest.fixture(scope="module")
def nh():
    return imrax.preset("agarose-1.0-nh", gas=GAS)


@pytest.fixture(scope="module")
def report(nh):
    return design.cramer_rao(nh, AMPS, **KW)


def _fd_fisher(bubble, amplitude, names, h=1e-3):
    """J'J of one record from central differences of `rheometry.residuals`, frames at
    t = j / frame_rate up to the first collapse, residuals
    in units of noise * R_max."""
    b = imrax.with_parameters(bubble, amplitude=amplitude)
    tr = imrax.simulate(
        b, 80e-6, n_save=4001, rtol=KW["rtol"], atol=KW["atol"], max_steps=50_000, save_steps=True
    )
    R_max, t_c = float(tr.max_radius()[0]), float(tr.first_collapse()[1])
    t = np.arange(0.0, t_c, 1.0 / KW["frame_rate"])
    R = np.asarray(
        imrax.simulate(b, float(t[-1]), ts=t, rtol=KW["rtol"], atol=KW["atol"], max_steps=50_000).R
    )
    sigma = KW["noise"] * R_max
    data = rheometry.from_arrays(t, R, weights=np.full(t.size, (float(R.max()) / sigma) ** 2))
    m = rheometry.make_misfit(
        data, b, fit=names, window="all", rtol=KW["rtol"], atol=KW["atol"], max_steps=50_000
    )
    truth = {n: float(v) for n, v in zip(names, [31e3, 0.15, 1.3e-6, 0.0])}
    z0 = np.asarray(m.space.to_unconstrained(truth))
    cols = []
    for i in range(z0.size):
        e = np.zeros_like(z0)
        e[i] = h
        rp = np.asarray(rheometry.residuals(jnp.asarray(z0 + e), m))
        rm = np.asarray(rheometry.residuals(jnp.asarray(z0 - e), m))
        cols.append((rp - rm) / (2 * h))
    J = np.stack(cols, axis=1)
    return J.T @ J, t.size


def test_standard_errors_match_finite_difference_fisher(nh, report):
    names = ("shear_modulus", "viscosity", "R0", "t_offset")
    assert report.shared == ("shear_modulus", "viscosity")
    info = np.zeros((2, 2))
    for k, a in enumerate(AMPS):
        F, n = _fd_fisher(nh, a, names)
        assert report.records[k].n_frames == n
        A, B, D = F[:2, :2], F[:2, 2:], F[2:, 2:]
        info += A - B @ np.linalg.solve(D, B.T)
    se = np.sqrt(np.diag(np.linalg.inv(info)))
    np.testing.assert_allclose(report.se, se, rtol=0.02)
    # Both moduli of a neo-Hookean gel are identified by one record at 2 % noise.
    assert report.unidentified() == []
    assert report.rel_se("G") == pytest.approx(report.se[0])  # log coordinate


def test_copies_add_information(nh, report):
    """Two records per amplitude, each with its own nucleus and offset: the shared
    information doubles, so every shared standard error shrinks by sqrt(2) exactly."""
    two = design.cramer_rao(nh, AMPS, copies=2, **KW)
    np.testing.assert_allclose(np.asarray(two.se) * math.sqrt(2), report.se, rtol=1e-9)
    # and the best-identified combination is listed first, with the smaller error
    (_, se_best), (_, se_worst) = two.combinations
    assert se_best <= se_worst
    assert report.to_json()["parameters"][0]["name"] == "shear_modulus"


def test_bad_input_names_the_argument(nh):
    with pytest.raises(ValueError, match="`amplitudes` repeats"):
        design.cramer_rao(nh, [-20e6, -20e6])
    with pytest.raises(ValueError, match="`noise`"):
        design.cramer_rao(nh, [-20e6], noise=-0.01)
    with pytest.raises(ValueError, match="`copies`"):
        design.cramer_rao(nh, [-20e6], copies=0)
    with pytest.raises(ValueError, match="cannot plan for"):
        design.cramer_rao(nh, [-20e6], shared=("stiffening",))
    laser = imrax.scenes.laser_bubble(385e-6, 40e-6, imrax.NeoHookean(3e3, 0.2))
    with pytest.raises(ValueError, match="no pulse amplitude"):
        design.cramer_rao(laser, [-20e6])


@pytest.mark.slow  # ~18 s: the command's printing; the numbers it prints are the report's,
# checked against a finite-difference Fisher matrix in the default run
def test_cli_prints_the_table_and_rejects_bad_lists(report):
    """`imrax design` on the same scene (served from the program cache the fixture filled)
    prints the same standard errors; a malformed list is one line on stderr, status 2."""
    cmd = [
        sys.executable,
        "-m",
        "imrax",
        "design",
        "--preset",
        "agarose-1.0-nh",
        "--gas",
        GAS,
        "--amplitudes=-24e6",
        "--frame-rate",
        "2e6",
        "--noise",
        "0.02",
    ]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    table = p.stdout.split("combinations")[0]  # the parameter rows (not the products)
    rows = {ln.split()[0]: ln.split() for ln in table.splitlines() if ln.split()}
    for label, name in (("G", "shear_modulus"), ("mu", "viscosity")):
        printed = float(rows[label][3]) / 100  # 'G  truth  se  rel %  identified'
        assert printed == pytest.approx(report.rel_se(name), rel=0.01)
    bad = subprocess.run(cmd[:6] + ["--amplitudes=-20e6,x"], capture_output=True, text=True)
    assert bad.returncode == 2
    assert "--amplitudes" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_joint_misfit_takes_one_template_per_record(nh):
    """A histotripsy series: each record keeps its own pulse amplitude in the stacked
    misfit; a wrong number of templates is an error naming `model`."""
    from imrax.rheometry import problem

    t = np.linspace(0.0, 10e-6, 21)
    recs = [
        rheometry.from_arrays(t, 1e-6 + 1e-5 * np.sin(np.pi * t / 10e-6) + 1e-7) for _ in range(2)
    ]
    models = [imrax.with_parameters(nh, amplitude=a) for a in (-20e6, -28e6)]
    jm = problem.make_joint_misfit(recs, models, shared=("G", "mu"), local=("R0", "t_offset"))
    np.testing.assert_array_equal(np.asarray(jm.stacked.bubble.forcing.amplitude), [-20e6, -28e6])
    with pytest.raises(ValueError, match="`model` holds 1 templates for 2 records"):
        problem.make_joint_misfit(recs, models[:1], shared=("G", "mu"), local=("R0", "t_offset"))
