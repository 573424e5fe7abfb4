"""Shared fixtures: a CliRunner and small simulated logs built once per session."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from exolog.dynamics.scenarios import write_scenario

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture
def runner() -> CliRunner:
    # Click 8.2+ keeps stderr apart from stdout in results.
    return CliRunner()


@pytest.fixture(scope="session")
def sim_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Short simulated logs of the named scenarios (written with exolog's writer)."""
    d = tmp_path_factory.mktemp("sim")
    out = {}
    for name, dur in (("lift", 12.0), ("excitation", 10.0), ("fig3", None)):
        path = d / f"{name}.mcap"
        write_scenario(path, name, seed=3, duration_s=dur)
        out[name] = path
    return out
