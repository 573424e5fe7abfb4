"""The text output of ``info``, ``energy`` and ``autonomy`` on the bundled logs, pinned.

Each command's stdout is compared line by line with ``tests/golden/NAME.txt``. A
change in wording or in a figure fails here on purpose: look at the diff, and if
the new text is right, regenerate the files and commit them with the change:

    EXOLOG_REGENERATE_GOLDEN=1 pytest tests/test_golden.py

(as pyulog's ``test_cli`` does with its expected outputs).

The words must match exactly; a number may differ by one unit in its last printed
digit (a rounding that went the other way): the logs are fixed bytes, but a fitted figure
(the valve lag, a residual) may move in its last digits on another CPU, whose
numpy sums in another order and whose libm rounds differently.
"""

from __future__ import annotations

import os
import re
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


#: A number as the commands print it (an integer, a decimal, an exponent).
NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.(\d+))?(?:e([-+]?\d+))?(?![\w.])")


def line_difference(got: str, want: str) -> str | None:
    """Why ``got`` does not match the golden line ``want``, or None if it does."""
    if NUMBER.sub("#", got) != NUMBER.sub("#", want):
        return f"the words differ:\n  got  {got!r}\n  want {want!r}"
    for g, w in zip(NUMBER.finditer(got), NUMBER.finditer(want)):
        decimals, exponent = len(w.group(1) or ""), int(w.group(2) or 0)
        unit = 10.0 ** (exponent - decimals)
        a, b = float(g.group(0)), float(w.group(0))
        if abs(a - b) > 1.000001 * unit:
            return f"{g.group(0)} where {w.group(0)} was printed, in {want!r}"
    return None


@pytest.mark.parametrize("got, want, same", [
    ("air 2.224 NL", "air 2.224 NL", True),
    ("air 2.225 NL", "air 2.224 NL", True),       # a last-digit flip
    ("air 2.226 NL", "air 2.224 NL", False),
    ("effort 3.273e+06", "effort 3.272e+06", True),
    ("effort 3.282e+06", "effort 3.272e+06", False),
    ("cycles 391", "cycles 390", True),
    ("cycles 399", "cycles 390", False),
    ("air 2.224 L", "air 2.224 NL", False),       # words
    ("lift_5kg.mcap: 45.0 s", "lift_5kg.mcap: 45.0 s", True),
    ("lift_6kg.mcap: 45.0 s", "lift_5kg.mcap: 45.0 s", False),
])
def test_a_golden_line_allows_a_last_digit_flip_only(got, want, same):
    assert (line_difference(got, want) is None) == same


@pytest.mark.parametrize("name", sorted(CASES))
def test_text_output_matches_its_golden_file(runner, name, monkeypatch):
    monkeypatch.chdir(REPO)  # relative paths: the text names the log as given
    res = runner.invoke(main, CASES[name])
    assert res.exit_code == 0 and res.exception is None, res.stderr
    path = GOLDEN / f"{name}.txt"
    if REGENERATE:
        GOLDEN.mkdir(exist_ok=True)
        path.write_text(res.stdout)
    got, want = res.stdout.splitlines(), path.read_text().splitlines()
    why = [f"line {i + 1}: {d}" for i, (g, w) in enumerate(zip(got, want))
           if (d := line_difference(g, w))]
    if len(got) != len(want):
        why.append(f"{len(got)} lines, not {len(want)}")
    assert not why, (f"{name}: the output changed ({'; '.join(why[:5])}); if that is "
                     "intended, regenerate with EXOLOG_REGENERATE_GOLDEN=1 pytest "
                     "tests/test_golden.py")
