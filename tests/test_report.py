"""The report as a person sees it: the page in headless Chromium, the PDF's pages, the JSON.

Two reports are rendered once per test session and shared: the bundled 45 s lift
with a planned task, and three short simulated sessions written days apart in an
order their file names do not follow.
"""

from __future__ import annotations

import dataclasses
import datetime
import html
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from exolog.cli import main
from exolog.dynamics.scenarios import START_NS, simulate_scenario
from exolog.io.writer import write_log
from exolog.analysis.trends import trend
from exolog.report.data import across_sessions
from exolog.report.figures import envelope
from exolog.report.tables import value_std

pytestmark = pytest.mark.e2e

REPO = Path(__file__).resolve().parent.parent
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
POPPLER = shutil.which("pdftoppm") and shutil.which("pdftotext") and shutil.which("pdfinfo")
need_chromium = pytest.mark.skipif(CHROMIUM is None and not os.environ.get("CI"),
                                   reason="chromium is not installed (CI installs it)")
need_poppler = pytest.mark.skipif(not POPPLER and not os.environ.get("CI"),
                                  reason="poppler-utils is not installed (CI installs it)")
DAY_NS = 86_400 * 10**9


def _run_report(args: list[str]) -> subprocess.CompletedProcess:
    """``exolog report`` in a fresh process, every Python warning shown."""
    env = {**os.environ, "PYTHONWARNINGS": "default", "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "exolog", "report", *args],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=600)


@pytest.fixture(scope="session")
def lift_report(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("lift") / "out"
    res = _run_report(["sample_logs/lift_5kg.mcap", "-o", str(out),
                       "--task", "examples/tasks/lift_5kg.toml"])
    assert res.returncode == 0, res.stderr
    return out, res


@pytest.fixture(scope="session")
def three_logs(tmp_path_factory) -> list[Path]:
    d = tmp_path_factory.mktemp("three")
    logs = []
    # File names in the reverse of time order: the report must sort by start time.
    for name, seed, day in (("c_first", 1, 0), ("b_second", 2, 3), ("a_third", 3, 7)):
        sim = simulate_scenario("lift", seed=seed, duration_s=12.0)
        shift = day * DAY_NS
        streams = [dataclasses.replace(s, log_time_ns=s.log_time_ns + shift)
                   for s in sim.streams]
        logs.append(write_log(d / f"{name}.mcap", sim.info, streams,
                              start_ns=START_NS + shift))
    return logs


@pytest.fixture(scope="session")
def three_report(tmp_path_factory, three_logs) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("three_out") / "out"
    res = _run_report([*map(str, three_logs), "-o", str(out)])
    assert res.returncode == 0, res.stderr
    return out, res


def _json(out: Path) -> dict:
    return json.loads((out / "report.json").read_text())


def _at(doc: dict, key: str) -> float:
    x: object = doc
    for part in key.split("."):
        x = x[int(part)] if isinstance(x, list) else x[part]  # type: ignore[index]
    return float(x)  # type: ignore[arg-type]


# -- numbers -------------------------------------------------------------------------
def test_envelope_keeps_a_one_sample_peak():
    t = np.arange(100_000) * 0.01
    y = np.sin(t)
    y[54_321] = 9.0
    tt, yy = envelope(t, y, 2000)
    assert len(yy) <= 2000 and yy.max() == 9.0 and tt[np.argmax(yy)] == t[54_321]


@pytest.mark.parametrize("value, std, shown", [
    (0.04056502, 0.0044874, ("0.0406", "0.0045")),
    (469.99160, 0.0182250, ("469.992", "0.018")),
    (0.6660096, 0.000917, ("0.66601", "0.00092")),
    (17.5, 2.34, ("17.5", "2.3")),
    (1234.5, 56.0, ("1234", "56")),
])
def test_a_std_keeps_two_significant_digits_and_the_value_matches(value, std, shown):
    assert value_std(value, std) == shown


def _dates(days) -> list[datetime.datetime]:
    t0 = datetime.datetime(2026, 1, 5, 9, tzinfo=datetime.timezone.utc)
    return [t0 + datetime.timedelta(days=float(d)) for d in days]


def _fit(days, y, sd=None) -> tuple[float, float | None, float | None]:
    tr = trend(_dates(days), list(y), list(sd if sd is not None else np.full(len(days), np.nan)))
    return tr["slope_per_day"], tr["std"], tr["p_value"]


def test_the_trend_fit_finds_a_known_slope_and_its_uncertainty():
    rng = np.random.default_rng(0)
    days = np.array([0.0, 2.0, 5.0, 7.0, 11.0, 14.0])
    sd = np.full(len(days), 0.05)
    slopes = []
    for _ in range(300):
        y = 1.0 + 0.02 * days + rng.normal(0.0, 0.05, len(days))
        slopes.append(_fit(days, y, sd)[0])
    # Weighted least squares with known stds: slope std = sd / sqrt(sum((x - mean)^2)).
    expect = 0.05 / math.sqrt(np.sum((days - days.mean()) ** 2))
    assert np.mean(slopes) == pytest.approx(0.02, abs=3 * expect / math.sqrt(300))
    slope, slope_sd, p = _fit(days, 1.0 + 0.02 * days + rng.normal(0, 0.05, 6), sd)
    assert slope_sd == pytest.approx(expect, rel=0.5) and slope_sd >= expect * 0.999
    flat, _, p_flat = _fit(days, np.array([1.0, 1.02, 0.98, 1.01, 0.99, 1.0]), sd)
    assert p_flat > 0.05 and p < 0.05
    assert _fit(days[:2], days[:2])[1:] == (None, None)  # two points: a slope, no test


def _fake_report(name: str, day: float, gain: float, gain_std: float | None,
                 air_per_min: float, device: str = "exo-1") -> SimpleNamespace:
    """What the comparison across sessions reads of one session's report."""
    start = (datetime.datetime(2026, 1, 5, 9, tzinfo=datetime.timezone.utc)
             + datetime.timedelta(days=day)).isoformat()
    par = SimpleNamespace(name="muscle1_gain_N_per_bar", status="estimated", value=gain,
                          std=gain_std)
    return SimpleNamespace(
        facts=SimpleNamespace(name=name, path=name, start_time_utc=start, load_kg=2.0,
                              duration_s=60.0, device_id=device),
        model=SimpleNamespace(load_arm_m=0.3),
        sections={"identification": SimpleNamespace(available=True, parameters=[par]),
                  "energy": SimpleNamespace(available=True, complete_cycles=lambda: [],
                                            air_NL_per_min=air_per_min, tank_check=None)})


def test_the_report_trends_as_the_fleet_does():
    """The report's comparison across sessions is the fleet's fit and test: weighted by
    the identified stds (an estimate without one left out), the air unweighted, Holm's
    correction over the quantities."""
    rng = np.random.default_rng(3)
    days = np.array([0.0, 1.0, 3.0, 4.0, 8.0, 9.0])
    sd = np.array([0.1, 0.4, 0.2, np.nan, 0.1, 1.5])
    gain = 450.0 - 0.5 * days + rng.normal(0.0, np.nan_to_num(sd, nan=0.3))
    air = 2.0 + rng.normal(0.0, 0.1, len(days))
    reports = [_fake_report(f"s{i}", d, g, None if np.isnan(s) else s, a)
               for i, (d, g, s, a) in enumerate(zip(days, gain, sd, air))]
    across, ordered = across_sessions(reports[::-1])
    assert [r.facts.name for r in ordered] == [f"s{i}" for i in range(6)]
    got = {t.quantity: t for t in across.trends}
    assert set(got) == {"muscle1_gain_N_per_bar", "air_NL_per_min"}
    g, a = got["muscle1_gain_N_per_bar"], got["air_NL_per_min"]
    # Weighted least squares in closed form over the five sessions with a std.
    k = np.isfinite(sd)
    x, y, w = days[k], gain[k], 1.0 / sd[k] ** 2
    xb = (w * x).sum() / w.sum()
    b = (w * (x - xb) * y).sum() / (w * (x - xb) ** 2).sum()
    chi2 = (w * (y - (w * y).sum() / w.sum() - b * (x - xb)) ** 2).sum()
    sb = math.sqrt(max(1.0, chi2 / 3) / (w * (x - xb) ** 2).sum())
    assert (g.slope_per_day, g.slope_std_per_day) == pytest.approx((b, sb), rel=1e-9)
    assert g.sessions == 5 and g.weighted and g.slope_per_day < 0
    # The air has no stds: ordinary least squares, its std from the scatter alone.
    ba = np.polyfit(days, air, 1)[0]
    resid = air - np.polyval(np.polyfit(days, air, 1), days)
    sa = math.sqrt((resid ** 2).sum() / 4 / ((days - days.mean()) ** 2).sum())
    assert (a.slope_per_day, a.slope_std_per_day) == pytest.approx((ba, sa), rel=1e-9)
    assert a.sessions == 6 and not a.weighted
    # Holm over the two quantities: the smaller p doubled (at most 1), the larger kept.
    lo, hi = sorted((g, a), key=lambda t: t.p_value)
    assert lo.p_value_adjusted == pytest.approx(min(1.0, 2 * lo.p_value))
    assert hi.p_value_adjusted == pytest.approx(max(lo.p_value_adjusted, hi.p_value))
    for t in (g, a):
        assert t.significant == (t.p_value_adjusted < 0.05)


def test_a_trend_goes_through_one_device_only():
    """Two devices' sessions interleaved in time: each gets its own line (and Holm over
    its own quantities), and no line mixes them, as the fleet's trends do."""
    days = np.arange(8.0)
    # device A loses gain, device B holds a gain 30 N/bar lower: mixed, B's offset and
    # the interleaving would make a line of neither
    gain = np.where(days % 2 == 0, 460.0 - 1.0 * days, 430.0 + 0.0 * days)
    dev = ["A" if d % 2 == 0 else "B" for d in days]
    jitter = np.array([0.05, -0.04, 0.02, 0.03, -0.05, 0.01, 0.04, -0.02])
    reports = [_fake_report(f"s{i}", d, g + j, 0.1, 2.0 + j, device=v)
               for i, (d, g, j, v) in enumerate(zip(days, gain, jitter, dev))]
    across, _ = across_sessions(reports)
    by = {(t.device, t.quantity): t for t in across.trends}
    assert set(by) == {("A", "muscle1_gain_N_per_bar"), ("B", "muscle1_gain_N_per_bar"),
                       ("A", "air_NL_per_min"), ("B", "air_NL_per_min")}
    for d in ("A", "B"):
        mine = np.array([v == d for v in dev])
        x, y = days[mine], gain[mine] + jitter[mine]
        t = by[(d, "muscle1_gain_N_per_bar")]
        assert t.sessions == 4
        # equal stds: the weighted line is the ordinary one through this device's points
        assert t.slope_per_day == pytest.approx(np.polyfit(x, y, 1)[0], rel=1e-9)
        # Holm over this device's two quantities
        a = by[(d, "air_NL_per_min")]
        lo, hi = sorted((t, a), key=lambda q: q.p_value)
        assert lo.p_value_adjusted == pytest.approx(min(1.0, 2 * lo.p_value))
    assert by[("A", "muscle1_gain_N_per_bar")].slope_per_day == pytest.approx(-1.0, abs=0.05)
    assert abs(by[("B", "muscle1_gain_N_per_bar")].slope_per_day) < 0.05
    assert [r["device_id"] for r in across.sessions] == dev  # the table keeps each session


@pytest.mark.slow
def test_headline_numbers_on_the_page_equal_the_json(lift_report, three_report):
    for out, _ in (lift_report, three_report):
        page = (out / "report.html").read_text()
        doc = _json(out)
        heads = re.findall(r'<span class="num" data-key="([^"]+)"(?: data-scale="([^"]+)")?>'
                           r'([^<]+)</span>', page)
        assert len(heads) >= 15
        for key, scale, shown in heads:
            s = float(scale or 1.0)
            decimals = len(shown.split(".")[1]) if "." in shown else 0
            # What is shown is the JSON's value rounded to the shown digits.
            assert abs(float(shown) - s * _at(doc, key)) <= 0.5 * 10**-decimals + 1e-9, key


@pytest.mark.slow
def test_the_summary_comes_first_and_says_what_matters(lift_report):
    out, _ = lift_report
    page = (out / "report.html").read_text()
    doc = _json(out)["sessions"][0]
    assert page.count('id="summary"') == 1
    assert page.index('id="summary"') < page.index('id="session"')
    summary = page[page.index('id="summary"'):page.index("</section>")]
    minutes = doc["autonomy"]["operating_min"]
    assert f">{minutes:.0f}</span> min" in summary and doc["autonomy"]["limiting"] in summary
    assert f"{doc['autonomy']['cycles']} task cycles" in summary
    assert "Data quality" in summary and "Tracking" in summary
    moved = doc["identification"]["moved_beyond_3sigma"]
    assert "viscous_friction_Nms" in moved and "viscous friction" in summary
    # The bundled lift's command chatters at rest (u1 about 150-210 N).
    assert doc["chatter"]["detected"] and doc["chatter"]["phases"] == ["rest"]
    assert "Command chatter at rest" in summary
    for href in re.findall(r'href="#([^"]+)"', summary):
        assert f'id="{href}"' in page, href


@pytest.mark.slow
def test_the_whiteness_caption_names_the_lags_the_test_used(lift_report):
    out, _ = lift_report
    ws = _json(out)["sessions"][0]["identification"]["whiteness"]
    page = (out / "report.html").read_text()
    assert f"residuals, lags 1–{max(w['lags'] for w in ws)};" in page

@pytest.mark.slow
def test_the_page_names_its_own_log_once_and_stderr_still_names_it(tmp_path):
    """A warning on stderr and in the JSON starts with the log; the page drops that prefix."""
    # The bundled lift reads clean; a device file with tanks twice their real size makes
    # the tank check warn about this log.
    device = tmp_path / "device.toml"
    device.write_text("tank_volume_L = 8.0\n")
    out = tmp_path / "out"
    res = _run_report(["sample_logs/lift_5kg.mcap", "-o", str(out), "--format", "html,json",
                       "--device", str(device)])
    assert res.returncode == 0, res.stderr
    doc = _json(out)["sessions"][0]
    log = doc["file"]
    warned = [w for w in doc["warnings"] if w.startswith(f"{log}: ")]
    assert warned, doc["warnings"]
    assert all(f"warning: {w}" in res.stderr for w in warned)
    page = (out / "report.html").read_text()
    items = page[page.index('<ul class="warnings">'):]
    items = items[:items.index("</ul>")]
    assert f"{log}: " not in items
    assert html.escape(warned[0][len(log) + 2:])[:60] in items   # as the page escapes


@pytest.mark.slow
def test_statistical_wording_follows_the_numbers(lift_report):
    out, _ = lift_report
    doc = _json(out)["sessions"][0]["identification"]
    for w in doc["whiteness"]:
        assert w["white"] == (w["ljung_box_p"] >= 0.05)
    page = (out / "report.html").read_text()
    for key, p, verdict in re.findall(r"<tr><td>(idim|didim)</td><td>([\d.e-]+)</td><td>"
                                      r"(?:<span[^>]*>)?(white|not white)", page):
        assert (verdict == "white") == (float(p) >= 0.05), key


@pytest.mark.slow
def test_identified_parameters_are_shown_with_interval_and_nominal(three_report):
    out, _ = three_report
    page = (out / "report.html").read_text()
    row = re.search(r"<tr><td>muscle 1 gain k1</td><td>N/bar</td><td><span[^>]*>([\d.]+)</span>"
                    r"</td><td>([\d.]+)</td><td>\[([\d.]+), ([\d.]+)\]</td><td>([\d.]+)</td>",
                    page)
    assert row, "no muscle 1 gain row"
    value, std, lo, hi, nominal = map(float, row.groups())
    assert lo < value < hi and hi - lo == pytest.approx(6 * std, rel=0.05)
    assert nominal == 500.0
    # The simulated muscle has worn to 470 N/bar: the interval says so, not the nominal.
    assert lo < 470.0 < hi and not lo < 500.0 < hi


@pytest.mark.slow
def test_the_open_loop_fit_is_shown_at_nominal_and_identified_parameters(lift_report):
    out, _ = lift_report
    ol = _json(out)["sessions"][0]["tracking"]["open_loop"]
    nominal, ident = ol["nominal"]["angle_fit_percent"], ol["identified"]["angle_fit_percent"]
    # The bundled lift's friction is 4x nominal: the identified model predicts better.
    assert ident > nominal + 5.0
    page = (out / "report.html").read_text()
    assert "nominal parameters: fit" in page and "identified parameters: fit" in page


@pytest.mark.slow
def test_a_controller_that_misses_the_task_fails_and_is_not_ranked(lift_report):
    out, _ = lift_report
    plan = _json(out)["sessions"][0]["plan"]
    rows = plan["controllers"]
    assert {r["controller"] for r in rows} == {"suboptimal", "suboptimal-paper", "pdg"}
    for r in rows:
        assert r["passes"] == (r["tracking_max_deg"] <= plan["tolerance_deg"])
        assert (r["rank"] is None) == (not r["passes"])
    assert any(not r["passes"] for r in rows)
    ranked = sorted((r for r in rows if r["passes"]), key=lambda r: r["rank"])
    assert [r["operating_h"] for r in ranked] == sorted((r["operating_h"] for r in ranked),
                                                       reverse=True)
    for r in ranked:
        pc = r["percentiles"]["operating_h"]
        assert pc["p10"] <= pc["p50"] <= pc["p90"]
    assert "fails the task" in (out / "report.html").read_text()


@pytest.mark.slow
def test_the_plan_names_settings_that_outlast_the_sessions_own_law(lift_report):
    out, _ = lift_report
    plan = _json(out)["sessions"][0]["plan"]
    o, own = plan["optimized"], plan["own_law"]
    assert o is not None and o["tracking_rms_deg"] <= plan["optimize"]["max_error_deg"]
    # the session ran exolog's law before; the found settings outlast it, by the gain named
    assert own["controller"] == "suboptimal" and own["settings"]["weights"] == "absolute"
    assert own["gain_of_optimized"] == pytest.approx(o["operating_h"]["p50"] /
                                                     own["operating_h_p50"])
    assert own["gain_of_optimized"] > 1.0
    page = (out / "report.html").read_text()
    assert "[controller.suboptimal]" in page and "the law this session ran" in page
    assert "The longest operating time found at each tracking error" in page


@pytest.mark.slow
def test_across_sessions_is_in_time_order_with_trends(three_report, three_logs):
    out, _ = three_report
    doc = _json(out)
    rows = doc["across_sessions"]["sessions"]
    assert [r["name"] for r in rows] == ["c_first", "b_second", "a_third"]
    times = [r["start_time_utc"] for r in rows]
    assert times == sorted(times) and len(set(times)) == 3
    assert [s["session"]["name"] for s in doc["sessions"]] == [r["name"] for r in rows]
    assert [r["days"] for r in rows] == pytest.approx([0.0, 3.0, 7.0])
    for r in rows:
        assert r["air_NL_per_min"] > 0 and "muscle1_gain_N_per_bar" in r["parameters"]
        # The forearm's own inertia: the session's less the load's.
        assert r["parameters"]["forearm_inertia_kgm2"]["value"] < 0.1
    trends = {t["quantity"]: t for t in doc["across_sessions"]["trends"]}
    assert {"muscle1_gain_N_per_bar", "air_NL_per_min"} <= set(trends)
    for t in trends.values():
        assert t["significant"] == (t["p_value_adjusted"] < 0.05) and t["slope_std_per_day"] >= 0
        assert t["p_value_adjusted"] >= t["p_value"]
    page = (out / "report.html").read_text()
    across = page[page.index('id="across"'):]
    for r in rows:
        assert f"{r['name']}" in across and r["start_time_utc"][:10] in across
    assert "model" in doc and "device" in doc and "model" in doc["sessions"][0]


# -- the page in a browser -----------------------------------------------------------
def _chromium_dump(page: Path) -> tuple[str, str]:
    probe = page.with_name("probe.html")
    probe.write_text(page.read_text().replace("</body>", """<script>
window.addEventListener('load', () => {
  const bad = [...document.images].filter(i => !i.complete || i.naturalWidth === 0).length;
  const svgs = [...document.querySelectorAll('svg')];
  const empty = svgs.filter(s => { const r = s.getBoundingClientRect();
                                   return r.width < 50 || r.height < 30; }).length;
  const first = document.querySelector('body section');
  const wide = document.documentElement.scrollWidth > window.innerWidth + 1;
  document.body.setAttribute('data-probe', [document.images.length, bad, svgs.length, empty,
    first ? first.id : '', wide].join(':'));
});</script></body>"""))
    with tempfile.TemporaryDirectory() as profile:
        res = subprocess.run(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0",
             "--window-size=1200,900", "--virtual-time-budget=5000", "--dump-dom",
             probe.as_uri()], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    return res.stdout, res.stderr


@pytest.mark.slow
@need_chromium
def test_chromium_shows_the_page_without_errors_or_broken_figures(lift_report, three_report):
    assert CHROMIUM, "CI must install chromium"
    for out, _ in (lift_report, three_report):
        page = out / "report.html"
        dom, log = _chromium_dump(page)
        m = re.search(r'data-probe="(\d+):(\d+):(\d+):(\d+):([^:]*):(\w+)"', dom)
        assert m, dom[:500]
        images, broken, svgs, empty, first, wide = m.groups()
        assert int(broken) == 0 and int(empty) == 0
        assert int(svgs) == page.read_text().count("<svg ") >= 8
        assert first == "summary" and wide == "false"
        errors = [ln for ln in log.splitlines()
                  if "CONSOLE" in ln or "Uncaught" in ln or "Failed to load" in ln]
        assert not errors, errors


@pytest.mark.slow
def test_the_page_is_self_contained_and_its_ids_unique(lift_report):
    out, _ = lift_report
    page = (out / "report.html").read_text()
    assert "https://" not in page and not re.search(r"http://(?!www\.w3\.org)", page)
    assert "<img" not in page  # figures are inline SVG
    ids = re.findall(r'\sid="([^"]+)"', page)
    assert len(ids) == len(set(ids))


# -- the PDF -------------------------------------------------------------------------
def _pdf_pages(pdf: Path) -> list[tuple[float, float]]:
    info = subprocess.run(["pdfinfo", "-f", "1", "-l", "999", str(pdf)], capture_output=True,
                          text=True, check=True).stdout
    return [(float(w), float(h)) for w, h in
            re.findall(r"Page\s+\d+ size:\s+([\d.]+) x ([\d.]+) pts", info)]


@pytest.mark.slow
@need_poppler
@need_chromium
def test_the_pdf_is_a4_throughout_with_nothing_outside_the_page(lift_report, three_report):
    for out, _ in (lift_report, three_report):
        pdf = out / "report.pdf"
        sizes = _pdf_pages(pdf)
        assert len(sizes) >= 3
        assert all(w == pytest.approx(595.0, abs=1.5) and h == pytest.approx(842.0, abs=1.5)
                   for w, h in sizes), set(sizes)
        box = subprocess.run(["pdftotext", "-bbox", str(pdf), "-"], capture_output=True,
                             text=True, check=True).stdout
        words = re.findall(r'<word xMin="([\d.-]+)" yMin="([\d.-]+)" xMax="([\d.-]+)" '
                           r'yMax="([\d.-]+)">([^<]*)</word>', box)
        assert len(words) > 200
        for x0, y0, x1, y1, word in words:
            # Inside the page, and inside the side margins (15 mm = 42.5 pt): a word
            # past them is a table or figure running off the text block.
            assert 35.0 <= float(x0) and float(x1) <= 595.0 - 35.0, word
            assert 0.0 <= float(y0) and float(y1) <= 842.0, word
        text = subprocess.run(["pdftotext", "-layout", str(pdf), "-"], capture_output=True,
                              text=True, check=True).stdout
        pages = text.split("\f")[:len(sizes)]
        doc = _json(out)
        first = doc["sessions"][0]["session"]["name"]
        for k, ptext in enumerate(pages, start=1):
            assert f"page {k} of {len(sizes)}" in ptext and first in ptext
        with tempfile.TemporaryDirectory() as d:
            subprocess.run(["pdftoppm", "-png", "-r", "20", str(pdf), f"{d}/p"], check=True)
            assert len(list(Path(d).glob("p*.png"))) == len(sizes)


@pytest.mark.slow
def test_no_python_warning_reaches_stderr(lift_report, three_report):
    for _, res in (lift_report, three_report):
        assert not re.search(r"\w+Warning\b", res.stderr), res.stderr


def _arrays(obj: object, where: str, seen: set[int], out: list[tuple[int, str]]) -> None:
    """Every numpy array reachable from ``obj`` (dataclasses, dicts, lists, objects)."""
    if id(obj) in seen or isinstance(obj, (str, bytes, int, float, type)) or obj is None:
        return
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        out.append((obj.size, where))
    elif isinstance(obj, dict):
        for k, v in obj.items():
            _arrays(v, f"{where}[{k!r}]", seen, out)
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _arrays(v, f"{where}[{i}]", seen, out)
    elif hasattr(obj, "__dict__"):
        for k, v in vars(obj).items():
            _arrays(v, f"{where}.{k}", seen, out)


def test_a_long_session_keeps_the_minute_its_figures_show_not_the_session(tmp_path):
    from exolog.dynamics.scenarios import write_scenario
    from exolog.analysis.resim import resimulate
    from exolog.io import read_log
    from exolog.report.data import WINDOW_S, analyse_session

    path = tmp_path / "long.mcap"
    write_scenario(path, "lift", seed=3, duration_s=130.0)
    rep = analyse_session(path)
    log = read_log(path)
    s = rep.sections
    shown = s["tracking"].series.shown
    first_lift = next(p.start_s for p in s["energy"].phase_spans if p.phase == "lift")
    a = int(np.searchsorted(log.t_s, max(first_lift - 1.0, 0.0)))
    assert shown.start == a
    assert len(shown.t_s) == pytest.approx(WINDOW_S / log.sample_time_s, abs=2)
    b = shown.stop
    # The shown ticks are the session's, computed as from the whole log.
    np.testing.assert_array_equal(s["tracking"].series.measured_deg,
                                  np.degrees(log.signals["angle_rad"])[a:b])
    np.testing.assert_array_equal(s["control"].p_commanded["p1_bar"], np.clip(
        log.signals["u1_N"] / rep.model.muscle_nominal_gain_N_per_bar, 0.0,
        rep.model.supply_pressure_bar)[a:b])
    np.testing.assert_array_equal(s["control"].u["u3_Nm"], log.signals["u3_Nm"][a:b])
    cl = resimulate(log, keep="angles").closed_loop.trajectory.theta_rad
    whole = np.full(len(log.t_s), np.nan)
    whole[len(whole) - len(cl):] = np.degrees(cl)  # the closed loop from its first angle
    np.testing.assert_array_equal(s["tracking"].series.closed_loop_deg, whole[a:b])
    assert f"of {log.t_s[-1]:.0f} s shown" in shown.note()
    # Nothing session-long outlives the analyses: no series, no energy per tick.
    found: list[tuple[int, str]] = []
    _arrays(rep, "report", set(), found)
    assert max(found)[0] == b - a, sorted(found)[-3:]


def test_importing_the_report_leaves_matplotlib_alone():
    code = ("import sys, matplotlib; matplotlib.use('svg'); "
            "import exolog, exolog.report.render, exolog.report.figures as F; "
            "assert 'matplotlib.pyplot' not in sys.modules; "
            "from exolog.report.data import Unavailable; "
            "svg = F.depletion.__wrapped__; "
            "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend(); "
            "print('ok')")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=120)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr
    code = ("import sys, exolog.report.render; "
            "print('matplotlib' in sys.modules)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=120)
    assert res.stdout.strip() == "False", res.stderr


@pytest.mark.slow
def test_without_chromium_the_html_and_json_are_still_written(runner, tmp_path, three_logs,
                                                               monkeypatch):
    monkeypatch.setenv("EXOLOG_CHROMIUM", str(tmp_path / "no-such-browser"))
    res = runner.invoke(main, ["report", str(three_logs[0]), "-o", str(tmp_path / "out")])
    assert res.exit_code == 0 and res.exception is None, res.stderr
    assert (tmp_path / "out" / "report.html").is_file()
    assert (tmp_path / "out" / "report.json").is_file()
    assert not (tmp_path / "out" / "report.pdf").exists()
    notes = [ln for ln in res.stderr.splitlines() if "Chromium" in ln]
    assert len(notes) == 1 and "not installed" in notes[0]


# -- what the analyses cannot fill ---------------------------------------------------
def test_a_log_with_missing_topics_still_gives_a_report(runner, tmp_path):
    sim = simulate_scenario("lift", seed=3, duration_s=12.0)
    streams = [s for s in sim.streams if s.topic in ("/exo/joint", "/exo/reference")]
    log = write_log(tmp_path / "thin.mcap", sim.info, streams, start_ns=START_NS)
    res = runner.invoke(main, ["report", str(log), "-o", str(tmp_path / "out"),
                               "--format", "json,html"])
    assert res.exit_code == 0 and res.exception is None, res.stderr
    s = json.loads((tmp_path / "out" / "report.json").read_text())["sessions"][0]
    assert s["tracking"]["available"]
    for key in ("control", "human", "chatter"):
        assert not s[key]["available"] and s[key]["reason"]
    assert not (tmp_path / "out" / "report.pdf").exists()
    assert "Not available" in (tmp_path / "out" / "report.html").read_text()


def test_bad_format_is_a_usage_error(runner, tmp_path):
    res = runner.invoke(main, ["report", "sample_logs/fig3.mcap", "-o", str(tmp_path),
                               "--format", "docx"])
    assert res.exit_code == 2 and "docx" in res.stderr


def test_datasheet_limits_from_the_device_file_are_checked(runner, tmp_path):
    sim = simulate_scenario("lift", seed=5, duration_s=12.0)
    log = write_log(tmp_path / "lift.mcap", sim.info, sim.streams, start_ns=START_NS)
    theta_max = float(np.nanmax(sim.streams[0].fields["angle_rad"]))
    # Muscle 1 at rest with the elbow straight: (1 - cos theta) L1 / rest length.
    c1 = 0.0532 * (1 - np.cos(theta_max)) / 0.25
    device = tmp_path / "tight.toml"
    device.write_text(f"muscle_max_contraction = {c1 * 0.9}\nmuscle_max_pressure_bar = 0.3\n"
                      "motor_continuous_torque_Nm = 0.5\n")
    res = runner.invoke(main, ["report", str(log), "-o", str(tmp_path / "out"), "--format",
                               "json", "--device", str(device)])
    assert res.exit_code == 0, res.stderr
    warnings = json.loads((tmp_path / "out" / "report.json").read_text())["sessions"][0]["warnings"]
    text = "\n".join(warnings)
    assert f"muscle 1 contracted beyond {100 * c1 * 0.9:g} %" in text
    assert f"up to {100 * c1:.0f} %" in text
    assert "p1_bar above the muscle's 0.3 bar rating" in text
    assert "exceeds the continuous rating 0.5 N·m" in text
    res = runner.invoke(main, ["report", str(log), "-o", str(tmp_path / "out2"), "--format",
                               "json"])
    text = "\n".join(json.loads((tmp_path / "out2" / "report.json").read_text())
                     ["sessions"][0]["warnings"])
    assert "contracted" not in text and "rating" not in text
