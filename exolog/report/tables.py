"""Numbers as a person reads them, and HTML tables of them.

A standard deviation keeps 2 significant digits and its value is rounded to the
same decimal place (``0.0406 ± 0.0045``); a value without one keeps 3. Every
number a test compares with ``report.json`` is wrapped by :func:`num` in a span
that names its JSON path and the factor between the two (``24`` min of
``operating_h`` has ``data-scale="60"``).
"""

from __future__ import annotations

import html
import math
from typing import Any, Iterable


def _decimals_for(sd: float, sig: int = 2) -> int:
    return max(0, sig - 1 - int(math.floor(math.log10(abs(sd)))))


def value_std(value: float, std: float | None, signed: bool = False) -> tuple[str, str]:
    """``value`` and ``std`` as text: the std to 2 significant digits, the value to match."""
    sign = "+" if signed else ""
    if value is None or not math.isfinite(value):
        return "–", ""
    if std is None or not math.isfinite(std) or std <= 0:
        return sig(value, 3, signed), ""
    dec = _decimals_for(std)
    if abs(std) >= 1e4 or abs(std) < 1e-5:
        return f"{value:{sign}.3g}", f"{std:.2g}"
    return f"{value:{sign}.{dec}f}", f"{std:.{dec}f}"


def sig(x: float | None, digits: int = 3, signed: bool = False) -> str:
    """``x`` to ``digits`` significant digits, in plain notation where it is readable."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–" if x is None or math.isnan(x) else ("∞" if x > 0 else "−∞")
    x = float(x)
    sign = "+" if signed else ""
    if x == 0:
        return "0"
    mag = int(math.floor(math.log10(abs(x))))
    if mag >= 6 or mag < -4:
        return f"{x:{sign}.{digits - 1}e}"
    dec = max(0, digits - 1 - mag)
    return f"{x:{sign}.{dec}f}"


def num(key: str, text: str, scale: float = 1.0) -> str:
    """A number shown on the page, tied to its place in ``report.json``."""
    extra = f' data-scale="{scale:g}"' if scale != 1.0 else ""
    return f'<span class="num" data-key="{html.escape(key)}"{extra}>{html.escape(text)}</span>'


def esc(x: Any) -> str:
    return html.escape(str(x))


def table(head: Iterable[str], rows: Iterable[Iterable[str]], cls: str = "",
          caption: str = "", raw: bool = False) -> str:
    """An HTML table; cells are escaped unless ``raw`` (already HTML)."""
    f = (lambda c: c) if raw else esc
    out = [f'<table class="{cls}">' if cls else "<table>"]
    if caption:
        out.append(f"<caption>{esc(caption)}</caption>")
    out.append("<thead><tr>" + "".join(f"<th>{esc(h)}</th>" for h in head) + "</tr></thead>")
    out.append("<tbody>")
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{f(c)}</td>" for c in r) + "</tr>")
    out.append("</tbody></table>")
    return "".join(out)
