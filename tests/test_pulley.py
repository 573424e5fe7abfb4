"""A pulley joint (``joint_geometry = "pulley"``) against the paper's lever.

On a pulley the muscles pull over radii ``R1, R2`` at every angle: torque
``R1 F1 - R2 F2``, no gate at theta0, and a McKibben muscle's contraction grows by
``R / l0`` per radian. The truths here are closed forms of that geometry, the
simulator's known parameters, and the lever's own formulas (which must not move).
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from exolog.dynamics.device import DeviceSettings, contraction, load_device
from exolog.analysis.identify import identify_logs
from exolog.analysis.identify.sensitivity import PV_INDEX
from exolog.analysis.resolve import resolve_model
from exolog.cli import main
from exolog.dynamics import controllers, plant
from exolog.dynamics import params as P
from exolog.dynamics.params import ModelParams, session_params
from exolog.dynamics.physics import load_device_params
from exolog.dynamics.scenarios import PULLEY_TRUTH, simulate_scenario
from exolog.io import read_log
from exolog.io.logformat import JointRecord, SessionInfo
from exolog.io.writer import write_log

PULLEY = ModelParams(joint_geometry="pulley", muscle1_pulley_radius_m=0.03,
                     muscle2_pulley_radius_m=0.035, theta0_rad=math.radians(50.0))
ANGLES = np.radians([-10.0, 20.0, 49.9, 50.0, 50.1, 90.0, 120.0])


def _pulley_device(tmp_path, text='joint_geometry = "pulley"\n'
                   "muscle1_pulley_radius_m = 0.03\nmuscle2_pulley_radius_m = 0.035\n"):
    f = tmp_path / "pulley.toml"
    f.write_text(text)
    return f


# -- the one function of the angle and the geometry ---------------------------------------
def test_a_pulley_acts_through_its_radii_at_every_angle():
    F1, F2 = np.full(len(ANGLES), 800.0), np.full(len(ANGLES), 300.0)
    tau = plant.joint_torque_Nm(ANGLES, F1, F2, 0.0, PULLEY)
    assert np.allclose(tau, 0.03 * 800.0 - 0.035 * 300.0, rtol=0, atol=1e-12)
    # both muscles on both sides of theta0: no gate
    a1, a2, s, g1, g2 = plant.muscle_geometry(PULLEY.as_vector(), float(ANGLES[0]))
    assert (a1, a2, s, g1, g2) == (0.03, 0.035, 1.0, 1.0, 1.0)


def test_the_lever_is_the_papers_bit_for_bit():
    p = ModelParams()
    assert p.as_vector()[P.JOINT] == 0.0 and p.muscle_arms_m == (p.muscle1_arm_m,
                                                                 p.muscle2_arm_m)
    F1, F2 = np.full(len(ANGLES), 800.0), np.full(len(ANGLES), 300.0)
    g1 = (ANGLES >= p.theta0_rad) * 1.0
    g2 = (ANGLES <= p.theta0_rad) * 1.0
    paper = (F1 * g1 * p.muscle1_arm_m - F2 * g2 * p.muscle2_arm_m) * np.sin(ANGLES)
    assert plant.joint_torque_Nm(ANGLES, F1, F2, 0.0, p).tobytes() == paper.tobytes()
    # a lever's pulley radii are unused
    q = p.replace(muscle1_pulley_radius_m=0.01)
    assert plant.joint_torque_Nm(ANGLES, F1, F2, 0.0, q).tobytes() == paper.tobytes()


def test_the_controllers_predict_with_the_pulley():
    pv = PULLEY.as_vector()
    ts, J = PULLEY.sample_time_s, PULLEY.J_kgm2
    for th in ANGLES:
        f1 = plant.f1(np.array([th, 0.3]), PULLEY)
        w = PULLEY.muscle1_gain_N_per_bar / PULLEY.muscle_nominal_gain_N_per_bar
        assert f1[1, 0] == pytest.approx(ts * 0.03 * w / J, rel=1e-12)
        assert f1[1, 1] == pytest.approx(-ts * 0.035 * w / J, rel=1e-12)
    # PD + G, split: below theta0 a flexing torque still goes to muscle 1
    cp = controllers.controller_params("pdg", None)
    cv = controllers.controller_vector("pdg", cp, PULLEY)
    u = np.empty(3)
    th = math.radians(30.0)
    controllers.controller_step.python(3, cv, pv, th, 0.0, th + 0.2, 0.0, th + 0.2, 0.0, 0, u)
    tau = cp.kp_Nm_per_rad * 0.2 - plant.gravity_torque(pv, th)
    assert u[1] == 0.0 and u[0] == pytest.approx((1 - cp.motor_share) * tau / 0.03)


def test_a_pulley_plant_runs_the_same_in_both_tiers():
    from test_tiers import closed_both, compiled, open_both, segments_both, segments_case
    from exolog.dynamics import simulate

    compiled(simulate._closed_loop_kernel)  # skips without the C kernels
    p = PULLEY.replace(pressure_time_constant_s=0.03, muscle_model="mckibben",
                       muscle_beta=0.3, muscle_contraction_per_rad=0.1,
                       muscle_precontraction=0.02, coulomb_friction_Nm=0.2)
    n = 240
    rng = np.random.default_rng(1)
    u_add = rng.normal(0, 200, (n, 3)) * (rng.random((n, 3)) < 0.3)
    for controller, settings in (("suboptimal", None), ("pdg", None)):
        closed_both(p, controllers.nominal_model(p), controller, settings, n, 3,
                    simulate.SensorModel(), 7, u_add)
    inputs = np.column_stack([rng.uniform(0, 4, n), rng.uniform(0, 4, n), rng.normal(0, 3, n)])
    x_start = np.column_stack([rng.uniform(0.2, 1.6, n), rng.normal(0, 1, n),
                               rng.uniform(0, 4, n), rng.uniform(0, 4, n)])
    open_both(p, inputs, 1, x_start, 7, 2, np.full(n, np.nan))
    every = sorted(set(PV_INDEX.values()))
    for model in ("linear", "mckibben"):
        case = segments_case(every, model, 1)
        pv = case["pv"].copy()
        pv[P.JOINT] = 1.0
        segments_both({**case, "pv": pv, "gate_start": np.ones_like(case["gate_start"]),
                       "cross_frac": np.full_like(case["cross_frac"], -1.0)})


def test_didim_jacobian_of_a_pulley_matches_central_differences(tmp_path):
    from exolog.analysis.identify.data import prepare_log
    from exolog.analysis.session import session_model
    from test_didim_jacobian import assert_jacobian_is_central_differences

    path = tmp_path / "p.mcap"
    sim = simulate_scenario("pulley", seed=5, duration_s=6.0)
    write_log(path, sim.info, sim.streams, start_ns=sim.start_ns)
    session = read_log(path)
    base = session_model(session).model.replace(
        muscle_model="mckibben", muscle_beta=0.3, muscle_contraction_per_rad=0.12,
        muscle_precontraction=0.02, pressure_time_constant_s=0.03)
    assert base.joint_geometry == "pulley"
    L = prepare_log(session, base, None, 0.3, True)
    assert (L.cross_frac < 0).all() and (L.gate_start == 1.0).all()  # nothing switches
    assert_jacobian_is_central_differences(L, base, list(PV_INDEX), "mckibben")


# -- the McKibben contraction ------------------------------------------------------------
def test_contraction_follows_the_geometry():
    th = np.linspace(0.1, 1.6, 50)
    l0 = 0.3
    # pulley: the rope winds R dtheta; M1 shortens as theta grows, M2 lengthens
    e1 = contraction(th, "pulley", 0.03, 1, l0)
    e2 = contraction(th, "pulley", 0.035, 2, l0)
    assert np.allclose(np.gradient(e1, th), 0.03 / l0)
    assert np.allclose(np.gradient(e2, th), -0.035 / l0)
    assert e1[0] == pytest.approx(0.03 * 0.1 / l0) and contraction(
        math.pi / 2, "pulley", 0.035, 2, l0) == pytest.approx(0.0)
    # lever: the slope is the moment arm L sin(theta) over l0 (as before)
    d = DeviceSettings(muscle_rest_length_m=l0)
    lever = d.muscle_contraction(th, 0.05, 1)
    assert np.allclose(np.gradient(lever, th)[1:-1], 0.05 * np.sin(th[1:-1]) / l0, rtol=1e-3)
    assert np.array_equal(d.muscle_contraction(th, 0.035, 2, "pulley"), e2)


def test_c_from_the_geometry_is_the_pulley_radius_over_the_rest_length(tmp_path):
    f = _pulley_device(tmp_path, 'joint_geometry = "pulley"\npulley_radius_m = 0.03\n'
                       'muscle_contraction_per_rad = "geometry"\nmuscle_rest_length_m = 0.3\n')
    r = resolve_model(ModelParams(), device=load_device(f))
    assert r.model.joint_geometry == "pulley"
    assert r.model.muscle_arms_m == (0.03, 0.03)
    assert r.model.muscle_contraction_per_rad == pytest.approx(0.1)


# -- the device file, the log and which wins ----------------------------------------------
def test_the_device_file_takes_one_radius_or_one_per_muscle(tmp_path):
    one = load_device(_pulley_device(tmp_path, 'joint_geometry = "pulley"\n'
                                               "pulley_radius_m = 0.04\n"))
    assert one.pulley_radii_m == (0.04, 0.04)
    mixed = load_device(_pulley_device(tmp_path, 'joint_geometry = "pulley"\npulley_radius_m '
                                                 '= 0.04\nmuscle2_pulley_radius_m = 0.05\n'))
    assert mixed.pulley_radii_m == (0.04, 0.05)
    each = load_device(_pulley_device(tmp_path))
    assert each.joint_changes() == {"joint_geometry": "pulley",
                                    "muscle1_pulley_radius_m": 0.03,
                                    "muscle2_pulley_radius_m": 0.035}
    assert DeviceSettings().joint_changes() == {}  # not stated: the session's


@pytest.mark.parametrize("text, needle", [
    ('joint_geometry = "pulley"\n', "needs the pulleys' radii"),
    ('joint_geometry = "pulley"\nmuscle1_pulley_radius_m = 0.03\n'
     'muscle2_pulley_radius_m = "same"\n', "needs pulley_radius_m"),
    ('joint_geometry = "chain"\n', "joint_geometry"),
    ('joint_geometry = "pulley"\npulley_radius_m = 3.0\n', "physical range"),
    ('joint_geometry = "pulley"\npulley_radius_m = "30 mm"\n', "pulley_radius_m"),
])
def test_a_bad_pulley_in_the_device_file_is_exit_6(runner, sim_logs, tmp_path, text, needle):
    from test_cli import one_line_error

    f = _pulley_device(tmp_path, text)
    one_line_error(runner.invoke(main, ["resim", str(sim_logs["lift"]), "--device", str(f)]),
                   6, needle, str(f))


def test_a_parameters_file_may_state_the_geometry_and_the_device_file_wins(
        runner, sim_logs, tmp_path):
    from test_cli import one_line_error

    f = tmp_path / "p.toml"
    f.write_text('[model]\njoint_geometry = "pulley"\nmuscle1_pulley_radius_m = 0.03\n')
    p = resolve_model(ModelParams(), load_device_params(f)).model
    assert p.joint_geometry == "pulley" and p.muscle_arms_m == (0.03, 0.0532)
    lever = load_device(_pulley_device(tmp_path, 'joint_geometry = "lever"\n'))
    assert resolve_model(ModelParams(), load_device_params(f), lever).model.joint_geometry \
        == "lever"
    f.write_text('[model]\njoint_geometry = "chain"\n')
    one_line_error(runner.invoke(main, ["resim", str(sim_logs["lift"]), "--params", str(f)]),
                   6, "joint_geometry")


def test_the_log_records_a_pulley_and_a_lever_as_before():
    lever = SessionInfo().to_message()
    assert set(lever["geometry"]) == {"L1_m", "L2_m", "Lm_m", "l_m", "m_kg"}
    info = SessionInfo(joint=JointRecord("pulley", R1_m=0.03, R2_m=0.035))
    back = SessionInfo.from_message(json.loads(json.dumps(info.to_message())))
    assert back == info
    p = session_params(back)
    assert p.joint_geometry == "pulley" and p.muscle_arms_m == (0.03, 0.035)
    bad = SessionInfo(joint=JointRecord("chain"))
    assert bad.out_of_range()[0] == "geometry.joint_geometry"


def test_a_stated_device_geometry_wins_over_the_log_with_a_warning(tmp_path):
    facts = session_params(SessionInfo(joint=JointRecord("pulley", R1_m=0.03, R2_m=0.035)))
    kept = resolve_model(facts, device=DeviceSettings())  # the device does not say
    assert kept.model.joint_geometry == "pulley" and not kept.warnings
    f = _pulley_device(tmp_path, 'joint_geometry = "lever"\n')
    r = resolve_model(facts, device=load_device(f), where="s.mcap")
    assert r.model.joint_geometry == "lever"
    assert any("pulley (radii 0.03 and 0.035 m)" in w and str(f) in w for w in r.warnings)


# -- the simulator's pulley session, identified ------------------------------------------
@pytest.fixture(scope="module")
def pulley_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("pulley") / "pulley.mcap"
    sim = simulate_scenario("pulley", seed=2, duration_s=20.0)
    write_log(path, sim.info, sim.streams, start_ns=sim.start_ns)
    return path, sim


def test_a_pulley_session_is_identified(pulley_log):
    path, sim = pulley_log
    assert read_log(path).info.joint.joint_geometry == "pulley"
    r = identify_logs([read_log(path)], method="both")
    v = {n: p.value for n, p in r.parameters.items()}
    assert v["muscle1_gain_N_per_bar"] == pytest.approx(
        PULLEY_TRUTH.muscle1_gain_N_per_bar, rel=0.02)
    assert v["muscle2_gain_N_per_bar"] == pytest.approx(
        PULLEY_TRUTH.muscle2_gain_N_per_bar, rel=0.02)
    assert v["inertia_kgm2"] == pytest.approx(sim.truth["inertia_kgm2"], rel=0.01)


def test_the_device_file_gives_the_geometry_a_log_does_not_record(pulley_log, tmp_path):
    path, sim = pulley_log
    bare = tmp_path / "bare.mcap"
    info = dataclasses.replace(sim.info, joint=None)  # no joint record
    write_log(bare, info, sim.streams, start_ns=sim.start_ns)
    dev = load_device(_pulley_device(tmp_path))
    r = identify_logs([read_log(bare)], method="both", device=dev)
    k1 = r.parameters["muscle1_gain_N_per_bar"].value
    assert k1 == pytest.approx(PULLEY_TRUTH.muscle1_gain_N_per_bar, rel=0.02)
    # the same data read as the paper's lever are another joint: the gains do not hold
    lever = identify_logs([read_log(bare)], method="both")
    assert abs(lever.parameters["muscle1_gain_N_per_bar"].value / 470.0 - 1.0) > 0.1


@pytest.mark.parametrize("command", ["resim", "energy", "identify"])
def test_every_command_runs_a_pulley_session(runner, pulley_log, tmp_path, command):
    path, _ = pulley_log
    f = _pulley_device(tmp_path)
    res = runner.invoke(main, [command, str(path), "--device", str(f), "--json"])
    assert res.exit_code == 0, (res.output, res.stderr, res.exception)
    d = json.loads(res.stdout)
    assert "differs" not in res.stderr and "says" not in res.stderr  # log and file agree
    if command != "identify":
        assert d["model"]["joint_geometry"] == "pulley"


def test_resim_of_a_pulley_session_at_its_truth_follows_it(pulley_log, tmp_path):
    from exolog.analysis.resim import resimulate
    from exolog.dynamics.physics import DeviceParams

    path, sim = pulley_log
    truth = DeviceParams.from_model(PULLEY_TRUTH)
    session = read_log(path)
    good = resimulate(session, truth, closed=False).open_loop.score.angle_fit_percent
    lever = load_device(_pulley_device(tmp_path, 'joint_geometry = "lever"\n'))
    wrong = resimulate(session, truth, device=lever,
                       closed=False).open_loop.score.angle_fit_percent
    # at the truth the open loop follows about as well as the lever's excitation run does
    # at its own (56 % there, 68 % here); read as a lever the same run is far off
    assert good > 50.0
    assert wrong < good - 50.0


def test_plan_takes_the_pulley_from_the_device_file(runner, tmp_path):
    task = tmp_path / "t.toml"
    task.write_text('load_kg = 2\nrepetitions = 2\ncycle = ["lift to 70 deg in 1.5 s", '
                    '"hold for 1 s", "lower to 20 deg in 1.5 s", "rest for 1 s"]\n')
    f = _pulley_device(tmp_path)
    res = runner.invoke(main, ["plan", str(task), "--device", str(f), "--json"])
    assert res.exit_code == 0, (res.stderr, res.exception)
    d = json.loads(res.stdout)
    assert d["model"]["joint_geometry"] == "pulley"
    assert d["model"]["muscle2_pulley_radius_m"] == 0.035


def test_the_c_header_codes_the_geometries_as_params_py():
    import re
    from pathlib import Path

    import exolog._native

    text = (Path(exolog._native.__file__).parent / "params.h").read_text()
    codes = dict(re.findall(r"^#define JOINT_(\w+) (\d+)\s*$", text, re.M))
    assert {k.lower(): int(v) for k, v in codes.items()} == {
        g: i for i, g in enumerate(P.JOINT_GEOMETRIES)}


def test_a_log_recording_a_pulley_without_its_radii_is_refused(runner, pulley_log, tmp_path):
    from test_cli import one_line_error

    path, sim = pulley_log
    bad = tmp_path / "bad.mcap"
    info = dataclasses.replace(sim.info, joint=JointRecord("pulley"))
    write_log(bad, info, sim.streams, start_ns=sim.start_ns)
    one_line_error(runner.invoke(main, ["resim", str(bad)]), 5, "R1_m", "--fact")
    # the facts the logger left out, given on the command line
    res = runner.invoke(main, ["resim", str(bad), "--json", "--fact", "geometry.R1_m=0.03",
                               "--fact", "geometry.R2_m=0.035"])
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["model"]["muscle2_pulley_radius_m"] == 0.035


@pytest.mark.slow
def test_mckibben_muscles_over_a_pulley_are_identified_with_c_from_the_radius():
    # c = R / l0 exactly on a pulley; with beta and c held (the device file), the
    # gain and the precontraction come out, the lengthening muscle's negative travel
    # included.
    truth = PULLEY_TRUTH.replace(muscle1_pulley_radius_m=0.03, muscle2_pulley_radius_m=0.03,
                                 muscle_model="mckibben", muscle_beta=0.3,
                                 muscle_contraction_per_rad=0.1, muscle_precontraction=0.02)
    sim = simulate_scenario("pulley", seed=3, duration_s=30.0, truth=truth)
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.mcap"
        write_log(path, sim.info, sim.streams, start_ns=sim.start_ns)
        dev = DeviceSettings(muscle_beta=0.3, muscle_contraction_per_rad="geometry",
                             muscle_rest_length_m=0.3)
        r = identify_logs([read_log(path)], method="both", device=dev)
    v = {n: p.value for n, p in r.parameters.items()}
    assert r.parameters["muscle_contraction_per_rad"].fixed and v[
        "muscle_contraction_per_rad"] == pytest.approx(0.1)
    assert v["muscle1_gain_N_per_bar"] == pytest.approx(470.0, rel=0.02)
    assert v["muscle2_gain_N_per_bar"] == pytest.approx(520.0, rel=0.02)
    assert v["muscle_precontraction"] == pytest.approx(0.02, abs=0.002)
    assert v["inertia_kgm2"] == pytest.approx(sim.truth["inertia_kgm2"], rel=0.01)


def test_radii_in_the_device_file_are_the_devices_and_a_lever_log_is_not_warned(tmp_path):
    facts = session_params(SessionInfo(joint=JointRecord("pulley", R1_m=0.03, R2_m=0.035)))
    radii = load_device(_pulley_device(tmp_path, "pulley_radius_m = 0.04\n"))
    r = resolve_model(facts, device=radii, where="s.mcap")
    assert r.model.joint_geometry == "pulley" and r.model.muscle_arms_m == (0.04, 0.04)
    assert any("radii 0.03 and 0.035" in w and "radii 0.04 and 0.04" in w for w in r.warnings)
    # a log without a record (the paper's lever by default) takes the file's pulley quietly
    q = resolve_model(ModelParams(), device=load_device(_pulley_device(tmp_path)))
    assert q.model.joint_geometry == "pulley" and not q.warnings


def test_a_pulley_record_is_a_valid_v1_session_message():
    # The optional keys are an addition v1's schema allows (its geometry is open), so
    # a pulley's log is read by any v1 reader and the schema's bytes, embedded in every
    # log, stay as they are.
    jsonschema = pytest.importorskip("jsonschema")
    from conftest import REPO

    schema = json.loads((REPO / "schemas" / "exolog.SessionInfo.json").read_text())
    info = SessionInfo(joint=JointRecord("pulley", R1_m=0.03, R2_m=0.035))
    jsonschema.validate(json.loads(json.dumps(info.to_message())), schema)


def test_exolog_simulate_pulley_writes_the_joint_in_the_log(runner, tmp_path):
    out = tmp_path / "p.mcap"
    res = runner.invoke(main, ["simulate", "pulley", "-o", str(out), "--duration", "2",
                               "--json"])
    assert res.exit_code == 0, (res.stderr, res.exception)
    truth = json.loads(res.stdout)["params"]
    assert truth["joint_geometry"] == "pulley"
    info = runner.invoke(main, ["info", str(out), "--json"])
    assert info.exit_code == 0, info.stderr
    geo = json.loads(info.stdout)["session"]["geometry"]
    assert (geo["joint_geometry"], geo["R1_m"], geo["R2_m"]) == (
        "pulley", truth["muscle1_pulley_radius_m"], truth["muscle2_pulley_radius_m"])
