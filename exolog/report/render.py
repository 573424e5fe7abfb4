"""``exolog report``: analyse the logs, then write report.html, report.pdf and report.json.

The content is gathered by :mod:`.data` (typed results; ``Report.to_dict()`` is
``report.json``), drawn by :mod:`.figures` in the style of :mod:`.style`, laid out
by :mod:`.page` and printed to PDF by :mod:`.pdf`. Importing this module does not
import matplotlib, and drawing never touches pyplot or the global backend; a report
with no page (``--format json``) imports none of the drawing modules.
"""

from __future__ import annotations

import json
import operator
import tempfile
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Sequence

from ..dynamics.device import DeviceSettings
from ..dynamics.physics import DeviceParams
from ..errors import UsageError
from ..io import SessionLog
from ..fileio import atomic_write, json_safe, output_folder
from .data import Report, build

if TYPE_CHECKING:  # the planner is imported only when a task is planned
    from ..analysis.plan import Task

FORMATS = ("html", "pdf", "json")

__all__ = ["FORMATS", "ReportOutcome", "build_report", "write_report"]


@dataclass
class ReportOutcome:
    """What ``exolog report`` wrote, and the report it wrote."""

    files: dict[str, Path]
    summary: dict[str, Any]
    warnings: list[str]
    report: Report | None = None


def _check(out_dir: Path, formats: tuple[str, ...]) -> None:
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise UsageError(f"unknown format {', '.join(bad) or '(none)'}; choose from "
                         f"{', '.join(FORMATS)}")
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"-o {out_dir} is a file; give a directory")


def write_report(rep: Report, out_dir: Path, formats: tuple[str, ...] = FORMATS) -> ReportOutcome:
    """Write ``rep`` into ``out_dir`` in ``formats``; a missing browser skips the PDF only."""
    out_dir = Path(out_dir)
    _check(out_dir, formats)
    # Every document is made before the first is written: a failure while drawing or
    # printing leaves none, and a failed write leaves no folder it made.
    notes: list[str] = []
    blobs: dict[str, bytes] = {}
    page = ""
    if "html" in formats or "pdf" in formats:
        from .page import render_html  # lazy: the page and matplotlib, not json

        page = render_html(rep)
    if "html" in formats:
        blobs["html"] = page.encode("utf-8")
    if "pdf" in formats:
        from .pdf import PdfUnavailable, print_pdf  # lazy: the PDF printer, pdf only

        try:
            with tempfile.TemporaryDirectory(prefix="exolog-page-") as d:
                src = Path(d) / "report.html"
                src.write_text(page, encoding="utf-8")
                blobs["pdf"] = print_pdf(src)
        except PdfUnavailable as exc:
            rest = [f"report.{f}" for f in formats if f != "pdf"]
            notes.append(exc.message + (f"; {' and '.join(rest)} written" if rest else ""))
    rep.files = {k: f"report.{k}" for k in (*blobs, *(("json",) if "json" in formats else ()))}
    summary = json_safe(rep.to_dict())
    if "json" in formats:
        blobs["json"] = (json.dumps(summary, indent=2, ensure_ascii=False) + "\n").encode("utf-8")
    files: dict[str, Path] = {}
    with output_folder(out_dir):
        for fmt, blob in blobs.items():
            files[fmt] = atomic_write(out_dir / f"report.{fmt}",
                                      operator.methodcaller("write", blob))
    return ReportOutcome(files, summary, rep.warnings + notes, rep)


def build_report(logs: Sequence[str | Path | SessionLog], out_dir: Path, formats: tuple[str, ...] = FORMATS,
                 params: DeviceParams | None = None, device: DeviceSettings | None = None,
                 task: Task | None = None,
                 progress: Callable[[int, int], None] | None = None,
                 mapping: Path | None = None, facts: dict[str, Any] | None = None,
                 stage: Callable[[str], None] | None = None) -> ReportOutcome:
    """Analyse ``logs`` (paths, or sessions already read) and write ``report.html``, ``report.pdf``, ``report.json`` in ``out_dir``.

    ``params`` (the device's physics, e.g. ``exolog.identify(...).params``), ``device``
    (the device file's settings) and ``task`` (a planned task) apply to every log.
    """
    out_dir = Path(out_dir)
    _check(out_dir, formats)
    rep = build(list(logs), params, device, task, progress, mapping=mapping, facts=facts,
                stage=stage)
    if stage is not None:
        stage("drawing and writing")
    return write_report(rep, out_dir, formats)
