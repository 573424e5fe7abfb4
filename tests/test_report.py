"""The report as a user sees it: HTML in headless Chromium, the PDF's pages, the JSON."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from exolog.cli import main
from exolog.io.writer import write_log
from exolog.report.render import envelope
from exolog.dynamics.scenarios import START_NS, simulate_scenario

pytestmark = pytest.mark.e2e

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def reported(tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    logs = []
    for name, seed in (("lift", 1), ("lift", 2)):
        sim = simulate_scenario(name, seed=seed, duration_s=12.0)
        logs.append(write_log(d / f"{name}{seed}.mcap", sim.info, sim.streams, start_ns=START_NS))
    from click.testing import CliRunner
    res = CliRunner().invoke(main, ["report", *map(str, logs), "-o", str(d / "out")])
    assert res.exit_code == 0, res.stderr
    return d / "out"


def test_envelope_keeps_a_one_sample_peak():
    t = np.arange(100_000) * 0.01
    y = np.sin(t)
    y[54_321] = 9.0
    tt, yy = envelope(t, y, 2000)
    assert len(yy) <= 2000 and yy.max() == 9.0 and tt[np.argmax(yy)] == t[54_321]


def test_headline_numbers_in_the_page_equal_the_json(reported):
    page = (reported / "report.html").read_text()
    summary = json.loads((reported / "report.json").read_text())
    heads = re.findall(r'data-key="(\d+)\.(\w+)\.(\w+)">([^<]+)<', page)
    assert len(heads) >= 10
    for i, section, key, shown in heads:
        value = summary["sessions"][int(i)][section][key]
        assert float(shown) == pytest.approx(value, rel=2e-3, abs=1e-3), (section, key)


def test_the_page_is_self_contained(reported):
    page = (reported / "report.html").read_text()
    assert "http://" not in page.replace("http://www.w3.org", "") and "https://" not in page
    assert page.count('src="data:image/png;base64,') == 2 * 5 + 1


@pytest.mark.skipif(CHROMIUM is None and not os.environ.get("CI"),
                    reason="chromium is not installed (CI installs it)")
def test_chromium_loads_the_page_without_errors_or_broken_images(reported):
    assert CHROMIUM, "CI must install chromium"
    probe = reported / "probe.html"
    page = (reported / "report.html").read_text()
    # A probe script reports broken images after load (naturalWidth 0 = not decoded).
    probe.write_text(page.replace("</body>", """<script>
window.addEventListener('load', () => {
  const bad = [...document.images].filter(i => !i.complete || i.naturalWidth === 0).length;
  document.body.setAttribute('data-images', document.images.length + ':' + bad);
});</script></body>"""))
    with tempfile.TemporaryDirectory() as profile:
        res = subprocess.run(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
             "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0",
             "--virtual-time-budget=5000", "--dump-dom", probe.as_uri()],
            capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    m = re.search(r'data-images="(\d+):(\d+)"', res.stdout)
    assert m, res.stdout[:500]
    assert int(m.group(1)) >= 6 and int(m.group(2)) == 0
    errors = [ln for ln in res.stderr.splitlines()
              if "CONSOLE" in ln or "Uncaught" in ln or "Failed to load" in ln]
    assert not errors, errors


def test_the_pdf_has_a_page_of_text_and_the_figures_of_each_log(reported):
    pdf = (reported / "report.pdf").read_bytes()
    assert pdf.startswith(b"%PDF")
    pages = len(re.findall(rb"/Type\s*/Page[^s]", pdf))
    # Per log: a summary page, tracking, control, human torque, energy, autonomy; plus the
    # across-sessions page.
    assert pages == 2 * 6 + 1
    if shutil.which("pdftoppm"):
        with tempfile.TemporaryDirectory() as d:
            subprocess.run(["pdftoppm", "-png", "-r", "30", str(reported / "report.pdf"),
                            f"{d}/p"], check=True)
            assert len(list(Path(d).glob("p*.png"))) == pages


def test_a_log_with_missing_topics_still_gives_a_report(runner, tmp_path):
    sim = simulate_scenario("lift", seed=3, duration_s=12.0)
    streams = [s for s in sim.streams if s.topic in ("/exo/joint", "/exo/reference")]
    log = write_log(tmp_path / "thin.mcap", sim.info, streams, start_ns=START_NS)
    res = runner.invoke(main, ["report", str(log), "-o", str(tmp_path / "out"), "--format", "json,html"])
    assert res.exit_code == 0, res.stderr
    s = json.loads((tmp_path / "out" / "report.json").read_text())["sessions"][0]
    assert s["tracking"]["available"]
    for key in ("control", "human"):
        assert not s[key]["available"] and s[key]["reason"]
    assert not (tmp_path / "out" / "report.pdf").exists()
    assert "Not available" in (tmp_path / "out" / "report.html").read_text()


def test_bad_format_is_a_usage_error(runner, tmp_path):
    res = runner.invoke(main, ["report", "sample_logs/fig3.mcap", "-o", str(tmp_path), "--format", "docx"])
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
    res = runner.invoke(main, ["report", str(log), "-o", str(tmp_path / "out"), "--format", "json",
                               "--device", str(device)])
    assert res.exit_code == 0, res.stderr
    warnings = json.loads((tmp_path / "out" / "report.json").read_text())["sessions"][0]["warnings"]
    text = "\n".join(warnings)
    assert f"muscle 1 contracted beyond {100 * c1 * 0.9:g} %" in text
    assert f"up to {100 * c1:.0f} %" in text
    assert "p1_bar above the muscle's 0.3 bar rating" in text
    assert "exceeds the continuous rating 0.5 N·m" in text
    # The defaults are not passed by this session.
    res = runner.invoke(main, ["report", str(log), "-o", str(tmp_path / "out2"), "--format", "json"])
    text = "\n".join(json.loads((tmp_path / "out2" / "report.json").read_text())["sessions"][0]["warnings"])
    assert "contracted" not in text and "rating" not in text


def test_identified_parameters_are_shown_with_interval_and_nominal(reported):
    page = (reported / "report.html").read_text()
    row = re.search(r"<th>muscle1_gain_N_per_bar</th><td>([^<]+)</td>", page)
    assert row, "no muscle 1 gain row"
    value, lo, hi, nominal = re.match(
        r"([\d.]+) ± [\d.e-]+ \[([\d.]+), ([\d.]+)\]; nominal ([\d.]+)", row.group(1)).groups()
    assert float(lo) < float(value) < float(hi)
    assert float(nominal) == 500.0
    # The simulated muscle has worn to 470 N/bar: the interval says so, not the nominal.
    assert float(lo) < 470.0 < float(hi) and not float(lo) < 500.0 < float(hi)
