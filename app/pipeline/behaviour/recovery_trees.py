"""The recovery behaviour trees of the FMEA table, built by pure functions, and their registry.

Each BT solution of `fmea.json` names one of these trees; the executor runs it in error state
with the instructions its responder generated, from the registry it is given
(`{**TREES, **RECOVERY_TREES}`). As in the dissertation the responders do the thinking (where to
stand, how far to push) and the trees execute: stop whatever the robot was doing (cancel_goal),
then work through the instructions (process_route / go_to until check_if_finished), failing as
soon as a goal fails so the responder can ask for help. A responder makes a tree check its
own outcome by sensing with a check instruction (`back_off_and_cross_perpendicularly` checks the
wheel-drop switches after backing off a ridge), which fails the tree like a failed goal.

`await_manual_intervention` only stops the robot and stays RUNNING: the responder controller
ends it once the person has acknowledged and the robot is upright.

`retreat_and_navigate_around` (shear cliff, wheel slippage, no progress) and
`perpendicular_alignment_and_speed` (small surface change) are instruction runners too.
"""

from __future__ import annotations

import py_trees
from py_trees.composites import Sequence

from app.pipeline.behaviour.behaviours import CancelGoal
from app.pipeline.behaviour.trees import TREES, TreeBuilder, TreeSpec, create_instruction_loop

PERPENDICULAR_ALIGNMENT_TO_DOORWAY = "perpendicular_alignment_to_doorway"
MOVE_CABLE = "move_cable"
BACK_OFF_AND_CROSS_PERPENDICULARLY = "back_off_and_cross_perpendicularly"
AWAIT_MANUAL_INTERVENTION = "await_manual_intervention"
RETREAT_AND_NAVIGATE_AROUND = "retreat_and_navigate_around"
PERPENDICULAR_ALIGNMENT_AND_SPEED = "perpendicular_alignment_and_speed"


def create_recovery_tree(spec: TreeSpec) -> py_trees.behaviour.Behaviour:
    """cancel_goal, then the responder's instructions one goal at a time."""
    return Sequence(
        spec.name,
        memory=True,
        children=[
            CancelGoal(name="stop_robot"),
            create_instruction_loop(spec.namespace, name="follow_recovery_instructions"),
        ],
    )


def create_await_manual_intervention_tree(spec: TreeSpec) -> py_trees.behaviour.Behaviour:
    """cancel_goal, then RUNNING until the controller ends the error state."""
    return Sequence(
        spec.name,
        memory=True,
        children=[
            CancelGoal(name="stop_robot"),
            py_trees.behaviours.Running(name="await_acknowledgement"),
        ],
    )


RECOVERY_TREES: dict[str, TreeBuilder] = {
    PERPENDICULAR_ALIGNMENT_TO_DOORWAY: create_recovery_tree,
    MOVE_CABLE: create_recovery_tree,
    BACK_OFF_AND_CROSS_PERPENDICULARLY: create_recovery_tree,
    AWAIT_MANUAL_INTERVENTION: create_await_manual_intervention_tree,
    RETREAT_AND_NAVIGATE_AROUND: create_recovery_tree,
    PERPENDICULAR_ALIGNMENT_AND_SPEED: create_recovery_tree,
}
"""Recovery tree name -> builder."""


def all_trees() -> dict[str, TreeBuilder]:
    """The executor's registry: the coverage trees plus the recovery trees."""
    return {**TREES, **RECOVERY_TREES}


def known_tree_names() -> set[str]:
    """Tree names an FMEA table may name (`load_fmea(path, known_trees=known_tree_names())`)."""
    return set(all_trees())
