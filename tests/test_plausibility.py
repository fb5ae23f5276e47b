"""Plausibility of units before any solve (issue 34 item 2) and one-line reading errors
(item 3): a record in the wrong unit, a binary file and an implausible `--init` value each
get one line naming the file or value, the problem and the fix, exit status 2, and no
output written."""

import glob
import os

import numpy as np
import pytest

from imrax.cli import main
from imrax.rheometry import from_arrays, load_csv
from imrax.rheometry.plausibility import (
    RECORD_RANGES,
    check_initial_values,
    check_record_units,
)

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _record_rows(n=80):
    """A laser-like record: 2 Mfps, R_max 120 um (t in s, R in m)."""
    t = np.arange(n) * 0.5e-6
    R = 120e-6 * (0.15 + 0.85 * np.abs(np.cos(np.linspace(0.0, 4.0, n))))
    return t, R


def _write(path, t, R):
    with open(path, "w") as f:
        f.write("t_s,R_m\n")
        for a, b in zip(t, R):
            f.write(f"{float(a)!r},{float(b)!r}\n")
    return str(path)


def test_stored_records_are_plausible():
    """Every record of data/ (histotripsy, synthetic) and of the series passes."""
    files = sorted(glob.glob(os.path.join(REPO, "data", "**", "p*.csv"), recursive=True))
    files += sorted(glob.glob(os.path.join(REPO, "data", "agarose-*.csv")))
    assert len(files) >= 44
    for f in files:
        check_record_units(load_csv(f))


def test_um_read_as_m_names_micrometres():
    t, R = _record_rows()
    data = from_arrays(t, R * 1e6, name="rec")  # the numbers 18-120 read as metres
    with pytest.raises(ValueError) as e:
        check_record_units(data, cli=True)
    msg = str(e.value)
    assert "R_max = 120 m" in msg and "micrometres" in msg and "--radius-unit um" in msg
    with pytest.raises(ValueError, match=r"radius_unit='um'"):  # the Python wording
        check_record_units(data)
    # in mm already: R_max 0.12 m read from "120 mm"? 120 um written as mm gives 0.12 m too
    with pytest.raises(ValueError, match=r"micrometres: pass --radius-unit um"):
        check_record_units(from_arrays(t, R * 1e3), radius_unit="mm", cli=True)


@pytest.mark.parametrize(
    ("scale", "unit", "word"),
    [(1e3, "ms", "milliseconds"), (1e6, "us", "microseconds")],
)
def test_times_in_another_unit_are_named(scale, unit, word):
    t, R = _record_rows()
    data = from_arrays(t * scale, R)
    with pytest.raises(ValueError, match=rf"frames .* s apart.*{word}: pass --time-unit {unit}"):
        check_record_units(data, cli=True)


def test_ranges_edges():
    lo, hi = RECORD_RANGES["R_max"]
    t, R = _record_rows()
    check_record_units(from_arrays(t, R / R.max() * lo))
    check_record_units(from_arrays(t, R / R.max() * hi))
    with pytest.raises(ValueError, match="not a cavitation bubble's"):
        check_record_units(from_arrays(t, R / R.max() * hi * 1.01))


@pytest.mark.parametrize(
    ("init", "pattern"),
    [
        ({"R0": 0.3}, r"--init R0=0.3 m .*if it is in um, pass --init R0=3e-07"),
        ({"viscosity": 500.0}, r"--init mu=500 Pa s .*mPa s, pass --init mu=0.5"),
        ({"t_offset": 2.0}, r"--init t_offset=2 s .*us, pass --init t_offset=2e-06"),
        ({"shear_modulus": 1e12}, r"--init G=1e\+12 Pa is outside .*\(1 to 1e\+08 Pa\)"),
        ({"stiffening": -1.0}, r"--init alpha=-1 is outside"),
    ],
)
def test_implausible_init_values(init, pattern):
    with pytest.raises(ValueError, match=pattern):
        check_initial_values(init, cli=True)


def test_plausible_init_values_pass():
    check_initial_values(
        {"shear_modulus": 7.5e3, "stiffening": 0.0, "viscosity": 0.15, "R0": 1.3e-6},
        cli=True,
    )
    check_initial_values({"shear_modulus": 0.0, "t_offset": -2e-6, "unknown": 1e9})


def _one_line_refusal(capsys, argv, out, *needles):
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("imrax fit: error:")]
    assert rc == 2, err
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0], lines[0]
    assert not os.path.exists(out)
    return lines[0]


def test_cli_um_as_m_record(tmp_path, capsys):
    t, R = _record_rows()
    path = _write(tmp_path / "um_as_m.csv", t, R * 1e6)
    out = str(tmp_path / "fit.json")
    _one_line_refusal(
        capsys,
        ["fit", path, "--out", out],
        out,
        "um_as_m.csv",
        "R_max = 120 m",
        "--radius-unit um",
        "--trust-units",
    )


def test_cli_ms_as_s_record(tmp_path, capsys):
    t, R = _record_rows()
    path = _write(tmp_path / "ms_as_s.csv", t * 1e3, R)
    out = str(tmp_path / "fit.json")
    _one_line_refusal(
        capsys,
        ["fit", path, "--scene", "laser", "--out", out],
        out,
        "ms_as_s.csv",
        "s apart",
        "--time-unit ms",
    )


def test_cli_binary_file(tmp_path, capsys):
    path = tmp_path / "camera.bin"
    path.write_bytes(bytes([0xA4, 0x00, 0xFF, 0x10]) * 64)
    out = str(tmp_path / "fit.json")
    line = _one_line_refusal(
        capsys,
        ["fit", str(path), "--out", out],
        out,
        "camera.bin",
        "is not a text CSV",
        "header t_s,R_m",
    )
    assert line.count("'utf-8' codec") == 1


def test_cli_implausible_init(tmp_path, capsys):
    t, R = _record_rows()
    path = _write(tmp_path / "rec.csv", t, R)
    out = str(tmp_path / "fit.json")
    _one_line_refusal(
        capsys,
        ["fit", path, "--init", "R0=0.3", "--out", out],
        out,
        "--init R0=0.3",
        "pass --init R0=3e-07",
    )


def test_cli_series_record_in_wrong_unit(tmp_path, capsys):
    t, R = _record_rows()
    a = _write(tmp_path / "a.csv", t, R)
    b = _write(tmp_path / "b.csv", t, R * 1e6)
    out = str(tmp_path / "fit.json")
    _one_line_refusal(
        capsys,
        ["fit", a, b, "--amplitudes=-20e6,-24e6", "--out", out],
        out,
        "b.csv",
        "--radius-unit um",
    )
