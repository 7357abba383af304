"""Fixtures of the reliability tests: real stacks (see _reliability.py), and a
summary of every figure measured (printed at the end of the run)."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from _reliability import FIGURES, RETRIES, Stack, launch


@pytest.fixture(scope="module")
def lockstep_stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    """A lockstep sim stack shared by the tests of a module (hammer in the scene)."""
    s = launch(tmp_path_factory.mktemp("stack"), "--clock", "lockstep", "--object", "hammer")
    yield s
    s.stop()


def pytest_terminal_summary(terminalreporter, exitstatus, config):  # noqa: ANN001
    if RETRIES:
        FIGURES["re-arms on the loaded machine"] = (
            f"{len(RETRIES)} (a realtime goal held before the test's fault: {sorted(set(RETRIES))})",
            "run_rearmed",
        )
    if not FIGURES:
        return
    tr = terminalreporter
    tr.section("reliability figures")
    width = max(len(k) for k in FIGURES)
    for name, (value, how) in FIGURES.items():
        tr.write_line(f"{name:<{width}}  {value}" + (f"  ({how})" if how else ""))
    out = os.environ.get("GRASP_HAL_RELIABILITY_FIGURES")
    if out:
        Path(out).write_text(
            json.dumps({k: {"value": v, "how": h} for k, (v, h) in FIGURES.items()}, indent=1)
        )
