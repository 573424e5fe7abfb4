"""The PDF: the report's page printed by headless Chromium.

Why Chromium and not WeasyPrint: the PDF is then the page exactly as a browser
shows it (the same SVG, CSS and fonts engine), and Chromium is one system package
(``apt-get install chromium``) where WeasyPrint, though a pip package, needs the
Pango libraries of the system too and renders SVG with its own, partial engine.
Paper size, margins and the footer come from the page's ``@page`` CSS (A4); the
browser's own header and footer are off.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from ..errors import ExologError

#: Names the browser goes by, in the order they are tried.
BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


class PdfUnavailable(ExologError):
    """The PDF could not be printed (no browser, or the browser failed)."""


def find_browser() -> str | None:
    """The headless browser to print with: ``$EXOLOG_CHROMIUM``, else the first on PATH."""
    env = os.environ.get("EXOLOG_CHROMIUM")
    if env:
        return shutil.which(env) or (env if Path(env).is_file() else None)
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


def browser_args(browser: str, profile: str) -> list[str]:
    """Headless, no network, no first-run work, a throwaway profile."""
    return [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
            "--no-first-run", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--disable-extensions", "--mute-audio", "--hide-scrollbars",
            f"--user-data-dir={profile}"]


def print_pdf(html_path: Path, timeout_s: float = 120.0) -> bytes:
    """The PDF of the page at ``html_path``, as bytes."""
    browser = find_browser()
    if browser is None:
        raise PdfUnavailable("report.pdf not written: Chromium is not installed "
                             "(apt-get install chromium)")
    with tempfile.TemporaryDirectory(prefix="exolog-pdf-") as d:
        out = Path(d) / "report.pdf"
        cmd = browser_args(browser, str(Path(d) / "profile")) + [
            "--no-pdf-header-footer", f"--print-to-pdf={out}",
            Path(html_path).resolve().as_uri()]
        try:
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s,
                                 stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired:
            raise PdfUnavailable(f"report.pdf not written: {Path(browser).name} took over "
                                 f"{timeout_s:.0f} s") from None
        if res.returncode != 0 or not out.is_file() or out.stat().st_size == 0:
            last = (res.stderr.strip().splitlines() or ["no output"])[-1][:200]
            raise PdfUnavailable(f"report.pdf not written: {Path(browser).name} failed "
                                 f"(exit {res.returncode}: {last})")
        return out.read_bytes()
