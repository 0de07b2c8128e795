"""Keep-clear cells (a pushed cable): resumed routes step around them, the follower slows."""

from __future__ import annotations

from app.maps import GridMap
from app.pipeline.behaviour.executor import CAUTION_SPEED, ExecutorMode
from app.pipeline.behaviour.instructions import (
    Instruction,
    InstructionKind,
    Move,
    moves_to_instructions,
)
from app.pipeline.planning.replan import reroute_around


def test_reroute_drops_steps_onto_avoided_cells_and_bridges_the_gap_with_a_go_to():
    route = moves_to_instructions((1, 1), ["right", "right", "right", "down", "left"])
    # (1, 3) is avoided: the step onto it goes, the next step (from (1, 3)) becomes a GO_TO.
    out = reroute_around((1, 1), route, {(1, 3)})
    assert [(i.kind, i.cell) for i in out] == [
        (InstructionKind.MOVE, (1, 2)),
        (InstructionKind.GO_TO, (1, 4)),
        (InstructionKind.MOVE, (2, 4)),
        (InstructionKind.MOVE, (2, 3)),
    ]
    assert out[0] == Instruction.step(Move.RIGHT, (1, 2))


def test_reroute_starts_with_a_go_to_when_the_robot_is_off_the_route():
    route = moves_to_instructions((1, 1), ["right", "right"])
    out = reroute_around((4, 4), route, {(9, 9)})
    assert [(i.kind, i.cell) for i in out] == [
        (InstructionKind.GO_TO, (1, 2)),
        (InstructionKind.MOVE, (1, 3)),
    ]
    assert reroute_around((1, 1), route, {(9, 9)}) == route


def test_resume_without_replan_keeps_off_cleaned_keep_clear_cells(fakes):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    executor, robot = fakes.make_executor(grid)
    executor.start()
    fakes.step(executor, robot, 200)
    remaining = executor.remaining_instructions
    ahead = [i.cell for i in remaining[:6] if i.kind is InstructionKind.MOVE]
    avoid = set(ahead[2:4])
    executor.cleaned.update(avoid)  # as after a sweep over them
    executor.keep_clear = lambda: frozenset(avoid)
    executor.enter_error_state("cable")
    executor.end_error_state(replan=False)
    cells = [i.cell for i in executor.remaining_instructions]
    assert not avoid & set(cells)
    assert InstructionKind.GO_TO in {i.kind for i in executor.remaining_instructions}


def test_follower_slows_to_caution_speed_near_keep_clear_cells(fakes):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    executor, robot = fakes.make_executor(grid)
    # Every free cell but the dock's row is "near the cable": the cap must hold there.
    near = frozenset(c for c in grid.reachable_cells() if c[0] <= 3)
    executor.keep_clear = lambda: near
    executor.start()
    fast_far, slow_near, capped_for = 0.0, 0.0, 0
    for _ in range(1200):
        fakes.step(executor, robot)
        if executor.mode is not ExecutorMode.COVERAGE:
            break
        v = executor.motion.command[0]
        capped_for = capped_for + 1 if executor.motion.speed_cap is not None else 0
        # The deceleration limit (1.5 m/s^2) takes two ticks from cruise to the cap; the
        # footprint check looks 0.4 m ahead, so the body is still short of the cells then.
        if capped_for >= 3:
            slow_near = max(slow_near, v)
        elif capped_for == 0:
            fast_far = max(fast_far, v)
    assert 0.0 < slow_near <= CAUTION_SPEED + 1e-9
    assert fast_far > CAUTION_SPEED + 0.05
