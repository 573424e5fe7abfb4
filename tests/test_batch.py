"""`exolog batch`: a simulated fleet, its trends, the Dask back ends, broken and new files."""

from __future__ import annotations

import datetime as dt
import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from exolog.app.batch.row import session_row
from exolog.analysis.trends import device_trends, holm, trend
from exolog.dynamics.scenarios import SCENARIOS, FleetDevice, write_fleet, write_scenario
from exolog.errors import LogError, UsageError
from exolog.app.fleet import FleetOutcome
from exolog.report.fleet import build_fleet

REPO = Path(__file__).resolve().parent.parent
GAIN_LOSS_PER_DAY = 0.012          # muscle 1 loses 12 % of its gain over 10 days
LEAK_START, LEAK_GROWTH = 0.1, 0.06  # NL/min, NL/min a day
R0_GROWTH = 0.01                   # ohm a day: the pack's resistance from 0.12 to 0.22 ohm
DAYS = 10.0
SESSIONS = 6
DURATION_S = 34.0                  # three lift cycles a session


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict]]:
    """exo-worn: muscle 1 wears and its leak grows; exo-ok: stable. Short sessions."""
    root = tmp_path_factory.mktemp("fleet")
    truths = write_fleet(root, [
        FleetDevice("exo-worn", muscle1_gain_loss_per_day=GAIN_LOSS_PER_DAY,
                    leak_NL_per_min=LEAK_START, leak_growth_NL_per_min_per_day=LEAK_GROWTH,
                    battery_resistance_growth_ohm_per_day=R0_GROWTH),
        FleetDevice("exo-ok"),
    ], SESSIONS, DAYS, duration_s=DURATION_S, seed=11)
    return root, truths


@pytest.fixture(scope="module")
def fleet_out(fleet: tuple[Path, list[dict]], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The fleet through the batch on one worker (in this process)."""
    out = tmp_path_factory.mktemp("fleet_out")
    build_fleet([str(fleet[0])], out, workers=1)
    return out


def _table(out: Path) -> pd.DataFrame:
    return pd.read_parquet(out / "sessions.parquet")


def _same_table(a: pd.DataFrame, b: pd.DataFrame) -> None:
    """Equal cell for cell (the lists of warnings too)."""
    assert list(a.columns) == list(b.columns)
    pd.testing.assert_frame_equal(a.drop(columns=["warnings"]), b.drop(columns=["warnings"]),
                                  check_exact=True)
    assert [list(w) for w in a["warnings"]] == [list(w) for w in b["warnings"]]


# -- the simulator's wear and leak --------------------------------------------------------
def test_simulated_leak_shows_only_in_the_tank(tmp_path: Path) -> None:
    a = write_scenario(tmp_path / "a.mcap", "lift", seed=2, duration_s=12.0)
    b = write_scenario(tmp_path / "b.mcap", "lift", seed=2, duration_s=12.0, leak_NL_per_min=1.5)
    # the muscles draw the same air; the tank falls faster by the leak
    assert b.truth["air_NL_muscle1"] == a.truth["air_NL_muscle1"]
    pa = a.streams[-1].fields["tank_pressure_bar"]
    pb = b.streams[-1].fields["tank_pressure_bar"]
    t_min = (len(pa) * 0.1) / 60.0
    extra_NL = (pa[-1] - pb[-1]) * 2 * 4.0 / 1.01325  # default device: 2 tanks of 4 L
    assert extra_NL == pytest.approx(1.5 * t_min, rel=0.03)


@pytest.mark.slow
def test_fleet_truth_wears_on_schedule(fleet: tuple[Path, list[dict]]) -> None:
    _, truths = fleet
    k0 = SCENARIOS["lift"].truth.muscle1_gain_N_per_bar
    worn = [t for t in truths if t["device_id"] == "exo-worn"]
    assert len(worn) == SESSIONS
    for t in worn:
        assert t["muscle1_gain_N_per_bar"] == pytest.approx(k0 * (1 - GAIN_LOSS_PER_DAY * t["day"]))
        assert t["leak_NL_per_min"] == pytest.approx(LEAK_START + LEAK_GROWTH * t["day"])
    days = [t["day"] for t in worn]
    assert max(days) - min(days) > 9.0 and days == sorted(days)


# -- trend statistics against closed forms ---------------------------------------------------
def _times(days: list[float]) -> list[dt.datetime]:
    t0 = dt.datetime(2026, 1, 5, 9, tzinfo=dt.timezone.utc)
    return [t0 + dt.timedelta(days=d) for d in days]


def test_weighted_slope_and_std_match_the_closed_form() -> None:
    rng = np.random.default_rng(4)
    days = np.linspace(0.0, 30.0, 12)
    sd = rng.uniform(0.5, 2.0, len(days))
    y = 10.0 - 0.2 * days + rng.normal(0.0, sd)
    tr = trend(_times(list(days)), list(y), list(sd))
    w = 1 / sd**2
    tbar = (w * days).sum() / w.sum()
    b = (w * (days - tbar) * y).sum() / (w * (days - tbar) ** 2).sum()
    a = (w * y).sum() / w.sum() - b * tbar
    chi2 = (w * (y - a - b * days) ** 2).sum()
    sb = math.sqrt(max(1.0, chi2 / (len(days) - 2)) / (w * (days - tbar) ** 2).sum())
    assert tr["slope_per_day"] == pytest.approx(b, rel=1e-10)
    assert tr["std"] == pytest.approx(sb, rel=1e-10)
    assert tr["n"] == 12 and tr["weighted"]
    assert tr["first"]["value"] == pytest.approx(y[0]) and tr["last"]["std"] == pytest.approx(sd[-1])
    # two-sided Student t with n - 2 degrees of freedom, as scipy.stats computes it
    from scipy import stats

    assert tr["p_value"] == pytest.approx(2 * stats.t.sf(abs(b / sb), len(days) - 2), rel=1e-9)


def test_estimates_without_a_std_are_left_out_or_unweight_the_fit() -> None:
    days = [0.0, 2.0, 3.0, 5.0, 8.0]
    y = [1.0, 0.9, 1.2, 0.7, 0.6]
    # four of five with a std: weighted over those four, the fifth left out
    tr = trend(_times(days), y, [0.1, 0.2, math.nan, 0.1, 0.3])
    same = trend(_times(days[:2] + days[3:]), y[:2] + y[3:], [0.1, 0.2, 0.1, 0.3])
    assert tr["weighted"] and tr["n"] == 4 and tr["without_std"] == 1
    assert tr["slope_per_day"] == same["slope_per_day"] and tr["std"] == same["std"]
    # two of five: too few to weigh, so all five unweighted, the scatter the scale
    tr = trend(_times(days), y, [0.1, math.nan, math.nan, 0.0, 0.3])
    b, a = np.polyfit(days, y, 1)
    res = np.asarray(y) - (a + b * np.asarray(days))
    sb = math.sqrt((res ** 2).sum() / 3 / ((np.asarray(days) - np.mean(days)) ** 2).sum())
    assert not tr["weighted"] and tr["n"] == 5 and tr["without_std"] == 0
    assert (tr["slope_per_day"], tr["std"]) == pytest.approx((b, sb), rel=1e-10)


def test_scatter_beyond_the_stds_widens_the_slope_std() -> None:
    rng = np.random.default_rng(5)
    days = list(np.linspace(0.0, 20.0, 15))
    # stds claim 0.01, the scatter is 1: the Birge ratio takes over
    y = list(rng.normal(0.0, 1.0, 15))
    tr = trend(_times(days), y, [0.01] * 15)
    assert tr["birge_ratio"] > 30
    assert tr["p_value"] > 0.01  # no trend in pure noise once the scatter counts


def test_holm_adjustment() -> None:
    # Holm (1979) worked example: p = 0.01, 0.04, 0.03, 0.005 over four tests
    adj = holm({"a": 0.01, "b": 0.04, "c": 0.03, "d": 0.005})
    assert adj == pytest.approx({"d": 0.02, "a": 0.03, "c": 0.06, "b": 0.06})


def test_holm_corrects_over_the_quantities() -> None:
    days = list(np.linspace(0, 10, 8))
    rng = np.random.default_rng(1)
    noise = {f"q{i}": (list(rng.normal(0, 1, 8)), [1.0] * 8) for i in range(6)}
    noise["real"] = (list(5.0 - 0.5 * np.array(days) + rng.normal(0, 0.2, 8)), [0.2] * 8)
    out = device_trends(_times(days), noise, level=0.05)
    assert out["real"]["significant"] and out["real"]["slope_per_day"] < 0
    for k, v in out.items():
        assert v["p_value_adjusted"] >= v["p_value"]
        if k != "real":
            assert not v["significant"]


def test_since_finds_where_a_change_starts() -> None:
    days = list(range(12))
    y = [1.0 if d < 6 else 1.0 - 0.1 * (d - 6) for d in days]
    tr = trend(_times(days), y, [0.005] * 12)
    assert tr["since"].startswith(_times([6])[0].date().isoformat())


# -- the fleet: wear and leak found, the stable device quiet -----------------------------------
@pytest.mark.slow
def test_fleet_trends_find_wear_and_leak(fleet_out: Path) -> None:
    doc = json.loads((fleet_out / "fleet.json").read_text())
    assert doc["model"]["muscle_model"] == "linear" and "device" in doc
    assert doc["significance"]["correction"] == "holm"
    worn = doc["devices"]["exo-worn"]["trends"]
    k0 = SCENARIOS["lift"].truth.muscle1_gain_N_per_bar
    gain = worn["muscle1_gain_N_per_bar"]
    assert gain["significant"] and gain["n"] == SESSIONS
    assert gain["slope_per_day"] == pytest.approx(-GAIN_LOSS_PER_DAY * k0, rel=0.2)
    leak = worn["leak_NL_per_min"]
    assert leak["significant"]
    assert leak["slope_per_day"] == pytest.approx(LEAK_GROWTH, rel=0.2)
    # the pack ages: its resistance, read from the valves' current steps at the bus
    r0 = worn["battery_internal_resistance_ohm"]
    assert r0["significant"] and r0["slope_per_day"] == pytest.approx(R0_GROWTH, rel=0.25)
    # the load-independent quantities only: the forearm's inertia, not the session's J
    assert "forearm_inertia_kgm2" in worn and "inertia_kgm2" not in worn
    assert "gravity_moment_Nm" not in worn
    ok = doc["devices"]["exo-ok"]["trends"]
    assert len(ok) >= 6
    assert not [q for q, t in ok.items() if t["significant"]]


@pytest.mark.slow
def test_leak_std_covers_the_truth(fleet: tuple[Path, list[dict]], fleet_out: Path) -> None:
    df = _table(fleet_out).set_index("file")
    z = [(df.loc[t["file"], "leak_NL_per_min"] - t["leak_NL_per_min"])
         / df.loc[t["file"], "leak_NL_per_min_std"] for t in fleet[1]]
    # 3 std hold 99.7 % of normal errors; and a std inflated to be safe would pass
    # that, so the errors' RMS in units of std must not be far below 1 either.
    assert sum(abs(x) <= 3 for x in z) >= 0.99 * len(z), sorted(np.round(np.abs(z), 2))
    assert 0.5 <= float(np.sqrt(np.mean(np.square(z)))) <= 1.6, z


@pytest.mark.slow
def test_table_columns_and_page(fleet_out: Path) -> None:
    df = _table(fleet_out)
    for col in ("file", "sha256", "device_id", "start_time_utc", "duration_s", "load_kg",
                "controller", "quality_gap_slots", "truncated", "muscle1_gain_N_per_bar",
                "muscle1_gain_N_per_bar_std", "muscle1_gain_N_per_bar_identifiable",
                "fit_percent_didim_angle_validation", "air_NL_per_cycle", "air_NL_per_min",
                "leak_NL_per_min", "leak_NL_per_min_std", "battery_J_per_cycle",
                "operating_h", "limiting_resource", "warnings", "error", "error_class"):
        assert col in df.columns, col
    assert df["error"].isna().all()
    assert str(df["start_time_utc"].dtype) == "datetime64[us, UTC]"
    assert (df["device_id"].tolist() == sorted(df["device_id"]))
    page = (fleet_out / "fleet.html").read_text()
    assert page.count("<svg") == 2  # one trend figure per device, inline
    assert "What changed" in page and "muscle1_gain_N_per_bar" in page
    # self-contained: nothing to fetch (XML namespaces are names, not requests)
    assert not re.search(r'(src|href)="(https?:)?//', page) and "<link" not in page


# -- broken sessions are rows ---------------------------------------------------------------
def _broken(folder: Path, good: Path) -> dict[str, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    data = good.read_bytes()
    paths = {"junk": folder / "junk.mcap", "cut": folder / "cut.mcap",
             "half": folder / "half.mcap"}
    paths["junk"].write_bytes(b"not a log at all\n" * 50)
    paths["cut"].write_bytes(data[:600])               # header and little else
    paths["half"].write_bytes(data[: len(data) // 2])  # a power cut half-way
    return paths


@pytest.mark.slow
def test_broken_sessions_are_rows(fleet: tuple[Path, list[dict]], tmp_path: Path,
                                  runner) -> None:
    from exolog.cli import main

    good = Path(fleet[1][0]["file"])
    paths = _broken(tmp_path / "in", good)
    shutil.copy(good, tmp_path / "in" / "good.mcap")
    res = runner.invoke(main, ["batch", str(tmp_path / "in"), "-o", str(tmp_path / "out"),
                               "--workers", "1"])
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert res.exit_code == 0, res.stderr
    assert "2 analysed, 0 skipped (unchanged), 2 failed" in res.stdout
    assert "analysing [" not in res.stderr  # no progress bar off a terminal
    df = _table(tmp_path / "out").set_index("file")
    junk = df.loc[str(paths["junk"].resolve())]
    assert junk["error_class"] == "LogError" and "MCAP" in junk["error"]
    cut = df.loc[str(paths["cut"].resolve())]
    assert cut["error_class"] in ("LogError", "LogContentError") and str(paths["cut"]) in cut["error"]
    half = df.loc[str(paths["half"].resolve())]  # read up to the cut, and analysed
    assert pd.isna(half["error"]) and bool(half["truncated"])
    assert any("trunc" in w for w in half["warnings"])


def test_all_failed_exits_with_the_failure_and_keeps_the_rows(tmp_path: Path) -> None:
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "junk.mcap").write_bytes(b"junk" * 100)
    with pytest.raises(LogError, match="no session could be analysed"):
        build_fleet([str(tmp_path / "in")], tmp_path / "out", workers=1)
    assert len(_table(tmp_path / "out")) == 1


def test_row_never_raises_and_names_internal_errors(fleet: tuple[Path, list[dict]],
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    import exolog.app.batch.row as row_mod

    def boom(*a, **k):
        raise ZeroDivisionError("x")

    monkeypatch.setattr(row_mod, "_identify", boom)
    row = session_row(fleet[1][0]["file"])
    assert row["error_class"] == "internal" and row["error"].startswith("identify: ZeroDivision")
    assert math.isfinite(row["air_NL_per_min"])  # the other stages still ran


# -- incremental, whole or nothing ---------------------------------------------------------
@pytest.mark.slow
def test_second_run_analyses_only_new_sessions(sim_logs: dict[str, Path],
                                               tmp_path: Path) -> None:
    files = [sim_logs["lift"], sim_logs["excitation"], sim_logs["fig3"]]
    src = tmp_path / "in"
    src.mkdir()
    for f in files[:2]:
        shutil.copy(f, src / f.name)
    out = tmp_path / "out"
    first = build_fleet([str(src)], out, workers=1)
    assert (first.analysed, first.skipped, first.failed) == (2, 0, 0)
    before = _table(out)
    shutil.copy(files[2], src / files[2].name)
    shutil.copy(files[0], src / "copy_of_lift.mcap")  # the same bytes: one session
    second = build_fleet([str(src)], out, workers=1)
    assert (second.analysed, second.skipped) == (1, 2)
    assert any("the same bytes" in w for w in second.warnings)
    after = _table(out)
    assert len(after) == 3
    kept = after.set_index("sha256").loc[before["sha256"]].reset_index()
    _same_table(kept[before.columns], before)
    forced = build_fleet([str(src)], out, workers=1, force=True)
    assert (forced.analysed, forced.skipped) == (3, 0)


def test_an_interrupted_batch_leaves_the_table(fleet: tuple[Path, list[dict]], tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    import exolog.app.batch.runner as runner_mod

    out = tmp_path / "out"
    build_fleet([fleet[1][0]["file"]], out, workers=1)
    table = (out / "sessions.parquet").read_bytes()

    def stop(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner_mod, "session_row", stop)
    with pytest.raises(KeyboardInterrupt):
        build_fleet([fleet[1][0]["file"], fleet[1][1]["file"]], out, workers=1)
    assert (out / "sessions.parquet").read_bytes() == table
    assert sorted(p.name for p in out.iterdir()) == ["fleet.html", "fleet.json",
                                                       "sessions.parquet"]


def test_inputs_are_never_outputs(fleet: tuple[Path, list[dict]], tmp_path: Path) -> None:
    from exolog.errors import UsageError

    folder = tmp_path / "in"
    folder.mkdir()
    log = folder / "sessions.parquet"  # a log named like the table, in the output folder
    shutil.copy(fleet[1][0]["file"], log)
    with pytest.raises(UsageError, match="input"):
        build_fleet([str(log)], folder, workers=1)
    assert log.read_bytes() == Path(fleet[1][0]["file"]).read_bytes()


# -- Dask: the same table on one worker, a local cluster and a scheduler's workers ------------
def _subset(sim_logs: dict[str, Path], tmp_path: Path) -> Path:
    """Two short sessions and a junk file."""
    src = tmp_path / "in"
    src.mkdir()
    for name in ("lift", "excitation"):
        shutil.copy(sim_logs[name], src / f"{name}.mcap")
    (src / "junk.mcap").write_bytes(b"junk" * 64)
    return src


def _same_as_one_worker(sim_logs: dict[str, Path], tmp_path: Path, local: str
                        ) -> tuple[Path, FleetOutcome]:
    """The subset's fleet on 1 worker (``one/``) and on 2 of ``local`` (``two/``): the
    same counts and the same table. Returns the subset's folder and the 2-worker run."""
    src = _subset(sim_logs, tmp_path)
    one = build_fleet([str(src)], tmp_path / "one", workers=1)
    two = build_fleet([str(src)], tmp_path / "two", workers=2, local=local)
    assert (one.analysed, one.failed) == (two.analysed, two.failed) == (2, 1)
    _same_table(_table(tmp_path / "one"), _table(tmp_path / "two"))
    return src, two


@pytest.mark.slow
def test_local_cluster_gives_the_same_table(sim_logs: dict[str, Path],
                                            tmp_path: Path) -> None:
    _, two = _same_as_one_worker(sim_logs, tmp_path, "distributed")
    assert len(two.timings["workers"]) == 2


@pytest.mark.slow
def test_multiprocessing_scheduler_gives_the_same_table(sim_logs: dict[str, Path],
                                                         tmp_path: Path) -> None:
    """Dask's own multiprocessing scheduler (the default local back end), then incremental."""
    src, two = _same_as_one_worker(sim_logs, tmp_path, "processes")
    # both workers ran tasks (the hashes, the sessions, the figures) and reported
    assert 1 <= len(two.timings["workers"]) <= 2
    assert all(w["peak_rss_MB"] > 0 for w in two.timings["workers"].values())
    again = build_fleet([str(src)], tmp_path / "two", workers=2, local="processes")
    assert (again.analysed, again.skipped) == (0, 3)  # the junk row stands too
    _same_table(_table(tmp_path / "one"), _table(tmp_path / "two"))


def test_process_pool_reports_a_dead_worker_as_lost(tmp_path: Path) -> None:
    """A worker that dies breaks the pool: its inputs come back as TaskFailed, not a hang."""
    from exolog.app.batch.cluster import Cluster, TaskFailed, run_tasks

    seen: list[tuple[int, int]] = []
    with Cluster(2, None, "processes") as cluster:
        got = dict(run_tasks(cluster.client, _die_on_three, [(i,) for i in range(6)],
                             progress=lambda done, total: seen.append((done, total)),
                             most=1))
    assert set(got) == {(i,) for i in range(6)}
    assert seen[0] == (0, 6) and seen[-1] == (6, 6)  # the lost ones count as done
    assert isinstance(got[(3,)], TaskFailed)
    assert all(got[(i,)] == 2 * i for i in range(6) if not isinstance(got[(i,)], TaskFailed))


def _die_on_three(i: int) -> int:
    if i == 3:
        os._exit(1)
    return 2 * i


@pytest.mark.slow
def test_scheduler_and_worker_processes_give_the_same_table(
        sim_logs: dict[str, Path], tmp_path: Path) -> None:
    """`dask scheduler` and `dask worker` as processes on 127.0.0.1, then `--scheduler`."""
    dask_cli = Path(sys.executable).parent / "dask"
    if not dask_cli.exists():
        pytest.skip("no dask command beside this Python")
    src = _subset(sim_logs, tmp_path)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(REPO)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    sched_file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(subprocess.Popen(
            [str(dask_cli), "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(sched_file)],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert sched_file.exists(), "the scheduler did not start within 60 s"
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen(
            [str(dask_cli), "worker", address, "--host", "127.0.0.1", "--nworkers", "1",
             "--nthreads", "1", "--no-dashboard", "--death-timeout", "60"],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(address, timeout=30) as c:
            c.wait_for_workers(1, timeout=60)
        res = subprocess.run(
            [sys.executable, "-c", "from exolog.cli import main; main()", "batch", str(src),
             "-o", str(tmp_path / "cluster"), "--scheduler", address],
            env=env, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
        assert "2 analysed, 0 skipped (unchanged), 1 failed" in res.stdout
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)
    build_fleet([str(src)], tmp_path / "one", workers=1)
    _same_table(_table(tmp_path / "one"), _table(tmp_path / "cluster"))


@pytest.mark.slow
def test_unreachable_scheduler_is_one_line(tmp_path: Path, fleet: tuple[Path, list[dict]],
                                           runner, monkeypatch: pytest.MonkeyPatch) -> None:
    import exolog.app.batch.cluster as cluster
    from exolog.cli import main

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1.0)
    res = runner.invoke(main, ["batch", fleet[1][0]["file"], "-o", str(tmp_path / "o"),
                               "--scheduler", "tcp://127.0.0.1:9"])
    assert res.exit_code == 2, (res.exception, res.stderr)
    assert "no Dask scheduler answered" in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_unknown_local_back_end_is_a_usage_error(tmp_path: Path, runner) -> None:
    from exolog.app.batch.cluster import Cluster
    from exolog.cli import main

    with pytest.raises(UsageError, match="processes, distributed"):
        Cluster(2, None, "threads")
    res = runner.invoke(main, ["batch", str(tmp_path), "-o", str(tmp_path / "o"),
                               "--local", "threads"])
    assert res.exit_code == 2, (res.exception, res.stderr)
    assert "--local" in res.stderr


def test_trends_do_not_mix_muscle_force_models() -> None:
    """A linear gain (an average over angles) never enters a McKibben gain's trend."""
    from exolog.app.batch.runner import fleet_summary, make_settings

    times = _times([0, 2, 4, 6, 8])
    rows = [{"device_id": "d", "start_time_utc": t, "muscle_model": "mckibben",
             "muscle1_gain_N_per_bar": 430.0 + 0.01 * i, "muscle1_gain_N_per_bar_std": 0.5,
             "muscle1_gain_N_per_bar_identifiable": True, "error": None}
            for i, t in enumerate(times)]
    rows[-1].update(muscle_model="linear", muscle1_gain_N_per_bar=250.0)  # one odd session
    doc = fleet_summary(rows, make_settings(None, None))
    d = doc["devices"]["d"]
    assert d["muscle_model_of_trends"] == "mckibben"
    tr = d["trends"]["muscle1_gain_N_per_bar"]
    assert tr["n"] == 4 and not tr["significant"]


def test_progress_bar_only_on_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    import io

    from exolog import cli

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.setattr(sys, "stderr", io.StringIO())
    assert cli._bar("analysing") is None
    tty = Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    bar = cli._bar("analysing")
    bar(1, 4)
    assert "analysing [#######" in tty.getvalue() and "1/4" in tty.getvalue()
    bar(4, 4)
    assert tty.getvalue().endswith("\r\033[K")


def test_tasks_take_a_few_sessions_and_fewer_at_the_end() -> None:
    """Batch sizes cover every input once, at most PER_TASK, down to 1 at the end."""
    from exolog.app.batch.cluster import PER_TASK, batch_sizes
    from exolog.app.batch.local import call_each

    for total, threads in [(200, 2), (7, 2), (1, 4), (1000, 8), (0, 2)]:
        sizes = list(batch_sizes(total, threads))
        assert sum(sizes) == total and all(1 <= s <= PER_TASK for s in sizes)
        if total >= 4 * threads * PER_TASK:
            assert sizes[0] == PER_TASK and sizes[-1] == 1
            # no task's work exceeds its share of what is left for the threads
            left = total
            for s in sizes:
                assert s <= max(1, left // (2 * threads))
                left -= s
    assert call_each(lambda a, b, k: (a, b, k), [(1, 2), (3, 4)], "shared") == [
        (1, 2, "shared"), (3, 4, "shared")]
