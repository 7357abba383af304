"""Fixtures: real service stacks (see _service_stack.py)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from _service_stack import Stack, launch


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    """A lockstep sim stack shared by the tests of a module (hammer in the scene)."""
    s = launch(tmp_path_factory.mktemp("stack"), "--clock", "lockstep", "--object", "hammer")
    yield s
    s.stop()


@pytest.fixture
def fresh_stack(tmp_path: Path) -> Iterator[Stack]:
    """A stack of its own for a test that kills or stops processes."""
    s = launch(tmp_path, "--clock", "lockstep")
    yield s
    s.stop()
