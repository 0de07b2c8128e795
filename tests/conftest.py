"""Shared fixtures: `fakes`, the pipeline's kinematic test kit (tests/pipeline/fakes.py).

Tests run with --import-mode=importlib (no packages under tests/), so the kit is loaded by path
once and handed out as a fixture.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import py_trees
import pytest

_FAKES = Path(__file__).parent / "pipeline" / "fakes.py"


def _load_fakes() -> ModuleType:
    spec = importlib.util.spec_from_file_location("pipeline_fakes", _FAKES)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_fakes_module = _load_fakes()


@pytest.fixture
def fakes() -> ModuleType:
    return _fakes_module


@pytest.fixture(autouse=True)
def _clean_blackboard():
    # py_trees keeps one process-wide blackboard.
    yield
    py_trees.blackboard.Blackboard.clear()
