"""`python -m app plan`: tile a map, plan its coverage, print the figures (or JSON, or a PNG)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from app.maps import GridMap, MapError, bundled_map_names, load_map
from app.pipeline.planning.coverage import (
    DEFAULT_PLANNER,
    PLANNERS,
    CoveragePlan,
    coverage,
    overlap,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan",
        help="plan the coverage of a map and print its figures",
        description="Plan the coverage of a map. MAP is a bundled name "
        f"({', '.join(bundled_map_names())}) or a path to a map YAML or a text grid.",
    )
    p.add_argument("map", nargs="?", default="custom_house", metavar="MAP")
    p.add_argument("--cell-size", type=float, default=None, metavar="M", help="cell side, metres")
    p.add_argument("--planner", choices=sorted(PLANNERS), default=DEFAULT_PLANNER)
    p.add_argument("--dock", type=_xy, default=None, metavar="X,Y", help="dock, world metres")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--png", type=Path, default=None, metavar="FILE", help="draw grid and path")
    p.set_defaults(func=run)


def _xy(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres, got {text!r}") from None
    return (x, y)


def plan_summary(grid: GridMap, plan: CoveragePlan) -> dict:
    """The `--json` object of `python -m app plan` (keys are a contract)."""
    return {
        "map": grid.name,
        "planner": plan.planner,
        "cell_size_m": round(grid.cell_size, 6),
        "rows": grid.rows,
        "cols": grid.cols,
        "reachable_cells": grid.reachable_count,
        "unreachable_cells": grid.unreachable_count,
        "moves": plan.length,
        "overlap": round(overlap(plan, grid), 4),
        "turns": plan.turns,
        "coverage": round(coverage(plan, grid), 6),
        "returns_to_dock": plan.returns_to_dock,
        "plan_ms": round(plan.plan_ms, 3),
        "dock": list(grid.dock),
        "path": [list(c) for c in plan.cells],
        "grid": grid.to_text(),
    }


def run(args: argparse.Namespace) -> int:
    try:
        grid = load_map(args.map, cell_size=args.cell_size, dock_xy=args.dock)
    except MapError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from app.pipeline.planning.coverage import plan_coverage

    plan = plan_coverage(grid, grid.dock, planner=args.planner)
    summary = plan_summary(grid, plan)
    if args.png is not None:
        draw_plan_png(grid, plan, args.png)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"map {summary['map']}: {grid.rows} x {grid.cols} cells of {grid.cell_size:.2f} m")
    print(
        f"reachable {summary['reachable_cells']}, unreachable {summary['unreachable_cells']}, "
        f"dock {tuple(grid.dock)}"
    )
    print(
        f"planner {plan.planner}: {summary['moves']} moves, overlap {summary['overlap']:.3f}, "
        f"{summary['turns']} turns, coverage {summary['coverage']:.1%}, "
        f"returns to dock: {'yes' if plan.returns_to_dock else 'no'}, {summary['plan_ms']:.1f} ms"
    )
    if args.png is not None:
        print(f"wrote {args.png}")
    return 0


def draw_plan_png(grid: GridMap, plan: CoveragePlan, path: Path, px: int = 14) -> None:
    """Draw obstacles, unreachable cells, reachable floor, the path and the dock."""
    from PIL import Image, ImageDraw

    img = Image.new("RGB", (grid.cols * px, grid.rows * px), (40, 44, 52))
    draw = ImageDraw.Draw(img)
    colours = {".": (236, 239, 244), "x": (191, 97, 106), "#": (46, 52, 64)}
    for r, line in enumerate(grid.to_text()):
        for c, ch in enumerate(line):
            draw.rectangle([c * px, r * px, (c + 1) * px - 1, (r + 1) * px - 1], fill=colours[ch])
    points = [(c * px + px / 2, r * px + px / 2) for r, c in plan.cells]
    if len(points) > 1:
        draw.line(points, fill=(94, 129, 172), width=max(1, px // 5))
    dr, dc = grid.dock
    draw.ellipse(
        [dc * px + 2, dr * px + 2, (dc + 1) * px - 3, (dr + 1) * px - 3], fill=(163, 190, 140)
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path)
