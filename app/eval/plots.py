"""The evaluation's pictures (matplotlib, Agg: no display needed).

- One PNG per run: the grid, the cells cleaned, the path driven (from the sim pose) with the
  recovery segments in another colour, the anomalies and where the run failed.
- summary.png: the overheads per cell against the dissertation's (Table 6.4), per map.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from app.eval import dissertation as diss  # noqa: E402
from app.eval.metrics import mean_spread  # noqa: E402
from app.maps import GridMap  # noqa: E402

COLOURS = {"doorway": "#dc2626", "cable": "#ea580c", "flip": "#eab308"}
"""Figure 5.1's markers: red thresholds, orange cables, yellow flips."""
PATH = "#2563eb"
RECOVERY = "#db2777"
TRACE_STEP_S = 0.2
"""Sim seconds between the path's points (`app.eval.execute.TRACE_EVERY_TICKS` ticks)."""


def _extent(grid: GridMap) -> tuple[float, float, float, float]:
    half = grid.cell_size / 2
    x0, y0 = grid.cell_to_world((0, 0))
    x1, y1 = grid.cell_to_world((grid.rows - 1, grid.cols - 1))
    return (x0 - half, x1 + half, y1 - half, y0 + half)


def run_png(
    path: Path,
    grid: GridMap,
    row: dict[str, Any],
    outcome: dict[str, Any],
    anomalies: list[dict[str, Any]],
) -> None:
    """Draw one run to `path`."""
    image = np.where(grid.reachable, 1.0, np.where(grid.free, 0.8, 0.25))
    cleaned = np.zeros(grid.free.shape, dtype=bool)
    for r, c in outcome.get("cleaned") or []:
        cleaned[r, c] = True
    fig, ax = plt.subplots(figsize=(7, 7 * grid.rows / max(1, grid.cols) + 0.6), dpi=90)
    extent = _extent(grid)
    ax.imshow(image, cmap="gray", vmin=0, vmax=1, extent=extent, interpolation="nearest")
    overlay = np.zeros((*grid.free.shape, 4))
    overlay[cleaned] = (0.13, 0.77, 0.37, 0.35)
    ax.imshow(overlay, extent=extent, interpolation="nearest")
    points = np.asarray(outcome.get("path") or [], dtype=float).reshape(-1, 2)
    recovering = list(outcome.get("recovering") or [])
    if len(points) > 1:
        flags = np.asarray(recovering[: len(points)] + [False] * (len(points) - len(recovering)))
        ax.plot(points[:, 0], points[:, 1], color=PATH, lw=0.8, label="path")
        masked = np.where(flags[:, None], points, np.nan)
        ax.plot(masked[:, 0], masked[:, 1], color=RECOVERY, lw=1.6, label="recovery")
    for anomaly in anomalies:
        _draw_anomaly(ax, grid, anomaly, points)
    dock = grid.cell_to_world(grid.dock)
    ax.plot(*dock, marker="s", color="black", ms=6, label="dock")
    if not row["success"] and len(points):
        ax.plot(points[-1, 0], points[-1, 1], marker="X", color="black", ms=12, label="failed")
    ok = "success" if row["success"] else f"FAILED: {row['failure_reason']}"
    ax.set_title(
        f"{row['map']}  {row['mode']}  {row['anomaly']}  ({row['detection']})\n{ok}  "
        f"sim {row['sim_time_s'] or 0:.0f} s  coverage {100 * row['coverage']:.1f} %",
        fontsize=9,
    )
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    ax.set_xticks([])
    ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _draw_anomaly(ax: Any, grid: GridMap, anomaly: dict[str, Any], points: np.ndarray) -> None:
    kind = anomaly["type"]
    colour = COLOURS.get(kind, "#6b7280")
    if kind == "doorway":
        x, y = grid.cell_to_world(tuple(anomaly["cell"]))
        ax.plot(x, y, marker="o", color=colour, ms=9, mec="black", label="threshold")
    elif kind == "cable":
        xy = np.asarray([grid.cell_to_world(tuple(c)) for c in anomaly["cells"]])
        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=4, solid_capstyle="round", label="cable")
    elif kind == "flip" and len(points):
        index = min(len(points) - 1, int((anomaly.get("at_s") or 0) / TRACE_STEP_S))
        ax.plot(*points[index], marker="*", color=colour, ms=14, mec="black", label="flip")


def summary_png(path: Path, rows: list[dict[str, Any]]) -> None:
    """Overhead per cell, ours against the dissertation's, for doorway and cable, with and
    without replanning (one group of bars per map, oracle detection first)."""
    detection = "oracle" if any(r["detection"] == "oracle" for r in rows) else rows[0]["detection"]
    rows = [r for r in rows if r["detection"] == detection]
    maps: list[str] = []
    for r in rows:
        if r["map"] not in maps:
            maps.append(r["map"])
    series = [("on", "doorway"), ("on", "cable"), ("replan", "doorway"), ("replan", "cable")]
    fig, axes = plt.subplots(1, len(series), figsize=(4 * len(series), 3.6), dpi=90, sharey=False)
    for ax, (mode, anomaly) in zip(axes, series, strict=True):
        ours, spread, theirs = [], [], []
        for name in maps:
            stats = mean_spread(
                r["overhead_per_cell_s"]
                for r in rows
                if (r["map"], r["mode"], r["anomaly"]) == (name, mode, anomaly)
            )
            ours.append(stats[0] if stats else 0.0)
            spread.append(stats[1] if stats else 0.0)
            col = diss.column_of(name)
            theirs.append(diss.OVERHEAD_PER_CELL_S[(mode, anomaly)][col] if col is not None else 0)
        x = np.arange(len(maps))
        ax.bar(x - 0.2, ours, 0.4, yerr=spread, label="ours", color=PATH)
        ax.bar(x + 0.2, theirs, 0.4, label="dissertation", color="#9ca3af")
        ax.set_xticks(x, maps, rotation=20, fontsize=7)
        ax.set_title(f"{anomaly}, {'replanning' if mode == 'replan' else 'no replanning'}")
        ax.set_ylabel("overhead per cell (s)")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Table 6.4: overhead per cell ({detection} detection)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
