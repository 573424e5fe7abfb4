"""`exolog identify`: accuracy, honest uncertainty, identifiability, bad input, output file.

Logs are simulated once per module (continuous plant, RK4 at 1 ms, sensors on) and
reused. Whole file: about 30–40 s on 2 cores.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from exolog.cli import main
from exolog.analysis.identify import PARAM_NAMES, identify_logs, write_params
from exolog.io import read_log
from exolog.io.writer import Stream, write_log
from exolog.dynamics.params import session_params
from exolog.dynamics.physics import load_device_params
from exolog.dynamics.scenarios import START_NS, simulate_scenario

EXC_TRUTH = {"inertia_kgm2": 0.07788, "viscous_friction_Nms": 0.05,
             "coulomb_friction_Nm": 0.0, "muscle1_gain_N_per_bar": 470.0,
             "muscle2_gain_N_per_bar": 520.0, "pressure_time_constant_s": 0.03}


def _write(path: Path, name: str, seed: int, duration_s: float, edit=None) -> Path:
    sim = simulate_scenario(name, seed=seed, duration_s=duration_s)
    streams = sim.streams if edit is None else edit(sim.streams)
    write_log(path, sim.info, streams, start_ns=START_NS)
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("identify")

    def replace(topic: str, **fields):
        def edit(streams: list[Stream]) -> list[Stream]:
            out = []
            for s in streams:
                if s.topic == topic:
                    f = dict(s.fields)
                    for k, v in fields.items():
                        f[k] = np.full_like(f[k], v)
                    s = dataclasses.replace(s, fields=f)
                out.append(s)
            return out
        return edit

    return {
        "excitation": _write(d / "exc60.mcap", "excitation", 100, 60.0),
        "lift": _write(d / "lift45.mcap", "lift", 1, 45.0),
        # too short to filter (a short run that can be filtered is used: test_identify_rigs)
        "short": _write(d / "short.mcap", "excitation", 5, 1.2),
        "still": _write(d / "still.mcap", "excitation", 6, 12.0,
                        replace("/exo/joint", angle_rad=0.9, velocity_rad_s=0.0)),
        "nopressure": _write(d / "nop.mcap", "excitation", 7, 12.0,
                             replace("/exo/muscles", p1_bar=0.0, p2_bar=0.0)),
        "nocommand": _write(d / "nocmd.mcap", "excitation", 8, 12.0,
                            lambda ss: [s for s in ss if s.topic != "/exo/command"]),
    }


@pytest.fixture(scope="module")
def exc_result(logs):
    return identify_logs([read_log(logs["excitation"])], method="both")


@pytest.fixture(scope="module")
def lift_result(logs):
    return identify_logs([read_log(logs["lift"])], method="both")


def _rel(value: float, truth: float) -> float:
    return abs(value / truth - 1.0)


# -- accuracy ------------------------------------------------------------------------
@pytest.mark.parametrize("name,tol", [("inertia_kgm2", 0.02), ("muscle1_gain_N_per_bar", 0.02),
                                      ("muscle2_gain_N_per_bar", 0.02),
                                      ("viscous_friction_Nms", 0.10)])
def test_excitation_accuracy(exc_result, name, tol):
    p = exc_result.parameters[name]
    assert p.identifiable and not p.fixed
    assert _rel(p.value, EXC_TRUTH[name]) < tol, (name, p.value, p.std)


def test_paper_model_sessions_keep_the_linear_model(exc_result, lift_result):
    # The simulated hardware's muscles are F = k p: auto compares both force models
    # and keeps the paper's, saying why.
    for r in (exc_result, lift_result):
        assert r.muscle_model == "linear", r.muscle_model_reason
        assert set(r.model_comparison) == {"linear", "mckibben"}
        assert "linear" in r.muscle_model_reason
        assert r.parameters["muscle_beta"].fixed and r.params.values["muscle_model"] == "linear"


def test_excitation_tau_p_and_fit(exc_result):
    p = exc_result.parameters["pressure_time_constant_s"]
    assert _rel(p.value, 0.03) < 0.05
    assert exc_result.fit_percent["didim_angle_validation"] > 80
    assert set(exc_result.estimates) == {"idim", "didim"}


def test_lift_accuracy_and_m2_not_identifiable(lift_result):
    P = lift_result.parameters
    assert _rel(P["inertia_kgm2"].value, 0.66588) < 0.02
    assert _rel(P["muscle1_gain_N_per_bar"].value, 470.0) < 0.02
    m2 = P["muscle2_gain_N_per_bar"]
    assert m2.identifiable is False and m2.std is None
    assert "M2 never active" in m2.reason and "theta0" in m2.reason
    d = lift_result.to_dict()
    assert d["parameters"]["muscle2_gain_N_per_bar"]["identifiable"] is False
    assert set(d) >= {"parameters", "fit_percent", "method", "condition_number",
                      "correlations", "warnings"}
    assert set(d["parameters"]["inertia_kgm2"]) >= {"value", "std", "identifiable", "fixed"}


def test_idim_alone_is_unbiased_on_a_slow_lift(lift_result):
    # The inertia from IDIM on its own: with a fixed 10 Hz filter the encoder's noise
    # in the acceleration shrank it by about 4 % on slow lifts, and the methods
    # disagreed; the cut-off that follows the motion removes it.
    idim = lift_result.estimates["idim"]
    assert _rel(idim.values["inertia_kgm2"], 0.66588) < 0.01
    assert not any("disagree on inertia_kgm2" in w for w in lift_result.warnings)


@pytest.mark.parametrize("period_s, expected_Hz", [(11.0, 3.0), (0.4, 10.0)])
def test_idim_cutoff_follows_the_motion(period_s, expected_Hz):
    from exolog.analysis.identify import idim_cutoff_Hz
    ts = 0.01
    t = np.arange(6000) * ts
    theta = 0.8 + 0.4 * np.sin(2 * np.pi * t / period_s)
    cutoff = idim_cutoff_Hz(theta, [(0, len(t))], ts)
    assert cutoff == pytest.approx(expected_Hz, abs=0.5)
    # In between, five times the 90 % bandwidth: a 1 Hz sine gives 5 Hz.
    assert idim_cutoff_Hz(np.sin(2 * np.pi * t), [(0, len(t))], ts) == pytest.approx(5.0, abs=0.3)


def test_wrong_fixed_gravity_shows(logs, lift_result):
    # 3 kg instead of the 5 kg carried.
    wrong = (3.0 * 0.35 + 0.2 * 0.18) * 9.80665
    r = identify_logs([read_log(logs["lift"])], fixed={"gravity_moment_Nm": wrong},
                      method="both")
    assert r.parameters["gravity_moment_Nm"].fixed
    # The free torque offset takes up part of the error (a constant against sin(theta)
    # over 20-70°), so the fit drops less than it did without it, but it drops.
    assert r.fit_percent["didim_angle_validation"] < lift_result.fit_percent[
        "didim_angle_validation"] - 0.1
    assert any("gravity_moment_Nm" in w and "contradict" in w for w in r.warnings), r.warnings
    assert not any("contradict" in w for w in lift_result.warnings)


@pytest.mark.slow
def test_coverage_of_reported_std(tmp_path):
    """24 seeds: the truth within 3 reported std as 3 std promises, and std not too wide.

    A normal error lies within 3 std 99.7 % of the time: over all (parameter, seed)
    pairs at least 99 % must. A std inflated to be safe would pass that, so each
    parameter's errors in units of its std must also have an RMS of at least 0.5
    (a std at most twice the actual error's) and at most 1.6.
    """
    z = {n: [] for n in EXC_TRUTH}
    for seed in range(24):
        path = _write(tmp_path / f"c{seed}.mcap", "excitation", 1000 + seed, 15.0)
        r = identify_logs([read_log(path)], method="both")
        for n, truth in EXC_TRUTH.items():
            p = r.parameters[n]
            if p.std is not None:
                z[n].append((p.value - truth) / p.std)
    _assert_honest_std(z, min_count=20)


def _assert_honest_std(z: dict[str, list[float]], min_count: int) -> None:
    """The coverage and the width of reported stds, from errors in units of std."""
    pooled = np.concatenate([np.asarray(v, dtype=float) for v in z.values()])
    assert np.mean(np.abs(pooled) <= 3.0) >= 0.99, sorted(np.round(np.abs(pooled), 2))[-5:]
    for n, v in z.items():
        v = np.asarray(v, dtype=float)
        assert len(v) >= min_count, (n, len(v))
        rms = float(np.sqrt(np.mean(v**2)))
        assert 0.5 <= rms <= 1.6, (n, rms)


def test_textbook_std_would_understate(exc_result):
    # The reason for the jackknife: sigma^2 (X'X)^-1 is much smaller.
    idim = exc_result.estimates["idim"]
    ratio = idim.stds["inertia_kgm2"] / idim.naive_stds["inertia_kgm2"]
    assert ratio > 1.5


# -- parameters file ---------------------------------------------------------------------
def test_output_round_trip(logs, exc_result, runner, tmp_path):
    out = tmp_path / "p.toml"
    res = runner.invoke(main, ["identify", str(logs["excitation"]), "-o", str(out), "--json"])
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert set(doc["parameters"]) == set(PARAM_NAMES)
    log = read_log(logs["excitation"])
    p = load_device_params(out).apply(session_params(log.info))
    v = doc["parameters"]
    assert math.isclose(p.J_kgm2, v["inertia_kgm2"]["value"], rel_tol=1e-9)
    assert math.isclose(p.muscle1_gain_N_per_bar, v["muscle1_gain_N_per_bar"]["value"])
    assert math.isclose(p.pressure_time_constant_s, v["pressure_time_constant_s"]["value"])
    text = out.read_text()
    assert "[uncertainty]" in text and "[identification]" in text
    res = runner.invoke(main, ["resim", str(logs["excitation"]), "--params", str(out), "--json"])
    assert res.exit_code == 0, res.stderr
    assert math.isclose(json.loads(res.stdout)["inertia_kgm2"], p.J_kgm2, rel_tol=1e-9)
    assert not list(tmp_path.glob(".p.toml.*"))  # no temporary file left


def test_write_params_is_atomic(exc_result, tmp_path):
    path = tmp_path / "q.toml"
    path.write_text("old")
    write_params(exc_result, path)
    assert path.read_text().startswith("# written by exolog identify")


# -- bad input ------------------------------------------------------------------------
def _one_line_error(res, code: int, *needles: str) -> None:
    assert res.exit_code == code, (res.exit_code, res.stdout, res.stderr)
    err = [ln for ln in res.stderr.splitlines() if not ln.startswith("warning:")]
    assert len(err) == 1, res.stderr
    # CliRunner catches exceptions: only sys.exit may have ended the command.
    assert isinstance(res.exception, (SystemExit, type(None))), res.exception
    for n in needles:
        assert n in err[0], err[0]


@pytest.mark.parametrize("key,needles", [
    ("short", ("short.mcap", "at least")),
    ("still", ("still.mcap", "no motion")),
])
def test_bad_logs(logs, runner, key, needles):
    _one_line_error(runner.invoke(main, ["identify", str(logs[key])]), 4, *needles)


def test_zero_pressures_are_muscles_not_in_the_session(logs):
    # All-zero pressures (vented muscles, or dummies mapped to zero): the muscles are
    # "not in this session", identification runs on the motor alone and says so; as
    # the muscles were commanded here, it also names the pressure sensor to check.
    r = identify_logs([read_log(logs["nopressure"])], method="idim")
    for n in ("muscle1_gain_N_per_bar", "muscle2_gain_N_per_bar", "muscle_beta"):
        p = r.parameters[n]
        assert not p.identifiable and p.std is None and "not in this session" in p.reason, n
    assert r.parameters["inertia_kgm2"].identifiable
    assert any("pressure sensor" in w for w in r.warnings), r.warnings
    # and --fixed muscle1_gain_N_per_bar=0 is accepted
    r0 = identify_logs([read_log(logs["nopressure"])], method="idim",
                       fixed={"muscle1_gain_N_per_bar": 0.0})
    assert r0.parameters["muscle1_gain_N_per_bar"].fixed


def test_no_command_for_didim(logs, runner):
    res = runner.invoke(main, ["identify", str(logs["nocommand"]), "--method", "didim"])
    _one_line_error(res, 4, "nocmd.mcap", "/exo/command", "DIDIM")


@pytest.mark.parametrize("args,needle", [
    (["--free", "inertia_kgm2,mass_kg"], "unknown parameter 'mass_kg'"),
    (["--free", "inertia_kgm2", "--fixed", "inertia_kgm2=0.1"], "both fixed and free"),
    (["--fixed", "bogus=1"], "unknown parameter 'bogus'"),
    (["--validate", "1.5"], "--validate"),
])
def test_bad_options(logs, runner, args, needle):
    res = runner.invoke(main, ["identify", str(logs["lift"]), *args])
    _one_line_error(res, 2, needle)
