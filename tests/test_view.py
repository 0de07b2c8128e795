"""The viser adapter: real port read back, a map drawn once, frames drawn incrementally."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from app.maps import GridMap
from app.view import AnomalyLines, SceneFrame, SceneView, TreeLine

GRID = GridMap.from_text("#######\n#D....#\n#.....#\n#######", name="tiny")


def busy_port() -> tuple[socket.socket, int]:
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen()
    return sock, int(sock.getsockname()[1])


@pytest.fixture
def view():
    sock, port = busy_port()
    frames: list[SceneFrame] = []
    v = SceneView(lambda: frames[-1] if frames else None, port=port, scene_hz=20)
    v.asked_port, v.frames = port, frames
    yield v
    v.close()
    sock.close()


def frame(**fields) -> SceneFrame:
    defaults = {"grid": GRID, "run_id": "run-1", "state": "cleaning", "detail": None,
                "sim_time": 3.0, "coverage": 0.25, "pose": (0.5, 0.8, 0.3)}  # fmt: skip
    return SceneFrame(**{**defaults, **fields})


def test_viser_takes_the_next_port_and_reports_it(view):
    assert view.port != view.asked_port and view.port > 0


def test_frames_draw_floor_colours_path_cable_and_tree(view):
    view.draw(frame())
    assert view._clean_handle is None
    clean = frame(cleaned=frozenset({(1, 2), (2, 3), (0, 0)}), path=((1, 2), (1, 3), (2, 3)),
                  anomalies=(AnomalyLines("cable", "#111111", polylines=(
                                 ((0.5, 0.5, 0.01), (1.0, 0.5, 0.01), (1.5, 0.6, 0.01)),)),
                             AnomalyLines("doorway", "#ea580c",
                                          segments=(((1.0, 0.2), (1.0, 0.9)),))),
                  tree_name="vacuum_coverage",
                  tree=(TreeLine("vacuum_coverage", "RUNNING", 0),
                        TreeLine("plan_route", "SUCCESS", 1)))  # fmt: skip
    view.draw(clean)
    # Two cleaned floor tiles (the wall cell (0, 0) is no floor): 8 vertices, 4 triangles.
    assert view.cleaned_tiles == 2 and len(view._clean_handle.vertices) == 8
    assert "plan_route" in view._tree_html.content and "#15803d" in view._tree_html.content
    assert "cleaning" in view._status_html.content and "25.0%" in view._status_html.content
    assert view._progress.value == 25.0
    assert view._robot.position[0] == pytest.approx(0.5)
    # The route ahead: three cells, two segments joining their centres.
    path = np.asarray(view._path_handle.points)
    assert path.shape == (2, 2, 3)
    assert path[0, 0, :2] == pytest.approx(GRID.cell_to_world((1, 2)))
    assert path[1, 1, :2] == pytest.approx(GRID.cell_to_world((2, 3)))
    # Each kind in its own colour: the cable's two segments, the threshold's one line.
    cable = view._anomaly_handles["/anomalies/cable/shapes"]
    assert np.asarray(cable.points).shape == (2, 2, 3) and cable.visible
    assert np.asarray(cable.colors).reshape(-1, 3)[0].tolist() == [17, 17, 17]
    door = view._anomaly_handles["/anomalies/doorway/lines"]
    assert np.asarray(door.points)[0, :, :2] == pytest.approx(np.array([[1.0, 0.2], [1.0, 0.9]]))
    assert np.asarray(door.colors).reshape(-1, 3)[0].tolist() == [234, 88, 12]
    # The cable taken away: its drawing is hidden, the threshold's stays.
    view.draw(frame(anomalies=(clean.anomalies[1],), path=clean.path, cleaned=clean.cleaned))
    assert not view._anomaly_handles["/anomalies/cable/shapes"].visible
    assert view._anomaly_handles["/anomalies/doorway/lines"].visible


def test_the_view_thread_follows_its_source(view):
    view.frames.append(frame())
    view.start()
    deadline = time.monotonic() + 5
    while view.frames_drawn < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert view.frames_drawn >= 3
