"""Schemathesis against the live server's /openapi.json: no 5xx, every answer as documented.

Requests generated from the schema, valid ones and invalid ones, go to every operation of a
real uvicorn server (with a maps folder, so map names reach the path checks too). Before each
operation a fresh run starts, so the current-run routes answer from a live run as well as 409s.
Every answer must be no 5xx, a status the operation documents, the documented content type and
a body matching its schema.

Bounded: at most `EXAMPLES` cases per operation and generation mode (operations with no input
have one case), derandomized so that a failure reproduces; the test asserts at least
`MIN_CASES` cases in under `MAX_SECONDS`.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import requests
from hypothesis import HealthCheck, Phase, given
from hypothesis import settings as hypothesis_settings
from hypothesis.errors import Unsatisfiable

schemathesis = pytest.importorskip("schemathesis")

from schemathesis import GenerationMode  # noqa: E402
from schemathesis.checks import not_a_server_error  # noqa: E402
from schemathesis.specs.openapi.checks import (  # noqa: E402
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

EXAMPLES = 120
MIN_CASES = 1000
MAX_SECONDS = 120
CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
]
TWO_ROOMS = (Path(__file__).parent / "two_rooms.txt").read_text()


def fuzz(operation, mode: GenerationMode, base: str, session: requests.Session) -> int:
    """Call and check the operation's generated cases of one mode; returns how many ran."""
    seen = 0

    @hypothesis_settings(
        max_examples=EXAMPLES,
        deadline=None,
        database=None,
        derandomize=True,
        phases=[Phase.explicit, Phase.generate, Phase.shrink],
        suppress_health_check=list(HealthCheck),
    )
    @given(case=operation.as_strategy(generation_mode=mode))
    def call(case) -> None:
        nonlocal seen
        seen += 1
        case.call_and_validate(base_url=base, session=session, checks=CHECKS, timeout=30)

    try:
        call()
    except Unsatisfiable:
        pass  # nothing to make invalid in an operation without input
    return seen


def test_generated_requests_get_no_5xx_and_documented_answers(tmp_path, serve, settings_for_tests):
    maps = tmp_path / "maps"
    maps.mkdir()
    (maps / "rooms.txt").write_text(TWO_ROOMS)
    (maps / "latin1.txt").write_bytes(b"#D\xe9\n")
    (maps / "folder.txt").mkdir()
    settings = settings_for_tests(maps_dir=maps, speed=1.0, max_anomalies=5)
    with serve(settings) as base, requests.Session() as session:
        schema = schemathesis.openapi.from_url(f"{base}/openapi.json")
        operations = [result.ok() for result in schema.get_all_operations()]
        assert len(operations) >= 16
        per_operation: dict[str, int] = {}
        t0 = time.monotonic()
        for operation in operations:
            # A live run for the current-run routes to act on (and to stop, pause, ...).
            session.post(f"{base}/api/runs", json={"speed": 1}, timeout=30).raise_for_status()
            for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
                label = f"{operation.method.upper()} {operation.path} {mode.value}"
                per_operation[label] = fuzz(operation, mode, base, session)
        elapsed = time.monotonic() - t0
    cases = sum(per_operation.values())
    print(f"schemathesis: {cases} cases over {len(operations)} operations in {elapsed:.1f} s")
    assert cases >= MIN_CASES, per_operation
    assert elapsed < MAX_SECONDS, f"{elapsed:.1f} s for {cases} cases"
