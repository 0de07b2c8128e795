"""Simulation speed: steps/s and real-time factor per scene, beside raw MuJoCo on the same scene.

Scenes: the robot alone in an empty room; each bundled map with the lidar at 10 Hz; a resting
cable; the robot pushing a cable. Each scene is driven the way a run drives it: a 50 ms control
tick (25 physics steps) with a velocity command and a lidar read per tick (cast at 10 Hz). The
raw figure replays the same scene from the same state with `mj_step` only.

The floor-ranging array sweeps inside every tick (20 Hz); its rows time that sweep where it
runs, in a furnished map without a cable, with a resting cable out of the fan's view, and with
a cable in view (driving at it, until just before the bumper reaches it), against the whole tick.

    python bench/sim.py [--json] [--seconds 10]

With --json the last stdout line is {"results": [{"scene", "rtf", "raw_rtf", ...}, ...],
"floor_scan": [{"scene", "sweep_us", "tick_us", "share", ...}, ...]}.
Targets: furnished map with lidar >= 50x real time; resting cable >= 25x.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.anomalies.cable import Cable  # noqa: E402
from app.maps import GridMap, bundled_map_names, load_map  # noqa: E402
from app.pipeline.robot_io import FloorScan  # noqa: E402
from app.sim.simulator import TIMESTEP, Simulator  # noqa: E402

TICK_STEPS = 25
EMPTY_ROOM = "\n".join(["#" * 14] + ["#" + "." * 12 + "#"] * 5 + ["#D" + "." * 11 + "#"])
EMPTY_ROOM += "\n" + "\n".join(["#" + "." * 12 + "#"] * 5 + ["#" * 14])


def measure(sim: Simulator, seconds: float, command: tuple[float, float], lidar: bool) -> dict:
    """Wrapper figure (the Simulator as a run uses it), then raw mj_step from the same state."""
    ticks = round(seconds / (TICK_STEPS * TIMESTEP))
    state_spec = mujoco.mjtState.mjSTATE_INTEGRATION
    saved = np.zeros(mujoco.mj_stateSize(sim.model, state_spec))
    mujoco.mj_getState(sim.model, sim.data, saved, state_spec)
    start = time.perf_counter()
    for tick in range(ticks):
        # A gentle weave so the robot meets walls and cables from varying angles.
        v, w = command
        sim.set_body_velocity(v, w * math.sin(tick / 20))
        sim.step(TICK_STEPS)
        if lidar:
            sim.lidar()
    wall = time.perf_counter() - start
    steps = ticks * TICK_STEPS

    model, data = sim.model, sim.data
    mujoco.mj_setState(model, data, saved, state_spec)
    mujoco.mj_forward(model, data)
    start = time.perf_counter()
    for _ in range(ticks):
        mujoco.mj_step(model, data, TICK_STEPS)
    raw_wall = time.perf_counter() - start
    return {
        "steps_per_s": steps / wall,
        "rtf": steps * TIMESTEP / wall,
        "raw_steps_per_s": steps / raw_wall,
        "raw_rtf": steps * TIMESTEP / raw_wall,
        "nbody": model.nbody,
        "ngeom": model.ngeom,
        "warnings": sim.warnings(),
    }


def scenes(seconds: float) -> list[dict]:
    results = []
    empty = GridMap.from_text(EMPTY_ROOM, name="empty_room")

    sim = Simulator(empty)
    row = measure(sim, seconds, (0.3, 1.0), lidar=False)
    results.append({"scene": "robot_alone", **row})

    for name in bundled_map_names():
        sim = Simulator(load_map(name))
        row = measure(sim, seconds, (0.3, 1.0), lidar=True)
        results.append({"scene": f"{name}_lidar", "walls": len(sim.walls), **row})

    grid = load_map("custom_house")
    sim = Simulator(grid)
    dock_r, dock_c = grid.dock
    # A cable three rows away from the dock, left alone while the robot weaves near the dock.
    cells = _free_run(grid, dock_r - 3, dock_c, 4)
    sim.add_anomaly(Cable(cells))
    sim.step(1000)  # let it settle (and fall asleep)
    row = measure(sim, seconds, (0.2, 2.0), lidar=True)
    results.append({"scene": "custom_house_lidar_resting_cable", **row})

    sim = Simulator(empty)
    dock_r, dock_c = empty.dock
    sim.add_anomaly(Cable(tuple((r, dock_c + 3) for r in range(dock_r - 3, dock_r + 4))))
    sim.set_body_velocity(0.1, 0.0)
    sim.step(3000)  # drive onto the cable: the bevel is pushing it from here on
    row = measure(sim, seconds, (0.1, 0.0), lidar=True)
    results.append({"scene": "empty_room_pushing_cable", **row})
    return results


def sweep_cost(sim: Simulator, ticks: int, command: tuple[float, float], until=None) -> dict:
    """Mean cost of the floor sweep inside `step()` per tick, and of the whole tick (velocity
    command with the weave of `measure`, 25 steps with their sweep, lidar read), over `ticks`
    or until `until(sim)`."""
    inner = sim._sweep_floor
    spent: list[float] = []

    def timed() -> FloorScan:
        start = time.perf_counter()
        scan = inner()
        spent.append(time.perf_counter() - start)
        return scan

    sim._sweep_floor = timed  # type: ignore[method-assign]
    start = time.perf_counter()
    done = 0
    try:
        for tick in range(ticks):
            if until is not None and until(sim):
                break
            v, w = command
            sim.set_body_velocity(v, w * math.sin(tick / 20))
            sim.step(TICK_STEPS)
            sim.lidar()
            done += 1
    finally:
        del sim._sweep_floor
    wall = time.perf_counter() - start
    return {
        "ticks": done,
        "rays": len(sim.floor_scan().ranges),
        "sweep_us": sum(spent) / max(1, len(spent)) * 1e6,
        "tick_us": wall / max(1, done) * 1e6,
        "share": sum(spent) / wall if wall > 0 else 0.0,
    }


def floor_scan_rows(seconds: float) -> list[dict]:
    ticks = round(seconds / (TICK_STEPS * TIMESTEP))
    rows = []
    sim = Simulator(load_map("custom_house"))
    rows.append({"scene": "custom_house_no_cable", **sweep_cost(sim, ticks, (0.3, 1.0))})

    grid = load_map("custom_house")
    sim = Simulator(grid)
    dock_r, dock_c = grid.dock
    sim.add_anomaly(Cable(_free_run(grid, dock_r - 3, dock_c, 4)))
    sim.step(1000)
    # Turning on the dock: the cable three rows away never enters the fan.
    row = sweep_cost(sim, ticks, (0.0, 2.0))
    rows.append({"scene": "custom_house_resting_cable_out_of_view", **row})

    empty = GridMap.from_text(EMPTY_ROOM, name="empty_room")
    best = None
    for _ in range(5):  # one pass over the cable is short: take the least disturbed of five
        sim = Simulator(empty)
        dock_r, dock_c = empty.dock
        sim.add_anomaly(Cable(tuple((r, dock_c + 3) for r in range(dock_r - 3, dock_r + 4))))
        cable_x = float(sim.anomalies()[0].vertices[:, 0].mean())  # type: ignore[index]
        # Skip to where the far row first reaches the cable, then time until the bumper is there.
        sim.set_body_velocity(0.3, 0.0)
        while sim.true_pose().x + sim.params.radius + 0.36 < cable_x:
            sim.step(TICK_STEPS)
        row = sweep_cost(
            sim, ticks, (0.3, 0.0), until=lambda s, x=cable_x: s.true_pose().x + s.params.radius > x
        )
        if best is None or row["sweep_us"] < best["sweep_us"]:
            best = row
    assert best is not None
    rows.append({"scene": "empty_room_cable_in_view", **best})
    return rows


def _free_run(grid: GridMap, row: int, col: int, length: int) -> tuple[tuple[int, int], ...]:
    """`length` free cells along `row` starting at or right of `col`."""
    for start in range(col, grid.cols - length):
        cells = tuple((row, c) for c in range(start, start + length))
        if all(grid.is_reachable(cell) and cell != grid.dock for cell in cells):
            return cells
    raise SystemExit(f"no free run of {length} cells in row {row} of {grid.name}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="last line: one JSON object")
    parser.add_argument("--seconds", type=float, default=10.0, help="sim seconds per scene")
    args = parser.parse_args()
    results = scenes(args.seconds)
    sweeps = floor_scan_rows(args.seconds)
    header = f"{'scene':36} {'steps/s':>9} {'rtf':>7} {'raw steps/s':>12} {'raw rtf':>8}"
    print(header)
    print("-" * len(header))
    for row in results:
        print(
            f"{row['scene']:36} {row['steps_per_s']:9.0f} {row['rtf']:6.1f}x "
            f"{row['raw_steps_per_s']:12.0f} {row['raw_rtf']:7.1f}x"
        )
    print()
    header = (
        f"{'floor scan':36} {'rays':>5} {'sweep us':>9} {'tick us':>8} {'share':>6} {'ticks':>6}"
    )
    print(header)
    print("-" * len(header))
    for row in sweeps:
        print(
            f"{row['scene']:36} {row['rays']:5d} {row['sweep_us']:9.1f} {row['tick_us']:8.0f} "
            f"{row['share']:6.1%} {row['ticks']:6d}"
        )
    if args.json:
        print(json.dumps({"results": results, "floor_scan": sweeps}))


if __name__ == "__main__":
    main()
