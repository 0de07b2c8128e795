"""The evaluation hands runs to its workers longest first, never more than it has workers."""

from __future__ import annotations

from typing import Any

from app.eval.matrix import build_matrix
from app.eval.runner import Evaluation, expected_cost


class RecordingBackend:
    def __init__(self) -> None:
        self.submitted: list[str] = []

    def submit(self, job: dict[str, Any]) -> None:
        self.submitted.append(job["key"])

    def next_done(self, timeout: float) -> dict[str, Any] | None:
        return None

    def close(self) -> None: ...

    def terminate(self) -> None: ...


def test_cables_with_the_pipeline_cost_most_and_failing_runs_least():
    cases = {(c.mode, c.anomaly): c for c in build_matrix(["custom_house"], ["oracle"])}
    cost = {key: expected_cost(case, 100) for key, case in cases.items()}
    assert max(cost, key=cost.get) == ("on", "mixture")
    assert cost[("replan", "cable")] > cost[("on", "doorway")] > cost[("on", "none")]
    assert cost[("off", "flip")] < cost[("off", "none")]


def test_runs_are_held_until_a_worker_is_free_then_the_longest_goes(tmp_path):
    cases = build_matrix(["custom_house", "bookstore"], ["oracle"])
    backend = RecordingBackend()
    evaluation = Evaluation(cases, tmp_path, backend, progress=None, in_flight=2)
    (tmp_path / "scenarios").mkdir()
    small, large = (c for c in cases if c.is_placement_run)
    later = [
        c
        for c in cases
        if c.map == "custom_house" and c.anomaly in ("none", "cable") and not c.is_placement_run
    ]
    for case in (small, large, *later):
        evaluation._submit(case, [], "")
    # Two workers: the first two runs go at once, the rest wait.
    assert backend.submitted == [small.file_stem(), large.file_stem()]
    evaluation._jobs.pop(small.file_stem())  # a worker finishes
    evaluation._pump()
    first = max(later, key=lambda c: expected_cost(c, 417))
    assert backend.submitted[2] == first.file_stem() and first.anomaly == "cable"
    assert len(backend.submitted) == 3


def test_rows_keep_the_matrix_order_whatever_order_runs_finish_in(tmp_path):
    cases = build_matrix(["custom_house"], ["oracle"])
    evaluation = Evaluation(cases, tmp_path, RecordingBackend(), progress=None, in_flight=2)
    for case in reversed(cases):
        evaluation._add_row(case, None, error="not run")
    assert [(r["mode"], r["anomaly"]) for r in evaluation.rows] == [
        (c.mode, c.anomaly) for c in cases
    ]
