"""Fixtures of the browser tests: the API tests' server helpers, loaded from tests/api/conftest.py.

Tests run with --import-mode=importlib (no packages under tests/), so the helpers are loaded by
path once; `serve(settings)` and `settings_for_tests(**overrides)` are the same as there.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

_API_CONFTEST = Path(__file__).parent.parent / "api" / "conftest.py"


def _load_helpers() -> ModuleType:
    spec = importlib.util.spec_from_file_location("api_server_helpers", _API_CONFTEST)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


helpers = _load_helpers()


@pytest.fixture(scope="module")
def serve():
    """`serve(settings)`: a context manager running a server (tests/api/conftest.py)."""
    return helpers.serve_app


@pytest.fixture(scope="module")
def settings_for_tests():
    """`settings_for_tests(**overrides)`: Settings for a test server (tests/api/conftest.py)."""
    return helpers.server_settings
