"""Blackboard keys: every key a behaviour reads or writes, in one place.

py_trees keeps one process-wide blackboard, so each tree an executor runs works in its own
namespace (`tree_namespace(executor_id, tree_name)`): the coverage tree's instructions survive
while a recovery tree runs, and two runs in one process (tests, the experiment runner) never see
each other's keys. Behaviours register the keys they use with access rights in `__init__`.
"""

from __future__ import annotations

import itertools

import py_trees

INSTRUCTIONS = "instructions"
"""list[Instruction]: the instructions the tree is working through."""
CURSOR = "cursor"
"""int: index of the first instruction not yet done (== len(instructions) when finished)."""
GOAL = "goal"
"""Goal | None: what process_route made of the next instruction(s), for go_to to execute."""
PLANNED = "planned"
"""bool: the instructions are current; plan_route plans only when this is False."""

_executor_ids = itertools.count(1)


def new_executor_id() -> int:
    """A process-unique id for one executor's namespaces."""
    return next(_executor_ids)


def tree_namespace(executor_id: int, tree_name: str) -> str:
    """The namespace of one tree of one executor, e.g. ``/executor_3/vacuum_coverage``."""
    return f"/executor_{executor_id}/{tree_name}"


def writer(namespace: str, name: str = "executor") -> py_trees.blackboard.Client:
    """A client with write access to every key of `namespace` (the executor loads instructions)."""
    client = py_trees.blackboard.Client(name=name, namespace=namespace)
    for key in (INSTRUCTIONS, CURSOR, GOAL, PLANNED):
        client.register_key(key, access=py_trees.common.Access.WRITE)
    return client
