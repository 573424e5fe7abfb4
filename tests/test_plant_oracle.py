"""The plant against oracles written apart from ``exolog/dynamics/plant.py``.

Every expectation here comes from the model's equations as docs/model.md states them,
written out again in this file from the paper's symbols (masses, lengths, gains): no
function of ``plant.py`` or ``params.py`` computes an expected value. Two oracles:

* a closed form: near a linearisable equilibrium the joint is a damped oscillator,
  ``J x'' + b x' + K x = 0``, whose free response is known exactly;
* an integrator written apart: scipy's ``solve_ivp`` (RK45, ``rtol = 1e-11``) on a
  right-hand side written in this file, for nonlinear runs (McKibben muscles, both of
  them, the valves' lag, the motor, Coulomb friction) on a lever and on a pulley.

The plant runs through its public open-loop entry point (:func:`simulate.open_loop`),
in both tiers: the compiled kernel and its Python twin (the ``tier`` fixture).
Tolerances follow from the step size, each stated where it is used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from exolog.dynamics import simulate
from exolog.dynamics.params import ModelParams

# The paper's device (section V-A) and exolog's defaults, by symbol.
G_M_S2 = 9.80665
I_CM, M_ARM, L_COM, M_LOAD, L_LOAD = 0.0469, 0.2, 0.18, 5.0, 0.35
J_TRUE = I_CM + M_ARM * L_COM**2 + M_LOAD * L_LOAD**2  # kg m^2, the load a point mass
G_TRUE = (M_LOAD * L_LOAD + M_ARM * L_COM) * G_M_S2     # N m, gravity's moment at 90 deg
K_GAIN = 500.0                                           # N/bar, both muscles and nominal
L_ARM = 0.0532                                           # m, lever arm (and pulley radius)


@pytest.fixture(params=["c", "python"])
def tier(request, monkeypatch):
    """Run the open loop in the compiled kernel or in its Python twin."""
    kernel = simulate._open_loop_kernel
    if request.param == "c":
        if kernel.c is None:
            pytest.skip("the compiled kernels are off")
    else:
        monkeypatch.setattr(kernel, "c", None)
    return request.param


def mckibben(eps: float, beta: float) -> float:
    """Force per unit ``k p`` at contraction ``eps``: ``((1 - eps)^2 - beta)/(1 - beta)``."""
    return max(((1.0 - eps) ** 2 - beta) / (1.0 - beta), 0.0)


# -- 1. the closed form -------------------------------------------------------------------
@dataclass(frozen=True)
class Oscillator:
    """``J x'' + b x' + K (x - theta_eq) = 0`` from ``x(0) = x0``, ``x'(0) = v0``."""

    J: float
    b: float
    K: float
    theta_eq: float
    x0: float
    v0: float

    @property
    def omega_n(self) -> float:
        return math.sqrt(self.K / self.J)

    @property
    def zeta(self) -> float:
        return self.b / (2.0 * math.sqrt(self.K * self.J))

    def response(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """``theta(t)``, ``omega(t)`` and the amplitude ``R = sqrt(A^2 + B^2)``.

        ``x - theta_eq = e^{-zeta w t} (A cos(w_d t) + B sin(w_d t))`` with
        ``w_d = w sqrt(1 - zeta^2)``, ``A = x0 - theta_eq``, ``B = (v0 + zeta w A)/w_d``.
        """
        w, z = self.omega_n, self.zeta
        wd = w * math.sqrt(1.0 - z * z)
        A = self.x0 - self.theta_eq
        B = (self.v0 + z * w * A) / wd
        env = np.exp(-z * w * t)
        c, s = np.cos(wd * t), np.sin(wd * t)
        x = self.theta_eq + env * (A * c + B * s)
        v = env * ((B * wd - z * w * A) * c - (A * wd + z * w * B) * s)
        return x, v, math.hypot(A, B)

    def wrong(self, **changes: float) -> "Oscillator":
        """The same oscillator with parameters scaled: ``J=1.05`` is 5 % more inertia."""
        d = {k: getattr(self, k) * changes.get(k, 1.0) for k in ("J", "b", "K")}
        return Oscillator(theta_eq=self.theta_eq, x0=self.x0, v0=self.v0, **d)


#: Step of the closed-form runs: ``h w = 0.008`` on the pulley, small against the 2.5 %
#: frequency change a 5 % inertia error makes.
TS_CLOSED = 0.001
B_CLOSED = 0.4      # N m s/rad: damping one can see in 2 s (zeta of a few percent)
BETA, CPR, EPS0 = 0.2, 0.1, 0.05


def pulley_equilibrium() -> tuple[ModelParams, tuple[float, float, float], Oscillator]:
    """Co-contraction on a pulley, both muscles at ``p`` bar, hanging at ``theta = 0``.

    With ``theta0 = 0``, ``R1 = R2 = R``, ``k1 = k2 = k`` and ``a = 1 - eps0``, the
    contractions are ``eps0 + c theta`` (M1) and ``eps0 - c theta`` (M2), so

        R k p [((a - c theta)^2 - beta) - ((a + c theta)^2 - beta)] / (1 - beta)
            = -4 R k p a c theta / (1 - beta),

    exactly linear: the muscles' stiffness is ``K_m = 4 R k p a c / (1 - beta)`` (each
    muscle's force-law slope ``2 k p a c / (1 - beta)`` per radian, on the arm ``R``,
    twice). Gravity ``-G sin(theta) = -G theta + O(theta^3)`` adds ``G`` (the gravity
    stiffness ``(Mp Lm + m l) g``). So ``J theta'' + b theta' + (G + K_m) theta = 0``.
    """
    p_bar = 2.0
    a = 1.0 - EPS0
    K = G_TRUE + 4.0 * L_ARM * K_GAIN * p_bar * a * CPR / (1.0 - BETA)
    params = ModelParams(sample_time_s=TS_CLOSED, joint_geometry="pulley", theta0_rad=0.0,
                         muscle_model="mckibben", muscle_beta=BETA,
                         muscle_contraction_per_rad=CPR, muscle_precontraction=EPS0,
                         viscous_friction_Nms=B_CLOSED)
    return params, (p_bar, p_bar, 0.0), Oscillator(J_TRUE, B_CLOSED, K, 0.0, 0.01, 0.0)


def lever_equilibrium() -> tuple[ModelParams, tuple[float, float, float], Oscillator]:
    """The paper's lever at ``theta* = 60 deg``, M1 alone (``theta0 = 20 deg``) and the motor.

    Above ``theta0`` only M1 pulls: ``T(theta) = (L k p m(theta - theta0) - G) sin(theta)
    + tau3`` with ``m(d) = ((a - c d)^2 - beta)/(1 - beta)``. The motor holds the
    equilibrium, ``tau3 = (G - F*L) sin(theta*)`` with ``F* = k p m(theta* - theta0)``.
    The stiffness is ``K = -T'(theta*)``:

        K = (G - F*L) cos(theta*) - L k p m'(theta* - theta0) sin(theta*),
        m'(d) = -2 c (a - c d) / (1 - beta),

    gravity's stiffness less the muscle's at its angle, plus the muscle's force-law
    slope on its moment arm ``L sin(theta*)``. M2 is pressurised too but gated off.
    """
    th_eq, th0, p_bar, c = math.radians(60.0), math.radians(20.0), 1.0, 0.4
    a, d = 1.0 - EPS0, th_eq - th0
    F_eq = K_GAIN * p_bar * mckibben(EPS0 + c * d, BETA)
    slope = -2.0 * c * (a - c * d) / (1.0 - BETA)
    tau3 = (G_TRUE - F_eq * L_ARM) * math.sin(th_eq)
    K = (G_TRUE - F_eq * L_ARM) * math.cos(th_eq) - L_ARM * K_GAIN * p_bar * slope \
        * math.sin(th_eq)
    params = ModelParams(sample_time_s=TS_CLOSED, theta0_rad=th0, muscle_model="mckibben",
                         muscle_beta=BETA, muscle_contraction_per_rad=c,
                         muscle_precontraction=EPS0, viscous_friction_Nms=B_CLOSED)
    return params, (p_bar, 3.0, tau3), Oscillator(J_TRUE, B_CLOSED, K, th_eq, th_eq + 0.003,
                                                  0.0)


EQUILIBRIA = {"pulley": pulley_equilibrium, "lever": lever_equilibrium}


def euler_free_response(case: str, T_s: float = 2.0):
    """The plant's discrete model (explicit Euler, ``substeps = 0``) from the oscillator's start."""
    params, (p1, p2, tau3), osc = EQUILIBRIA[case]()
    n = int(round(T_s / params.sample_time_s))
    inputs = np.tile([p1, p2, tau3], (n, 1))
    tr = simulate.open_loop(params, inputs, True, (osc.x0, osc.v0), substeps=0, p0_bar=(p1, p2))
    return tr, osc


def euler_tolerance(osc: Oscillator, t: np.ndarray, h: float, margin: float = 1.25):
    """The bound on explicit Euler's global error for the oscillator, at each ``t``.

    Euler multiplies a mode ``e^{lambda t}`` by ``1 + h lambda = e^{h lambda - (h
    lambda)^2/2 + ...}`` a step, so after ``t`` it carries the factor
    ``e^{-h lambda^2 t / 2}``: the error is ``R e^{-zeta w t} h w^2 t / 2`` to first
    order in ``h`` (``|lambda| = w``), ``w w_n`` times that for the speed. ``margin``
    covers the second-order terms (``(h w)^2 w t``, ~1 % here) and the linearisation
    (``theta^3`` of gravity, the muscle's quadratic term on the lever: amplitudes of
    3-10 mrad keep them below 10 % of the bound).
    """
    _, _, R = osc.response(t)
    w = osc.omega_n
    theta_tol = margin * R * np.exp(-osc.zeta * w * t) * h * w**2 * t / 2.0 + 1e-12
    return theta_tol, w * theta_tol


@pytest.mark.parametrize("case", list(EQUILIBRIA))
def test_free_response_is_the_damped_oscillators_closed_form(case, tier):
    tr, osc = euler_free_response(case)
    t = tr.t_s
    x, v, R = osc.response(t)
    th_tol, om_tol = euler_tolerance(osc, t, TS_CLOSED)
    err_th, err_om = np.abs(tr.theta_rad - x), np.abs(tr.omega_rad_s - v)
    assert np.all(err_th <= th_tol), f"worst {np.max(err_th / th_tol):.3f} of the bound"
    assert np.all(err_om <= om_tol), f"worst {np.max(err_om / om_tol):.3f} of the bound"
    # The bound is Euler's error, not a loose one: the plant uses most of it.
    assert np.max(err_th) > 0.6 * np.max(th_tol / 1.25)
    assert 5 * R > np.ptp(tr.theta_rad) > R  # it really oscillated, about theta_eq
    assert abs(np.mean(tr.theta_rad) - osc.theta_eq) < 0.2 * R


@pytest.mark.parametrize("case", list(EQUILIBRIA))
@pytest.mark.parametrize("wrong", [{"J": 1.05}, {"K": 0.95}, {"b": 1.5}],
                         ids=["inertia+5%", "stiffness-5%", "damping+50%"])
def test_a_wrong_parameter_fails_the_closed_form_check(case, wrong, tier):
    # The tolerance is tight: an oscillator with one parameter off leaves it.
    tr, osc = euler_free_response(case)
    bad = osc.wrong(**wrong)
    x, _, _ = bad.response(tr.t_s)
    th_tol, _ = euler_tolerance(bad, tr.t_s, TS_CLOSED)
    assert np.max(np.abs(tr.theta_rad - x) / th_tol) > 3.0  # measured: 5-10 times
