"""Runtime: one run of a scenario, a simulator and the pipeline, stepped by one owner thread.

The referee (`app.runtime.referee`) watches the run with ground truth and labels its failures;
the pipeline never sees what it reads.
"""

from app.runtime.owner import RunEnded
from app.runtime.run import (
    InterventionAlreadyAcknowledged,
    InterventionNotFound,
    Run,
    RunResult,
    RunSnapshot,
    RunState,
    run_scenario,
)
from app.runtime.schedule import AnomalyLimitReached, CellTaken

__all__ = [
    "AnomalyLimitReached",
    "CellTaken",
    "InterventionAlreadyAcknowledged",
    "InterventionNotFound",
    "Run",
    "RunEnded",
    "RunResult",
    "RunSnapshot",
    "RunState",
    "run_scenario",
]
