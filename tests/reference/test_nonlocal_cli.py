"""CLI smoke test of ``mcdem reference compress`` (generated packing, plain Hertz and the
patch kernel)."""

import argparse
import json

import pytest

from mcdem.cli import reference as cli


@pytest.mark.parametrize("kernel", ["none", "sphere_patch"])
def test_cli_compress_generated(tmp_path, capsys, kernel):
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    cli.add_parser(sub)
    args = parser.parse_args(
        [
            "compress",
            "--generate",
            "32",
            "--kernel",
            kernel,
            "--steps",
            "2",
            "--out",
            str(tmp_path),
            "--json",
            "--no-progress",
        ]
    )
    assert cli.main(args) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["converged_steps"] == 2 and out["stress"][1] > out["stress"][0]
    for f in ("compress.csv", "compress.png", "compress.json"):
        assert (tmp_path / f).stat().st_size > 0
