"""`serve`: the real command line starts API + viser, and Ctrl-C ends it cleanly."""

from __future__ import annotations

import argparse
import logging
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


@pytest.fixture
def no_server(monkeypatch):
    """Fail, rather than serve for ever, if `serve` gets as far as starting uvicorn."""
    import uvicorn

    def started(*args, **kwargs):
        raise AssertionError("serve started the server")

    monkeypatch.setattr(uvicorn, "run", started)


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.startswith("error: "), err
    assert err.count("\n") == 1, err
    return err


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (b'{"rows": [', "not valid JSON"),
        (b"\xff\xfe{}", "not UTF-8"),
        (b'{"rows": [{"cause": "cable"}]}', "FMEA"),
        (None, "cannot read"),  # a folder where the file belongs
    ],
)
def test_a_malformed_fmea_table_stops_serve_with_one_line_and_status_2(
    tmp_path, monkeypatch, capsys, no_server, content, words
):
    path = tmp_path / "fmea.json"
    if content is None:
        path.mkdir()
    else:
        path.write_bytes(content)
    monkeypatch.setenv("VACUUM_FMEA_PATH", str(path))
    args = parse("--map", str(ROOT / "tests/api/two_rooms.txt"), "--port", str(free_port()))
    assert args.func(args) == 2
    assert words in one_line_error(capsys)


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda p: (p / "latin1.txt").write_bytes(b"#D\xe9\n") and p / "latin1.txt", "UTF-8"),
        (lambda p: (p / "x.txt").mkdir() or p / "x.txt", "folder"),
        (lambda p: p / ("n" * 300 + ".txt"), "too long"),
        (lambda p: (p / "m.yaml").write_text("image: [\nsecret line\n") and p / "m.yaml", "YAML"),
    ],
)
def test_a_bad_map_stops_serve_with_one_line_and_status_2(tmp_path, capsys, no_server, make, words):
    args = parse("--map", str(make(tmp_path)))
    assert args.func(args) == 2
    err = one_line_error(capsys)
    assert words in err and "secret" not in err


def test_a_bad_setting_stops_serve_with_one_line_naming_its_variable(
    monkeypatch, capsys, no_server
):
    monkeypatch.setenv("VACUUM_PORT", "eighty")
    args = parse()
    assert args.func(args) == 2
    assert "VACUUM_PORT" in one_line_error(capsys)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_the_app_does_not_start_without_its_fmea_table(tmp_path, serve, settings_for_tests):
    bad = tmp_path / "fmea.json"
    bad.write_text("{")
    with pytest.raises(RuntimeError, match="exited during start-up"):
        with serve(settings_for_tests(fmea_path=bad)):
            pass


def test_log_lines_are_cut_to_a_short_prefix():
    record = logging.LogRecord("app", logging.ERROR, __file__, 1, "map %s", ("m" * 10**6,), None)
    text = serve_cli.BoundedFormatter("%(message)s").format(record)
    assert len(text) < serve_cli.LOG_LINE_CHARS + 40 and "(1000004 chars)" in text
