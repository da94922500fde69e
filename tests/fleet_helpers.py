"""Helpers of the fleet tests: a throwaway redis-server (and haproxy) on free loopback ports, as subprocesses."""

import contextlib
import re
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
HAPROXY_CONFIG = REPO / "deploy" / "haproxy.cfg"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def need(program: str) -> str:
    """The program's path; skips the test, saying how to get it, where it is not installed."""
    path = shutil.which(program) or (f"/usr/sbin/{program}" if Path(f"/usr/sbin/{program}").exists() else None)
    if path is None:
        pytest.skip(f"{program} is not installed (apt-get install haproxy redis-server; .ci/run does)")
    return path


def wait_for_port(port: int, process: subprocess.Popen, what: str, timeout_s: float = 10.0) -> None:
    """Waits until something accepts on loopback ``port``; fails naming ``what`` if it exits or times out."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"{what} exited with {process.returncode} before listening on {port}")
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.2):
            return
        time.sleep(0.05)
    raise RuntimeError(f"{what} did not listen on {port} within {timeout_s} s")


def stop(process: subprocess.Popen) -> None:
    """Ends a process this test started (SIGTERM, then SIGKILL)."""
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(5)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5)


@contextlib.contextmanager
def redis_server(tmp: Path) -> Iterator[str]:
    """A redis-server on a free loopback port, no persistence, its files in ``tmp``; yields its URL."""
    program = need("redis-server")
    port = free_port()
    args = [program, "--port", str(port), "--bind", "127.0.0.1", "--dir", str(tmp), "--save", "", "--appendonly", "no"]
    process = subprocess.Popen(args, stdout=(tmp / "redis.log").open("w"), stderr=subprocess.STDOUT)
    try:
        wait_for_port(port, process, "redis-server")
        yield f"redis://127.0.0.1:{port}/0"
    finally:
        stop(process)


def haproxy_config(frontend_port: int, replicas: list[int], stats_socket: Path) -> str:
    """deploy/haproxy.cfg with its frontend port and replica list for loopback (the compose file's
    ``digitact-N:50051`` servers replaced by ``127.0.0.1:<port>``), and a stats socket to ask it
    which servers are up (``servers_up``)."""
    text = HAPROXY_CONFIG.read_text().replace("global\n", f"global\n    stats socket {stats_socket} mode 600\n", 1)
    begin, end = "# BEGIN replicas", "# END replicas"
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    servers = "".join(f"    server replica-{i} 127.0.0.1:{port}\n" for i, port in enumerate(replicas))
    # Plain h2 on loopback: the TLS settings go, the rest (balance, hashing, checks, timeouts) stays.
    head = re.sub(r"^(\s*)bind .*$", rf"\1bind 127.0.0.1:{frontend_port} proto h2", head, count=1, flags=re.M)
    head = re.sub(r"^(\s*default-server proto h2) ssl alpn h2 verify required ca-file \S+", r"\1", head, flags=re.M)
    return f"{head}{begin}\n{servers}    {end}{tail}"


def servers_up(stats_socket: Path) -> dict[str, bool]:
    """Whether HAProxy takes each replica for up (its ``show stat``), by server name."""
    with socket.socket(socket.AF_UNIX) as s:
        s.settimeout(2)
        s.connect(str(stats_socket))
        s.sendall(b"show stat\n")
        text = b"".join(iter(lambda: s.recv(65536), b"")).decode()
    header, *rows = [line.split(",") for line in text.splitlines() if line]
    column = {name: i for i, name in enumerate(header)}
    return {
        row[column["svname"]]: row[column["status"]].startswith("UP")
        for row in rows
        if row[column["svname"]] not in ("FRONTEND", "BACKEND")
    }
