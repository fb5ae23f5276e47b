"""Tests of the progress lines of long work (`imrax._progress`): when a line is printed, the
time left it estimates (exact for work at a constant pace), and that the samplers report
through it without changing a draw."""

from __future__ import annotations

import io
import re

import jax.numpy as jnp
import numpy as np
import pytest

from imrax._progress import ProfileProgress, Progress, format_seconds
from imrax.rheometry import posterior as post
from imrax.rheometry.transforms import AffineTransform, ParameterSpace


class _Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_progress_prints_at_most_every_interval_with_the_time_left():
    """Work at a constant pace (2 % a second): the first line comes `every` seconds after
    the start, none between, and each says the elapsed time and the exact time left
    (the pace measured from the first update); the final line says done."""
    clock, out = _Clock(), io.StringIO()
    pr = Progress("posterior", every=10.0, stream=out, clock=clock)
    for k in range(1, 50):
        clock.t = 100.0 + k
        pr.update(0.02 * k, f"step {k}")
    lines = out.getvalue().splitlines()
    assert len(lines) == 4  # at 10, 20, 30, 40 s
    assert lines[0] == "imrax: posterior: step 10; 10 s elapsed, about 40 s left"
    assert lines[3] == "imrax: posterior: step 40; 40 s elapsed, about 10 s left"
    pr.update(1.0, "step 50", final=True)
    assert out.getvalue().splitlines()[-1] == "imrax: posterior: step 50; 49 s elapsed, done"
    assert format_seconds(185) == "3 min 05 s" and format_seconds(3720) == "1 h 02 min"
    with pytest.raises(ValueError, match="`every`"):
        Progress("x", every=-1.0)


def test_profile_progress_estimates_from_the_finished_profiles():
    """Three profiles, the first of 10 re-fits at 1 s each: during the second, the time
    left is its remaining points plus one more profile of 10, at the measured pace."""
    clock, out = _Clock(), io.StringIO()
    pp = ProfileProgress(Progress("profile", every=0.0, stream=out, clock=clock), 3)
    pp.begin("G")
    for _ in range(10):
        clock.t += 1.0
        pp.point()
    pp.begin("mu")
    for _ in range(4):
        clock.t += 1.0
        pp.point()
    last = out.getvalue().splitlines()[-1]
    # 14 re-fits done in 14 s (the pace from the first, 13 s for 13): 6 + 10 left
    assert last == "imrax: profile: mu (2 of 3), grid point 4; 14 s elapsed, about 16 s left"
    pp.end()
    assert out.getvalue().splitlines()[-1].endswith(": 2 profiles; 14 s elapsed, done")


def _linear():
    rng = np.random.default_rng(1)
    A = rng.standard_normal((40, 3))
    b = A @ np.array([0.3, -1.0, 2.0]) + 0.5 * rng.standard_normal(40)
    Aj, bj = jnp.asarray(A), jnp.asarray(b)
    z = np.linalg.lstsq(A, b, rcond=None)[0]
    space = ParameterSpace(("a", "b", "c"), (AffineTransform(0.0, 1.0),) * 3)
    return (lambda u: Aj @ u - bj), z, space, {k: post.Flat() for k in space.names}


_TIME = r"(\d+ h \d\d min|\d+ min \d\d s|\d+ s)"
_LINE = re.compile(
    rf"^imrax: posterior: (.*); {_TIME} elapsed, (about {_TIME} left|done|time left not yet known)$"
)


def test_nuts_reports_warmup_and_draws_without_changing_them():
    """NUTS with a progress reporter (printing every report): one line per iteration,
    warm-up then draws, each with the elapsed time and (after the first) the time left;
    the last says done; the draws are those of the run without it."""
    fn, z, space, flat = _linear()
    nuts = post.NUTS(chains=2, warmup=20, draws=10)
    out = io.StringIO()
    kw = dict(priors=flat, sigma=0.5, seed=3, sampler=nuts)
    quiet = post.sample_least_squares(fn, z, space, **kw)
    told = post.sample_least_squares(
        fn, z, space, progress=Progress("posterior", every=0.0, stream=out), **kw
    )
    np.testing.assert_array_equal(told.z, quiet.z)
    lines = out.getvalue().splitlines()
    assert len(lines) == 30 and all(_LINE.match(s) for s in lines), lines[:3]
    assert lines[0].startswith("imrax: posterior: warm-up 1/20;")
    assert lines[19].startswith("imrax: posterior: warm-up 20/20;")
    assert lines[20].startswith("imrax: posterior: warm-up 20/20, draws 1/10;")
    assert all("left" in s for s in lines[1:-1]) and lines[-1].endswith("done")


def test_smc_reports_stages_and_tempering_level_without_changing_them():
    """SMC with a progress reporter: one line per stage with its tempering level, rising
    to 1, the time left, and done at the end; the draws are those of the run without."""
    fn, z, space, flat = _linear()
    smc = post.SMC(runs=2, particles=64, reference_points=None)
    out = io.StringIO()
    kw = dict(priors=flat, seed=4, sampler=smc)
    quiet = post.sample_least_squares(fn, z, space, **kw)
    told = post.sample_least_squares(
        fn, z, space, progress=Progress("posterior", every=0.0, stream=out), **kw
    )
    np.testing.assert_array_equal(told.z, quiet.z)
    lines = out.getvalue().splitlines()
    assert len(lines) == max(told.settings["stages"]) + 1 and all(_LINE.match(s) for s in lines)
    levels = [float(re.search(r"tempering level ([0-9.e-]+)", s).group(1)) for s in lines]
    assert np.all(np.diff(levels) >= 0) and levels[-1] == 1.0 and levels[0] < 1.0
    assert lines[0].startswith("imrax: posterior: stage 1, tempering level")
    assert "left" in lines[-2] and lines[-1].endswith("done")
