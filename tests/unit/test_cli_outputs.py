"""Output paths are checked before a command runs: an existing file, a folder that cannot be
created or one that cannot be written is one line naming the option and the reason, exit 2,
and no simulation is started."""

from __future__ import annotations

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
