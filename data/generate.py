"""Generate the synthetic camera-like records of the four Table I cases (deterministic).

    python data/generate.py            # writes data/<preset>.csv and data/truth.json

Each record is what an ultra-high-speed camera would give for the histotripsy bubble of
one Table I case (Mancia et al. 2021), simulated by imrax:

- 256 frames at 5 Mfps (interframe time 0.2 us, 51.2 us in all);
- the camera's clock is not the pulse's: frame k is at simulation time
  t_offset + k * 0.2 us, with t_offset drawn uniformly in [-2, 0] us (the camera starts up
  to 2 us before the pulse); the file's t_s is the camera clock, t_s = k * 0.2 us;
- Gaussian noise of standard deviation 1 % of the true maximum radius on every radius;
- a bubble smaller than 4 noise standard deviations (6.0 um in the 0.3 % gel, 4.7 um in
  the 1 % gel) is not detected: its radius is written as NaN (this is the nucleus before
  the pulse, and the bubble from just before the first collapse on; at 4 sigma a noisy
  radius is negative with probability 3e-5, i.e. never in these records).

Forward model: `imrax.preset(name, gas="energy", n_points=25)` (Keller-Miksis, advanced
time; energy equation; the paper's pulse and medium), solved with Kvaerno5 at
rtol = 1e-8, atol = 1e-10 (tighter than the fits' default 1e-6, so that the records are
not made with the fitter's own discretisation). The random numbers come from
`numpy.random.default_rng(SEED)`, one generator for all records, drawn in the order of
`PRESETS` (offset first, then the 256 noise values).
"""

from __future__ import annotations

import json
import pathlib
import sys

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import imrax  # noqa: E402

SEED = 20210601
N_FRAMES = 256
FRAME_INTERVAL = 0.2e-6  # 5 Mfps
OFFSET_RANGE = (-2e-6, 0.0)
NOISE = 0.01  # of R_max
DETECTION_SIGMAS = 4.0
RTOL, ATOL = 1e-8, 1e-10
PRESETS = ("agarose-0.3-nh", "agarose-0.3-qlkv", "agarose-1.0-nh", "agarose-1.0-qlkv")


def film(bubble, t_offset: float, rng: np.random.Generator):
    """What the camera records of `bubble` (also used by `data/generate_series.py`): camera
    times [s], measured radii [m] (NaN where not detected), true R_max, noise sigma and the
    detection mask. Draws the `N_FRAMES` noise values from `rng`."""
    t_cam = FRAME_INTERVAL * np.arange(N_FRAMES)
    t_sim = np.clip(t_cam + t_offset, 0.0, None)
    tr = imrax.simulate(
        bubble, float(t_sim[-1]), ts=t_sim, rtol=RTOL, atol=ATOL, max_steps=200_000, throw=True
    )
    R_true = np.asarray(tr.R)
    R_max = float(R_true.max())
    sigma = NOISE * R_max
    noisy = R_true + sigma * rng.standard_normal(N_FRAMES)
    detected = R_true >= DETECTION_SIGMAS * sigma
    return t_cam, np.where(detected, noisy, np.nan), R_max, sigma, detected


def make_record(name: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, dict]:
    """One record: camera times [s], measured radii [m] (NaN where not detected), truth."""
    bubble = imrax.preset(name, gas="energy", n_points=25)
    t_offset = float(rng.uniform(*OFFSET_RANGE))
    t_cam, R_meas, R_max, sigma, detected = film(bubble, t_offset, rng)
    gel, model = name.rsplit("-", 1)
    G, alpha, mu, R0 = imrax.presets.TABLE_I[(gel, model)]
    truth = {
        "preset": name,
        "model": model,
        "shear_modulus": G,
        "stiffening": alpha,
        "viscosity": mu,
        "R0": R0,
        "t_offset": t_offset,
        "R_max_true_m": R_max,
        "noise_sigma_m": sigma,
        "detection_limit_m": DETECTION_SIGMAS * sigma,
        "frames": N_FRAMES,
        "frames_detected": int(detected.sum()),
        "frame_interval_s": FRAME_INTERVAL,
    }
    return t_cam, R_meas, truth


def main(out_dir: pathlib.Path) -> None:
    rng = np.random.default_rng(SEED)
    truths = {}
    for name in PRESETS:
        t, R, truth = make_record(name, rng)
        path = out_dir / f"{name}.csv"
        with open(path, "w") as f:
            f.write("t_s,R_m\n")
            for ti, Ri in zip(t, R):
                f.write(f"{ti:.10e},{'NaN' if not np.isfinite(Ri) else f'{Ri:.10e}'}\n")
        truths[name] = truth
        print(
            f"{path}: {truth['frames_detected']} frames detected, "
            f"t_offset = {truth['t_offset'] * 1e6:.4f} us, R_max = "
            f"{truth['R_max_true_m'] * 1e6:.2f} um"
        )
    meta = {
        "generator": "data/generate.py",
        "seed": SEED,
        "imrax_version": imrax.__version__,
        "forward_model": "imrax.preset(name, gas='energy', n_points=25); Kvaerno5, "
        f"rtol={RTOL}, atol={ATOL}",
        "camera": f"{N_FRAMES} frames at {1 / FRAME_INTERVAL / 1e6:g} Mfps; record clock "
        "t_s = k * interframe; simulation time = t_s + t_offset",
        "noise": f"Gaussian, sigma = {NOISE:g} * R_max (true)",
        "detection": f"R_true < {DETECTION_SIGMAS:g} sigma written as NaN",
        "records": truths,
    }
    (out_dir / "truth.json").write_text(json.dumps(meta, indent=2) + "\n")
    print(f"{out_dir / 'truth.json'}")


if __name__ == "__main__":
    main(pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else pathlib.Path(__file__).parent)
