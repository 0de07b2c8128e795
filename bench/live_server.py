"""What the server benches share: start `serve` on free loopback ports, and a percentile."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
SERVE = (
    "import argparse, sys; from app import serve_cli; p = argparse.ArgumentParser(); "
    "serve_cli.register(p.add_subparsers()); a = p.parse_args(sys.argv[1:]); "
    "raise SystemExit(a.func(a))"
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(
    map_name: str, *extra: str, env: dict[str, str] | None = None, stderr=subprocess.DEVNULL
) -> tuple[subprocess.Popen, str]:
    """`serve --map map_name` plus `extra` flags on free ports; returns the process and its base
    URL once /api/health answers (RuntimeError after 60 s)."""
    port, viser_port = free_port(), free_port()
    cmd = [sys.executable, "-c", SERVE, "serve", "--map", map_name, "--port", str(port),
           "--viser-port", str(viser_port), *extra]  # fmt: skip
    proc = subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=stderr, env=env or dict(os.environ)
    )
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"{base}/api/health", timeout=1).status_code == 200:
                return proc, base
        except httpx.HTTPError:
            time.sleep(0.1)
    proc.kill()
    raise RuntimeError("server did not start within 60 s")


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]
