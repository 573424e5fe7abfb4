"""One figure style for every figure of the report.

Figures are drawn at the size they are printed: :data:`COLUMN_IN` is one IEEE column
(3.5 in), :data:`PAGE_IN` the width of the report's A4 text block (and close to
IEEE's two-column width), so a font set in points here *is* its printed size. No
text is smaller than 8 pt. Each actuator has one colour in every figure
(Okabe–Ito, readable by colour-blind readers and in grey print).

Nothing in this module imports matplotlib: the style is a dictionary handed to
``matplotlib.rc_context`` by :mod:`exolog.report.figures` while it draws.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.typing import RcKeyType

COLUMN_IN = 3.5
PAGE_IN = 7.0
FONT_PT = 8.0

#: One colour per actuator (and the signals that are not actuators), in every figure.
COLOURS = {
    "muscle1": "#0072B2",     # blue
    "muscle2": "#D55E00",     # vermillion
    "motor": "#009E73",       # green
    "valves": "#CC79A7",      # purple
    "electronics": "#7F7F7F",  # grey
    "reference": "#9A9A9A",
    "measured": "#000000",
    "simulated": "#56B4E9",   # sky blue
    "identified": "#E69F00",  # orange
    "battery": "#009E73",
    "air": "#0072B2",
    "trend": "#D55E00",
}

#: Light fills of the phases, behind the curves.
PHASE_FILL = {"lift": "#FCE8B2", "hold": "#E4E4E4", "lower": "#D4ECD9", "rest": "#FFFFFF"}

RC: dict[RcKeyType, Any] = {
    "font.family": "sans-serif",
    "font.sans-serif": ["DejaVu Sans", "Liberation Sans", "Arial"],
    "font.size": FONT_PT,
    "axes.titlesize": FONT_PT,
    "axes.labelsize": FONT_PT,
    "xtick.labelsize": FONT_PT,
    "ytick.labelsize": FONT_PT,
    "legend.fontsize": FONT_PT,
    "figure.titlesize": FONT_PT + 1,
    "legend.frameon": False,
    "legend.handlelength": 1.6,
    "legend.borderaxespad": 0.3,
    "axes.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.linewidth": 0.4,
    "grid.color": "#DDDDDD",
    "lines.linewidth": 1.0,
    "xtick.major.width": 0.6,
    "ytick.major.width": 0.6,
    "xtick.major.size": 2.5,
    "ytick.major.size": 2.5,
    "figure.dpi": 72,
    "svg.fonttype": "none",       # text stays text: selectable, searchable, crisp
    "svg.hashsalt": "exolog",     # the same figure gives the same SVG
    "axes.formatter.use_mathtext": False,
    "axes.formatter.useoffset": False,   # 470 N/bar reads as 470, not 0.07 + 4.699e2
}
