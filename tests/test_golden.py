"""The text output of ``info``, ``energy`` and ``autonomy`` on the bundled logs, pinned.

Each command's stdout is compared line by line with ``tests/golden/NAME.txt``. A
change in wording or in a figure fails here on purpose: look at the diff, and if
the new text is right, regenerate the files and commit them with the change:

    EXOLOG_REGENERATE_GOLDEN=1 pytest tests/test_golden.py

(as pyulog's ``test_cli`` does with its expected outputs).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from exolog.cli import main

from conftest import REPO

GOLDEN = Path(__file__).parent / "golden"
REGENERATE = os.environ.get("EXOLOG_REGENERATE_GOLDEN", "") not in ("", "0")

CASES = {
    "info_lift_5kg": ["info", "sample_logs/lift_5kg.mcap"],
    "info_fig3": ["info", "sample_logs/fig3.mcap"],
    "energy_lift_5kg": ["energy", "sample_logs/lift_5kg.mcap"],
    "energy_joystick_2kg": ["energy", "sample_logs/joystick_2kg.mcap"],
    "autonomy_lift_5kg": ["autonomy", "sample_logs/lift_5kg.mcap"],
    "autonomy_joystick_2kg": ["autonomy", "sample_logs/joystick_2kg.mcap", "--tanks", "3",
                              "--battery-Ah", "10"],
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_text_output_matches_its_golden_file(runner, name, monkeypatch):
    monkeypatch.chdir(REPO)  # relative paths: the text names the log as given
    res = runner.invoke(main, CASES[name])
    assert res.exit_code == 0 and res.exception is None, res.stderr
    path = GOLDEN / f"{name}.txt"
    if REGENERATE:
        GOLDEN.mkdir(exist_ok=True)
        path.write_text(res.stdout)
    expected = path.read_text()
    assert res.stdout.splitlines() == expected.splitlines(), (
        f"{name}: the output changed; if that is intended, regenerate with "
        "EXOLOG_REGENERATE_GOLDEN=1 pytest tests/test_golden.py")
