"""Optional back ends: a missing extra is one line naming it, exit 8, in a fresh process."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from exolog.errors import MissingExtraError
from exolog.extras import EXTRAS, require

from conftest import REPO

# A child in which the named modules cannot be imported, as on a machine without them.
_CHILD = r"""
import json, sys
for name in json.loads(sys.argv[1]):
    sys.modules[name] = None
from exolog.cli import main
main(json.loads(sys.argv[2]))
"""


def _run(blocked: list[str], argv: list[str], cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", _CHILD, json.dumps(blocked), json.dumps(argv)],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


def test_require_names_the_extra() -> None:
    with pytest.raises(MissingExtraError) as err:
        require("exolog_no_such_backend", "tdms", "reading LabVIEW TDMS files")
    assert "pip install 'exolog[tdms]'" in err.value.message
    assert err.value.exit_code == 8
    assert require("json", "tdms", "x").dumps([1]) == "[1]"


def test_every_extra_is_in_pyproject() -> None:
    text = (REPO / "pyproject.toml").read_text()
    for extra, dists in EXTRAS.items():
        line = next(ln for ln in text.splitlines() if ln.startswith(f"{extra} = "))
        assert all(d in line for d in dists), (extra, line)


@pytest.mark.e2e
def test_a_tdms_file_without_nptdms_is_one_line_exit_8(tmp_path) -> None:
    f = tmp_path / "run.tdms"
    f.write_bytes(b"TDSm" + bytes(60))
    mapping = REPO / "examples" / "mappings" / "labview_tdms.toml"
    r = _run(["nptdms"], ["info", str(f), "--mapping", str(mapping)], tmp_path)
    assert r.returncode == 8, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install 'exolog[tdms]'" in lines[0], r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.e2e
def test_batch_without_dask_is_one_line_exit_8_and_writes_nothing(tmp_path) -> None:
    out = tmp_path / "fleet"
    r = _run(["dask", "distributed"],
             ["batch", str(REPO / "sample_logs" / "lift_5kg.mcap"), "-o", str(out)], tmp_path)
    assert r.returncode == 8, r.stderr
    assert "pip install 'exolog[fleet]'" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()
