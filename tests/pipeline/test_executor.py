"""Executor: 20 Hz ticking, and the error-state mode tested with a small tree of our own."""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from app.maps import GridMap
from app.pipeline.behaviour.behaviours import MoveForward
from app.pipeline.behaviour.executor import ExecutorMode
from app.pipeline.behaviour.instructions import Instruction
from app.pipeline.behaviour.trees import TREES, TreeSpec, create_run_instructions_tree
from app.pipeline.events import EventBus


def back_off_tree(spec: TreeSpec) -> py_trees.behaviour.Behaviour:
    """A little recovery: drive backwards a bit, then work through the given instructions."""
    return py_trees.composites.Sequence(
        spec.name,
        memory=True,
        children=[MoveForward(speed=-0.1, duration_s=1.0), create_run_instructions_tree(spec)],
    )


REGISTRY = {**TREES, "back_off": back_off_tree}


def start_and_run(fakes, seconds: float, **kwargs):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    executor, robot = fakes.make_executor(grid, trees=REGISTRY, **kwargs)
    executor.start()
    fakes.step(executor, robot, int(seconds * 20))
    return grid, executor, robot


def finish(fakes, executor, robot):
    fakes.run_until(executor, robot, lambda: executor.mode is not ExecutorMode.COVERAGE)


def test_error_state_pauses_runs_a_tree_and_resumes_the_remaining_route(fakes):
    grid, executor, robot = start_and_run(fakes, 20.0)
    bus_events = []
    executor.bus = EventBus()
    executor.bus.subscribe(bus_events.append)
    remaining = executor.remaining_instructions
    assert 0 < len(remaining) < len(executor.instructions)
    executor.enter_error_state("test")
    assert executor.mode is ExecutorMode.ERROR and not executor.goal_active
    fakes.step(executor, robot, 5)
    assert robot.velocity == (0.0, 0.0)
    assert executor.remaining_instructions == remaining
    far_cell = (1, 9) if remaining[0].cell != (1, 9) else (6, 1)
    executor.run_tree("back_off", [Instruction.wait(0.5), Instruction.go_to(far_cell)])
    assert executor.error_tree_status is Status.RUNNING
    for _ in range(2000):
        fakes.step(executor, robot)
        if executor.error_tree_status is not Status.RUNNING:
            break
    assert executor.error_tree_status is Status.SUCCESS
    assert executor.mode is ExecutorMode.ERROR
    executor.end_error_state(replan=False)
    assert executor.mode is ExecutorMode.COVERAGE
    # The robot moved off the route, so resuming starts with a GO_TO back onto it.
    assert executor.remaining_instructions[0].kind.value == "go_to"
    assert executor.remaining_instructions[1:] == remaining[1:]
    finish(fakes, executor, robot)
    assert executor.mode is ExecutorMode.FINISHED and executor.plans == 1
    assert executor.cleaned == set(grid.reachable_cells())
    kinds = [e.kind for e in bus_events]
    assert kinds[:3] == ["error_state_entered", "tree_started", "tree_finished"]
    assert "error_state_ended" in kinds


def test_end_error_state_with_replan_plans_over_cells_not_yet_cleaned(fakes):
    grid, executor, robot = start_and_run(fakes, 30.0)
    cleaned_before = set(executor.cleaned)
    executor.enter_error_state("test")
    executor.run_tree("back_off", [])
    fakes.run_until(executor, robot, lambda: executor.error_tree_status is not Status.RUNNING)
    executor.end_error_state(replan=True)
    fakes.step(executor, robot)
    assert executor.plans == 2
    new_route_cells = {ins.cell for ins in executor.instructions}
    todo = set(grid.reachable_cells()) - cleaned_before
    assert todo <= new_route_cells
    assert len(executor.instructions) < len(grid.reachable_cells())
    finish(fakes, executor, robot)
    assert executor.mode is ExecutorMode.FINISHED


def test_run_tree_needs_error_state_and_a_known_tree(fakes):
    _, executor, _ = start_and_run(fakes, 1.0)
    try:
        executor.run_tree("back_off", [])
    except RuntimeError:
        pass
    else:
        raise AssertionError("run_tree outside error state must raise")
    executor.enter_error_state("x")
    try:
        executor.run_tree("no_such_tree", [])
    except KeyError as exc:
        assert "back_off" in str(exc)
    else:
        raise AssertionError("unknown tree must raise")


def test_a_failing_error_tree_reports_failure_and_holds(fakes):
    def failing(spec):
        return py_trees.behaviours.Failure(name=spec.name)

    grid = GridMap.from_text(fakes.TWO_ROOMS)
    executor, robot = fakes.make_executor(grid, trees={**TREES, "fails": failing})
    executor.start()
    fakes.step(executor, robot, 40)
    executor.enter_error_state("x")
    executor.run_tree("fails", [])
    fakes.step(executor, robot, 3)
    assert executor.error_tree_status is Status.FAILURE
    assert executor.mode is ExecutorMode.ERROR and robot.velocity == (0.0, 0.0)


def test_cells_of_non_cleaning_instructions_are_not_counted(fakes):
    _, executor, robot = start_and_run(fakes, 2.0)
    executor.enter_error_state("x")
    before = set(executor.cleaned)
    far = Instruction(Instruction.go_to((1, 9)).kind, cell=(1, 9), cleans=False)
    executor.run_tree("run_instructions", [far])
    fakes.run_until(executor, robot, lambda: executor.error_tree_status is not Status.RUNNING)
    assert executor.error_tree_status is Status.SUCCESS
    assert executor.cleaned == before


def test_pause_and_resume_keep_the_route(fakes):
    _, executor, robot = start_and_run(fakes, 10.0)
    remaining = executor.remaining_instructions
    executor.pause()
    fakes.step(executor, robot, 20)
    assert executor.mode is ExecutorMode.PAUSED and robot.velocity == (0.0, 0.0)
    executor.resume()
    assert executor.remaining_instructions[-len(remaining) + 1 :] == remaining[1:]
    finish(fakes, executor, robot)
    assert executor.mode is ExecutorMode.FINISHED and executor.plans == 1


def test_planned_cells_lead_with_the_robots_cell_until_it_is_cleaned(fakes):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    executor, robot = fakes.make_executor(grid)
    executor.start()
    seen = {"dirty": 0, "cleaned": 0}
    for _ in range(30 * 20):
        fakes.step(executor, robot)
        if executor.mode is not ExecutorMode.COVERAGE:
            break
        here = executor.context.current_cell()
        planned = executor.planned_cells()
        if here in executor.cleaned:
            seen["cleaned"] += 1
            assert not planned or planned[0] != here
        else:
            seen["dirty"] += 1
            assert planned[0] == here
    assert seen["dirty"] > 0 and seen["cleaned"] > 0
