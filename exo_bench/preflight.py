"""Checks made before a benchmark runs, so that a run is not lost at its end: the output folder
takes files, and a Ray cluster answers at the address given.

Each raises :class:`~exo_bench.harness.BenchError` naming what it checked (the command line
turns it into a usage error).
"""

from __future__ import annotations

import socket
import tempfile
from pathlib import Path

from exo_bench.harness import BenchError

#: Seconds to wait for a Ray cluster's address to accept a connection.
RAY_CONNECT_TIMEOUT_S = 10.0
#: Ports Ray listens on by default: the cluster's GCS (``HOST:PORT``) and Ray Client
#: (``ray://HOST:PORT``).
RAY_PORTS = {"": 6379, "ray://": 10001}


def writable_folder(path: Path, name: str) -> None:
    """Checks that ``path`` is, or can be made, a folder that takes files: its nearest existing
    ancestor (``path`` itself if it exists) must be a folder in which a file can be written
    (one is written and removed; nothing else is created). ``name`` is what the message calls
    it (``--out``)."""
    existing = path
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        where = "is a file" if existing == path else f"lies under the file {str(existing)!r}"
        raise BenchError(f"{name} {str(path)!r} {where}: give a folder")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise BenchError(
            f"{name} {str(path)!r} cannot be written to ({str(existing)!r}: {reason})"
        ) from None


def ray_address(address: str, timeout: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """Checks that something accepts a connection at a Ray address (``HOST:PORT``,
    ``ray://HOST:PORT``; ``auto`` and ``local`` are resolved by Ray itself and pass) within
    ``timeout`` seconds: Ray's own connection attempts retry for minutes."""
    if address in ("auto", "local"):
        return
    scheme = "ray://" if address.startswith("ray://") else ""
    rest = address.removeprefix(scheme)
    host, sep, port_text = rest.rpartition(":")
    if not sep or "]" in port_text:  # no port, or an IPv6 address without one
        host, port_text = rest, str(RAY_PORTS[scheme])
    host = host.strip("[]")
    if not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise BenchError(
            f"--address {address!r} is not a Ray address: expected HOST:PORT or "
            "ray://HOST:PORT (or auto)"
        )
    try:
        with socket.create_connection((host, int(port_text)), timeout=timeout):
            pass
    except TimeoutError:
        reason = f"no answer within {timeout:g} s"
    except OSError as err:
        reason = err.strerror or type(err).__name__
    else:
        return
    raise BenchError(
        f"--address {address!r}: no Ray cluster can be reached there ({reason}); start one "
        "(ray start --head) or leave --address out to run an embedded Ray"
    )
