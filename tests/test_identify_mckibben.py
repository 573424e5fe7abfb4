"""`exolog identify` on a McKibben plant: force model chosen, shape identified, valve dead
time exact, gains that do not depend on the range a session covered, honest stds.

The plant: ``F = k p ((1 - eps)^2 - beta)/(1 - beta)``, ``beta = 0.3``, ``eps = 0.02 +
0.12 x`` with ``x`` the travel that shortens the muscle, ``k1 = 430 N/bar``, a valve
dead time of two ticks and a 30 ms lag. ``eps0`` is given (held): with the
gains free the quadratic force fixes only three of ``k, beta, c, eps0``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from exolog.analysis.identify import identify_logs
from exolog.dynamics import scenarios as S
from exolog.dynamics.reference import hold, move, profile
from exolog.io import read_log

pytest.importorskip("exolog.dynamics.plant", reason="needs the one plant with the McKibben "
                    "force and the valve dead time (exolog.dynamics.plant)")

TRUTH = S.HARDWARE_TRUTH.replace(
    muscle_model="mckibben", muscle1_gain_N_per_bar=430.0, muscle2_gain_N_per_bar=470.0,
    muscle_beta=0.3, muscle_contraction_per_rad=0.12, muscle_precontraction=0.02,
    valve_dead_time_s=0.02)
EPS0 = {"muscle_precontraction": 0.02}


def _wide_reference(p, rng, duration_s):
    """Random moves over 20-110°: M1 works over 1.6 rad of travel (theta0 = 15°)."""
    total = duration_s or 30.0
    steps = [hold(0.5)]
    t = 0.5
    while t < total - 0.5:
        d = rng.uniform(0.5, 1.2)
        steps += [move(rng.uniform(20.0, 110.0), d), hold(rng.uniform(0.05, 0.4))]
        t += d + steps[-1].duration_s
    th, om, _ = profile(math.radians(65.0), steps, p.sample_time_s)
    n = int(round(total / p.sample_time_s)) + 1
    return th[:n], om[:n]


def _lift_to(deg: float):
    def ref(p, rng, duration_s):
        cycle = [move(deg, 1.5), hold(5.0), move(20, 1.5), hold(3.0)]
        reps = max(1, int(round(((duration_s or 45.0) - 1.0) / 11.0)))
        th, om, _ = profile(math.radians(20), [hold(1.0)] + cycle * reps, p.sample_time_s)
        return th, om
    return ref


SESSIONS = {
    "wide": dataclasses.replace(S.SCENARIOS["excitation"], name="mck-wide",
                                truth=TRUTH.replace(load_kg=2.0), reference=_wide_reference),
    "lift50": dataclasses.replace(S.SCENARIOS["lift"], name="mck-lift50", truth=TRUTH,
                                  reference=_lift_to(50.0)),
    "lift90": dataclasses.replace(S.SCENARIOS["lift"], name="mck-lift90", truth=TRUTH,
                                  reference=_lift_to(90.0)),
}


def _write(path: Path, key: str, seed: int, duration_s: float):
    sc = SESSIONS[key]
    S.SCENARIOS[sc.name] = sc
    try:
        return S.write_scenario(path, sc.name, seed=seed, duration_s=duration_s)
    finally:
        del S.SCENARIOS[sc.name]


@pytest.fixture(scope="module")
def wide(tmp_path_factory):
    path = tmp_path_factory.mktemp("mck") / "wide.mcap"
    sim = _write(path, "wide", seed=0, duration_s=20.0)
    return sim, identify_logs([read_log(path)], fixed=EPS0), path


def _rel(value: float, truth: float) -> float:
    return abs(value / truth - 1.0)


def test_mckibben_plant_identified(wide):
    sim, r, _ = wide
    P = r.parameters
    assert r.muscle_model == "mckibben", r.muscle_model_reason
    assert "McKibben" in r.muscle_model_reason
    assert _rel(P["muscle1_gain_N_per_bar"].value, 430.0) < 0.02
    assert _rel(P["muscle_beta"].value, 0.3) < 0.10
    assert _rel(P["muscle_contraction_per_rad"].value, 0.12) < 0.10
    assert _rel(P["inertia_kgm2"].value, sim.truth["inertia_kgm2"]) < 0.01
    assert _rel(P["viscous_friction_Nms"].value, 0.05) < 0.10
    assert P["valve_dead_time_s"].value == pytest.approx(0.02, abs=1e-12)
    assert P["muscle_precontraction"].fixed


def test_both_models_reported(wide):
    _, r, _ = wide
    d = r.to_dict()
    cmp = d["model_comparison"]
    assert set(cmp) == {"linear", "mckibben"}
    for m in cmp.values():
        assert set(m) >= {"parameters", "idim_torque_validation_fit_percent", "ljung_box_p",
                          "white", "bic"}
    assert cmp["mckibben"]["bic"] < cmp["linear"]["bic"] - 10
    assert cmp["mckibben"]["idim_torque_validation_fit_percent"] > \
        cmp["linear"]["idim_torque_validation_fit_percent"]
    assert d["muscle_model"] == "mckibben"
    assert r.params.values["muscle_model"] == "mckibben"  # what -o writes


def test_forced_linear_is_obeyed(wide):
    _, _, path = wide
    r = identify_logs([read_log(path)], fixed=EPS0, muscle_model="linear", method="idim")
    assert r.muscle_model == "linear" and set(r.model_comparison) == {"linear"}
    assert r.parameters["muscle_beta"].fixed  # not in the linear model
    # The linear gain is an average over the angles visited: well below k at zero
    # contraction, and the model check says so.
    assert r.parameters["muscle1_gain_N_per_bar"].value < 0.9 * 430.0
    assert any("not white" in w for w in r.warnings)


def test_range_does_not_change_the_gain(tmp_path):
    """Two sessions of one device, lifting to 50° and to 90°: the same k1 within 2 std."""
    out = {}
    for key in ("lift50", "lift90"):
        path = tmp_path / f"{key}.mcap"
        _write(path, key, seed=7, duration_s=23.0)
        out[key] = identify_logs([read_log(path)], fixed=EPS0).parameters[
            "muscle1_gain_N_per_bar"]
    a, b = out["lift50"], out["lift90"]
    assert abs(a.value - b.value) <= 2.0 * math.hypot(a.std, b.std), (a, b)
    assert _rel(b.value, 430.0) < 0.02  # the wider lift pins it down


COVERED = ("inertia_kgm2", "viscous_friction_Nms", "muscle1_gain_N_per_bar", "muscle_beta",
           "muscle_contraction_per_rad", "pressure_time_constant_s")


def _inside(sim, r) -> list[bool]:
    """Per covered parameter: the truth within 3 reported std."""
    truth = {**{n: getattr(TRUTH, n) for n in COVERED if n != "inertia_kgm2"},
             "inertia_kgm2": sim.truth["inertia_kgm2"]}
    out = []
    for n in COVERED:
        p = r.parameters[n]
        assert p.std is not None and np.isfinite(p.std) and p.std > 0, n
        out.append(abs(p.value - truth[n]) <= 3.0 * p.std)
    return out


def _errors_in_std(tmp_path: Path, seeds: range, duration_s: float) -> dict[str, list[float]]:
    """Per covered parameter, each seed's error in units of its reported std."""
    z: dict[str, list[float]] = {n: [] for n in COVERED}
    for seed in seeds:
        path = tmp_path / f"c{seed}.mcap"
        sim = _write(path, "wide", seed=100 + seed, duration_s=duration_s)
        r = identify_logs([read_log(path)], fixed=EPS0)
        truth = {**{n: getattr(TRUTH, n) for n in COVERED if n != "inertia_kgm2"},
                 "inertia_kgm2": sim.truth["inertia_kgm2"]}
        for n in COVERED:
            p = r.parameters[n]
            z[n].append((p.value - truth[n]) / p.std)
    return z


def test_coverage_small(wide):
    """The default run's share of the coverage check: one session, every parameter."""
    sim, r, _ = wide
    assert all(_inside(sim, r))


@pytest.mark.slow
def test_coverage_20_seeds(tmp_path):
    """The truth within 3 reported std for >= 99 % of the (parameter, seed) pairs, as 3 std
    promise, and no std grossly wider than the errors (each parameter's RMS error in
    units of its std between 0.5 and 1.6)."""
    z = _errors_in_std(tmp_path, range(20), 20.0)
    pooled = np.concatenate([np.asarray(v) for v in z.values()])
    assert np.mean(np.abs(pooled) <= 3.0) >= 0.99, sorted(np.round(np.abs(pooled), 2))[-5:]
    for n, v in z.items():
        rms = float(np.sqrt(np.mean(np.square(v))))
        assert 0.5 <= rms <= 1.6, (n, rms)


# -- the device file fixes the force curve (beta, c, eps0) -----------------------------------
def _device(tmp_path: Path, text: str) -> Path:
    f = tmp_path / "device.toml"
    f.write_text(text)
    return f


def test_device_fixed_beta_is_held_and_recorded(wide, tmp_path, runner):
    """beta held at the device's value, exactly; the rest still within the issue's tolerances."""
    import json

    from exolog.cli import main
    from exolog.dynamics.physics import load_device_params

    sim, _, path = wide
    dev = _device(tmp_path, "muscle_beta = 0.3\nmuscle_precontraction = 0.02\n")
    out = tmp_path / "p.toml"
    res = runner.invoke(main, ["identify", str(path), "--device", str(dev), "-o", str(out),
                               "--json"])
    assert res.exit_code == 0 and res.exception is None, (res.stderr, res.exception)
    d = json.loads(res.stdout)
    P = d["parameters"]
    assert P["muscle_beta"]["value"] == 0.3
    assert P["muscle_beta"]["fixed"] and P["muscle_beta"]["std"] is None
    assert str(dev) in P["muscle_beta"]["reason"]
    assert P["muscle_precontraction"]["fixed"]
    assert d["fixed_by_device"] == ["muscle_beta", "muscle_precontraction"]
    assert "muscle_beta" not in d["estimates"]["didim"]  # never fitted
    assert d["muscle_model"] == "mckibben"
    assert _rel(P["muscle1_gain_N_per_bar"]["value"], 430.0) < 0.02
    assert _rel(P["muscle_contraction_per_rad"]["value"], 0.12) < 0.10
    assert _rel(P["inertia_kgm2"]["value"], sim.truth["inertia_kgm2"]) < 0.01
    assert _rel(P["viscous_friction_Nms"]["value"], 0.05) < 0.10
    assert d["model"]["muscle_beta"] == 0.3 and d["device"]["muscle_beta"] == 0.3
    # The parameters file records the held value and where it came from.
    back = load_device_params(out)
    assert back.values["muscle_beta"] == 0.3 and "muscle_beta" not in back.std
    assert back.provenance["fixed_by_device"] == ["muscle_beta", "muscle_precontraction"]
    assert back.provenance["device_file"] == str(dev)
    assert "muscle_beta" in back.provenance["fixed"]


def test_device_fixing_beta_and_c_frees_eps0(wide):
    """With beta and c both held, the gain and eps0 are what the quadratic leaves: both fitted."""
    from exolog.dynamics.device import DeviceSettings

    sim, _, path = wide
    r = identify_logs([read_log(path)], device=DeviceSettings(
        muscle_beta=0.3, muscle_contraction_per_rad=0.12))
    P = r.parameters
    assert P["muscle_beta"].fixed and P["muscle_contraction_per_rad"].fixed
    eps0 = P["muscle_precontraction"]
    assert not eps0.fixed and eps0.std > 0
    assert abs(eps0.value - 0.02) <= 3 * eps0.std
    assert _rel(P["muscle1_gain_N_per_bar"].value, 430.0) < 0.02


def test_device_fixing_a_wrong_c_fits_worse(wide):
    """c held at twice the truth: the held-out fit drops and the model check fails."""
    from exolog.dynamics.device import DeviceSettings

    _, _, path = wide
    log = read_log(path)
    fits = {}
    for c in (0.12, 0.24):
        r = identify_logs([log], method="idim", device=DeviceSettings(
            muscle_contraction_per_rad=c, muscle_precontraction=0.02, muscle_rest_length_m=0.4))
        fits[c] = r
    right, wrong = fits[0.12], fits[0.24]
    assert wrong.parameters["muscle_contraction_per_rad"].value == 0.24
    drop = right.fit_percent["idim_torque_validation"] - wrong.fit_percent["idim_torque_validation"]
    assert drop > 5.0, drop
    assert not any("not white" in w for w in right.warnings)
    assert any("not white" in w for w in wrong.warnings)


def test_free_and_device_fixed_is_a_usage_error(wide, tmp_path, runner):
    from exolog.cli import main

    _, _, path = wide
    dev = _device(tmp_path, "muscle_beta = 0.3\n")
    res = runner.invoke(main, ["identify", str(path), "--device", str(dev), "--method", "idim",
                               "--free", "inertia_kgm2,muscle1_gain_N_per_bar,muscle_beta"])
    assert res.exit_code == 2 and isinstance(res.exception, SystemExit), res.exception
    assert "muscle_beta" in res.stderr and str(dev) in res.stderr


def test_a_held_beta_is_written_as_given(wide):
    """A device's beta above the estimate's clip (0.99) reaches the parameters unchanged."""
    from exolog.dynamics.device import DeviceSettings

    _, _, path = wide
    r = identify_logs([read_log(path)], method="idim", device=DeviceSettings(
        muscle_beta=0.995, muscle_precontraction=0.02))
    assert r.parameters["muscle_beta"].fixed
    assert r.device_changes()["muscle_beta"] == 0.995
    assert r.params.values["muscle_beta"] == 0.995
