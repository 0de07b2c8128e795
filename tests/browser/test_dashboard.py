"""The dashboard in real headless Chromium (Debian's package, driven by Playwright).

- A first load asks only for what exists (no 409 for a missing run), logs no console error and
  no failed request, and builds one anomaly tool per kind that GET /api/anomaly-kinds lists.
- A run started from the page meets a threshold laid with the Threshold tool: the page shows
  the recovery start (pill, recovery tree) and finish (its outcome in the log) and the tree
  view back on the coverage tree.
- Flip robot: the "Place robot upright" banner, acknowledged; a cable laid by two clicks; a
  refused placement shows the server's reason.
- Kinds the dashboard has never seen (served by a stubbed endpoint) get working tools.
- A row's solution switched in the FMEA card answers the next injected detection (the banner
  asks with the new message) and the event log says which row matched.

One browser serves every test. The real viser view is loaded by the first-load test only, at a
low scene rate: its start-up in software WebGL holds the renderer that the dashboard shares with
it for several seconds per page load on a busy 2-core machine, so the other tests serve a stub
page in its iframe.
"""

from __future__ import annotations

import json
import shutil

import httpx
import pytest

from app.__main__ import main as app_main

playwright = pytest.importorskip("playwright.sync_api")

CHROMIUM = "/usr/bin/chromium"
LAN_NAME = "vacuum-lab.test"
TOKEN = "correct-horse-battery-staple"
FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    # A name for this machine that is not a loopback name: the page as another machine sees it.
    f"--host-resolver-rules=MAP {LAN_NAME} 127.0.0.1",
]  # fmt: skip
COVERAGE_TREE = "vacuum_coverage"

pytestmark = pytest.mark.skipif(
    shutil.which(CHROMIUM) is None, reason="Debian chromium is not installed (.ci/run installs it)"
)


@pytest.fixture(scope="module")
def base_url(serve, settings_for_tests):
    settings = settings_for_tests(speed=5.0, viewer=True, scene_hz=4.0, snapshot_hz=8.0)
    with serve(settings) as base:
        yield base


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    with playwright.sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            user_data_dir=str(tmp_path_factory.mktemp("profile")),
            executable_path=CHROMIUM,
            args=FLAGS,
            headless=True,
            viewport={"width": 1280, "height": 800},
        )
        yield context
        context.close()


@pytest.fixture(autouse=True)
def _stop_the_run_after_each_test(base_url):
    """A run left going would tick on after tests/conftest.py clears py_trees' blackboard."""
    yield
    httpx.post(f"{base_url}/api/runs/current/stop", timeout=30)  # 409 when none is active


@pytest.fixture
def kinds(base_url) -> list[dict]:
    return httpx.get(f"{base_url}/api/anomaly-kinds").json()


class Watch:
    """What went wrong in a page: console errors, uncaught exceptions, failed requests and
    answers of 400 or more, from the page and its frames (the viser iframe included)."""

    def __init__(self, page) -> None:
        self.problems: list[str] = []
        self.requested: list[str] = []
        page.on("console", self._console)
        page.on("pageerror", lambda e: self.problems.append(f"uncaught: {e}"))
        page.on("requestfailed", lambda r: self.problems.append(f"failed: {r.url} {r.failure}"))
        page.on("request", lambda r: self.requested.append(r.url))
        page.on("response", self._response)

    def _console(self, message) -> None:
        if message.type == "error":
            self.problems.append(f"console: {message.text} at {message.location}")

    def _response(self, response) -> None:
        if response.status >= 400:
            self.problems.append(
                f"HTTP {response.status}: {response.request.method} {response.url}"
            )


# Built tools, the event stream up, the map drawn and the 3D view's page loaded.
READY = """() =>
    document.querySelectorAll('#tools [data-kind]').length > 0
    && document.querySelector('#conn').dataset.ok === 'true'
    && document.querySelector('#map-canvas').height > 0
    && document.querySelector('#viser-wait').hidden"""

VISER_STUB = "<!doctype html><title>3D view (stub)</title><p>3D view stubbed in this test</p>"


def open_dashboard(browser, base_url: str, *, viewer: bool = False, stub=None):
    """A fresh page on the dashboard once its first load is over, and its Watch.

    `viewer` loads the real viser page and waits until it has drawn its scene (else a stub
    page stands in for it); `stub(page)` may install more routes before the page loads.
    """
    page = browser.new_page()
    watch = Watch(page)
    if not viewer:
        port = httpx.get(f"{base_url}/api/health").json()["viser_port"]
        page.route(
            f"http://127.0.0.1:{port}/**",
            lambda route: route.fulfill(body=VISER_STUB, content_type="text/html"),
        )
    if stub is not None:
        stub(page)
    page.goto(base_url + "/")
    page.wait_for_function(READY, timeout=20000)
    if viewer:
        page.frame_locator("#viser").locator("canvas").first.wait_for(timeout=60000)
    return page, watch


def wait_state(page, state: str, timeout: float = 20000) -> None:
    page.wait_for_function(
        f"document.querySelector('#state').dataset.state === {json.dumps(state)}", timeout=timeout
    )


def cell_centre(page, cell: list[int]) -> tuple[float, float]:
    """Where a cell's centre is on the screen (the canvas draws whole pixels per cell)."""
    box = page.locator("#map-canvas").bounding_box()
    cols = page.evaluate("window.dashboard.maps.get(window.dashboard.mapName).cols")
    px = int(box["width"] // cols)
    return box["x"] + cell[1] * px + px / 2, box["y"] + cell[0] * px + px / 2


def click_cell(page, cell: list[int]) -> None:
    page.mouse.click(*cell_centre(page, cell))


def pixel(page, cell: list[int], at: float = 0.5) -> tuple[int, int, int]:
    """The canvas colour in a cell, `at` of the way across it from its top-left corner (the
    centre by default; 0.2 is clear of the route line through the centre)."""
    return tuple(
        page.evaluate(
            """([[r, c], at]) => {
                const canvas = document.querySelector('#map-canvas');
                const map = window.dashboard.maps.get(window.dashboard.mapName);
                const px = Math.floor(canvas.clientWidth / map.cols);
                const dpr = canvas.width / canvas.clientWidth;
                const pos = (i) => Math.floor((i + at) * px * dpr);
                const rgba = canvas.getContext('2d').getImageData(pos(c), pos(r), 1, 1).data;
                return [...rgba.slice(0, 3)];
            }""",
            [cell, at],
        )
    )


def rgb(colour: str) -> tuple[int, int, int]:
    return tuple(int(colour[i : i + 2], 16) for i in (1, 3, 5))


def near(a, b, tolerance: int = 12) -> bool:
    return all(abs(x - y) <= tolerance for x, y in zip(a, b, strict=True))


def kind_named(kinds: list[dict], name: str) -> dict:
    return next(k for k in kinds if k["name"] == name)


def wait_toast(page, text: str) -> None:
    page.wait_for_function(
        f"document.querySelector('#toast').textContent.includes({json.dumps(text)})", timeout=10000
    )


def wait_disarmed(page, name: str) -> None:
    """A tool disarms once the server accepted what it placed."""
    page.wait_for_function(
        f"document.querySelector('#tool-{name}').getAttribute('aria-checked') === 'false'",
        timeout=10000,
    )


def start_run(page, speed: str = "10") -> None:
    page.select_option("#speed-select", speed)
    page.click("#start")
    wait_state(page, "cleaning", timeout=15000)


def pause(page) -> dict:
    page.click("#pause")
    page.wait_for_function("window.dashboard.snap?.state === 'paused'")
    return page.evaluate("window.dashboard.snap")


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


def test_first_load_is_clean_and_builds_one_tool_per_kind(browser, base_url, kinds):
    health = httpx.get(f"{base_url}/api/health").json()
    page, watch = open_dashboard(browser, base_url, viewer=True)
    try:
        assert watch.problems == []
        if health["run_id"] is None:
            assert f"{base_url}/api/runs/current" not in watch.requested
        assert f"{base_url}/api/anomaly-kinds" in watch.requested

        buttons = page.eval_on_selector_all(
            "#tools [data-kind]",
            """els => els.map(b => ({
                name: b.dataset.kind, label: b.textContent, title: b.title,
                radio: b.getAttribute('role') === 'radio', disabled: b.disabled,
                colour: getComputedStyle(b.querySelector('.sw')).backgroundColor}))""",
        )
        assert [b["name"] for b in buttons] == [k["name"] for k in kinds]
        for button, kind in zip(buttons, kinds, strict=True):
            assert button["label"] == kind["label"]
            assert button["title"] == kind["description"]
            assert button["radio"] == (kind["placement"] != "none")
            assert button["colour"] == "rgb({}, {}, {})".format(*rgb(kind["colour"]))
            if health["run_id"] is None:
                assert button["disabled"]  # nothing to place anything in
        legend = page.inner_text("#legend")
        for kind in kinds:
            assert (kind["label"].lower() in legend) == (kind["placement"] != "none")
        # Nothing hidden shows: with no evaluation yet the Results card has no image frames.
        shown_hidden = page.eval_on_selector_all(
            "[hidden]", "els => els.filter(e => getComputedStyle(e).display !== 'none').length"
        )
        assert shown_hidden == 0
        assert page.locator("#result-run-png").is_hidden()
    finally:
        page.close()


def test_threshold_tool_recovery_starts_and_finishes(browser, base_url, kinds):
    doorway = kind_named(kinds, "doorway")
    page, watch = open_dashboard(browser, base_url)
    try:
        assert watch.problems == []
        # Every pill state and tree name the page shows, in order, however briefly.
        page.evaluate(
            """() => {
                const seen = window.seen = { states: [], trees: [] };
                const keep = (list, value) => { if (list.at(-1) !== value) list.push(value); };
                const pill = document.querySelector('#state');
                const tree = document.querySelector('#tree-name');
                new MutationObserver(() => keep(seen.states, pill.dataset.state))
                    .observe(pill, { attributes: true, attributeFilter: ['data-state'] });
                new MutationObserver(() => keep(seen.trees, tree.textContent))
                    .observe(tree, { childList: true, characterData: true, subtree: true });
            }"""
        )
        start_run(page)
        snap = pause(page)
        map_info = page.evaluate("window.dashboard.maps.get(window.dashboard.mapName)")
        doors = {tuple(c) for c in map_info["doorway_cells"]}
        target = next(c for c in snap["route_ahead"][2:] if tuple(c) in doors)
        floor = next(c for c in snap["route_ahead"][2:] if tuple(c) not in doors)

        page.click(f"#tool-{doorway['name']}")
        assert page.get_attribute(f"#tool-{doorway['name']}", "aria-checked") == "true"
        # Armed, the doorway cells light up (yellow) and the other floor dims.
        lit, dimmed = pixel(page, target, at=0.2), pixel(page, floor, at=0.2)
        assert lit[0] > lit[2] + 40 and lit[1] > lit[2] + 40, lit
        assert sum(dimmed) < sum(lit) - 100, (dimmed, lit)

        click_cell(page, target)
        wait_toast(page, "placed doorway")
        wait_disarmed(page, doorway["name"])
        page.wait_for_function(
            "window.dashboard.snap.anomalies.some(a => a.type === 'doorway')", timeout=10000
        )
        placed = page.evaluate("window.dashboard.snap.anomalies")
        assert [a["cells"] for a in placed if a["type"] == "doorway"][0].count(target) == 1
        assert near(pixel(page, target), rgb(doorway["colour"]))

        page.click("#resume")
        # Slowed to 2x a few cells before the doorway, so the short recovery is on screen for
        # several tree polls and snapshots (a run paces itself from the speed change).
        page.wait_for_function(
            f"window.dashboard.snap.route_ahead.slice(0, 4).some(c => c[0] === {target[0]}"
            f" && c[1] === {target[1]}) || window.dashboard.snap.recoveries.length > 0",
            timeout=30000,
        )
        page.select_option("#speed-select", "2")
        page.wait_for_function(
            "document.querySelector('#log li[data-type=recovery_finished]') !== null", timeout=40000
        )
        page.wait_for_function(
            f"document.querySelector('#tree-name').textContent === {json.dumps(COVERAGE_TREE)}",
            timeout=10000,
        )

        # The event reaches the log before the next snapshot carries the outcome.
        page.wait_for_function("window.dashboard.snap.recoveries[0]?.outcome != null")
        recovery = page.evaluate("window.dashboard.snap.recoveries[0]")
        assert recovery["cause"] == doorway["cause"]
        assert recovery["outcome"] == "succeeded"
        log = page.eval_on_selector_all(
            "#log li", "els => els.map(e => [e.dataset.type, e.dataset.tone, e.textContent])"
        )
        types = [t for t, _, _ in log]
        finished = types.index("recovery_finished")
        assert finished < types.index("recovery_started")  # newest first: started came before
        assert recovery["solution"] in log[finished][2] and "succeeded" in log[finished][2]
        assert log[finished][1] == "docked"  # the success tone
        assert page.inner_text("#recoveries") == "1"

        seen = page.evaluate("window.seen")
        assert "recovering" in seen["states"], seen
        assert recovery["solution"] in seen["trees"], seen
        after = seen["trees"][seen["trees"].index(recovery["solution"]) :]
        assert COVERAGE_TREE in after, seen
        assert watch.problems == []
    finally:
        page.close()


def test_flip_acknowledge_cable_and_a_refused_placement(browser, base_url, kinds):
    cable = kind_named(kinds, "cable")
    page, watch = open_dashboard(browser, base_url)
    try:
        assert watch.problems == []
        start_run(page)
        page.click("#tool-flip")
        banner = page.locator("#banner")
        banner.wait_for(state="visible", timeout=20000)
        assert "upright" in page.locator("#banner-title").inner_text().lower()
        assert "wheels off ground" in page.locator("#banner-detail").inner_text()
        page.click("#ack")
        banner.wait_for(state="hidden", timeout=10000)
        wait_state(page, "cleaning")

        snap = pause(page)
        map_info = page.evaluate("window.dashboard.maps.get(window.dashboard.mapName)")
        doors = {tuple(c) for c in map_info["doorway_cells"]}
        wall_side = next(
            [r, c]
            for r, line in enumerate(map_info["grid"])
            for c, ch in enumerate(line)
            if ch == "." and (r, c) not in doors and [r, c] != snap["pose"]["cell"]
        )
        page.click("#tool-doorway")
        click_cell(page, wall_side)
        wait_toast(page, "not a doorway")
        assert page.get_attribute("#tool-doorway", "aria-checked") == "true"  # still armed
        page.keyboard.press("Escape")
        assert page.get_attribute("#tool-doorway", "aria-checked") == "false"

        first, last = cable_across_route(snap["route_ahead"], map_info["grid"])
        page.click(f"#tool-{cable['name']}")
        click_cell(page, first)
        click_cell(page, last)
        page.wait_for_function(
            "window.dashboard.snap.anomalies.some(a => a.type === 'cable')", timeout=10000
        )
        laid = next(
            a for a in page.evaluate("window.dashboard.snap.anomalies") if a["type"] == "cable"
        )
        assert sorted(laid["cells"]) == sorted([first, last])
        assert near(pixel(page, first), rgb(cable["colour"]))
    finally:
        page.close()


def test_a_solution_edited_in_the_fmea_card_answers_the_next_detection(browser, base_url):
    message = "Carry the robot down the step"
    page, watch = open_dashboard(browser, base_url)
    try:
        start_run(page)
        line = page.locator("#fmea tr[data-cause=shear_cliff]")
        assert line.locator("select.fmea-solution").input_value() == "retreat_and_navigate_around"
        assert line.locator("input.fmea-message").is_hidden()
        assert line.locator("button.fmea-save").is_disabled()
        line.locator("select.fmea-solution").select_option("manual")
        line.locator("input.fmea-message").fill(message)
        line.locator("button.fmea-save").click()
        wait_toast(page, "shear cliff → manual")
        row = next(
            r for r in httpx.get(f"{base_url}/api/fmea").json() if r["cause"] == "shear_cliff"
        )
        assert row["solution"] == {"kind": "manual", "message": message, "tree": None}

        page.select_option("#cause-select", "shear_cliff")
        assert message in page.inner_text("#cause-solution")
        page.click("#inject")
        page.locator("#banner").wait_for(state="visible", timeout=20000)
        assert page.inner_text("#banner-title") == message
        page.wait_for_function(
            "document.querySelector('#log li[data-type=detection]') !== null", timeout=10000
        )
        detected = page.inner_text("#log li[data-type=detection]")
        assert "shear cliff" in detected and f'manual "{message}"' in detected
        changed = page.inner_text("#log li[data-type=fmea_changed]")
        assert "retreat_and_navigate_around" in changed and message in changed
        assert watch.problems == []
    finally:
        page.close()
        httpx.delete(f"{base_url}/api/fmea", timeout=30).raise_for_status()


NEW_KINDS = [
    {"name": "puddle", "label": "Puddle", "placement": "cell", "cells_from": "reachable",
     "max_cells": 1, "auto_place": True, "cause": "wet_floor", "colour": "#0891b2",
     "description": "Spilt water"},
    {"name": "runner", "label": "Runner", "placement": "straight_run", "cells_from": "reachable",
     "max_cells": 4, "auto_place": False, "cause": "rug_fringe", "colour": "#7c3aed",
     "description": "A runner rug's fringe"},
    {"name": "kick", "label": "Kick", "placement": "none", "cells_from": None,
     "max_cells": 0, "auto_place": False, "cause": "wheels_off_ground", "colour": "#be123c",
     "description": "A kick"},
]  # fmt: skip


def test_kinds_it_has_never_seen_get_working_tools(browser, base_url, kinds):
    """The tools come from the endpoint alone: kinds appended to it (stubbed here, and the
    placements answered by a stub too) are placed with the bodies their placement calls for."""
    httpx.post(f"{base_url}/api/runs", json={"speed": 5}, timeout=30).raise_for_status()
    posted: list[dict] = []

    def stub(page) -> None:
        page.route(
            "**/api/anomaly-kinds",
            lambda route: route.fulfill(json=kinds + NEW_KINDS),
        )

        def placed(route) -> None:
            if route.request.method != "POST":
                route.continue_()
                return
            body = route.request.post_data_json
            posted.append(body)
            answer = {"id": len(posted), "type": body["type"], "cells": [], "auto_placed": False}
            route.fulfill(status=201, json={**answer, "reason": "stubbed"})

        page.route("**/api/runs/current/anomalies", placed)

    page, watch = open_dashboard(browser, base_url, stub=stub)
    try:
        assert watch.problems == []
        wait_state(page, "cleaning")
        grid = page.evaluate("window.dashboard.maps.get(window.dashboard.mapName).grid")
        row = next(r for r, line in enumerate(grid) if "...." in line)
        col = grid[row].index("....")

        page.click("#tool-puddle")
        assert page.is_enabled("#auto-place")
        click_cell(page, [row, col])
        wait_disarmed(page, "puddle")
        page.click("#tool-puddle")
        page.click("#auto-place")
        wait_disarmed(page, "puddle")
        page.click("#tool-runner")
        assert page.is_disabled("#auto-place")  # the runner's kind has no auto_place
        click_cell(page, [row, col])
        click_cell(page, [row, col + 3])
        wait_disarmed(page, "runner")
        page.click("#tool-kick")
        wait_toast(page, "placed kick")
        assert posted == [
            {"type": "puddle", "cell": [row, col]},
            {"type": "puddle"},
            {"type": "runner", "start": [row, col], "end": [row, col + 3]},
            {"type": "kick"},
        ]
        assert watch.problems == []
    finally:
        page.close()


# Built tools, the event stream up and the map drawn (the 3D view aside).
LOADED = """() =>
    document.querySelectorAll('#tools [data-kind]').length > 0
    && document.querySelector('#conn').dataset.ok === 'true'
    && document.querySelector('#map-canvas').height > 0"""


def test_the_page_asks_for_the_api_token_once_per_tab(browser, serve, settings_for_tests):
    with serve(settings_for_tests(api_token=TOKEN, speed=5.0)) as base:
        page = browser.new_page()
        watch = Watch(page)
        asked: list[str] = []
        page.on("dialog", lambda d: (asked.append(d.message), d.accept(TOKEN)))
        page.goto(base + "/")
        page.wait_for_function(LOADED, timeout=20000)
        assert len(asked) == 1 and "VACUUM_API_TOKEN" in asked[0]
        assert watch.problems == []  # asked before the first refusal: no 401 at all
        page.reload()
        page.wait_for_function(LOADED, timeout=20000)
        assert len(asked) == 1  # the tab kept it
        start_run(page, "5")  # writes carry it too
        page.close()

        # Another tab asks again; a wrong answer is refused and asked for once more.
        other = browser.new_page()
        answers = iter(["not-the-token", TOKEN])
        asked.clear()
        other.on("dialog", lambda d: (asked.append(d.message), d.accept(next(answers))))
        other.goto(base + "/")
        other.wait_for_function(LOADED, timeout=20000)
        assert len(asked) == 2 and "refused" in asked[1]
        other.close()


def test_the_3d_view_on_loopback_is_not_framed_for_another_machine(
    browser, serve, settings_for_tests
):
    settings = settings_for_tests(viewer=True, allowed_hosts=[LAN_NAME], scene_hz=4.0)
    with serve(settings) as base:
        port = base.rsplit(":", 1)[1]
        page = browser.new_page()
        watch = Watch(page)
        page.goto(f"http://{LAN_NAME}:{port}/")
        page.wait_for_function(LOADED, timeout=20000)
        note = page.locator("#viser-wait")
        assert "loopback only" in note.text_content() and note.is_visible()
        assert page.locator("#viser").get_attribute("src") is None
        assert watch.problems == []
        page.close()


ONE_ROOM = """
########
#......#
#......#
#.D....#
########
"""


def test_the_results_view_shows_an_evaluation_and_runs_a_row_live(
    browser, serve, settings_for_tests, tmp_path
):
    map_path = tmp_path / "one_room.txt"
    map_path.write_text(ONE_ROOM)
    data = tmp_path / "data"
    argv = ["eval", "--maps", str(map_path), "--out", str(data / "eval-test"), "--jobs", "2"]
    assert app_main([*argv, "--only", "off:none,on:none", "--no-store"]) == 0
    # The server serves the evaluation's map (its own path as the operator gave it), so the
    # row's scenario can run on it.
    settings = settings_for_tests(data_dir=data, map=str(map_path), viewer=True, scene_hz=4.0)
    with serve(settings) as base:
        page, watch = open_dashboard(browser, base)
        try:
            page.wait_for_function(
                "document.querySelectorAll('#result-rows tbody tr').length === 2", timeout=20000
            )
            assert "eval-test: 2/2 ok" in page.inner_text("#result-select")
            assert page.locator("#result-empty").is_hidden()
            rows = page.eval_on_selector_all(
                "#result-rows tbody tr", "trs => trs.map(tr => tr.innerText)"
            )
            assert [r.split("\t")[1:4] for r in rows] == [
                ["one_room", "off", "none"],
                ["one_room", "on", "none"],
            ]
            page.wait_for_function(
                "document.querySelector('#result-summary').naturalWidth > 0", timeout=20000
            )
            assert "Table 6.1" in page.text_content("#result-tables")
            # A row's own PNG on a click, then the row again live.
            page.click("#result-rows tbody tr:nth-child(2) td:nth-child(2)")
            page.wait_for_function(
                "document.querySelector('#result-run-png').naturalWidth > 0", timeout=20000
            )
            page.select_option("#speed-select", "1")  # slow enough to see it cleaning
            page.click("#result-rows tbody tr:nth-child(2) button")
            wait_state(page, "cleaning", timeout=20000)
            current = httpx.get(f"{base}/api/runs/current").json()
            assert current["map_name"] == "one_room"
            assert watch.problems == []
        finally:
            httpx.post(f"{base}/api/runs/current/stop", timeout=30)
            page.close()
