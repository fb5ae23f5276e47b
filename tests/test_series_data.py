"""The stored pressure series (data/series/): complete, consistent with truth.json, and
reproduced by their generator (one record re-simulated here; the random draws replayed)."""

import csv
import importlib.util
import json
import pathlib

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1] / "data"
SERIES = ROOT / "series"


def _generator():
    spec = importlib.util.spec_from_file_location("generate_series", ROOT / "generate_series.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _manifest(name):
    with open(SERIES / name / "manifest.csv") as f:
        return list(csv.DictReader(f))


def test_manifests_list_every_record_with_its_amplitude():
    meta = json.loads((SERIES / "truth.json").read_text())
    gen = _generator()
    assert set(meta["series"]) == set(gen.PRESETS)
    for name, s in meta["series"].items():
        rows = _manifest(name)
        assert [r["file"] for r in rows] == [r["file"] for r in s["records"]]
        amps = sorted({float(r["amplitude_Pa"]) for r in rows})
        assert amps == sorted(gen.AMPLITUDES) and len(rows) == 2 * len(amps)
        for r in rows:
            d = np.genfromtxt(SERIES / name / r["file"], delimiter=",", names=True)
            assert d.shape == (gen.N_FRAMES,)
            assert np.all(np.isnan(d["R_m"]) | (d["R_m"] > 0))


@pytest.mark.slow  # 23 s (an energy-equation solve at rtol 1e-8); the same check as the
# single records' provenance, run with `pytest -m slow`
def test_one_record_is_reproduced_by_the_generator():
    """The last record of the 1 % QLKV series (the 40th draw sequence): replay the random
    draws of the 39 records before it, simulate it, and compare with the file."""
    gen = _generator()
    rng = np.random.default_rng(gen.SEED)
    n_before = len(gen.PRESETS) * len(gen.AMPLITUDES) * gen.COPIES - 1
    for _ in range(n_before):  # each record draws: ln R0 deviate, offset, N_FRAMES noise
        rng.standard_normal()
        rng.uniform(*gen.OFFSET_RANGE)
        rng.standard_normal(gen.N_FRAMES)
    t, R, truth = gen.make_record("agarose-1.0-qlkv", gen.AMPLITUDES[-1], rng)
    stored = json.loads((SERIES / "truth.json").read_text())
    rec = stored["series"]["agarose-1.0-qlkv"]["records"][-1]
    assert truth["R0"] == pytest.approx(rec["R0"], rel=1e-12)
    assert truth["t_offset"] == pytest.approx(rec["t_offset"], rel=1e-12)
    d = np.genfromtxt(SERIES / "agarose-1.0-qlkv" / rec["file"], delimiter=",", names=True)
    np.testing.assert_array_equal(np.isnan(d["R_m"]), np.isnan(R))
    ok = ~np.isnan(R)
    np.testing.assert_allclose(d["R_m"][ok], R[ok], rtol=1e-7)
