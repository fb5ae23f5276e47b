"""The `imrax` command line: output, and one-line errors with exit status 2."""

import subprocess
import sys

import numpy as np
import pytest

from imrax.cli import main


def test_simulate_writes_csv_and_prints_summary(tmp_path, capsys):
    out = tmp_path / "run.csv"
    rc = main(
        [
            "simulate",
            "--preset",
            "agarose-1.0-qlkv",
            "--gas",
            "polytropic",
            "--t-end",
            "25e-6",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "R_max" in text and "first collapse" in text
    with open(out) as f:
        assert f.readline().strip() == "t_s,R_m,Rdot_m_s,p_b_Pa"
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape[1] == 4 and data[0, 1] == pytest.approx(1.3e-6)
    rmax_printed = float(text.split("R_max")[1].split()[0])
    assert rmax_printed == pytest.approx(data[:, 1].max() * 1e6, rel=1e-3)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["simulate", "--set", "foo=1"], "valid names"),
        (["simulate", "--set", "shear_modulus=-5"], "shear_modulus"),
        (["simulate", "--set", "shear_modulus"], "NAME=VALUE"),
        (["simulate", "--set", "shear_modulus=abc"], "not a number"),
        (["simulate", "--t-end", "-1"], "t_end"),
        (["simulate", "--points", "2"], "n_points"),
        (["simulate", "--rtol", "5"], "rtol"),
        (["simulate", "--solver", "Euler2"], "solver"),
    ],
)
def test_user_errors_are_one_line_exit_2(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and "Traceback" not in err


def test_refuses_to_overwrite_without_force(tmp_path, capsys):
    out = tmp_path / "mine.csv"
    out.write_text("precious\n")
    assert main(["simulate", "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert out.read_text() == "precious\n"


def test_unknown_preset_via_subprocess():
    p = subprocess.run(
        [sys.executable, "-m", "imrax", "simulate", "--preset", "nope"],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and "invalid choice" in p.stderr


def test_imports_are_lazy():
    """Building the CLI parser imports neither jax nor the inversion stack nor matplotlib;
    building and solving a scene does not import the inversion stack or matplotlib."""
    code = (
        "import sys\n"
        "import imrax.cli\n"
        "imrax.cli.build_parser()\n"
        "heavy = ('jax', 'equinox', 'diffrax', 'optax', 'matplotlib', 'imrax.rheometry.fit')\n"
        "assert not [m for m in heavy if m in sys.modules], [m for m in heavy if m in sys.modules]\n"
        "import jax; jax.config.update('jax_enable_x64', True)\n"
        "import imrax\n"
        "b = imrax.preset('agarose-0.3-qlkv', gas='polytropic')\n"
        "heavy = ('optax', 'matplotlib', 'imrax.rheometry.fit', 'imrax.rheometry.data')\n"
        "assert not [m for m in heavy if m in sys.modules], [m for m in heavy if m in sys.modules]\n"
        "assert callable(imrax.simulate) and imrax.rheometry.fit.__module__ == 'imrax.rheometry.fit'\n"
        "assert 'optax' in sys.modules\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr


def test_negative_amplitude_lists_parse_without_equals():
    """`--amplitudes -20e6,-30e6` reaches `imrax design` as the list (argparse alone would
    take the negative list for an option); other arguments are untouched."""
    from imrax import cli

    argv = ["design", "--amplitudes", "-20e6,-30e6", "--noise", "0.02", "--set", "R0=1e-6"]
    args = cli.build_parser().parse_args(cli._main._negative_lists(argv))
    assert args.amplitudes == "-20e6,-30e6" and args.noise == 0.02
    assert cli._main._negative_lists(["fit", "-", "--amplitudes"]) == ["fit", "-", "--amplitudes"]


def test_without_matplotlib_a_plot_fails_first_and_says_how_to_install(
    tmp_path, capsys, monkeypatch
):
    """matplotlib is the optional `plot` extra: with it missing, `imrax fit --plot` stops
    before the fit with one line naming the extra, and `imrax reproduce` before simulating;
    a fit without --plot does not need it."""
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # `import matplotlib` raises
    record = tmp_path / "r.csv"
    record.write_text("t_s,R_m\n0,1e-6\n1e-7,2e-6\n2e-7,3e-6\n")
    rc = main(["fit", str(record), "--plot", str(tmp_path / "fit.png")])
    err = capsys.readouterr().err
    assert rc == 2 and "pip install 'imrax[plot]'" in err and "--plot" in err
    assert not (tmp_path / "fit.png").exists()
    rc = main(["reproduce", "--out", str(tmp_path / "figs")])
    err = capsys.readouterr().err
    assert rc == 2 and "imrax[plot]" in err and not (tmp_path / "figs").exists()


def test_without_blackjax_the_posterior_fails_first_and_names_its_extra(
    tmp_path, capsys, monkeypatch
):
    """blackjax and ArviZ are the optional `posterior` extra: without blackjax, `imrax fit
    --uncertainty posterior` stops before the fit with one line naming the extra."""
    monkeypatch.setitem(sys.modules, "blackjax", None)
    record = tmp_path / "r.csv"
    record.write_text("t_s,R_m\n0,1e-6\n1e-7,2e-6\n2e-7,3e-6\n")
    rc = main(["fit", str(record), "--uncertainty", "posterior", "--out", str(tmp_path / "f.json")])
    err = capsys.readouterr().err
    assert rc == 2 and "pip install 'imrax[posterior]'" in err and "blackjax" in err
    assert not (tmp_path / "f.json").exists()


@pytest.mark.parametrize("cores,chains,expect", [(2, 4, 2), (16, 4, 4), (3, 4, 2), (2, 3, 1)])
def test_posterior_command_splits_the_chains_over_the_cores(monkeypatch, cores, chains, expect):
    """`imrax fit --uncertainty posterior` asks XLA for one host device per core, as many
    as divide the chains (none for 1), and leaves a count the user set alone."""
    from imrax.cli import _main

    monkeypatch.setattr(
        _main.os, "sched_getaffinity", lambda _pid: set(range(cores)), raising=False
    )
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
    _main._host_devices_for_chains(chains)
    flags = _main.os.environ["XLA_FLAGS"]
    assert flags.startswith("--xla_cpu_multi_thread_eigen=false")
    if expect == 1:
        assert "device_count" not in flags
    else:
        assert flags.endswith(f"--xla_force_host_platform_device_count={expect}")
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=3")
    _main._host_devices_for_chains(chains)
    assert _main.os.environ["XLA_FLAGS"] == "--xla_force_host_platform_device_count=3"


def test_simulate_a_laser_scene_from_its_own_words(tmp_path, capsys):
    """`imrax simulate --scene laser --set R_max=... --set R_eq=...`: the bubble starts at rest
    at R_max (the first CSV row, and the printed maximum at t = 0) and settles towards R_eq;
    a histotripsy preset or --vapor without the laser scene is refused in one line."""
    out = tmp_path / "laser.csv"
    argv = ["simulate", "--scene", "laser", "--gas", "polytropic", "--t-end", "60e-6"]
    argv += ["--set", "R_max=300e-6", "--set", "R_eq=40e-6", "--out", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "laser-pa" in text and "vapor=none" in text
    assert float(text.split("R_max")[1].split()[0]) == pytest.approx(300.0, rel=1e-9)
    assert float(text.split("t(R_max)")[1].split()[0]) == 0.0
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data[0, 1] == pytest.approx(300e-6, rel=1e-12) and data[0, 2] == 0.0
    assert data[:, 1].min() < 40e-6 < data[:, 1].max()  # it collapses past R_eq
    for bad, needle in (
        (["--scene", "laser", "--preset", "agarose-0.3-qlkv"], "is a histotripsy scene"),
        (["--vapor", "saturated"], "--vapor is for --scene laser"),
    ):
        assert main(["simulate", *bad]) == 2
        assert needle in capsys.readouterr().err
