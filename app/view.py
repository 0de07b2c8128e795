"""The viser 3D view of a run: one adapter that owns its scene handles, fed by frames only.

`SceneView` starts a viser server, draws a map once (walls as one batched mesh of boxes, floor
cells as one batched mesh of tiles whose colours change as they get cleaned) and then follows
`SceneFrame`s: the robot with its heading and tilt, the planned path as one line-segments
object, door thresholds, the live cable shape, optional lidar rays, and a GUI panel with state,
coverage, sim time and the active behaviour tree with coloured node statuses.

It never touches the simulation: `frame_from_snapshot` builds a frame from a run's immutable
`RunSnapshot`, pulled by the view's own thread at up to `scene_hz`. Software WebGL (no GPU)
makes every scene update expensive for a browser, so the view only sends what changed, and drops
to `fast_hz` while a run goes faster than real time.
"""

from __future__ import annotations

import html
import logging
import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from app.anomalies import ANOMALY_KINDS
from app.geometry import ROBOT_RADIUS_M
from app.maps import Cell, GridMap

if TYPE_CHECKING:
    from app.runtime.state import RunSnapshot

log = logging.getLogger(__name__)

STATE_COLOURS: dict[str, str] = {
    "idle": "#6b7280",
    "cleaning": "#2563eb",
    "paused": "#a16207",
    "returning": "#7c3aed",
    "docked": "#15803d",
    "error": "#dc2626",
    "stopped": "#6b7280",
    "recovering": "#ea580c",
    "awaiting_intervention": "#dc2626",
}
"""Shared with the dashboard's CSS (static/style.css): banner, tree and log use the same hues."""

STATUS_COLOURS: dict[str, str] = {
    "RUNNING": "#ea580c",
    "SUCCESS": "#15803d",
    "FAILURE": "#dc2626",
    "INVALID": "#9ca3af",
}

_DIRTY_RGB = (196, 201, 210)
_CLEAN_RGB = (96, 165, 250)
_WALL_RGB = (71, 85, 105)
_PATH_RGB = (37, 99, 235)
_ROBOT_RGB = (30, 41, 59)
_HEADING_RGB = (250, 204, 21)
_LIDAR_RGB = (220, 38, 38)

ROBOT_HEIGHT = 0.09


@dataclass(frozen=True)
class TreeLine:
    """One behaviour-tree node as the GUI lists it (depth 0 = root)."""

    name: str
    status: str
    depth: int


@dataclass(frozen=True)
class AnomalyLines:
    """One anomaly as the view draws it: world segments (a threshold's line) and polylines (a
    cable's live shape), in its kind's colour."""

    kind: str
    colour: str
    segments: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = ()
    polylines: tuple[tuple[tuple[float, float, float], ...], ...] = ()


@dataclass(frozen=True)
class SceneFrame:
    """Everything the 3D view shows at one instant. All arrays are copies the view may keep."""

    grid: GridMap
    run_id: str | None
    state: str
    detail: str | None
    sim_time: float
    coverage: float
    pose: tuple[float, float, float]
    """World x, y (metres) and yaw (radians) of the robot."""
    cleaned: frozenset[Cell] = frozenset()
    path: tuple[Cell, ...] = ()
    """The remaining planned route, robot's next cell first."""
    body_wxyz: tuple[float, float, float, float] | None = None
    """Full 3D orientation of the chassis (shows a flipped robot); None = flat at `pose` yaw."""
    body_z: float = 0.0
    anomalies: tuple[AnomalyLines, ...] = ()
    lidar: np.ndarray | None = field(default=None, compare=False)
    """(N, 2) world points where the rays ended, or None."""
    tree_name: str = ""
    tree: tuple[TreeLine, ...] = ()
    real_time_factor: float = 1.0


class SceneView:
    """A viser server drawing one run. Create, `start()` its thread, `close()` when done."""

    def __init__(
        self,
        source: Callable[[], SceneFrame | None],
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        scene_hz: float = 30.0,
        fast_hz: float = 10.0,
        lidar: bool = False,
    ) -> None:
        import viser  # deferred: the headless parts of the app never pay viser's import

        self._source = source
        self._server = viser.ViserServer(host=host, port=port, label="vacuum", verbose=False)
        self.port = int(self._server.get_port())
        """The real port (viser takes the next free one when the asked one is busy)."""
        self._scene_hz = scene_hz
        self._fast_hz = min(fast_hz, scene_hz)
        self._show_lidar = lidar
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._map_key: tuple[str, int] | None = None
        self._last: SceneFrame | None = None
        self.frames_drawn = 0
        self._build_gui()

    # -- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, name="scene-view", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._server.stop()

    def _loop(self) -> None:
        while not self._stop.is_set():
            frame = None
            try:
                frame = self._source()
                if frame is not None:
                    self.draw(frame)
            except Exception:  # one bad frame must not end the view for the session
                log.exception("scene update failed")
            fast = frame is not None and frame.real_time_factor > 1.5
            self._stop.wait(1.0 / (self._fast_hz if fast else self._scene_hz))

    # -- drawing -----------------------------------------------------------------------------
    def draw(self, frame: SceneFrame) -> None:
        """Bring the scene up to `frame`, sending only what changed since the last one."""
        key = (frame.grid.name, id(frame.grid))
        last = self._last
        with self._server.atomic():
            if key != self._map_key:
                self._draw_map(frame.grid)
                self._map_key = key
                last = None
            if last is None or frame.cleaned != last.cleaned:
                self._colour_floor(frame.grid, frame.cleaned)
            if last is None or frame.path != last.path:
                self._draw_path(frame.grid, frame.path)
            if last is None or frame.anomalies != last.anomalies:
                self._draw_anomalies(frame.anomalies)
            if self._show_lidar:
                self._draw_lidar(frame)
            self._place_robot(frame)
            self._update_gui(frame, last)
        self._last = frame
        self.frames_drawn += 1

    def _draw_map(self, grid: GridMap) -> None:
        from app.sim.world import wall_boxes

        scene = self._server.scene
        scene.set_up_direction("+z")
        boxes = wall_boxes(grid, height=0.25)
        if boxes:
            # All walls as one mesh: a few hundred boxes cost one draw call.
            centres = np.array([(b.x, b.y, b.height / 2) for b in boxes])
            sizes = np.array([(2 * b.half_x, 2 * b.half_y, b.height) for b in boxes])
            vertices, faces = _boxes_mesh(centres, sizes)
            scene.add_mesh_simple("/map/walls", vertices, faces, color=_WALL_RGB)
        cells = grid.reachable_cells()
        self._floor_cells = cells
        self._tile_size = grid.cell_size * 0.94  # a hairline gap shows the cell grid
        self._tile_centres = {c: grid.cell_to_world(c) for c in cells}
        vertices, faces = _tiles_mesh(list(self._tile_centres.values()), self._tile_size, 0.002)
        scene.add_mesh_simple(
            "/map/floor", vertices, faces, color=_DIRTY_RGB, flat_shading=True, cast_shadow=False
        )
        self._clean_handle = None
        dx, dy = grid.cell_to_world(grid.dock)
        scene.add_cylinder(
            "/map/dock", radius=0.2, height=0.01, color=(21, 128, 61), position=(dx, dy, 0.005)
        )
        # Look at the map's centre from the south, high enough to see every room.
        (x0, y0), (x1, y1) = (
            grid.cell_to_world((grid.rows - 1, 0)),
            grid.cell_to_world((0, grid.cols - 1)),
        )
        cx, cy, span = (x0 + x1) / 2, (y0 + y1) / 2, max(x1 - x0, y1 - y0, 1.0)
        # Far enough that the whole map fits a view narrower than it is wide (the dashboard's
        # iframe at 1280 px, beside viser's own fixed panel).
        eye = (cx, cy - 0.55 * span, 0.95 * span)
        self._server.initial_camera.look_at = (cx, cy, 0.0)
        self._server.initial_camera.position = eye
        for client in self._server.get_clients().values():
            client.camera.look_at = (cx, cy, 0.0)
            client.camera.position = eye
        robot = scene.add_frame("/robot", show_axes=False)
        self._robot = robot
        scene.add_cylinder(
            "/robot/body",
            radius=ROBOT_RADIUS_M,
            height=ROBOT_HEIGHT,
            color=_ROBOT_RGB,
            position=(0.0, 0.0, ROBOT_HEIGHT / 2),
        )
        scene.add_box(
            "/robot/heading",
            color=_HEADING_RGB,
            dimensions=(0.12, 0.04, 0.01),
            position=(0.09, 0.0, ROBOT_HEIGHT + 0.005),
        )
        self._path_handle = None
        self._anomaly_handles: dict[str, object] = {}
        self._lidar_handle = None

    def _colour_floor(self, grid: GridMap, cleaned: frozenset[Cell]) -> None:
        """Cleaned tiles are one mesh a hair above the floor, rebuilt when the set changes."""
        centres = [self._tile_centres[c] for c in sorted(cleaned) if c in self._tile_centres]
        if not centres:
            if self._clean_handle is not None:
                self._clean_handle.visible = False
            return
        vertices, faces = _tiles_mesh(centres, self._tile_size, 0.004)
        self._clean_handle = self._server.scene.add_mesh_simple(
            "/map/cleaned", vertices, faces, color=_CLEAN_RGB, flat_shading=True, cast_shadow=False
        )
        self.cleaned_tiles = len(centres)

    def _segments(self, name: str, points: np.ndarray, rgb: tuple[int, int, int], width: float):
        """Replace (or hide) one line-segments object; `points` is (N, 2, 3)."""
        if len(points) == 0:
            return self._server.scene.add_line_segments(
                name, np.zeros((1, 2, 3)), rgb, thickness=width, visible=False
            )
        return self._server.scene.add_line_segments(name, points, rgb, thickness=width)

    def _draw_path(self, grid: GridMap, path: Sequence[Cell]) -> None:
        xy = np.array([grid.cell_to_world(c) for c in path]) if path else np.zeros((0, 2))
        pts = np.column_stack([xy, np.full(len(xy), 0.01)]) if len(xy) else np.zeros((0, 3))
        segs = np.stack([pts[:-1], pts[1:]], axis=1) if len(pts) > 1 else np.zeros((0, 2, 3))
        self._path_handle = self._segments("/path", segs, _PATH_RGB, 0.03)

    def _draw_anomalies(self, anomalies: Sequence[AnomalyLines]) -> None:
        """One segments object per kind and drawing style; kinds no longer present are hidden."""
        groups: dict[str, tuple[str, list[np.ndarray], float]] = {}
        for item in anomalies:
            if item.segments:
                flat = [[(*a, 0.012), (*b, 0.012)] for a, b in item.segments]
                key = f"/anomalies/{item.kind}/lines"
                groups.setdefault(key, (item.colour, [], 0.06))[1].append(np.array(flat))
            for line in item.polylines:
                if len(line) > 1:
                    v = np.asarray(line, dtype=float)
                    key = f"/anomalies/{item.kind}/shapes"
                    groups.setdefault(key, (item.colour, [], 0.02))[1].append(
                        np.stack([v[:-1], v[1:]], axis=1)
                    )
        for key in set(self._anomaly_handles) - set(groups):
            self._anomaly_handles[key] = self._segments(key, np.zeros((0, 2, 3)), (0, 0, 0), 0.01)
        for key, (colour, parts, width) in groups.items():
            segs = np.concatenate(parts).reshape(-1, 2, 3)
            self._anomaly_handles[key] = self._segments(key, segs, _rgb(colour), width)

    def _draw_lidar(self, frame: SceneFrame) -> None:
        if frame.lidar is None or len(frame.lidar) == 0:
            self._lidar_handle = self._segments("/lidar", np.zeros((0, 2, 3)), _LIDAR_RGB, 0.005)
            return
        x, y, _ = frame.pose
        ends = np.column_stack([frame.lidar, np.full(len(frame.lidar), 0.1)])
        starts = np.tile([x, y, 0.1], (len(ends), 1))
        self._lidar_handle = self._segments(
            "/lidar", np.stack([starts, ends], axis=1), _LIDAR_RGB, 0.005
        )

    def _place_robot(self, frame: SceneFrame) -> None:
        x, y, yaw = frame.pose
        if frame.body_wxyz is not None:
            wxyz = frame.body_wxyz
        else:
            wxyz = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        self._robot.position = (x, y, frame.body_z)
        self._robot.wxyz = wxyz

    # -- GUI panel ---------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self._server.gui
        gui.configure_theme(show_logo=False, show_share_button=False, control_width="small")
        # Docked beside the scene, never over the robot (floating, it covered the far rooms of
        # the map at 1280 px).
        gui.main_panel.dock_right()
        self._status_html = gui.add_html(_status_html(None))
        self._progress = gui.add_progress_bar(0.0, color="blue")
        self._tree_html = gui.add_html(_tree_html("", ()))

    def _update_gui(self, frame: SceneFrame, last: SceneFrame | None) -> None:
        status = _status_html(frame)
        if status != self._status_html.content:
            self._status_html.content = status
        percent = round(frame.coverage * 100, 1)
        if self._progress.value != percent:
            self._progress.value = percent
        if last is None or (frame.tree_name, frame.tree) != (last.tree_name, last.tree):
            self._tree_html.content = _tree_html(frame.tree_name, frame.tree)


def frame_from_snapshot(
    grid: GridMap, run_id: str | None, state: str, snap: RunSnapshot | None
) -> SceneFrame:
    """What the view draws for a run's snapshot (None: the map idle, robot on the dock)."""
    if snap is None:
        x, y = grid.cell_to_world(grid.dock)
        return SceneFrame(
            grid=grid, run_id=run_id, state=state, detail=None, sim_time=0.0, coverage=0.0,
            pose=(x, y, 0.0),
        )  # fmt: skip
    anomalies = []
    for a in snap.anomalies:
        kind = ANOMALY_KINDS.get(a.type)
        colour = kind.colour if kind is not None else "#6b7280"
        if a.drawing.segments or a.drawing.polylines:
            anomalies.append(AnomalyLines(a.type, colour, a.drawing.segments, a.drawing.polylines))
    return SceneFrame(
        grid=grid,
        run_id=run_id,
        state=state,
        detail=snap.detail or None,
        sim_time=snap.sim_time,
        coverage=snap.coverage,
        pose=snap.pose,
        cleaned=snap.cleaned,
        path=snap.route_ahead,
        body_wxyz=snap.body_wxyz,
        body_z=snap.body_z,
        anomalies=tuple(anomalies),
        tree_name=snap.active_tree or "",
        tree=tuple(TreeLine(n.name, n.status, n.depth) for n in snap.nodes),
        real_time_factor=snap.real_time_factor,
    )


def _rgb(colour: str) -> tuple[int, int, int]:
    value = colour.lstrip("#")
    return int(value[0:2], 16), int(value[2:4], 16), int(value[4:6], 16)


def _status_html(frame: SceneFrame | None) -> str:
    if frame is None:
        return "<div style='font:13px sans-serif;color:#6b7280'>No run</div>"
    # Only the two known details name a state; other details are free text (why it stopped).
    label = frame.detail if frame.detail in ("recovering", "awaiting_intervention") else frame.state
    colour = STATE_COLOURS.get(label, STATE_COLOURS.get(frame.state, "#6b7280"))
    words = html.escape(label.replace("_", " "))
    return (
        "<div style='font:13px sans-serif;line-height:1.6'>"
        f"<span style='background:{colour};color:#fff;border-radius:4px;padding:1px 8px;"
        f"font-weight:600'>{words}</span>"
        f"<span style='margin-left:8px'>coverage <b>{frame.coverage:.1%}</b></span>"
        f"<span style='margin-left:8px'>sim <b>{_clock(frame.sim_time)}</b></span></div>"
    )


def _tree_html(name: str, lines: Sequence[TreeLine]) -> str:
    if not lines:
        return "<div style='font:12px sans-serif;color:#6b7280'>No behaviour tree yet</div>"
    rows = [
        f"<div style='font:12px/1.5 monospace'><b>{html.escape(name)}</b></div>",
    ]
    for line in lines:
        colour = STATUS_COLOURS.get(line.status, "#9ca3af")
        rows.append(
            f"<div style='font:12px/1.5 monospace;padding-left:{line.depth * 12}px'>"
            f"<span style='color:{colour}'>&#9679;</span> {html.escape(line.name)}</div>"
        )
    return "".join(rows)


def _clock(seconds: float) -> str:
    minutes, secs = divmod(int(seconds), 60)
    return f"{minutes}:{secs:02d}"


def _boxes_mesh(centres: np.ndarray, sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One mesh of axis-aligned boxes (centres and full sizes, (N, 3) each)."""
    unit = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    faces = np.array(
        [
            [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],  # -x, +x
            [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],  # -y, +y
            [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],  # -z, +z
        ]
    )  # fmt: skip
    vertices = (unit[None, :, :] * sizes[:, None, :] + centres[:, None, :]).reshape(-1, 3)
    all_faces = (faces[None, :, :] + 8 * np.arange(len(centres))[:, None, None]).reshape(-1, 3)
    return vertices, all_faces


def _tiles_mesh(
    centres: Sequence[tuple[float, float]], size: float, z: float
) -> tuple[np.ndarray, np.ndarray]:
    """One mesh of flat square tiles facing up."""
    xy = np.asarray(centres, dtype=float).reshape(-1, 2)
    half = size / 2
    corners = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    vertices = np.concatenate(
        [(xy[:, None, :] + corners[None, :, :]), np.full((len(xy), 4, 1), z)], axis=2
    ).reshape(-1, 3)
    quad = np.array([[0, 1, 2], [0, 2, 3]])
    faces = (quad[None, :, :] + 4 * np.arange(len(xy))[:, None, None]).reshape(-1, 3)
    return vertices, faces
