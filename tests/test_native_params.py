"""The C kernels' parameter positions (exolog/_native/params.h) are params.py's.

The header is written by hand; a position out of step would make a kernel read the
wrong parameter, so every ``#define`` is checked against :mod:`exolog.dynamics.params`.
"""

from __future__ import annotations

import re
from pathlib import Path

import exolog._native
from exolog.dynamics import params as P

HEADER = Path(exolog._native.__file__).parent / "params.h"


def defines() -> dict[str, int]:
    found = re.findall(r"^#define\s+(P_\w+)\s+(\S+)\s*$", HEADER.read_text(), re.M)
    return {name: int(value) for name, value in found}


def test_every_position_in_the_header_is_params_py_s() -> None:
    d = defines()
    models = {k: v for k, v in d.items() if k.startswith("P_MUSCLE_") and k != "P_MUSCLE_MODEL"}
    assert models == {f"P_MUSCLE_{m.upper()}": i for i, m in enumerate(P.MUSCLE_MODELS)}
    assert d.pop("P_N_PARAMS") == P.N_PARAMS
    positions = {k[2:]: v for k, v in d.items() if k not in models}
    for name, value in positions.items():
        assert getattr(P, name) == value, name
    # every position of the layout, once: 0 .. N_PARAMS - 1
    assert sorted(positions.values()) == list(range(P.N_PARAMS))
