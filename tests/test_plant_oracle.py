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


# -- 2. an integrator written apart -------------------------------------------------------
TS = 0.01          # s, the hardware's tick
TAU_P = 0.03       # s, the valves' lag: the pressures are states the integrators share
P_SUP = 6.0        # bar
TAU_MAX = 28.0     # N m
TAU_0 = 0.15       # N m, a torque offset on the side of friction
F_C = 0.3          # N m, Coulomb friction
B_RIG = 0.05       # N m s/rad, viscous friction


@dataclass(frozen=True)
class Rig:
    """One joint by the paper's symbols and docs/model.md's extensions."""

    geometry: str          # "lever" (arms L sin(theta), gated at theta0) or "pulley" (radii)
    arm1_m: float
    arm2_m: float
    theta0_rad: float
    c_per_rad: float
    beta: float = 0.25
    eps0: float = 0.03

    def params(self) -> ModelParams:
        radii = {"muscle1_pulley_radius_m": self.arm1_m, "muscle2_pulley_radius_m": self.arm2_m}
        arms = {"muscle1_arm_m": self.arm1_m, "muscle2_arm_m": self.arm2_m}
        return ModelParams(
            sample_time_s=TS, joint_geometry=self.geometry, theta0_rad=self.theta0_rad,
            muscle_model="mckibben", muscle_beta=self.beta,
            muscle_contraction_per_rad=self.c_per_rad, muscle_precontraction=self.eps0,
            viscous_friction_Nms=B_RIG, coulomb_friction_Nm=F_C,
            torque_offset_Nm=TAU_0, pressure_time_constant_s=TAU_P, supply_pressure_bar=P_SUP,
            motor_torque_max_Nm=TAU_MAX, **(radii if self.geometry == "pulley" else arms))

    def rhs(self, u: np.ndarray, gates: tuple[float, float] | None = None):
        """``d/dt [theta, omega, p1, p2]`` with the commands ``u = [u1_N, u2_N, u3_Nm]`` held.

        The valve asks for ``clip(u_i / k_nom, 0, p_supply)`` and the pressure follows
        through the lag ``tau_p``; ``F_i = k_i p_i m(eps_i)`` with M1's contraction
        ``eps0 + c (theta - theta0)``, M2's ``eps0 - c (theta - theta0)``; the motor
        applies ``clip(u3, +-tau_max)``. Coulomb friction is ``f_c sign(omega)``: the
        runs stay above 0.5 rad/s (checked), where the plant's smoothed friction
        ``tanh(omega / 5 mrad/s)`` is the sign to the last bit. On the lever the gates
        ``(s1, s2)`` are given (the integration stops where theta crosses theta0 and
        restarts with the other gate).
        """
        pc = np.clip(u[:2] / K_GAIN, 0.0, P_SUP)
        tau3 = float(np.clip(u[2], -TAU_MAX, TAU_MAX))

        def f(_t, x):
            th, om, p1, p2 = x
            F1 = K_GAIN * p1 * mckibben(self.eps0 + self.c_per_rad * (th - self.theta0_rad),
                                        self.beta)
            F2 = K_GAIN * p2 * mckibben(self.eps0 - self.c_per_rad * (th - self.theta0_rad),
                                        self.beta)
            if self.geometry == "pulley":
                muscles = F1 * self.arm1_m - F2 * self.arm2_m
            else:
                s1, s2 = gates
                muscles = (F1 * s1 * self.arm1_m - F2 * s2 * self.arm2_m) * math.sin(th)
            torque = muscles + tau3 - G_TRUE * math.sin(th) - B_RIG * om \
                - F_C * math.copysign(1.0, om) - TAU_0
            return [om, torque / J_TRUE, (pc[0] - p1) / TAU_P, (pc[1] - p2) / TAU_P]
        return f

    def tick(self, x: np.ndarray, u: np.ndarray) -> list:
        """One tick on from ``x`` by RK45 at ``rtol = 1e-11``: its pieces ``(t0, t1, dense, rhs)``.

        One piece, or on the lever one more each time theta crosses theta0.
        """
        t, pieces = 0.0, []
        while True:
            gates = None
            if self.geometry == "lever":
                z = x[0] - self.theta0_rad
                # On theta0 itself the gate goes to the side the motion is heading.
                gates = (1.0, 0.0) if z > 0 or (z == 0 and x[1] > 0) else (0.0, 1.0)

            def cross(_t, y):
                return y[0] - self.theta0_rad
            cross.terminal = True
            # Only the crossing out of the present side (not the start on theta0).
            cross.direction = -1.0 if gates == (1.0, 0.0) else 1.0
            sol = solve_ivp(self.rhs(u, gates), (t, TS), x, method="RK45", rtol=1e-11,
                            atol=1e-13, events=cross if gates else None, dense_output=True)
            pieces.append((t, sol.t[-1], sol.sol, self.rhs(u, gates)))
            x = sol.y[:, -1].copy()
            if sol.status != 1:
                return pieces
            t = sol.t[-1]
            x[0] = self.theta0_rad


@dataclass(frozen=True)
class Run:
    """A rig, its commands and start, and the oracle's answer tick by tick."""

    rig: Rig
    u: np.ndarray
    x0: np.ndarray
    ticks: list           # the oracle's pieces of each tick
    x: np.ndarray         # (n + 1, 4): the oracle's state at each tick

    @property
    def crossings(self) -> np.ndarray:
        return np.array([len(p) - 1 for p in self.ticks])

    def plant(self, substeps: int, params: ModelParams | None = None):
        """The plant through the open loop from the oracle's start."""
        p = params or self.rig.params()
        return simulate.open_loop(p, self.u, False, self.x0[:2], substeps, tuple(self.x0[2:]))

    def one_tick_errors(self, substeps: int) -> np.ndarray:
        """``|plant - oracle|`` of each tick ``k -> k + 1`` started from the oracle's ``x[k]``.

        Open-loop segments of two ticks, restarted from the oracle's states (the
        second tick's output is the first tick's result), once from the even ticks and
        once from the odd ones. Row ``k``: angle, speed; the last tick is NaN.
        """
        n = len(self.u)
        out = np.full((n, 2), np.nan)
        for first in (0, 1):
            tr = simulate.open_loop_segments(self.rig.params(), self.u[first:], False,
                                             self.x[first:n], 2, substeps)
            j = np.arange(1, n - first, 2)
            out[first + j - 1, 0] = np.abs(tr.theta_rad[j] - self.x[first + j, 0])
            out[first + j - 1, 1] = np.abs(tr.omega_rad_s[j] - self.x[first + j, 1])
        return out


N_TICKS = 50


def _oracle(rig: Rig, u: np.ndarray, x0: list[float]) -> Run:
    x, ticks, xs = np.array(x0, dtype=float), [], [np.array(x0, dtype=float)]
    for k in range(len(u)):
        ticks.append(rig.tick(x, u[k]))
        x = ticks[-1][-1][2](TS)
        xs.append(x)
    return Run(rig, u, np.array(x0, dtype=float), ticks, np.array(xs))


_RUNS: dict[str, Run] = {}


def oracle_run(name: str) -> Run:
    """The two nonlinear runs, each solved once by the oracle (about 0.1 s each).

    * ``pulley``: radii 30 and 35 mm, both muscles pulling all the time, their
      commands and the motor's sinusoids; theta 0.6 to 1.66 rad, omega >= 0.96 rad/s.
    * ``lever``: theta0 = 50 deg; M2 holds below theta0 while its command falls (and
      goes below zero: the valve's clip), the motor lifts, M1's command rises: the arm
      crosses theta0 once (tick 11), M2 gives way to M1; theta 0.75 to 1.40 rad,
      omega >= 0.74 rad/s.
    """
    if name not in _RUNS:
        t = np.arange(N_TICKS) * TS
        if name == "pulley":
            rig = Rig("pulley", 0.03, 0.035, math.radians(50.0), 0.1)
            u = np.column_stack([700.0 + 150.0 * np.sin(2 * np.pi * 1.3 * t),
                                 280.0 + 100.0 * np.cos(2 * np.pi * 0.9 * t),
                                 6.0 + 3.0 * np.sin(2 * np.pi * 2.1 * t)])
            x0 = [0.6, 1.0, 1.2, 0.6]
        else:
            rig = Rig("lever", L_ARM, L_ARM, math.radians(50.0), L_ARM / 0.3)
            u = np.column_stack([200.0 * t / t[-1], 200.0 - 250.0 * t / t[-1],
                                 14.0 + 2.0 * np.sin(2 * np.pi * 2.1 * t)])
            x0 = [0.75, 1.5, 0.0, 0.4]
        _RUNS[name] = _oracle(rig, u, x0)
    return _RUNS[name]


def test_the_oracle_runs_are_in_the_regime_they_claim():
    for name in ("pulley", "lever"):
        run = oracle_run(name)
        # Far from rest, where the plant's smooth Coulomb friction is the sign.
        assert run.x[:, 1].min() > 0.5
        assert (run.x[:, 2:] >= 0).all() and run.x[:, 2:].max() < P_SUP
    assert oracle_run("pulley").crossings.sum() == 0
    lever = oracle_run("lever")
    assert list(np.nonzero(lever.crossings)[0]) == [11]
    assert lever.x[:11, 0].max() < lever.rig.theta0_rad < lever.x[12:, 0].min()
    assert np.any(lever.u[:, 1] < 0)


def errors(run: Run, tr) -> tuple[float, float, float]:
    n = len(run.u)
    return (np.abs(tr.theta_rad - run.x[:n, 0]).max(), np.abs(tr.omega_rad_s - run.x[:n, 1]).max(),
            np.abs(tr.p_bar - run.x[:n, 2:]).max())


def test_rk4_substeps_converge_to_the_oracle_at_fourth_order_on_a_pulley(tier):
    """Classical RK4 at ``h = ts/n`` has a global error ``C h^4``: halving ``h`` divides it
    by 16. Any difference between the plant's equations and the oracle's would leave an
    error that does not shrink with ``h``, and the ratio would fall towards 1. Measured:
    ratios 17-18 in angle, speed and pressure; at ``h = 2.5 ms`` 7e-10 rad, 2e-8 rad/s.
    """
    run = oracle_run("pulley")
    e1, e2, e4 = (np.array(errors(run, run.plant(n))) for n in (1, 2, 4))
    assert np.all(e1 / e2 > 12) and np.all(e2 / e4 > 12)
    # The absolute tolerance at h = 2.5 ms is (1/4)^4 of the error at h = ts, doubled.
    tol = 2.0 * e1 / 4**4
    assert np.all(e4 <= tol) and e4[0] < 1e-8
    # ... which a 1 % error in the inertia leaves far behind.
    wrong = run.plant(4, run.rig.params().replace(inertia_kgm2=1.01 * J_TRUE))
    assert errors(run, wrong)[0] > 100 * tol[0]


def test_rk4_one_tick_from_the_oracle_on_a_lever_crossing_theta0(tier):
    """Restarted from the oracle every tick, the plant's error is RK4's local error.

    Away from theta0 that is ``O(h^5)`` a substep (measured below 1e-10). In the tick
    where theta crosses theta0 the acceleration jumps by ``da = (F1 L1 + F2 L2)
    sin(theta0) / J`` (M1 on, M2 off): RK4 weighs its four stages 1/6, 2/6, 2/6, 1/6,
    so it counts the substep's share before the crossing as 1/6, 1/2 or 5/6 where
    the truth is any ``s`` in (0, 1): the speed is off by at most ``da h / 3`` (first
    order in ``h``), the angle by that over the rest of the tick, ``da h ts / 3``.
    """
    run = oracle_run("lever")
    k = 11
    th0 = run.rig.theta0_rad
    x = run.ticks[k][1][2](run.ticks[k][1][0])  # the state on theta0
    F1 = K_GAIN * x[2] * mckibben(run.rig.eps0, run.rig.beta)
    F2 = K_GAIN * x[3] * mckibben(run.rig.eps0, run.rig.beta)
    da = (F1 + F2) * L_ARM * math.sin(th0) / J_TRUE
    smooth = np.arange(N_TICKS - 1) != k  # (the last tick has no successor)
    previous = None
    for n in (1, 2, 4):
        h = TS / n
        err = run.one_tick_errors(n)[:-1]
        assert err[k, 1] <= 1.1 * da * h / 3 and err[k, 0] <= 1.1 * da * h * TS / 3
        # The crossing is a first-order error, far above the smooth ticks' ...
        assert err[k, 1] > 1e3 * err[smooth, 1].max()
        # ... which shrink as n h^5 = ts^5 / n^4: 16 times a halving (measured 18).
        if previous is not None:
            assert np.all(previous / err[smooth].max(axis=0) > 12)
        previous = err[smooth].max(axis=0)
    assert previous[0] < 1e-9 and previous[1] < 1e-8  # h = 2.5 ms: 9e-11 rad, 3e-9 rad/s


def along_tick(piece_list, points: int = 41):
    """The oracle's ``omega'`` and ``omega''`` sampled over one tick (all its pieces)."""
    acc, t_all = [], []
    for t0, t1, dense, f in piece_list:
        t = np.linspace(t0, t1, points)
        acc.append([f(ti, dense(ti))[1] for ti in t])
        t_all.append(t)
    jerk = [np.gradient(a, t) for a, t in zip(acc, t_all) if t[-1] > t[0]]
    return np.concatenate(acc), np.concatenate(jerk)


@pytest.mark.parametrize("name", ["pulley", "lever"])
def test_the_discrete_model_is_eulers_step_with_taylors_remainder(name, tier):
    """The paper's discrete model (``substeps = 0``) from the oracle's state, one tick.

    Explicit Euler's angle is ``theta + ts omega``; the truth is that plus
    ``int (ts - s) omega'(s) ds``, so the angle's error lies between ``ts^2/2`` times
    the least and the largest ``omega'`` over the tick. Its speed uses the
    acceleration at the tick's start, ``omega'(0)``: the error is ``int (ts - s)
    omega''(s) ds``, within ``ts^2/2`` times the range of ``omega''`` (a tick where the
    lever crosses theta0 has a jump in ``omega'``, not in this bound: it is left out).
    The pressures follow the lag's exact solution (``1 - e^{-ts/tau_p}``): to 1e-10.
    """
    run = oracle_run(name)
    err_signed = np.full((N_TICKS - 1, 2), np.nan)
    n = N_TICKS
    for first in (0, 1):
        tr = simulate.open_loop_segments(run.rig.params(), run.u[first:], False,
                                         run.x[first:n], 2, 0)
        j = np.arange(1, n - first, 2)
        err_signed[first + j - 1, 0] = run.x[first + j, 0] - tr.theta_rad[j]
        err_signed[first + j - 1, 1] = run.x[first + j, 1] - tr.omega_rad_s[j]
        assert np.abs(tr.p_bar[j] - run.x[first + j, 2:]).max() < 1e-10
    half = TS**2 / 2
    for k in range(N_TICKS - 1):
        if len(run.ticks[k]) > 1:
            continue
        acc, jerk = along_tick(run.ticks[k])
        slack = 1e-3 * half * np.ptp(jerk) + 1e-12
        assert half * acc.min() - 1e-12 <= err_signed[k, 0] <= half * acc.max() + 1e-12
        assert half * jerk.min() - slack <= err_signed[k, 1] <= half * jerk.max() + slack
