"""Files written atomically get the mode a plain open() gives (0666 less the umask), not
mkstemp's 0600: results and package data written by one user stay readable by others."""

import os
import stat

from mcdem.io.files import atomic_write_text, write_json


def test_atomic_writes_are_readable_by_others(tmp_path):
    umask = os.umask(0o022)
    os.umask(umask)
    want = 0o666 & ~umask
    atomic_write_text(tmp_path / "a.txt", "x")
    write_json(tmp_path / "b.json", {"a": 1})
    for name in ("a.txt", "b.json"):
        mode = stat.S_IMODE((tmp_path / name).stat().st_mode)
        assert mode == want, (name, oct(mode))
    plain = tmp_path / "c.txt"
    plain.write_text("x")
    assert stat.S_IMODE(plain.stat().st_mode) == want
