"""Cross-site control and exposure: Host, Origin, JSON bodies, body size, the API token.

A page on another site can make a browser post forms, fetch without CORS, open websockets and
rebind a DNS name to 127.0.0.1; each of those is refused here, in the documented error shape,
while the dashboard's own requests (same origin, JSON, with the token when one is set) pass.
"""

from __future__ import annotations

import socket

import httpx
import pytest
from pydantic import ValidationError
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from app.api import security
from app.api.app import create_app
from app.config import Settings

TOKEN = "correct-horse-battery-staple"


def assert_refused(answer: httpx.Response, status: int, field: str | None) -> dict:
    assert answer.status_code == status, answer.text
    body = answer.json()
    assert body["field"] == field and isinstance(body["detail"], str), body
    return body


def ws_url(base: str, query: str = "") -> str:
    return base.replace("http://", "ws://") + "/api/events" + query


def ws_status(url: str, **kwargs) -> int:
    """The HTTP status a websocket handshake is refused with (101 when it is accepted)."""
    try:
        with connect(url, open_timeout=10, **kwargs) as ws:
            assert ws.recv(timeout=5)  # the hello
            return 101
    except InvalidStatus as exc:
        return exc.response.status_code


def raw_status(base: str, request: str) -> str:
    """The status line the server answers a hand-written request with."""
    host, port = base.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=10) as s:
        s.sendall(request.encode())
        return s.recv(4096).decode("latin-1").split("\r\n")[0]


# -- Host ------------------------------------------------------------------------------------
def test_a_host_the_server_does_not_serve_is_refused(client, server):
    body = assert_refused(client.get("/api/health", headers={"Host": "evil.example"}), 400, "host")
    assert "evil.example" in body["detail"]
    assert client.get("/api/health", headers={"Host": "localhost:8000"}).status_code == 200
    handshake = (
        "GET /api/events HTTP/1.1\r\nHost: rebound.example\r\nUpgrade: websocket\r\n"
        "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
        "Sec-WebSocket-Version: 13\r\n\r\n"
    )
    assert " 400 " in raw_status(server, handshake)


def test_served_hosts_are_the_loopback_names_or_the_bind_address():
    assert security.served_hosts(Settings()) == ["localhost", "127.0.0.1", "[::1]"]
    exposed = Settings(host="10.1.2.3", api_token=TOKEN)
    assert security.served_hosts(exposed) == ["10.1.2.3"]
    every = Settings(host="0.0.0.0", api_token=TOKEN, allowed_hosts="lab.local,fe80::1")
    assert security.served_hosts(every) == [
        "localhost", "127.0.0.1", "[::1]", "lab.local", "[fe80::1]",
    ]  # fmt: skip
    assert Settings(allowed_hosts='["Lab.Local", "10.0.0.2"]').allowed_hosts == [
        "lab.local", "10.0.0.2",
    ]  # fmt: skip
    for bad in ("lab.local:8000", "*lab", "a.*.b"):
        with pytest.raises(ValidationError):
            Settings(allowed_hosts=bad)


# -- Origin and bodies -----------------------------------------------------------------------
def test_a_cross_site_write_is_refused_and_a_same_origin_one_passes(client, server):
    foreign = {"Origin": "http://evil.example"}
    assert_refused(client.post("/api/runs", json={}, headers=foreign), 403, "origin")
    assert_refused(client.post("/api/runs/current/stop", headers=foreign), 403, "origin")
    assert_refused(client.post("/api/runs", json={}, headers={"Origin": "null"}), 403, "origin")
    same = client.post("/api/runs", json={"speed": 1}, headers={"Origin": server})
    assert same.status_code == 201, same.text
    # Reads are not writes: another site cannot read the answer anyway (no CORS headers).
    assert client.get("/api/runs/current", headers=foreign).status_code == 200
    assert "access-control-allow-origin" not in client.get("/api/health").headers


def test_a_cross_site_websocket_is_refused(server):
    assert ws_status(ws_url(server), origin="http://evil.example") == 403
    assert ws_status(ws_url(server), origin=server) == 101
    assert ws_status(ws_url(server)) == 101  # no Origin: not a browser


@pytest.mark.parametrize(
    ("content", "content_type"),
    [
        ("seed=1", "application/x-www-form-urlencoded"),
        ('{"seed": 1}', "text/plain"),
        ('{"seed": 1}', None),
        ("--b\r\n\r\n--b--", "multipart/form-data; boundary=b"),
    ],
)
def test_bodies_that_are_not_json_answer_415(client, content, content_type):
    headers = {"Content-Type": content_type} if content_type else {}
    answer = client.post("/api/runs", content=content, headers=headers)
    assert_refused(answer, 415, "content-type")


def test_json_with_a_charset_and_bodiless_commands_pass(client):
    answer = client.post(
        "/api/runs",
        content='{"speed": 1}',
        headers={"Content-Type": "application/json; charset=utf-8"},
    )
    assert answer.status_code == 201, answer.text
    assert client.post("/api/runs/current/pause").status_code == 200
    # A cross-site form may post an empty body; its content type still gives it away.
    form = {"Content-Type": "application/x-www-form-urlencoded"}
    assert_refused(client.post("/api/runs/current/stop", headers=form), 415, "content-type")


def test_a_body_over_the_limit_answers_413_whether_announced_or_streamed(client):
    big = b'{"map": "' + b"x" * (20 * 2**20) + b'"}'
    announced = client.post("/api/runs", content=big, headers={"Content-Type": "application/json"})
    assert_refused(announced, 413, "body")
    assert len(announced.content) < 300

    def chunks():
        for start in range(0, len(big), 2**16):
            yield big[start : start + 2**16]

    streamed = client.post(
        "/api/runs", content=chunks(), headers={"Content-Type": "application/json"}
    )
    assert_refused(streamed, 413, "body")


# -- the token -------------------------------------------------------------------------------
def test_with_a_token_every_api_request_needs_it_but_the_page_and_health(serve, settings_for_tests):
    with serve(settings_for_tests(api_token=TOKEN)) as base, httpx.Client(base_url=base) as c:
        health = c.get("/api/health")
        assert health.status_code == 200 and health.json()["auth"] is True
        for path in ("/", "/js/main.js", "/style.css"):
            assert c.get(path).status_code == 200, path
        for method, path in [("GET", "/api/maps"), ("GET", "/openapi.json"), ("GET", "/docs"),
                             ("POST", "/api/runs"), ("GET", "/api/runs/current")]:  # fmt: skip
            answer = c.request(method, path, json={} if method == "POST" else None)
            assert_refused(answer, 401, "authorization")
            assert answer.headers["www-authenticate"] == "Bearer"
        wrong = c.get("/api/maps", headers={"Authorization": "Bearer " + TOKEN[:-1] + "X"})
        assert_refused(wrong, 401, "authorization")
        assert_refused(c.get("/api/maps", headers={"Authorization": TOKEN}), 401, "authorization")
        auth = {"Authorization": f"Bearer {TOKEN}"}
        assert c.get("/api/maps", headers=auth).status_code == 200
        assert c.post("/api/runs", json={"speed": 1}, headers=auth).status_code == 201
        # The websocket: the token as ?token= (browsers cannot set its headers) or the header.
        assert ws_status(ws_url(base)) == 401
        assert ws_status(ws_url(base, "?token=nope")) == 401
        assert ws_status(ws_url(base, f"?token={TOKEN}")) == 101
        assert ws_status(ws_url(base), additional_headers=auth) == 101
        assert c.get("/api/health").json()["run_id"] == "run-1"  # health names no secret


def test_the_token_is_compared_in_constant_time(serve, settings_for_tests, monkeypatch):
    compared = []
    real = security.hmac.compare_digest

    def spy(a, b):
        compared.append((a, b))
        return real(a, b)

    monkeypatch.setattr(security.hmac, "compare_digest", spy)
    with serve(settings_for_tests(api_token=TOKEN)) as base:
        httpx.get(f"{base}/api/maps", headers={"Authorization": "Bearer guess"})
    assert (b"guess", TOKEN.encode()) in compared


# -- exposure at start-up --------------------------------------------------------------------
@pytest.mark.parametrize(
    ("overrides", "words"),
    [
        ({"host": "0.0.0.0"}, "VACUUM_API_TOKEN"),
        ({"host": "192.168.1.20"}, "VACUUM_API_TOKEN"),
        ({"host": "0.0.0.0", "api_token": TOKEN}, "VACUUM_ALLOWED_HOSTS"),
        ({"api_token": "short"}, "16 characters"),
    ],
)
def test_an_exposed_bind_without_a_token_is_refused(overrides, words):
    settings = Settings(**overrides)
    assert words in security.exposure_problem(settings)
    with pytest.raises(ValueError, match=words):
        create_app(settings)


def test_serve_refuses_a_non_loopback_host_without_a_token(capsys, monkeypatch):
    import uvicorn

    from app import serve_cli

    started = []
    monkeypatch.setattr(uvicorn, "run", lambda *a, **k: started.append(k))
    parser = __import__("argparse").ArgumentParser()
    serve_cli.register(parser.add_subparsers())
    args = parser.parse_args(["serve", "--host", "0.0.0.0", "--map", "small_house"])
    assert args.func(args) == 2 and not started
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "VACUUM_API_TOKEN" in err and "Traceback" not in err
    monkeypatch.setenv("VACUUM_API_TOKEN", TOKEN)
    args = parser.parse_args(["serve", "--host", "192.168.1.20", "--map", "small_house"])
    assert args.func(args) == 0 and started[0]["host"] == "192.168.1.20"
