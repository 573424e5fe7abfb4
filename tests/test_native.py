"""The C kernels' loader: it uses a library only if built from the sources beside it."""

from __future__ import annotations

import shutil

import pytest

from exolog import _native
from exolog._native import digest


def copy_package(tmp_path):
    """The kernels' folder (sources and built library) copied to ``tmp_path``."""
    target = tmp_path / "_native"
    shutil.copytree(_native._HERE, target, ignore=shutil.ignore_patterns("__pycache__"))
    return target


def test_the_digest_follows_every_source_byte(tmp_path) -> None:
    folder = copy_package(tmp_path)
    before = digest.sources_digest(folder)
    assert before == digest.sources_digest(_native._HERE)
    src = folder / "filters.c"
    src.write_bytes(src.read_bytes() + b" ")
    assert digest.sources_digest(folder) != before


@pytest.mark.skipif(not _native.available(), reason="the C kernels are not built")
def test_a_library_built_from_other_sources_is_refused(tmp_path, monkeypatch, capsys) -> None:
    folder = copy_package(tmp_path)
    monkeypatch.setattr(_native, "_HERE", folder)
    assert _native._load() is not None  # the same sources: used
    assert capsys.readouterr().err == ""
    (folder / "filters.c").write_text((folder / "filters.c").read_text() + "\n/* edited */\n")
    assert _native._load() is None
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "built from other sources" in err[0] and "pip install" in err[0]


def test_a_kernel_without_the_library_runs_its_python_tier(monkeypatch) -> None:
    monkeypatch.setattr(_native, "_LIB", None)
    k = _native.Native(lambda x: x + 1, "exo_lag", None, [])
    assert k.c is None and k(1) == 2
