"""Behaviour trees, built by pure functions, and the registry the executor runs them from.

`vacuum_coverage` is the dissertation's default tree (its Figure 4.4): plan the route, then
process route / go to / check finished until every instruction is done, then return to the dock.
`run_instructions` is the same loop without planning or docking: the generic way to execute a
list of instructions handed over by a responder. The recovery trees are added to the registry
the executor is given (`{**TREES, **RECOVERY_TREES}`), never by import-time magic.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import py_trees
from py_trees.composites import Selector, Sequence
from py_trees.decorators import SuccessIsRunning

from app.maps import Cell
from app.pipeline.behaviour.behaviours import (
    CheckIfFinished,
    GoTo,
    PlanMissed,
    PlanRoute,
    ProcessRoute,
)

VACUUM_COVERAGE = "vacuum_coverage"
RUN_INSTRUCTIONS = "run_instructions"


@dataclass(frozen=True)
class TreeSpec:
    """What a tree builder is told: its blackboard namespace and the dock cell."""

    name: str
    namespace: str
    dock: Cell


TreeBuilder = Callable[[TreeSpec], py_trees.behaviour.Behaviour]
"""A pure function: spec -> root behaviour (not yet set up)."""


def create_instruction_loop(
    namespace: str, name: str = "work_through_instructions", *, suffix: str = ""
) -> py_trees.behaviour.Behaviour:
    """Until check_if_finished succeeds: process_route then go_to, one goal at a time.

    The selector re-checks `check_if_finished` every tick (memory off); a goal that succeeds
    turns into RUNNING so the loop goes on; a goal that fails fails the loop. `suffix` keeps
    the node names of a second loop in one tree apart from the first's.
    """
    one_goal = Sequence(
        "next_goal" + suffix,
        memory=True,
        children=[
            ProcessRoute(namespace, name="process_route" + suffix),
            GoTo(namespace, name="go_to" + suffix),
        ],
    )
    return Selector(
        name,
        memory=False,
        children=[
            CheckIfFinished(namespace, name="check_if_finished" + suffix),
            SuccessIsRunning("until_finished" + suffix, child=one_goal),
        ],
    )


def create_coverage_tree(spec: TreeSpec) -> py_trees.behaviour.Behaviour:
    """vacuum_coverage: plan_route, work through the instructions, plan once more over any
    cell the estimate says was missed and work through that, return to the dock."""
    return Sequence(
        spec.name,
        memory=True,
        children=[
            PlanRoute(spec.namespace),
            create_instruction_loop(spec.namespace),
            PlanMissed(spec.namespace),
            create_instruction_loop(
                spec.namespace, name="work_through_missed_cells", suffix="_missed"
            ),
            GoTo(target=spec.dock, name="return_to_dock"),
        ],
    )


def create_run_instructions_tree(spec: TreeSpec) -> py_trees.behaviour.Behaviour:
    """run_instructions: work through the instructions the executor was handed, then stop."""
    return create_instruction_loop(spec.namespace, name=spec.name)


TREES: dict[str, TreeBuilder] = {
    VACUUM_COVERAGE: create_coverage_tree,
    RUN_INSTRUCTIONS: create_run_instructions_tree,
}
"""The named trees this module provides."""
