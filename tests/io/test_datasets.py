"""Data by URL and checksum (``mcdem.io.datasets``, ``mcdem data``) against a real HTTP server
on the loopback address serving a copy laid out like the origin (``MCDEM_DATA_BASE_URL``):
a download lands verified in the cache, a second call makes no request, a wrong digest, a
server that is down and a transfer cut in the middle each exit 2 with one line and leave
nothing in the cache. Nothing here reaches past 127.0.0.1."""

from __future__ import annotations

import hashlib
import http.server
import json
import threading
from pathlib import Path

import numpy as np
import pytest

from mcdem.cli import main
from mcdem.io import datasets

TOY_PATH = "examples/toy/data/toy.data"
TOY_BYTES = np.random.default_rng(7).bytes(300_000)  # several chunks of the downloader


class _Handler(http.server.BaseHTTPRequestHandler):
    """Serves ``server.files`` (path -> bytes); ``server.mode``: ``ok``, ``corrupt`` (one byte
    changed) or ``truncate`` (the announced length, half the bytes, then the connection
    closes). Counts requests per path."""

    def do_GET(self):  # the http.server API
        srv = self.server
        path = self.path.lstrip("/")
        srv.requests.append(path)
        body = srv.files.get(path)
        if body is None:
            self.send_error(404)
            return
        if srv.mode == "corrupt":
            body = bytes([body[0] ^ 1]) + body[1:]
        self.send_response(200)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if srv.mode == "truncate":
            self.wfile.write(body[: len(body) // 2])
            self.wfile.flush()
            self.close_connection = True
            return
        self.wfile.write(body)

    def log_message(self, *args):  # keep the test output clean
        pass


@pytest.fixture
def mirror(monkeypatch, tmp_path):
    """A loopback server laid out like the origin, an empty cache (``MCDEM_DATA_DIR``), the toy
    dataset registered, and no ``shared/`` folder beside the checkout consulted."""
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    srv.files, srv.mode, srv.requests = {TOY_PATH: TOY_BYTES}, "ok", []
    srv.daemon_threads = True
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    base = f"http://127.0.0.1:{srv.server_address[1]}/mirror"
    srv.files = {f"mirror/{k}": v for k, v in srv.files.items()}
    cache = tmp_path / "cache"
    monkeypatch.setenv("MCDEM_DATA_DIR", str(cache))
    monkeypatch.setenv("MCDEM_DATA_BASE_URL", base)
    monkeypatch.setattr(datasets, "_beside_checkout", lambda ds: [])
    toy = datasets.Dataset("toy", "toy.data", TOY_PATH, hashlib.sha256(TOY_BYTES).hexdigest(), "")
    monkeypatch.setitem(datasets.REGISTRY, "toy", toy)
    srv.cache = cache
    yield srv
    srv.shutdown()
    srv.server_close()


def _cache_files(cache: Path) -> list[Path]:
    return sorted(p for p in cache.rglob("*") if p.is_file()) if cache.exists() else []


def _one_line_exit_2(capsys, argv, *needles):
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip() and "%" not in ln]  # no progress bar
    assert rc == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def test_fetch_downloads_verifies_and_caches(mirror, capsys):
    assert main(["data", "fetch", "toy", "--no-progress"]) == 0
    dest = mirror.cache / "toy" / "toy.data"
    assert capsys.readouterr().out.strip() == f"toy: {dest}"
    assert dest.read_bytes() == TOY_BYTES
    assert mirror.requests == [f"mirror/{TOY_PATH}"]  # the origin's path below the mirror's base
    assert _cache_files(mirror.cache) == [dest]  # no temporary file left beside it


def test_second_call_uses_the_cache_without_a_request(mirror):
    first = datasets.fetch("toy", progress=False)
    second = datasets.fetch("toy", progress=False)
    assert first == second and len(mirror.requests) == 1
    assert datasets.locate("toy") == first


def test_progress_bar_only_on_a_terminal(mirror, capsys, monkeypatch):
    """stderr captured (not a terminal, like a log file): no bar; on a terminal: the bar."""
    import mcdem.cli

    assert main(["data", "fetch", "toy"]) == 0
    assert "%" not in capsys.readouterr().err
    datasets.locate("toy").unlink()
    monkeypatch.setattr(mcdem.cli, "_stderr_is_terminal", lambda: True)
    assert main(["data", "fetch", "toy"]) == 0
    assert "100%" in capsys.readouterr().err  # tqdm's bar, on stderr


def test_checksum_mismatch_exit_2_names_both_digests_and_keeps_nothing(mirror, capsys):
    mirror.mode = "corrupt"
    bad = bytes([TOY_BYTES[0] ^ 1]) + TOY_BYTES[1:]
    line = _one_line_exit_2(
        capsys,
        ["data", "fetch", "toy", "--no-progress"],
        hashlib.sha256(bad).hexdigest(),
        datasets.REGISTRY["toy"].sha256,
    )
    assert "not kept" in line
    assert _cache_files(mirror.cache) == [] and not (mirror.cache / "toy").exists()


def test_server_down_exit_2_names_url_cache_and_manual_placement(mirror, capsys, monkeypatch):
    mirror.shutdown()
    mirror.server_close()  # the port is closed now: connection refused
    line = _one_line_exit_2(
        capsys,
        ["data", "fetch", "toy", "--no-progress"],
        datasets.url("toy"),
        str(mirror.cache / "toy" / "toy.data"),
        "by hand",
    )
    assert "no connection" in line
    assert _cache_files(mirror.cache) == []


def test_missing_file_on_the_mirror_is_an_http_error(mirror, capsys):
    mirror.files = {}
    line = _one_line_exit_2(capsys, ["data", "fetch", "toy", "--no-progress"], "HTTP 404")
    assert datasets.url("toy") in line and _cache_files(mirror.cache) == []


def test_interrupted_transfer_leaves_no_partial_file(mirror, capsys):
    mirror.mode = "truncate"
    line = _one_line_exit_2(capsys, ["data", "fetch", "toy", "--no-progress"], "interrupted")
    assert datasets.url("toy") in line
    assert _cache_files(mirror.cache) == [] and not (mirror.cache / "toy").exists()
    mirror.mode = "ok"  # and the next try succeeds
    assert datasets.fetch("toy", progress=False).read_bytes() == TOY_BYTES


def test_a_corrupted_cached_file_is_reported_not_used(mirror, capsys):
    dest = datasets.fetch("toy", progress=False)
    dest.write_bytes(b"changed")
    _one_line_exit_2(
        capsys, ["data", "fetch", "toy", "--no-progress"], str(dest), "differs", "remove"
    )
    assert len(mirror.requests) == 1


def test_list_shows_cache_state(mirror, capsys):
    assert main(["data", "list", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)["datasets"]}
    assert rows["toy"]["path"] is None and rows["toy"]["url"] == datasets.url("toy")
    assert rows["toy"]["cache"] == str(mirror.cache / "toy" / "toy.data")
    datasets.fetch("toy", progress=False)
    assert main(["data", "list"]) == 0
    out = capsys.readouterr().out
    assert f"toy: {mirror.cache / 'toy' / 'toy.data'} (cache)" in out


def test_unknown_dataset_exit_2_before_any_request(mirror, capsys):
    _one_line_exit_2(capsys, ["data", "fetch", "toy", "nope"], "nope", "hydrogel514")
    assert mirror.requests == []


def test_registry_entry_of_the_measured_packing_fetches_from_a_mirror(hydrogel_path, mirror):
    """The real entry (path below the base, digest) against a mirror holding the published
    file: the packing loads with its 514 spheres. Needs a local copy to serve."""
    ds = datasets.REGISTRY["hydrogel514"]
    mirror.files[f"mirror/{ds.path}"] = Path(hydrogel_path).read_bytes()
    from mcdem.scenes import hydrogel514

    x, r, rho = hydrogel514.load()
    assert x.shape == (514, 3) and len(r) == 514
    assert mirror.requests == [f"mirror/{ds.path}"]
    assert datasets.locate("hydrogel514") == mirror.cache / "hydrogel514" / "input.data"


def test_the_suite_downloads_nothing_by_default():
    """conftest points every download the suite did not arrange at a closed loopback port."""
    import os

    from tests.conftest import NO_NETWORK_URL

    assert os.environ["MCDEM_DATA_BASE_URL"] == NO_NETWORK_URL


def test_file_or_dataset_takes_a_name_or_a_file(mirror, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert datasets.file_or_dataset("toy", progress=False).read_bytes() == TOY_BYTES
    (tmp_path / "toy").write_text("a file of that name wins")
    assert datasets.file_or_dataset("toy") == Path("toy")
    assert datasets.file_or_dataset("missing.data") == Path("missing.data")  # caller reports it
    assert len(mirror.requests) == 1
