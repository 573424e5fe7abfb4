"""`exolog identify` on real rigs' kinds of session: a short run, a default geometry the
data contradict, honest messages.

Truth comes from simulated sessions with known parameters (``exolog.dynamics.scenarios``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from exolog.analysis.identify import identify_logs
from exolog.analysis.identify.core import ModelFit, choose_model
from exolog.analysis.identify.results import MethodResult
from exolog.cli import main
from exolog.dynamics.scenarios import AXIS_TRUTH, write_scenario
from exolog.errors import LogContentError
from exolog.io import read_log
from exolog.io.mapping import session_info

TS_300HZ = 1.0 / 300.0


def _rel(value: float, truth: float) -> float:
    return abs(value / truth - 1.0)


@pytest.fixture(scope="module")
def short_axis(tmp_path_factory: pytest.TempPathFactory):
    """4 s of the motor-only axis at 300 Hz, and its identification."""
    path = tmp_path_factory.mktemp("short") / "short.mcap"
    sim = write_scenario(path, "axis", seed=0, duration_s=4.0,
                         truth=AXIS_TRUTH.replace(sample_time_s=TS_300HZ))
    return path, sim, identify_logs([read_log(path)], fixed={"gravity_moment_Nm": 0.0})


@pytest.fixture(scope="module")
def pendulum(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 6 s motor-only pendulum at 300 Hz whose gravity moment (3.7 N·m) is ten times
    what the session's (default) geometry gives (0.353 N·m)."""
    path = tmp_path_factory.mktemp("pend") / "pend.mcap"
    truth = AXIS_TRUTH.replace(sample_time_s=TS_300HZ, load_kg=0.0, gravity_moment_Nm=3.7,
                               forearm_inertia_kgm2=0.05, torque_offset_Nm=0.0)
    write_scenario(path, "axis", seed=1, duration_s=6.0, truth=truth)
    return path


# -- a short run is used: the std decide ---------------------------------------------
def test_short_motor_run_is_identified(short_axis):
    _, sim, r = short_axis
    P = r.parameters
    J = P["inertia_kgm2"]
    assert _rel(J.value, sim.truth["inertia_kgm2"]) < 0.02
    assert abs(J.value - sim.truth["inertia_kgm2"]) < 3 * J.std
    assert _rel(P["viscous_friction_Nms"].value, AXIS_TRUTH.viscous_friction_Nms) < 0.05
    assert _rel(P["coulomb_friction_Nm"].value, AXIS_TRUTH.coulomb_friction_Nm) < 0.05
    assert r.logs[0].duration_s < 4.1


def test_short_run_names_what_it_is_too_short_for(short_axis):
    _, _, r = short_axis
    short = [w for w in r.warnings if "s of usable samples" in w]
    assert len(short) == 1, r.warnings
    loose = [n for n, p in r.parameters.items()
             if p.std is not None and p.std > 0.1 * abs(p.value)]
    assert loose and all(n in short[0] for n in loose), (loose, short)
    assert "inertia_kgm2" not in short[0]  # pinned down (0.3 %): not named


def test_too_short_to_filter_is_one_line_exit_4(tmp_path, runner):
    path = tmp_path / "tiny.mcap"
    write_scenario(path, "axis", seed=0, duration_s=1.0,
                   truth=AXIS_TRUTH.replace(sample_time_s=TS_300HZ))
    res = runner.invoke(main, ["identify", str(path), "--fixed", "gravity_moment_Nm=0"])
    assert res.exit_code == 4, (res.stderr, res.exception)
    assert "tiny.mcap" in res.stderr and "no run of usable samples" in res.stderr


# -- no exit 1 from data ---------------------------------------------------------------
def test_contradicted_default_gravity_is_freed_not_a_crash(pendulum):
    for method in ("idim", "both"):
        r = identify_logs([read_log(pendulum)], method=method)
        g = r.parameters["gravity_moment_Nm"]
        assert not g.fixed and g.std is not None
        # freed, the estimate is near the truth and far from the default 0.353
        assert g.value > 2.0, g
        assert r.parameters["inertia_kgm2"].value > 0
        said = [w for w in r.warnings if "which no joint has" in w]
        assert len(said) == 1 and "gravity_moment_Nm = 0.35304" in said[0], r.warnings
        # the message quotes the estimate, negative, not a clipped value
        assert "inertia_kgm2 comes out -" in said[0]


def test_contradicted_fixed_gravity_is_an_error_quoting_the_estimate(pendulum, runner):
    res = runner.invoke(main, ["identify", str(pendulum), "--method", "idim",
                               "--fixed", "gravity_moment_Nm=0.353"])
    assert res.exit_code == 4, (res.stderr, res.exception)
    assert isinstance(res.exception, (SystemExit, type(None))), res.exception
    err = [ln for ln in res.stderr.splitlines() if not ln.startswith("warning:")]
    assert len(err) == 1 and "pend.mcap" in err[0]
    assert "inertia_kgm2 comes out -" in err[0] and "given with --fixed" in err[0]
    assert "freed, it comes out" in err[0]


def test_didim_start_that_diverges_is_caught(pendulum):
    from exolog.analysis.identify.core import _session_bases, prior
    from exolog.analysis.identify.data import prepare_log
    from exolog.analysis.identify.didim import StartNotFinite, fit_didim

    s = read_log(pendulum)
    base = _session_bases([s], None, None, {}, [])[0]
    L = prepare_log(s, base, None, 0.3, True)
    values = prior(base)
    free = ["inertia_kgm2", "viscous_friction_Nms", "torque_offset_Nm"]
    # what the clipped negative IDIM inertia gave DIDIM before: J at its bound
    start = dict(values, inertia_kgm2=1.01e-5, viscous_friction_Nms=0.38, torque_offset_Nm=2.84)
    with pytest.raises(StartNotFinite):
        fit_didim([L], free, values, start)
    assert issubclass(StartNotFinite, LogContentError)


# -- honest messages --------------------------------------------------------------------
def test_facts_warning_names_only_the_defaulted_facts():
    _, w = session_info({"load_kg": 0.0, "theta0_rad": 0.0, "sample_time_s": 0.01})
    assert len(w) == 1 and "geometry" in w[0] and "the paper's geometry" in w[0]
    assert "5 kg" not in w[0] and "20°" not in w[0]
    _, w = session_info({"sample_time_s": 0.01})
    assert "load 5 kg" in w[0] and "theta0 20°" in w[0]


def _fit(model: str, bic: float, val_fit: float) -> ModelFit:
    r = MethodResult("idim", {}, {}, np.zeros((0, 0)), information_criterion=bic)
    return ModelFit(model, r, val_fit, None)


@pytest.mark.parametrize("d_ic,d_fit,needle,absent", [
    (192.7, -0.5, "lower by 192.7 (> 10) but its held-out torque fit is 0.50 points worse",
     "only"),
    (4.0, 1.0, "lower by only 4.0 (needs to be lower by > 10)", "worse"),
    (-3.0, 1.0, "higher by 3.0", "only"),
])
def test_model_choice_note_says_why(d_ic, d_fit, needle, absent):
    model, why = choose_model({"linear": _fit("linear", 100.0, 90.0),
                               "mckibben": _fit("mckibben", 100.0 - d_ic, 90.0 + d_fit)},
                              "auto")
    assert model == "linear"
    assert needle in why and absent not in why, why
    assert math.isfinite(d_ic)


# -- muscles only: no command topic, no motor -----------------------------------------
@pytest.fixture(scope="module")
def muscles_only(tmp_path_factory: pytest.TempPathFactory):
    """25 s of lifts with the motor unpowered, logged without /exo/command."""
    from exolog.dynamics.scenarios import SCENARIOS, START_NS, simulate_scenario
    from exolog.io.writer import write_log

    path = tmp_path_factory.mktemp("muscles") / "muscles.mcap"
    truth = SCENARIOS["lift"].truth.replace(motor_gain=0.0)
    sim = simulate_scenario("lift", seed=2, duration_s=25.0, truth=truth)
    assert np.abs(sim.trajectory.u[:, 2] * truth.motor_gain).max() == 0.0
    write_log(path, sim.info, [s for s in sim.streams if s.topic != "/exo/command"],
              start_ns=START_NS)
    return path, sim, truth


def test_muscles_only_session_without_commands_is_identified(muscles_only):
    path, sim, truth = muscles_only
    r = identify_logs([read_log(path)])
    P = r.parameters
    assert _rel(P["muscle1_gain_N_per_bar"].value, truth.muscle1_gain_N_per_bar) < 0.02
    assert _rel(P["inertia_kgm2"].value, sim.truth["inertia_kgm2"]) < 0.05
    assert P["viscous_friction_Nms"].std is not None
    assert not P["motor_gain"].identifiable and "no motor" in P["motor_gain"].reason
    # the motor does not set the scale here, so no check pretends the gravity moment is
    # contradicted by freeing it against the absent motor's gain
    assert not any("contradict" in w for w in r.warnings), r.warnings
    assert r.actuators[0]["motor"] is False


def test_muscles_only_session_resimulates_from_the_pressures(muscles_only, tmp_path):
    from exolog.analysis.resim import resimulate

    path, _, _ = muscles_only
    log = read_log(path)
    assert "identification" not in log.ruled_out
    r = identify_logs([log])
    res = resimulate(log, r.params)
    ol = res.to_dict()["open_loop"]
    assert ol["source"] == "pressures" and ol["angle_fit_percent"] > 90.0


# -- a weakly excited session: unloaded, theta0 45°, both muscles at low pressure -------
def _weak(seed: int, dead_ticks: int, duration_s: float, path: Path):
    import exolog.dynamics.scenarios as scenarios

    truth = scenarios.SCENARIOS["weak"].truth.replace(valve_dead_time_s=0.01 * dead_ticks)
    sim = write_scenario(path, "weak", seed=seed, duration_s=duration_s, truth=truth)
    return sim, truth


def _valve_series(log, truth):
    out = []
    for i in (1, 2):
        pc = np.clip(np.nan_to_num(log.signals[f"u{i}_N"]) / truth.muscle_nominal_gain_N_per_bar,
                     0.0, truth.supply_pressure_bar)
        out.append((np.asarray(log.signals[f"p{i}_bar"]), pc))
    return out


@pytest.mark.parametrize("dead_ticks", [0, 1])
def test_weak_session_dead_time_found_as_it_is(tmp_path, dead_ticks):
    from exolog.analysis.identify import estimate_valve

    sim, truth = _weak(1, dead_ticks, 30.0, tmp_path / "weak.mcap")
    assert sim.trajectory.p_meas_bar.max() < 0.12  # weak indeed: 0.01 bar of noise
    v = estimate_valve(_valve_series(read_log(tmp_path / "weak.mcap"), truth), 0.01)
    assert v.dead_time_ticks == dead_ticks
    assert _rel(v.time_constant_s, truth.pressure_time_constant_s) < 0.03


def test_dead_time_rule_prefers_zero_at_the_noise_level():
    from exolog.analysis.identify.valve import choose_dead_ticks

    n, s2 = 10_000, 1e-4
    margin = math.log(n) * s2
    assert choose_dead_ticks([1.0, 1.0 - 0.5 * margin, 1.1], s2, n) == 0  # weak: zero
    assert choose_dead_ticks([1.0, 1.0 - 2.0 * margin, 1.1], s2, n) == 1  # clear: one
    # among several within the margin of the least, the smallest
    assert choose_dead_ticks([1.0, 0.5, 0.5 + 0.5 * margin, 0.5 - 0.5 * margin], s2, n) == 1


@pytest.mark.slow
def test_weak_session_accuracy(tmp_path):
    """60 s of the weak session: what last round had, with the truth inside 3 std."""
    from exolog.analysis.energy import session_energy

    sim, truth = _weak(1, 0, 60.0, tmp_path / "weak.mcap")
    log = read_log(tmp_path / "weak.mcap")
    r = identify_logs([log])
    P = r.parameters
    for n, v in (("muscle1_gain_N_per_bar", truth.muscle1_gain_N_per_bar),
                 ("muscle2_gain_N_per_bar", truth.muscle2_gain_N_per_bar)):
        assert _rel(P[n].value, v) < 0.005, (n, P[n])
    J = P["inertia_kgm2"]
    assert _rel(J.value, sim.truth["inertia_kgm2"]) < 0.005
    assert abs(J.value - sim.truth["inertia_kgm2"]) < 3 * J.std
    assert P["valve_dead_time_s"].value == 0.0
    assert not any("contradict the fixed motor_gain" in w for w in r.warnings), r.warnings
    e = session_energy(log).to_dict()
    for i in (1, 2):
        assert _rel(e["actuators"][f"muscle{i}"]["air_NL"],
                    sim.truth[f"air_NL_muscle{i}"]) < 0.03


# -- the bundled samples read clean ----------------------------------------------------
REPO = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("name", ["lift_5kg", pytest.param("joystick_2kg",
                                                          marks=pytest.mark.slow)])
def test_bundled_sample_is_not_called_a_model_miss(name):
    """The simulator's own sessions: the model matches the plant, and the whiteness
    verdict (on end errors with the start state projected out) says so."""
    r = identify_logs([read_log(REPO / "sample_logs" / f"{name}.mcap")])
    assert r.whiteness["didim"].white, r.whiteness["didim"]
    assert not any("not white" in w or "contradict" in w for w in r.warnings), r.warnings


def test_an_instant_valve_is_said_to_have_no_measurable_lag():
    r = identify_logs([read_log(REPO / "sample_logs" / "fig3.mcap")])
    tau = [w for w in r.warnings if w.startswith("pressure_time_constant_s")]
    assert len(tau) == 1 and "no lag is measurable" in tau[0], r.warnings


def test_a_defaulted_geometry_frees_the_gravity_moment(tmp_path):
    """A pendulum logged without session facts (as a CSV without geometry reads): its
    gravity moment is fitted, with the motor gain setting the scale."""
    from exolog.dynamics.scenarios import simulate_scenario
    from exolog.io.align import session_from_topics

    truth = AXIS_TRUTH.replace(sample_time_s=TS_300HZ, load_kg=0.0, gravity_moment_Nm=3.7,
                               forearm_inertia_kgm2=0.05, torque_offset_Nm=0.0)
    sim = simulate_scenario("axis", seed=1, duration_s=6.0, truth=truth)
    topics = {s.topic: (s.log_time_ns, s.fields) for s in sim.streams
              if s.topic in ("/exo/joint", "/exo/command")}
    log = session_from_topics(tmp_path / "pend.csv", None, topics)
    r = identify_logs([log], method="idim")
    g = r.parameters["gravity_moment_Nm"]
    assert not g.fixed and abs(g.value - 3.7) < 3 * g.std + 0.05 * 3.7, g
    assert any("gravity_moment_Nm is fitted, not held" in w for w in r.warnings)
    assert not any("which no joint has" in w for w in r.warnings)
    # held when the user says so
    r2 = identify_logs([log], method="idim", fixed={"gravity_moment_Nm": 3.7})
    assert r2.parameters["gravity_moment_Nm"].fixed
