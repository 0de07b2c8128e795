"""Instructions: what planners and responders hand the executor to carry out.

The coverage planner produces grid moves (the dissertation's four primitives); recovery
responders also need sub-cell motions (push a cable 10 cm, back off 5 cm, face a heading). Every
instruction is one small immutable record, so a list of them can be paused, resumed, logged and
compared in tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from app.maps import Cell


class Move(StrEnum):
    """One grid step (row 0 is the top of the map, so UP decreases the row)."""

    UP = "up"
    DOWN = "down"
    LEFT = "left"
    RIGHT = "right"

    @property
    def delta(self) -> Cell:
        """(d_row, d_col) of this move."""
        return _DELTAS[self]


_DELTAS: dict[Move, Cell] = {
    Move.UP: (-1, 0),
    Move.DOWN: (1, 0),
    Move.LEFT: (0, -1),
    Move.RIGHT: (0, 1),
}


class InstructionKind(StrEnum):
    """What an instruction asks of the robot."""

    MOVE = "move"
    """Step to the adjacent cell in `move` (coverage primitive); `cell` is the target cell."""
    GO_TO = "go_to"
    """Drive to `cell` along a planned path (the follower may cut corners, as Nav2 does)."""
    DRIVE = "drive"
    """Drive straight `distance_m` (negative = reverse) at `speed` m/s, holding heading."""
    TURN_TO = "turn_to"
    """Turn in place to face `heading` (radians, world frame)."""
    WAIT = "wait"
    """Stand still for `duration_s` sim seconds."""
    CHECK_WHEELS_DOWN = "check_wheels_down"
    """Stand still for `duration_s` sim seconds, then succeed only if neither wheel-drop switch
    reads dropped: a recovery that lifts the robot off something checks it by sensing."""


@dataclass(frozen=True)
class Instruction:
    """One step of work for the executor. Only the fields of its kind are meaningful."""

    kind: InstructionKind
    cell: Cell | None = None
    move: Move | None = None
    distance_m: float = 0.0
    speed: float = 0.0
    heading: float = 0.0
    duration_s: float = 0.0
    cleans: bool = True
    """Whether cells the robot passes while doing this count as cleaned."""

    @staticmethod
    def step(move: Move, target: Cell) -> Instruction:
        return Instruction(InstructionKind.MOVE, cell=target, move=move)

    @staticmethod
    def go_to(cell: Cell) -> Instruction:
        return Instruction(InstructionKind.GO_TO, cell=cell)

    @staticmethod
    def drive(distance_m: float, speed: float) -> Instruction:
        return Instruction(InstructionKind.DRIVE, distance_m=distance_m, speed=speed)

    @staticmethod
    def turn_to(heading: float) -> Instruction:
        return Instruction(InstructionKind.TURN_TO, heading=heading)

    @staticmethod
    def wait(duration_s: float) -> Instruction:
        return Instruction(InstructionKind.WAIT, duration_s=duration_s)

    @staticmethod
    def check_wheels_down(settle_s: float = 0.25) -> Instruction:
        return Instruction(InstructionKind.CHECK_WHEELS_DOWN, duration_s=settle_s)


def moves_to_instructions(start: Cell, moves: list[Move] | list[str]) -> list[Instruction]:
    """Turn a planner's move list into MOVE instructions carrying their target cells."""
    out: list[Instruction] = []
    r, c = start
    for m in moves:
        move = Move(m)
        dr, dc = move.delta
        r, c = r + dr, c + dc
        out.append(Instruction.step(move, (r, c)))
    return out
