"""Each command imports only what it uses: what a fresh process has loaded after it.

scipy's signal and stats packages take 0.5-1 s to import and matplotlib 1 s; a
command that does not need them must not pay that.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

# Fresh processes (about 1-2 s each): run with the long checks (`pytest -m slow`).
pytestmark = [pytest.mark.e2e, pytest.mark.slow]

LOG = str(REPO / "sample_logs" / "lift_5kg.mcap")
#: Every bundled log: a command's imports may depend on what a log holds (commands or
#: not, a reference or not, one session or several).
LOGS = sorted(str(p) for p in (REPO / "sample_logs").glob("*.mcap"))
HEAVY = ["scipy.signal", "scipy.stats", "matplotlib"]

_CHILD = r"""
import json, sys
from exolog.cli import main
try:
    main(json.loads(sys.argv[1]), standalone_mode=False)
    code = 0
except SystemExit as exc:
    code = exc.code or 0
print(json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""


def _loaded(argv: list[str], **env: str) -> set[str]:
    r = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(argv)], capture_output=True,
                       text=True, cwd=REPO, timeout=600,
                       env={**os.environ, **env, "PYTHONPATH": os.pathsep.join(
                           [str(REPO), os.environ.get("PYTHONPATH", "")])})
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["code"] == 0, r.stderr[-3000:]  # a command that failed early proves nothing
    return set(out["modules"])


def _present(loaded: set[str], names: list[str]) -> list[str]:
    return [n for n in names if n in loaded]


@pytest.mark.parametrize("log", LOGS, ids=lambda p: Path(p).stem)
@pytest.mark.parametrize("command", ["info", "resim", "identify", "energy", "autonomy",
                                     "report"])
def test_no_command_loads_scipy_stats_signal_or_matplotlib_on_a_bundled_log(
        command: str, log: str, tmp_path: Path) -> None:
    argv = ([command, log, "--json"] if command != "report" else
            [command, log, "-o", str(tmp_path), "--format", "json"])
    loaded = _loaded(argv)
    assert "exolog.cli" in loaded  # the child really ran the command
    assert _present(loaded, HEAVY) == []


def test_a_report_of_several_sessions_loads_no_scipy_stats(tmp_path: Path) -> None:
    # Several sessions add the comparison across them, whose trend test is Student's t:
    # from scipy.special, not scipy.stats.
    loaded = _loaded(["report", *LOGS, "-o", str(tmp_path), "--format", "json"])
    doc = json.loads((tmp_path / "report.json").read_text())
    assert doc["across_sessions"] is not None  # the comparison ran
    assert "exolog.analysis.trends" in loaded
    assert _present(loaded, HEAVY) == []


def test_plan_loads_no_scipy_stats_signal_or_matplotlib() -> None:
    loaded = _loaded(["plan", str(REPO / "examples" / "tasks" / "lift_5kg.toml"), "--json"])
    assert "exolog.analysis.plan" in loaded
    assert _present(loaded, HEAVY) == []


def test_info_loads_no_scipy_and_no_matplotlib() -> None:
    loaded = _loaded(["info", LOG])
    assert _present(loaded, ["scipy", "matplotlib", "pandas"]) == []


def test_resim_loads_neither_scipys_analyses_nor_matplotlib() -> None:
    loaded = _loaded(["resim", LOG, "--json"])
    assert _present(loaded, HEAVY + ["scipy.optimize", "scipy.interpolate"]) == []


def test_identify_loads_no_signal_stats_or_matplotlib() -> None:
    loaded = _loaded(["identify", LOG, "--json"])
    assert "scipy.optimize" in loaded  # it fits: the check below is not vacuous
    # scipy.interpolate (0.1-0.6 s): the gate's crossings are timed by exolog's own spline
    assert _present(loaded, HEAVY + ["scipy.interpolate"]) == []


def test_report_as_json_draws_nothing(tmp_path: Path) -> None:
    loaded = _loaded(["report", LOG, "-o", str(tmp_path), "--format", "json"])
    assert (tmp_path / "report.json").is_file()
    assert _present(loaded, HEAVY) == []
    # Nor the page, its figures and the PDF printer; the planner only with a --task.
    assert _present(loaded, ["exolog.report.page", "exolog.report.figures",
                             "exolog.report.pdf", "exolog.analysis.plan"]) == []
    assert "exolog.report.data" in loaded  # the check above is not vacuous


def test_batch_loads_no_scipy_stats(tmp_path: Path) -> None:
    out = tmp_path / "fleet"
    loaded = _loaded(["batch", *LOGS, "-o", str(out), "--workers", "1"])
    assert (out / "fleet.html").is_file() and "scipy.optimize" in loaded
    assert _present(loaded, ["scipy.signal", "scipy.stats"]) == []
