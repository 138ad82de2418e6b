"""Output paths are checked before a command runs: an existing file, a folder that cannot be
created or one that cannot be written is one line naming the option and the reason, exit 2,
and no simulation is started."""

from __future__ import annotations

import json

import pytest

from mcdem.cli import main


@pytest.mark.parametrize(
    "command",
    [
        ["run", "bed", "--steps", "10"],
        ["compress", "--n", "50", "--end-phi", "0.5"],
        ["shear", "--phi", "0.6", "--shear-rate-star", "0.01", "--n", "50"],
    ],
    ids=["run", "compress", "shear"],
)
@pytest.mark.parametrize(
    "out, reason",
    [
        ("/proc/x", "cannot create the folder"),
        ("/proc/self", "the folder is not writable"),
        ("FILE", "exists and is not a folder"),
    ],
    ids=["uncreatable", "unwritable", "a-file"],
)
def test_bad_output_folder_is_one_line_and_exit_2(tmp_path, capsys, command, out, reason):
    if out == "FILE":
        out = str(tmp_path / "results.csv")
        (tmp_path / "results.csv").write_text("x")
    rc = main([*command, "--out", out])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"mcdem: error: --out {out}: {reason}")


def _options(*path):
    """The option strings of a sub-command (``("reference", "compress")``)."""
    import argparse

    from mcdem.cli import build_parser

    p = build_parser()
    for name in path:
        sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
        p = sub.choices[name]
    return {s for a in p._actions for s in a.option_strings}


@pytest.mark.parametrize(
    "option, commands",
    [
        ("--end-phi", [("compress",), ("reference", "compress"), ("calibrate",)]),
        ("--youngs-modulus", [("compress",), ("reference", "compress")]),
        ("--out", [("run",), ("compress",), ("shear",), ("calibrate",), ("tradeoff",)]),
        ("--no-progress", [("run",), ("compress",), ("shear",), ("calibrate",), ("data", "fetch")]),
    ],
)
def test_one_name_for_one_quantity_in_every_command(option, commands):
    for c in commands:
        assert option in _options(*c), (option, c)


@pytest.mark.parametrize("kernel", [None, "sphere", "halfspace", "none"])
def test_reference_compress_runs_with_each_kernel(tmp_path, capsys, kernel):
    """The default kernel is the calibration's (the finite sphere); ``--kernel sphere`` used to
    fail with a TypeError (a keyword the kernel does not take)."""
    argv = ["reference", "compress", "--generate", "64", "--steps", "2", "--json"]
    argv += ["--out", str(tmp_path)] + ([] if kernel is None else ["--kernel", kernel])
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["kernel"] == (kernel or "sphere") and out["converged_steps"] == 2
    assert out["stress"][1] > out["stress"][0] > 0
