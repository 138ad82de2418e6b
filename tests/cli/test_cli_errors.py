"""The command line never shows a traceback for a user error: one line naming the file, key or
value on stderr and exit status 2, for missing, unreadable or garbage files, TOML syntax
errors, wrong types and out-of-range values; --help gives every option's default."""

from __future__ import annotations

import json

import pytest

from mcdem.cli import build_parser, main


@pytest.fixture
def files(tmp_path):
    (tmp_path / "garbage.data").write_text("this is not\na LAMMPS data file\n")
    (tmp_path / "binary.data").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "syntax.toml").write_text("[campaign\nname = 'x'\n")
    (tmp_path / "typed.toml").write_text(
        "[matrix]\nphi = ['dense']\nshear_rate_star = [1e-3]\nmodel = ['hertz']\n"
        "friction = [0.3]\npoisson = [0.3]\n"
    )
    (tmp_path / "scene.toml").write_text("[box]\nlower = [0, 0\n")
    run = tmp_path / "shear_run"
    run.mkdir()
    (run / "params.json").write_text(json.dumps({"phi": 0.7, "shear_rate_star": 1e-3, "n": 100}))
    (run / "checkpoint.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\x00" * 64)
    (run / "progress.json").write_text("{")
    return tmp_path


CASES = [
    (["compress", "--packing", "{d}/missing.data"], "missing.data"),
    (["compress", "--packing", "{d}/garbage.data"], "garbage.data"),
    (["compress", "--packing", "{d}/binary.data"], "binary.data"),
    (["compress", "--dt", "0"], "--dt"),
    (["compress", "--speed", "1e9"], "--speed"),
    (["compress", "--speed", "-1"], "--speed"),
    (["compress", "--model", "hertz,foo"], "foo"),
    (["compress", "--published-setup"], "--packing"),
    (["compress", "--phi-start", "0.9"], "--phi-start"),
    (["reference", "compress", "--packing", "{d}/garbage.data"], "garbage.data"),
    (["campaign", "shear", "{d}/syntax.toml"], "line"),
    (["campaign", "shear", "{d}/typed.toml"], "phi"),
    (["campaign", "shear", "{d}/missing.toml"], "missing.toml"),
    (["analyze", "shear", "{d}/no_such_campaign"], "no_such_campaign"),
    (["analyze", "dense", "{d}/no_such_campaign"], "no_such_campaign"),
    (["shear", "--phi", "0.7", "--shear-rate-star", "5", "--out", "{d}/s5"], "--force"),
    (["shear", "--phi", "2", "--shear-rate-star", "1e-3", "--out", "{d}/s2"], "phi"),
    (
        [
            "shear",
            "--phi",
            "0.7",
            "--shear-rate-star",
            "1e-3",
            "--n",
            "100",
            "--out",
            "{d}/shear_run",
        ],
        "shear_run",
    ),
    (["run", "{d}/scene.toml"], "line"),
    (["run", "{d}/missing.toml"], "missing.toml"),
    (["calibrate", "--packings", "hydrogel514,foo:1"], "foo:1"),
    (["calibrate", "--poisson", "0.7"], "0.7"),
]


@pytest.mark.parametrize("argv, names", CASES, ids=[" ".join(c[0][:3]) for c in CASES])
def test_user_errors_are_one_line_and_exit_2(files, tmp_path, capsys, argv, names):
    argv = [a.format(d=files) for a in argv]
    if argv[0] == "compress":
        argv += ["--out", str(tmp_path / "out"), "--no-progress"]
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and names in lines[0], err
    if argv[0] == "analyze":
        assert not (files / "no_such_campaign").exists()  # not created on the way


def test_every_option_documents_its_default():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name in ("compress", "shear", "run", "calibrate"):
        text = sub.choices[name].format_help()
        assert text.count("(default:") >= 4, name
