"""Generate synthetic pressure series of the four Table I cases (deterministic).

    python data/generate_series.py      # writes data/series/<preset>/{manifest.csv, *.csv}
                                        # and data/series/truth.json

A rheometry experiment films many bubbles, driven at several pulse amplitudes. Each series
here is what such an experiment would give for one Table I case (Mancia et al. 2021),
simulated by imrax, with the camera of the single records (`data/generate.py`):

- 2 records at each of 5 pulse amplitudes, -12, -16, -20, -24 and -30 MPa (f = 1 MHz,
  n = 3.7, the paper's pulse shape), 10 records per gel model;
- each bubble its own nucleus: R0 drawn log-normally around the Table I value,
  ln R0 ~ N(ln R0_TableI, 0.25^2) (a spread of about +-25 %);
- 256 frames at 5 Mfps; the camera's clock is not the pulse's: frame k is at simulation
  time t_offset + k * 0.2 us, t_offset uniform in [-2, 0] us, drawn per record;
- Gaussian noise of 1 % of that record's true maximum radius on every radius; a bubble
  smaller than 4 noise standard deviations is not detected (NaN).

Forward model: `imrax.preset(name, gas="energy", n_points=25, amplitude=..., R0=...)`,
Kvaerno5 at rtol 1e-8, atol 1e-10. Random numbers: `numpy.random.default_rng(SEED)`, one
generator, drawn preset by preset (in `PRESETS` order), record by record (amplitudes in
order, two records each): first ln R0's normal deviate, then the offset, then the 256 noise
values.

Each folder's `manifest.csv` (header `file,amplitude_Pa`, paths relative to it) lists the
records with their known pulse amplitude, the format `imrax fit MANIFEST.csv` is to read;
the nuclei and offsets are the unknowns, in `truth.json` only.
"""

from __future__ import annotations

import json
import pathlib
import sys

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import imrax  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).parent))
import generate as _single  # noqa: E402  (the single records' camera: data/generate.py)

SEED = 20261216
AMPLITUDES = (-12e6, -16e6, -20e6, -24e6, -30e6)
COPIES = 2
R0_LOG_SD = 0.25
# The camera, clock, noise and solver settings of the single records (data/generate.py).
N_FRAMES = _single.N_FRAMES
FRAME_INTERVAL = _single.FRAME_INTERVAL  # 5 Mfps
OFFSET_RANGE = _single.OFFSET_RANGE
NOISE = _single.NOISE  # of R_max
DETECTION_SIGMAS = _single.DETECTION_SIGMAS
RTOL, ATOL = _single.RTOL, _single.ATOL
PRESETS = ("agarose-0.3-nh", "agarose-0.3-qlkv", "agarose-1.0-nh", "agarose-1.0-qlkv")


def make_record(name, amplitude, rng):
    """One record: camera times [s], measured radii [m] (NaN where not detected), truth."""
    gel, model = name.rsplit("-", 1)
    G, alpha, mu, R0_table = imrax.presets.TABLE_I[(gel, model)]
    R0 = float(R0_table * np.exp(R0_LOG_SD * rng.standard_normal()))
    t_offset = float(rng.uniform(*OFFSET_RANGE))
    bubble = imrax.preset(name, gas="energy", n_points=25, amplitude=amplitude, R0=R0)
    t_cam, R_meas, R_max, sigma, detected = _single.film(bubble, t_offset, rng)
    truth = {
        "amplitude_Pa": amplitude,
        "R0": R0,
        "t_offset": t_offset,
        "R_max_true_m": R_max,
        "noise_sigma_m": sigma,
        "frames_detected": int(detected.sum()),
    }
    return t_cam, R_meas, truth


def main(out_dir: pathlib.Path) -> None:
    rng = np.random.default_rng(SEED)
    series = {}
    for name in PRESETS:
        folder = out_dir / name
        folder.mkdir(parents=True, exist_ok=True)
        gel, model = name.rsplit("-", 1)
        G, alpha, mu, R0_table = imrax.presets.TABLE_I[(gel, model)]
        rows, records = [], []
        for a in AMPLITUDES:
            for c in range(COPIES):
                t, R, truth = make_record(name, a, rng)
                fname = f"p{abs(a) / 1e6:02.0f}MPa_{c + 1}.csv"
                with open(folder / fname, "w") as f:
                    f.write("t_s,R_m\n")
                    for ti, Ri in zip(t, R):
                        f.write(f"{ti:.10e},{'NaN' if not np.isfinite(Ri) else f'{Ri:.10e}'}\n")
                rows.append(f"{fname},{a:.6e}")
                records.append({"file": fname, **truth})
                print(
                    f"{folder / fname}: R0 {truth['R0'] * 1e6:.3f} um, R_max "
                    f"{truth['R_max_true_m'] * 1e6:.2f} um, {truth['frames_detected']} "
                    f"frames detected",
                    flush=True,
                )
        (folder / "manifest.csv").write_text("file,amplitude_Pa\n" + "\n".join(rows) + "\n")
        series[name] = {
            "model": model,
            "shear_modulus": G,
            "stiffening": alpha,
            "viscosity": mu,
            "R0_median": R0_table,
            "records": records,
        }
    meta = {
        "generator": "data/generate_series.py",
        "seed": SEED,
        "imrax_version": imrax.__version__,
        "forward_model": "imrax.preset(name, gas='energy', n_points=25, amplitude=a, R0=R0); "
        f"Kvaerno5, rtol={RTOL}, atol={ATOL}",
        "design": f"{COPIES} records at each of {[a / 1e6 for a in AMPLITUDES]} MPa",
        "nuclei": f"ln R0 ~ N(ln R0_TableI, {R0_LOG_SD}^2)",
        "camera": f"{N_FRAMES} frames at {1 / FRAME_INTERVAL / 1e6:g} Mfps; t_s = k * "
        "interframe; simulation time = t_s + t_offset, t_offset uniform in "
        f"[{OFFSET_RANGE[0] * 1e6:g}, {OFFSET_RANGE[1] * 1e6:g}] us",
        "noise": f"Gaussian, sigma = {NOISE:g} * R_max (true, per record)",
        "detection": f"R_true < {DETECTION_SIGMAS:g} sigma written as NaN",
        "series": series,
    }
    (out_dir / "truth.json").write_text(json.dumps(meta, indent=2) + "\n")
    print(out_dir / "truth.json")


if __name__ == "__main__":
    here = pathlib.Path(__file__).parent
    main(pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else here / "series")
