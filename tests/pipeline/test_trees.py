"""Trees are pure builders; ticking vacuum_coverage walks plan -> route -> dock."""

from __future__ import annotations

from py_trees.common import Status

from app.maps import GridMap
from app.pipeline.behaviour.executor import ExecutorMode
from app.pipeline.behaviour.trees import (
    RUN_INSTRUCTIONS,
    TREES,
    VACUUM_COVERAGE,
    TreeSpec,
    create_coverage_tree,
)


def names(root):
    return [node.name for node in root.iterate()]


def test_builders_are_pure_and_registered():
    spec = TreeSpec(VACUUM_COVERAGE, "/trees_test", (1, 1))
    a, b = create_coverage_tree(spec), create_coverage_tree(spec)
    assert a is not b and names(a) == names(b)
    assert a.name == "vacuum_coverage"
    assert sorted(names(a)) == sorted(
        [
            "vacuum_coverage",
            "plan_route",
            "work_through_instructions",
            "check_if_finished",
            "until_finished",
            "next_goal",
            "process_route",
            "go_to",
            "plan_missed",
            "work_through_missed_cells",
            "check_if_finished_missed",
            "until_finished_missed",
            "next_goal_missed",
            "process_route_missed",
            "go_to_missed",
            "return_to_dock",
        ]
    )
    assert [c.name for c in a.children] == [
        "plan_route",
        "work_through_instructions",
        "plan_missed",
        "work_through_missed_cells",
        "return_to_dock",
    ]
    assert set(TREES) >= {VACUUM_COVERAGE, RUN_INSTRUCTIONS}


def test_coverage_tree_statuses_while_running(fakes):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    executor, robot = fakes.make_executor(grid)
    executor.start()
    fakes.step(executor, robot)
    status = dict(executor.node_statuses())
    assert status["plan_route"] == Status.SUCCESS.value
    assert status["check_if_finished"] == Status.FAILURE.value
    assert status["go_to"] == Status.RUNNING.value
    assert status["vacuum_coverage"] == Status.RUNNING.value
    assert status["return_to_dock"] == Status.INVALID.value


def test_coverage_tree_cleans_everything_and_docks(fakes):
    grid = GridMap.from_text(fakes.TWO_ROOMS)
    executor, robot = fakes.make_executor(grid)
    executor.start()
    fakes.run_until(executor, robot, lambda: executor.mode is not ExecutorMode.COVERAGE)
    assert executor.mode is ExecutorMode.FINISHED
    assert executor.cleaned == set(grid.reachable_cells())
    assert grid.world_to_cell(robot.pose().x, robot.pose().y) == grid.dock
    assert executor.cursor == len(executor.instructions) and executor.plans == 1
