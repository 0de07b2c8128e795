"""`serve`: the real command line starts API + viser, and Ctrl-C ends it cleanly."""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from app import serve_cli

ROOT = Path(__file__).resolve().parents[2]
SERVE = (
    "import argparse, sys; from app import serve_cli; p = argparse.ArgumentParser(); "
    "serve_cli.register(p.add_subparsers()); a = p.parse_args(sys.argv[1:]); "
    "raise SystemExit(a.func(a))"
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    serve_cli.register(parser.add_subparsers())
    return parser.parse_args(["serve", *argv])


def test_flags_and_defaults():
    args = parse()
    assert (args.map, args.host, args.port, args.viser_port) == (
        "custom_house", "127.0.0.1", 8000, 8080,
    )  # fmt: skip
    assert parse("--speed", "max").speed == "max" and parse("--speed", "20").speed == 20.0
    for bad in ("0", "51", "fast"):
        with pytest.raises(SystemExit):
            parse("--speed", bad)


def test_unknown_map_exits_2(capsys):
    args = parse("--map", "atlantis")
    assert args.func(args) == 2
    assert "atlantis" in capsys.readouterr().err


def test_ctrl_c_stops_api_and_viser_without_a_traceback(tmp_path):
    port, viser_port = free_port(), free_port()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            SERVE,
            "serve",
            "--port",
            str(port),
            "--viser-port",
            str(viser_port),
            "--map",
            str(ROOT / "tests/api/two_rooms.txt"),
        ],  # fmt: skip
        cwd=ROOT,
        env={**os.environ, "VACUUM_DATA_DIR": str(tmp_path / "history")},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        health = None
        while health is None and time.monotonic() < deadline:
            try:
                health = httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=1).json()
            except httpx.HTTPError:
                time.sleep(0.1)
        assert health is not None, "server did not start"
        assert health["viser_port"] == viser_port
        assert httpx.get(f"http://127.0.0.1:{viser_port}/", timeout=5).status_code == 200
        httpx.post(f"http://127.0.0.1:{port}/api/runs", json={"speed": 1}, timeout=10)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
