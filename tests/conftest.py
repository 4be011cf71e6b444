"""Shared fixtures: the shipped smoke scenarios and synthetic CommonRoad scenarios."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
sys.path.insert(0, str(Path(__file__).resolve().parent))

_EXIT_STATUS = 0


@pytest.fixture(scope="session")
def smoke_files() -> list[Path]:
    files = sorted(SCENARIOS.glob("*.xml"))
    assert len(files) == 12
    return files


def pytest_sessionfinish(session, exitstatus):
    global _EXIT_STATUS
    _EXIT_STATUS = int(exitstatus)


def pytest_unconfigure(config):
    # The drivability checker's nanobind extension prints hundreds of "leaked instance" lines at
    # interpreter shutdown; leave right after pytest has written its summary, keeping its status.
    from riskplan.runtime import run_cleanups

    run_cleanups()  # temporary folders (os._exit skips atexit)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_EXIT_STATUS)
