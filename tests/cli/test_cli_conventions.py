"""One convention across the commands that run simulations: rerunning a command continues the
run its --out holds (compress, shear and run alike), ``--fresh`` starts afresh, and a run of
other physics in --out is refused naming ``--fresh`` (never continued silently)."""

from __future__ import annotations

import pytest

from mcdem.cli import main


def _rows(path):
    return [line for line in path.read_text().splitlines() if not line.startswith("#")]


COMPRESS = ["compress", "--n", "60", "--end-phi", "0.62", "--samples", "3", "--no-progress"]


def test_compress_resumes_by_default_and_refuses_other_physics(tmp_path, capsys):
    out = ["--out", str(tmp_path)]
    assert main([*COMPRESS, "--model", "mc", *out]) == 0
    first = _rows(tmp_path / "compress_mc.csv")
    capsys.readouterr()
    assert main([*COMPRESS, "--model", "mc", *out]) == 0  # continued: the finished run
    assert _rows(tmp_path / "compress_mc.csv") == first
    assert "afresh" not in capsys.readouterr().err
    assert main([*COMPRESS, "--model", "mc", "--end-phi", "0.64", *out]) == 2  # another plan
    err = capsys.readouterr().err
    assert "belongs to a different compression" in err and "rerun with --fresh" in err
    assert main([*COMPRESS, "--model", "mc", "--gamma", "1.3", *out]) == 2
    err = capsys.readouterr().err
    assert "checkpoint_mc.h5 holds a compression of mc with another model" in err
    assert "--fresh" in err and err.count("\n") == 1
    assert main([*COMPRESS, "--model", "mc", "--gamma", "1.3", "--fresh", *out]) == 0
    assert "starting afresh (--fresh)" in capsys.readouterr().err
    assert _rows(tmp_path / "compress_mc.csv") != first


@pytest.mark.filterwarnings("ignore:shear run")
def test_shear_fresh_removes_the_run_it_would_resume(tmp_path, capsys):
    argv = ["shear", "--phi", "0.62", "--shear-rate-star", "0.02", "--n", "120", "--json"]
    argv += ["--pre-strain", "0.05", "--window-strain", "0.05", "--max-transient-strain", "0.05"]
    argv += ["--strain", "0.05", "--out", str(tmp_path), "--no-progress"]
    assert main(argv) == 0
    capsys.readouterr()
    (tmp_path / "summary.json").write_text('{"marker": 1}')  # what a rerun would return
    assert main(argv) == 0
    assert '"marker"' in capsys.readouterr().out  # resumed: the finished run's summary
    assert main([*argv, "--fresh"]) == 0
    assert '"marker"' not in capsys.readouterr().out  # computed again


@pytest.mark.filterwarnings("ignore:shear run")
@pytest.mark.parametrize("model", ["mc_patch_cal", "amc_cal"])
def test_shear_runs_a_calibrated_model(tmp_path, capsys, model):
    """``mcdem shear --model`` of a calibrated model fills in its stored calibration."""
    import json

    import mcdem

    argv = ["shear", "--phi", "0.62", "--shear-rate-star", "0.02", "--n", "120", "--json"]
    argv += ["--pre-strain", "0.05", "--window-strain", "0.05", "--max-transient-strain", "0.05"]
    argv += ["--strain", "0.05", "--out", str(tmp_path), "--no-progress", "--model", model]
    argv += ["--poisson", "0.45"]
    assert main(argv) == 0
    params = json.loads((tmp_path / "summary.json").read_text())["params"]
    closure = "sphere_patch" if model == "mc_patch_cal" else "advanced"
    want = mcdem.calibrated_parameters(0.45, closure=closure)
    assert (params["model"], params["gamma"], params["e_scale"], params["mpr"]) == (
        model,
        want["gamma"],
        want["e_scale"],
        want["mpr"],
    )


def test_shear_runs_the_conservative_closure(tmp_path, capsys):
    """``mcdem shear --conservative --mc-mode implicit`` reaches the run's parameters."""
    import json

    argv = ["shear", "--phi", "0.7", "--shear-rate-star", "0.02", "--n", "120", "--json"]
    argv += ["--pre-strain", "0.05", "--window-strain", "0.05", "--max-transient-strain", "0.05"]
    argv += ["--strain", "0.05", "--out", str(tmp_path), "--no-progress", "--model", "mc_patch"]
    argv += ["--conservative", "--mc-mode", "implicit"]
    assert main(argv) == 0
    params = json.loads((tmp_path / "summary.json").read_text())["params"]
    assert params["conservative"] is True and params["mc_mode"] == "implicit"


def test_run_fresh_and_its_older_spelling(tmp_path, capsys):
    base = ["run", "bed", "--steps", "100", "--out", str(tmp_path), "--no-progress"]
    assert main(base) == 0
    assert main([*base[:3], "200", *base[4:]]) == 0  # extends the run there
    for flag in ("--fresh", "--force"):
        capsys.readouterr()
        assert main([*base, flag]) == 0
        assert "resumed" not in capsys.readouterr().out


@pytest.mark.parametrize(
    "command", [["run"], ["compress"], ["shear"], ["reference", "compress"], ["calibrate"]]
)
def test_help_is_plain_text(command, capsys):
    with pytest.raises(SystemExit):
        main([*command, "--help"])
    text = capsys.readouterr().out
    assert "usage: mcdem" in text
    for markup in ("``", ":func:", ":class:", ":meth:", ":mod:", ":doc:"):
        assert markup not in text, markup


def test_warnings_are_one_line_during_a_command(tmp_path, capsys):
    """A warning raised while a command runs prints as 'mcdem: warning: ...', no source line;
    the format is restored afterwards."""
    import warnings

    from mcdem import cli

    before = warnings.formatwarning
    seen = []

    def fake(args):
        seen.append(
            warnings.formatwarning("calibrated: nu = 0.25 is outside", UserWarning, "f.py", 3)
        )
        return 0

    parser = cli.build_parser()
    args = parser.parse_args(["data", "list"])
    args.func = fake
    restore = cli._console(args)
    try:
        fake(args)
    finally:
        restore()
    assert seen == ["mcdem: warning: calibrated: nu = 0.25 is outside\n"]
    assert warnings.formatwarning is before
