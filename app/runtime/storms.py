"""Seeded anomaly storms: many anomalies and live commands thrown at one headless run.

`make_storm(grid, seed)` is pure and deterministic (the same map and seed give the same storm):
a scenario whose schedule holds several anomalies at random sim times (door thresholds, cables,
flips), plus live commands for the run's command queue, the path the API's commands take
(`Run.submit`, drained at the start of the next tick). Each storm mixes in some of the
`INGREDIENTS`, the situations a plain schedule rarely meets: a flip while a cable is being
swept aside, a cable lying across a threshold, two commands in one tick, anomalies beside the
dock, commands sent while the run is paused.

`run_storm(storm)` steps the run on the caller's thread and sends each command before the tick
it is due in, so a storm replays exactly. It never raises: a run ends docked or with the
referee's failure reason, an exception (out of a tick, or a command failing with anything but
the refusals the API maps to 4xx) is a `crash`, and a run its watchdog had to stop is a
`hang`. What bounds a run is the referee's sim-time budget (`TIMEOUT`), which every unpaused
tick advances; the watchdog here is the harness checking that bound: a tick budget derived from
it, and a wall-clock limit that also interrupts a tick which never returns.
"""

from __future__ import annotations

import math
import random
import signal
import threading
import time
import traceback
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from app.anomalies import ANOMALY_KINDS, AnomalyEntry, KindContext
from app.maps import Cell, Doorway, GridMap, find_doorways
from app.pipeline.behaviour.executor import CONTROL_HZ
from app.pipeline.behaviour.recovery_trees import MOVE_CABLE
from app.runtime.owner import RunEnded
from app.runtime.run import Run, default_max_sim_s
from app.runtime.schedule import AnomalyLimitReached
from app.runtime.state import RunResult, RunState
from app.scenario import Scenario

INGREDIENTS = (
    "flip_in_cable_recovery",
    "cable_across_threshold",
    "two_in_one_tick",
    "beside_dock",
    "while_paused",
)
"""The situations a storm may mix in beyond its random schedule (each storm takes 2-4)."""

CAUSES = (
    "doorway_boundary",
    "cable",
    "wheels_off_ground",
    "shear_cliff",
    "small_surface_change",
    "wheel_slippage",
    "semi_static_object",
    "no_such_cause",
)
"""Causes of fake detections: the FMEA table's, and one it lacks (the run must refuse it)."""

MAX_ANOMALIES = 20
"""Anomalies commands may hold in the world at once: the server's default bound."""

REFUSALS = (ValueError, KeyError, AnomalyLimitReached, RunEnded)
"""What a command may fail with and still be answered (the API maps each to a 4xx); any other
exception from a command is a bug."""

WHEN_AT = "at"
WHEN_CABLE_RECOVERY = "cable_recovery"
"""A command sent `at_s` sim seconds after the run's first cable sweep starts."""


@dataclass(frozen=True)
class StormCommand:
    """One command for the run's queue, or `hold`: send nothing more for `args[0]` ticks (so
    commands after a pause arrive over several paused ticks, where sim time stands still)."""

    at_s: float
    command: str
    args: tuple[Any, ...] = ()
    when: str = WHEN_AT
    why: str = "random"

    def to_dict(self) -> dict[str, Any]:
        args = [
            ANOMALY_KINDS[a.type].to_dict(a) if isinstance(a, AnomalyEntry) else a
            for a in self.args
        ]
        return {
            "at_s": self.at_s,
            "command": self.command,
            "args": args,
            "when": self.when,
            "why": self.why,
        }


@dataclass(frozen=True)
class Storm:
    """A scenario and the live commands sent to its run."""

    seed: int
    scenario: Scenario
    commands: tuple[StormCommand, ...]
    ingredients: tuple[str, ...]

    @property
    def hold_ticks(self) -> int:
        return sum(int(c.args[0]) for c in self.commands if c.command == "hold")

    def to_dict(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "ingredients": list(self.ingredients),
            "scenario": self.scenario.to_dict(),
            "commands": [c.to_dict() for c in self.commands],
        }


# -- generation (pure) ------------------------------------------------------------------------


def make_storm(
    grid: GridMap,
    seed: int,
    *,
    map_name: str | None = None,
    horizon_s: float | None = None,
    max_sim_s: float | None = None,
) -> Storm:
    """The storm of `seed` on `grid` (`map_name`: what the scenario names, the grid's name by
    default). Anomalies and commands fall in [1, `horizon_s`] sim seconds (by default about the
    length of a clean run); `max_sim_s` is the run's budget (None: the runtime's default)."""
    rng = random.Random(seed)
    doorways = tuple(find_doorways(grid))
    ctx = KindContext(grid, doorways)
    horizon = horizon_s if horizon_s is not None else 1.2 * grid.reachable_count
    places = _Places(grid, ctx)
    scheduled: list[AnomalyEntry] = []
    commands: list[StormCommand] = []

    def when() -> float:
        return round(rng.uniform(1.0, horizon), 2)

    for _ in range(rng.randint(2, 4)):
        scheduled.append(places.random_anomaly(rng, at_s=when()))
    for _ in range(rng.randint(1, 3)):
        commands.append(_random_command(rng, places, when()))
    ingredients = tuple(sorted(rng.sample(INGREDIENTS, rng.randint(2, 4))))
    for name in ingredients:
        if name == "flip_in_cable_recovery":
            commands.append(StormCommand(when(), "place_on_route", ("cable",), why=name))
            delay = round(rng.uniform(0.0, 20.0), 2)
            flip = (AnomalyEntry.make("flip"),)
            commands.append(StormCommand(delay, "add_anomaly", flip, WHEN_CABLE_RECOVERY, name))
        elif name == "cable_across_threshold":
            across = places.cable_across_threshold(rng)
            if across is not None:
                door_cell, cable_cells = across
                t = when()
                scheduled.append(AnomalyEntry.make("doorway", (door_cell,), at_s=t))
                scheduled.append(AnomalyEntry.make("cable", cable_cells, at_s=t))
        elif name == "two_in_one_tick":
            t = when()
            for _ in range(2):
                commands.append(_random_command(rng, places, t, why=name))
        elif name == "beside_dock":
            cable = places.cable_beside_dock(rng)
            if cable is not None:
                scheduled.append(AnomalyEntry.make("cable", cable, at_s=when()))
            # Late, so it may meet the robot on its way home.
            door = places.doorway_nearest_dock()
            if door is not None:
                t = round(rng.uniform(0.5 * horizon, 1.1 * horizon), 2)
                commands.append(StormCommand(t, "add_anomaly", (_doorway(door),), why=name))
        elif name == "while_paused":
            t = when()
            commands.append(StormCommand(t, "pause", why=name))
            for _ in range(rng.randint(1, 3)):
                commands.append(StormCommand(t, "hold", (rng.randint(1, 5),), why=name))
                commands.append(_random_command(rng, places, t, why=name))
            commands.append(StormCommand(t, "hold", (rng.randint(1, 5),), why=name))
            commands.append(StormCommand(t, "resume", why=name))
    scenario = Scenario(
        map=map_name or grid.name,
        seed=rng.randrange(2**16),
        replan=rng.random() < 0.7,
        detection="detectors" if rng.random() < 0.2 else "oracle",
        auto_ack_s=rng.choice((1.0, 5.0, 15.0, 30.0)),
        max_sim_s=max_sim_s,
        anomalies=tuple(scheduled),
        name=f"storm-{seed}",
    )
    # Stable by time: commands of one instant keep the order they were made in.
    ordered = sorted(enumerate(commands), key=lambda ic: (ic[1].when, ic[1].at_s, ic[0]))
    return Storm(seed, scenario, tuple(c for _, c in ordered), ingredients)


def _doorway(cell: Cell) -> AnomalyEntry:
    return AnomalyEntry.make("doorway", (cell,))


def _random_command(
    rng: random.Random, places: _Places, at_s: float, why: str = "random"
) -> StormCommand:
    choice = rng.choice(("add", "add", "route", "inject", "ack", "flip"))
    if choice == "add":
        return StormCommand(at_s, "add_anomaly", (places.random_anomaly(rng, at_s=None),), why=why)
    if choice == "route":
        return StormCommand(at_s, "place_on_route", (rng.choice(("doorway", "cable")),), why=why)
    if choice == "inject":
        cells = (rng.choice(places.floor),) if rng.random() < 0.5 else ()
        return StormCommand(at_s, "inject_detection", (rng.choice(CAUSES), cells), why=why)
    if choice == "ack":
        return StormCommand(at_s, "ack", (None,), why=why)
    return StormCommand(at_s, "add_anomaly", (AnomalyEntry.make("flip"),), why=why)


class _Places:
    """Where anomalies may go on one map: doorway cells and straight cable runs, all valid
    for the simulator (checked with the kinds' own rules), in a fixed order."""

    def __init__(self, grid: GridMap, ctx: KindContext) -> None:
        self.grid, self.ctx = grid, ctx
        dock = tuple(grid.dock)
        self.floor: list[Cell] = [
            (r, c)
            for r in range(grid.rows)
            for c in range(grid.cols)
            if grid.is_reachable((r, c)) and (r, c) != dock
        ]
        self.doors: list[Doorway] = [d for d in ctx.doorways if dock not in d.cells]
        self.door_cells: list[Cell] = [cell for d in self.doors for cell in d.cells]
        self.cables: list[tuple[Cell, ...]] = [
            run for run in self._straight_runs(2, 6) if self._valid("cable", run)
        ]

    def _valid(self, kind: str, cells: tuple[Cell, ...]) -> bool:
        try:
            ANOMALY_KINDS[kind].validate(self.grid, AnomalyEntry.make(kind, cells))
        except ValueError:
            return False
        return True

    def _straight_runs(self, shortest: int, longest: int) -> Iterator[tuple[Cell, ...]]:
        floor = set(self.floor)
        for r, c in self.floor:
            for dr, dc in ((0, 1), (1, 0)):
                run = [(r, c)]
                while len(run) < longest:
                    nxt = (run[-1][0] + dr, run[-1][1] + dc)
                    if nxt not in floor:
                        break
                    run.append(nxt)
                    if len(run) >= shortest:
                        yield tuple(run)

    def random_anomaly(self, rng: random.Random, *, at_s: float | None) -> AnomalyEntry:
        kinds = ["cable", "flip"] + (["doorway", "doorway"] if self.door_cells else [])
        kind = rng.choice(kinds)
        if kind == "doorway":
            return AnomalyEntry.make("doorway", (rng.choice(self.door_cells),), at_s=at_s)
        if kind == "cable" and self.cables:
            return AnomalyEntry.make("cable", rng.choice(self.cables), at_s=at_s)
        return AnomalyEntry.make("flip", at_s=at_s, direction=rng.choice((1, -1)))

    def cable_across_threshold(self, rng: random.Random) -> tuple[Cell, tuple[Cell, ...]] | None:
        """A doorway cell and a cable through it along the passage, reaching up to two cells
        into each room, or None when the map has no such doorway."""
        options = []
        for door in self.doors:
            step = (1, 0) if door.passage == "vertical" else (0, 1)
            for cell in door.cells:
                run = [cell]
                for sign in (-1, 1):
                    for k in (1, 2):
                        nxt = (cell[0] + sign * k * step[0], cell[1] + sign * k * step[1])
                        if nxt not in self.floor:
                            break
                        run.insert(0 if sign < 0 else len(run), nxt)
                if len(run) >= 3 and self._valid("cable", tuple(run)):
                    options.append((cell, tuple(run)))
        return rng.choice(options) if options else None

    def cable_beside_dock(self, rng: random.Random) -> tuple[Cell, ...] | None:
        """A cable with a cell next to the dock (8-neighbours), or None."""
        dr, dc = self.grid.dock
        near = {(dr + i, dc + j) for i in (-1, 0, 1) for j in (-1, 0, 1)}
        options = [run for run in self.cables if near.intersection(run)]
        return rng.choice(options) if options else None

    def doorway_nearest_dock(self) -> Cell | None:
        if not self.door_cells:
            return None
        dr, dc = self.grid.dock
        return min(self.door_cells, key=lambda cell: (abs(cell[0] - dr) + abs(cell[1] - dc), cell))


# -- running ----------------------------------------------------------------------------------


class StormHung(Exception):
    """The storm's wall-clock watchdog fired while a tick was running."""


@dataclass
class StormOutcome:
    """How a storm's run ended: `outcome` is "docked", the failure reason, "crash" or "hang"."""

    seed: int
    outcome: str
    ingredients: tuple[str, ...]
    result: RunResult | None = None
    error: str = ""
    sent: int = 0
    refused: int = 0
    ticks: int = 0
    wall_s: float = 0.0
    refusals: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        result = self.result
        return {
            "seed": self.seed,
            "outcome": self.outcome,
            "ingredients": list(self.ingredients),
            "state": result.state.value if result else None,
            "failure_reason": result.failure_reason.value if result else None,
            "detail": result.detail if result else "",
            "coverage": round(result.coverage, 4) if result else None,
            "sim_time_s": round(result.sim_time_s, 2) if result else None,
            "recoveries": len(result.recoveries) if result else 0,
            "interventions": len(result.interventions) if result else 0,
            "commands_sent": self.sent,
            "commands_refused": self.refused,
            "refusals": dict(self.refusals),
            "ticks": self.ticks,
            "wall_s": round(self.wall_s, 2),
            "error": self.error,
        }


def tick_budget(run: Run, storm: Storm) -> int:
    """Ticks a storm's run may take: its sim-time budget in ticks, the paused ones, and slack
    for the ticks a pause lasts before its resume arrives."""
    budget = run.referee.max_sim_s or default_max_sim_s(run.grid, run.follower.desired_speed)
    return math.ceil(budget * CONTROL_HZ) + storm.hold_ticks + 100


def run_storm(
    storm: Storm, *, grid: GridMap | None = None, wall_limit_s: float = 600.0
) -> StormOutcome:
    """Run `storm` to its end on this thread; never raises (see the module docstring)."""
    t0 = time.perf_counter()
    outcome = StormOutcome(storm.seed, "crash", storm.ingredients)
    # Later than the between-ticks check, which says more about where the run stood.
    alarm = _WallAlarm(wall_limit_s + min(30.0, wall_limit_s))
    try:
        with alarm:
            run = Run(storm.scenario, grid=grid, max_anomalies=MAX_ANOMALIES)
            _drive(run, storm, outcome, t0 + wall_limit_s, tick_budget(run, storm))
            if outcome.outcome != "hang":
                outcome.result = run.result()
                outcome.outcome, outcome.error = _judge(outcome.result)
    except StormHung:
        outcome.outcome = "hang"
        outcome.error = f"wall-clock watchdog: still in a tick after {wall_limit_s:g} s"
    except Exception as exc:
        outcome.outcome = "crash"
        outcome.error = "".join(traceback.format_exception(exc))[-2000:]
    outcome.wall_s = time.perf_counter() - t0
    return outcome


def _drive(run: Run, storm: Storm, outcome: StormOutcome, deadline: float, budget: int) -> None:
    timed = [c for c in storm.commands if c.when == WHEN_AT]
    triggered = [c for c in storm.commands if c.when == WHEN_CABLE_RECOVERY]
    sweep_started: float | None = None
    hold = 0
    waiting: list[tuple[StormCommand, Any]] = []
    while not run.finished:
        now = run.sim.sim_time
        if sweep_started is None and run.snapshot.active_tree == MOVE_CABLE:
            sweep_started = now
            due = [StormCommand(round(now + c.at_s, 2), c.command, c.args, why=c.why)
                   for c in triggered]  # fmt: skip
            timed = sorted(timed + due, key=lambda c: c.at_s)
        while timed and hold == 0 and timed[0].at_s <= now + 1e-9:
            command = timed.pop(0)
            if command.command == "hold":
                hold = int(command.args[0])
            else:
                waiting.append((command, run.submit(command.command, *command.args)))
                outcome.sent += 1
        run.tick()
        hold = max(0, hold - 1)
        outcome.ticks += 1
        for command, future in waiting:
            if future.done():
                _account(command, future, outcome)
        waiting = [(c, f) for c, f in waiting if not f.done()]
        if outcome.ticks > budget:
            outcome.outcome = "hang"
            outcome.error = (
                f"tick watchdog: {outcome.ticks} ticks (budget {budget}) and the run has not "
                f"ended; state {run.state.value}, sim time {run.sim.sim_time:.1f} s"
            )
            return
        if time.perf_counter() > deadline:
            outcome.outcome = "hang"
            outcome.error = f"wall-clock watchdog: not ended by sim time {run.sim.sim_time:.1f} s"
            return
    # Sent in the run's last tick: the run ended before draining them (as RunEnded would).
    outcome.refused += len(waiting)
    for command, _ in waiting:
        key = f"{command.command}: unanswered, the run ended"
        outcome.refusals[key] = outcome.refusals.get(key, 0) + 1


def _account(command: StormCommand, future: Any, outcome: StormOutcome) -> None:
    exc = future.exception()
    if exc is None:
        return
    if not isinstance(exc, REFUSALS):
        raise exc
    outcome.refused += 1
    key = f"{command.command}: {type(exc).__name__}"
    outcome.refusals[key] = outcome.refusals.get(key, 0) + 1


def _judge(result: RunResult) -> tuple[str, str]:
    """The outcome label, and what is wrong when the result itself breaks a rule."""
    if result.state is RunState.DOCKED and result.success:
        return "docked", ""
    if result.state is RunState.ERROR and result.failure_reason.value != "none":
        if result.failure_reason.value == "internal_error":
            return "crash", result.detail
        return result.failure_reason.value, ""
    return "crash", f"ended in state {result.state.value} with reason {result.failure_reason}"


class _WallAlarm:
    """SIGALRM after `seconds`, raising StormHung in the main thread: the one way to stop a
    tick that never returns. Off the main thread (or without setitimer) it does nothing, and
    only the between-ticks checks stand."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds
        self._armed = False
        self._previous: Any = None

    def __enter__(self) -> _WallAlarm:
        if hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGALRM, self._fire)
            signal.setitimer(signal.ITIMER_REAL, self.seconds)
            self._armed = True
        return self

    def _fire(self, signum: int, frame: Any) -> None:
        raise StormHung()

    def __exit__(self, *exc: object) -> None:
        if self._armed:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._previous)
