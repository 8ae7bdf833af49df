"""exo-bench checks its output folder and its Ray cluster before it runs anything."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from exo_bench import BenchError, backends, preflight
from exo_bench.cli import main

TINY = ["--policy", "baseline:pd", "--mu-theta", "0.56", "--stiffness", "10000"]
TINY += ["--references", "knee", "--seeds", "1", "--heldout", "0", "--no-figures", "--no-progress"]


def usage_error(capsys, argv: list[str]) -> str:
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2 and "Traceback" not in err, err
    return err.strip().splitlines()[-1]


@pytest.fixture
def nothing_runs(monkeypatch):
    def run(*args, **kwargs):
        raise AssertionError("the benchmark ran before its output folder was checked")

    monkeypatch.setattr(backends, "evaluate", run)


def test_an_out_under_a_file_is_a_usage_error_before_any_run(tmp_path, capsys, nothing_runs):
    file = tmp_path / "notes.txt"
    file.write_text("not a folder")
    out = file / "run"
    assert usage_error(capsys, [*TINY, "--out", str(out)]) == (
        f"exo-bench: error: --out {str(out)!r} lies under the file {str(file)!r}: give a folder"
    )
    message = usage_error(capsys, [*TINY, "--out", str(file)])
    assert message == f"exo-bench: error: --out {str(file)!r} is a file: give a folder"
    doc = file / "page.md"
    message = usage_error(capsys, [*TINY, "--out", str(tmp_path / "run"), "--doc", str(doc)])
    assert message.startswith(f"exo-bench: error: the folder of --doc {str(file)!r} is a file")
    assert not (tmp_path / "run").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_out_is_a_usage_error_before_any_run(tmp_path, capsys, nothing_runs):
    folder = tmp_path / "read_only"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        message = usage_error(capsys, [*TINY, "--out", str(folder / "run")])
    finally:
        folder.chmod(0o755)
    assert message == (
        f"exo-bench: error: --out {str(folder / 'run')!r} cannot be written to "
        f"({str(folder)!r}: Permission denied)"
    )


def test_run_benchmark_checks_its_output_folder_first(tmp_path, nothing_runs):
    from exo_bench import Grid, run_benchmark

    (tmp_path / "f").write_text("")
    grid = Grid.from_dict({"seeds": 1, "heldout": 0})
    with pytest.raises(BenchError, match="output folder .* lies under the file"):
        run_benchmark(["baseline:pd"], grid, tmp_path / "f" / "run", progress=False)


def closed_port() -> int:
    """A loopback port that nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_ray_address_fails_fast_with_a_clear_error(tmp_path):
    address = f"127.0.0.1:{closed_port()}"
    args = [sys.executable, "-m", "exo_bench", *TINY, "--out", str(tmp_path / "run")]
    started = time.monotonic()
    res = subprocess.run(
        [*args, "--backend", "ray", "--address", address],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert time.monotonic() - started < 30
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines()[-1] == (
        f"exo-bench: error: --address {address!r}: no Ray cluster can be reached there "
        "(Connection refused); start one (ray start --head) or leave --address out to run an "
        "embedded Ray"
    )
    assert not (tmp_path / "run").exists()


def test_ray_addresses_are_probed_as_ray_reads_them():
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        port = server.getsockname()[1]
        preflight.ray_address(f"127.0.0.1:{port}")  # something answers: Ray takes it from here
        preflight.ray_address(f"ray://127.0.0.1:{port}")
    preflight.ray_address("auto")  # Ray's own lookup
    with pytest.raises(BenchError, match=r"ray://127\.0\.0\.1:\d+'.*Connection refused"):
        preflight.ray_address(f"ray://127.0.0.1:{closed_port()}")
    for bad in ("127.0.0.1:http", "127.0.0.1:70000", ":6379"):
        with pytest.raises(BenchError, match="is not a Ray address: expected HOST:PORT"):
            preflight.ray_address(bad)


def test_an_address_without_the_ray_backend_is_a_usage_error(tmp_path, capsys):
    message = usage_error(capsys, [*TINY, "--address", "127.0.0.1:6379", "--out", str(tmp_path)])
    assert message == (
        "exo-bench: error: --address is the Ray cluster of --backend ray; add --backend ray"
    )


def test_a_writable_out_passes(tmp_path):
    preflight.writable_folder(tmp_path / "new" / "run", "--out")
    assert not (tmp_path / "new").exists()  # the check creates nothing
    assert list(Path(tmp_path).iterdir()) == []
