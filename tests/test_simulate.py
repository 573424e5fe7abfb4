"""The simulator against invariants and an independent numpy loop."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from exolog.dynamics.controllers import suboptimal_paper_matrix
from exolog.dynamics.params import ModelParams
from exolog.dynamics.plant import step_discrete
from exolog.dynamics.reference import hold, move, profile
from exolog.dynamics.simulate import closed_loop, open_loop, open_loop_segments


def test_paper_law_closed_loop_equals_a_plain_numpy_loop():
    # Independent implementation: eq. (24) in matrix form and eq. (10), per step.
    p = ModelParams.paper(load_kg=0.5)
    th, om, _ = profile(math.radians(20), [move(60, 1.5), hold(1.0)], p.sample_time_s)
    tr = closed_loop(p, "suboptimal-paper", th, om)
    x = np.array([th[0], 0.0])
    Q, R = np.diag([10.0, 15.0]), np.eye(3)
    for k in range(len(th)):
        assert x == pytest.approx([tr.theta_rad[k], tr.omega_rad_s[k]], abs=1e-9)
        kn = min(k + 1, len(th) - 1)
        u = suboptimal_paper_matrix(x, np.array([th[kn], om[kn]]), p, Q, R)
        np.testing.assert_allclose(u, tr.u[k], rtol=1e-8, atol=1e-10)
        # The plant: muscles only pull, the motor is bounded.
        ua = np.array([max(u[0], 0), max(u[1], 0), np.clip(u[2], -28, 28)])
        x = step_discrete(x, ua, p)


def test_rk4_plant_conserves_energy_of_a_free_pendulum():
    p = ModelParams(viscous_friction_Nms=0.0, load_kg=1.0)
    n = 300
    tr = open_loop(p, np.zeros((n, 3)), True, (math.radians(80), 0.0), substeps=20)
    J, G = p.J_kgm2, p.gravity_torque_max_Nm
    energy = 0.5 * J * tr.omega_rad_s**2 - G * np.cos(tr.theta_rad)
    assert np.ptp(energy) < 1e-6 * G
    assert np.ptp(tr.theta_rad) > 1.0  # it really swung


def test_motor_work_equals_kinetic_energy_gained():
    p = ModelParams(viscous_friction_Nms=0.0, gravity_m_s2=1e-12)
    n = 100
    inputs = np.zeros((n, 3))
    inputs[:, 2] = 2.0
    # RK4 is exact for a constant torque: work = kinetic energy gained.
    tr = open_loop(p, inputs, True, (0.5, 0.0), substeps=10)
    om_end = tr.omega_rad_s[-1] + 2.0 / p.J_kgm2 * p.sample_time_s
    assert tr.motor_work_J.sum() == pytest.approx(0.5 * p.J_kgm2 * om_end**2, rel=1e-9)
    # The Euler model books tau * omega(k) * ts a tick, omega taken at the tick's start.
    tr = open_loop(p, inputs, True, (0.5, 0.0), substeps=0)
    assert tr.motor_work_J.sum() == pytest.approx(2.0 * p.sample_time_s * tr.omega_rad_s.sum(), rel=1e-12)


def test_pressure_rise_counts_the_air_let_in():
    p = ModelParams(pressure_time_constant_s=0.05)
    n = 200
    u = np.zeros((n, 3))
    u[:100, 0] = 1000.0  # 2 bar, then exhaust
    for substeps in (0, 10):
        tr = open_loop(p, u, False, (1.0, 0.0), substeps=substeps)
        peak = tr.p_bar[:, 0].max()
        # The pressure rises monotonically to its peak, then only falls.
        assert tr.pressure_rise_bar[:, 0].sum() == pytest.approx(peak, rel=1e-6)
        assert 1.9 < peak <= 2.0


def test_open_loop_segments_restart_from_the_given_states():
    p = ModelParams()
    rng = np.random.default_rng(0)
    n = 40
    states = np.column_stack([rng.uniform(0.3, 1.4, n), rng.normal(0, 1, n), rng.uniform(0, 3, n), np.zeros(n)])
    inputs = np.column_stack([states[:, 2], states[:, 3], rng.normal(0, 5, n)])
    tr = open_loop_segments(p, inputs, True, states, every=1)
    np.testing.assert_allclose(tr.theta_rad, states[:, 0])
    np.testing.assert_allclose(tr.omega_rad_s, states[:, 1])


def test_compiled_and_plain_python_kernels_agree(tmp_path):
    # The same loops in C (the default) and as Python (EXOLOG_NO_NATIVE=1), each in its
    # own process, on the paper's plant and on one with McKibben muscles, dead time and
    # offset: the same numbers bit for bit (JSON keeps every float exactly).
    code = """
import json, math, numpy as np
from exolog import _native
from exolog.dynamics.params import ModelParams
from exolog.dynamics.reference import hold, move, profile
from exolog.dynamics.simulate import SensorModel, closed_loop, open_loop
out = [_native.available()]
for p in (ModelParams(pressure_time_constant_s=0.03),
          ModelParams(pressure_time_constant_s=0.03, muscle_model="mckibben", muscle_beta=0.3,
                      muscle_contraction_per_rad=0.12, muscle_precontraction=0.02,
                      valve_dead_time_s=0.03, torque_offset_Nm=0.5, coulomb_friction_Nm=0.2)):
    th, om, _ = profile(math.radians(20), [move(70, 1.0), hold(0.5)], p.sample_time_s)
    tr = closed_loop(p, 'suboptimal', th, om, substeps=4, sensors=SensorModel(), seed=5)
    ol = open_loop(p, tr.u, False, (th[0], 0.0), substeps=0)
    out += [tr.theta_rad.tolist(), tr.u.tolist(), tr.p_meas_bar.tolist(), ol.theta_rad.tolist()]
print(json.dumps(out))
"""
    outs = []
    for flags in ({}, {"EXOLOG_NO_NATIVE": "1"}):
        env = {k: v for k, v in os.environ.items() if k != "EXOLOG_NO_NATIVE"}
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env={**env, **flags}, check=True)
        outs.append(json.loads(res.stdout))
    (compiled_on, *compiled), (python_on, *python) = outs
    if not compiled_on:
        pytest.skip("the C kernels are not built")
    assert not python_on
    assert compiled == python
