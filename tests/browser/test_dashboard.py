"""The dashboard in real headless Chromium (Debian's package, driven by Playwright).

One page load: start a run, flip the robot, see the "Place robot upright" banner, acknowledge
it and see the state return to cleaning; then pause, place a cable across the route by
clicking two cells of the map canvas, resume, and see a recovery start. The viser view runs
in its iframe at a low scene rate (software WebGL keeps both cores busy at 30 Hz).
"""

from __future__ import annotations

import shutil
import socket
import threading
import time
from pathlib import Path

import httpx
import pytest
import uvicorn

from app.api.app import create_app
from app.config import Settings

playwright = pytest.importorskip("playwright.sync_api")

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip
TEST_MAP = Path(__file__).parent.parent / "api" / "two_rooms.txt"

pytestmark = pytest.mark.skipif(
    shutil.which(CHROMIUM) is None, reason="Debian chromium is not installed (.ci/run installs it)"
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def base_url():
    settings = Settings(
        map=str(TEST_MAP), speed=5.0, viser_port=free_port(), scene_hz=4.0, snapshot_hz=8.0
    )
    port = free_port()
    server = uvicorn.Server(
        uvicorn.Config(create_app(settings), host="127.0.0.1", port=port, log_level="warning")
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
    while True:
        try:
            if httpx.get(f"{base}/api/health", timeout=1).status_code == 200:
                break
        except httpx.HTTPError:
            if time.monotonic() > deadline:
                raise
        time.sleep(0.05)
    yield base
    server.should_exit = True
    thread.join(timeout=10)


@pytest.fixture(autouse=True)
def _stop_the_run_after_each_test(base_url):
    """A run left going would tick on after tests/conftest.py clears py_trees' blackboard."""
    yield
    httpx.post(f"{base_url}/api/runs/current/stop", timeout=30)  # 409 when none is active


def cable_across_route(route: list[list[int]], grid: list[str]) -> tuple[list[int], list[int]]:
    """Two cells of a straight run across the route, 3-11 cells ahead on a straight stretch.

    How far the robot has gone when the route is read depends on timing, and the route zigzags
    in places, so the search reaches past the first few cells.
    """
    for i in range(3, min(12, len(route) - 1)):
        (r0, c0), (r, c), (r1, c1) = route[i - 1], route[i], route[i + 1]
        if (r - r0, c - c0) != (r1 - r, c1 - c):
            continue
        dr, dc = c - c0, r - r0  # perpendicular to the travel direction
        for end in ((r + dr, c + dc), (r - dr, c - dc)):
            if grid[end[0]][end[1]] == "." and list(end) not in route[:2]:
                return [r, c], list(end)
    raise AssertionError(f"no straight stretch in {route}")


def click_cell(page, cell: list[int]) -> None:
    box = page.locator("#map-canvas").bounding_box()
    cols = page.evaluate("window.dashboard.maps.get(window.dashboard.mapName).cols")
    px = int(box["width"] // cols)
    page.mouse.click(box["x"] + cell[1] * px + px / 2, box["y"] + cell[0] * px + px / 2)


def test_flip_acknowledge_then_cable_recovery(base_url, tmp_path):
    sync_playwright = playwright.sync_playwright
    with sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            user_data_dir=str(tmp_path / "profile"),
            executable_path=CHROMIUM,
            args=FLAGS,
            headless=True,
            viewport={"width": 1280, "height": 800},
        )
        try:
            page = context.new_page()
            page.goto(base_url + "/")
            page.wait_for_function("document.querySelectorAll('#cause-select option').length > 0")
            assert page.locator("#viser").get_attribute("src").endswith("/")

            page.select_option("#speed-select", "10")
            page.click("#start")
            page.wait_for_function(
                "document.querySelector('#state').dataset.state === 'cleaning'", timeout=15000
            )
            page.click("#flip")
            banner = page.locator("#banner")
            banner.wait_for(state="visible", timeout=20000)
            assert "upright" in page.locator("#banner-title").inner_text().lower()
            assert "wheels off ground" in page.locator("#banner-detail").inner_text()
            page.screenshot(path=str(tmp_path / "intervention.png"))
            page.click("#ack")
            banner.wait_for(state="hidden", timeout=10000)
            page.wait_for_function(
                "document.querySelector('#state').dataset.state === 'cleaning'", timeout=20000
            )

            page.click("#pause")
            page.wait_for_function("window.dashboard.snap?.state === 'paused'")
            snap = page.evaluate("window.dashboard.snap")
            grid = page.evaluate("window.dashboard.maps.get(window.dashboard.mapName).grid")
            first, last = cable_across_route(snap["route_ahead"], grid)
            page.click("#tool-cable")
            click_cell(page, first)
            click_cell(page, last)
            page.wait_for_function(
                "window.dashboard.snap.anomalies.some(a => a.type === 'cable')", timeout=10000
            )
            page.click("#resume")
            page.wait_for_function(
                "document.querySelector('#state').dataset.state === 'recovering' ||"
                " document.querySelector('#log li[data-type=recovery_started]') !== null",
                timeout=40000,
            )
            page.screenshot(path=str(tmp_path / "recovery.png"))
            assert (tmp_path / "recovery.png").stat().st_size > 10_000
        finally:
            context.close()
