"""The air a McKibben muscle draws: its pressure and its volume, which grows as it contracts.

A muscle holds the air mass ``m = p_abs V(eps) / (R T)`` (isothermal), ``eps`` its
contraction (a fraction of its rest length). The supply gives the positive increments
of ``m``; a fall is vented to the exhaust and lost. So a muscle draws air while its
pressure rises and also while it holds its pressure and shortens (its volume grows):
``p_abs dV``. Lengthening at constant pressure vents air.

Volume against contraction
    An ideal braid of fixed thread length has ``V ∝ sin² α cos α`` with ``cos α =
    (1 - eps) cos α0`` (α the braid angle). A real muscle has end caps and fittings
    whose volume does not change, so exolog takes the braid's shape between the
    two volumes the device file states, at rest (``muscle_volume_L``) and at
    ``muscle_max_contraction`` (``muscle_volume_at_max_contraction_L``)::

        V(eps) = V_rest + (V_max - V_rest) (g(eps) - g(0)) / (g(eps_max) - g(0)),
        g(eps) = (1 - x²) x,  x = (1 - eps) cos α0

    That is a braided part following the ideal law from ``α0`` = :data:`BRAID_ANGLE_DEG`
    plus a constant part (caps, fittings). Where the stated growth is more than an
    ideal braid from that angle gives, the constant part would be negative: ``α0``
    is then the smaller angle at which an ideal braid alone gives the stated growth.
    ``V_max = V_rest`` is a constant volume: exactly the older model of a muscle
    (positive increments of ``V dp``). The contraction is clipped to ``[0, eps_max]``:
    a muscle stretched beyond its rest length, or contracted beyond its rating, keeps
    the volume of the end it passed.
Where the contraction comes from
    :func:`muscle_strain`, the one route from the joint angle to a muscle's
    contraction (the joint's geometry, a lever or a pulley, and the device's rest
    length: :meth:`DeviceSettings.muscle_contraction`).
A vented muscle
    A muscle whose valve is commanded to (about) zero, :data:`VENTED_BAR` gauge or
    less, is open to the exhaust: a volume change then draws from (or vents to) the
    atmosphere, not the tanks, and is not counted. The command decides, where it is
    known: it is exact in the log and in the simulation alike, where a pressure near
    the threshold is not (on a session held at 0.05 bar a 0.01 bar filter error moved
    the air by 15-30 %). Without commands the pressure decides. A pressure rise is
    always counted.

The traces given here are taken as noise-free (a simulation, or the energy
estimator's filtered pressure and angle): the positive increments of a noisy trace
count its noise as air.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .params import ModelParams
from .device import DeviceSettings, air_mass_kg, normal_litres

#: Braid angle at rest of the muscles' braided part (an ideal braid: 20-25 deg), deg.
BRAID_ANGLE_DEG = 22.5
#: Gauge pressure under which a muscle is open to the exhaust (its valve's dead zone and
#: the sensor's noise band), bar.
VENTED_BAR = 0.05


def _braid(eps: np.ndarray | float, cos_a0: float) -> np.ndarray:
    """``sin² α cos α`` of an ideal braid at contraction ``eps`` (unnormalised volume; an
    array, 0-d for a number)."""
    x = (1.0 - np.asarray(eps, dtype=np.float64)) * cos_a0
    return (1.0 - x * x) * x


@lru_cache(maxsize=64)
def braid_angle_rad(growth: float, eps_max: float) -> float:
    """The rest braid angle ``α0`` whose shape :func:`muscle_volume_L` uses.

    :data:`BRAID_ANGLE_DEG`, unless an ideal braid from there grows less than
    ``growth = V_max / V_rest`` by ``eps_max`` (or not at all): then the angle at
    which an ideal braid alone grows by ``growth`` (bisection; the growth rises as
    ``α0`` falls, without bound).
    """
    a0 = math.radians(BRAID_ANGLE_DEG)

    def ratio(a: float) -> float:
        c = math.cos(a)
        return float(_braid(eps_max, c) / _braid(0.0, c))

    if ratio(a0) > max(growth, 1.0 + 1e-9):
        return a0
    lo, hi = 1e-4, a0   # ratio(lo) is huge, ratio(hi) <= growth
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if ratio(mid) > growth:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def muscle_strain(theta_rad: np.ndarray, muscle: int, p: ModelParams,
                  d: DeviceSettings) -> np.ndarray:
    """Contraction of muscle 1 or 2 (fraction of its rest length) at the joint angles.

    The one place the air model asks the joint's geometry: ``p``'s geometry (a lever
    or a pulley) and that muscle's arm, through :meth:`DeviceSettings.muscle_contraction`.
    """
    arm = p.muscle_arms_m[muscle - 1]
    return d.muscle_contraction(np.asarray(theta_rad, dtype=np.float64), arm, muscle,
                                p.joint_geometry)


def _shape(strain: np.ndarray | float, growth: float, eps_max: float) -> np.ndarray:
    """The braid's normalised shape, 0 at rest and 1 at ``eps_max``, for a growth
    ``V_max / V_rest`` (its ``α0``: :func:`braid_angle_rad`); the contraction clipped."""
    eps = np.clip(np.asarray(strain, dtype=np.float64), 0.0, eps_max)
    c0 = math.cos(braid_angle_rad(growth, eps_max))
    g0, g1 = float(_braid(0.0, c0)), float(_braid(eps_max, c0))
    return (_braid(eps, c0) - g0) / (g1 - g0)


def muscle_volume_L(strain: np.ndarray | float, d: DeviceSettings) -> np.ndarray:
    """A muscle's inner volume (tube not included) at contraction ``strain``, L.

    See the module docstring: the braid's shape between the device's two volumes;
    the contraction clipped to ``[0, muscle_max_contraction]``.
    """
    v0, v1 = d.muscle_volume_L, d.muscle_volume_contracted_L
    if v1 == v0:
        return np.full_like(np.asarray(strain, dtype=np.float64), v0)
    return v0 + (v1 - v0) * _shape(strain, v1 / v0, d.muscle_max_contraction)


def volume_ratio(strain: np.ndarray, d: DeviceSettings) -> np.ndarray:
    """Air volume (muscle plus tube) over its value at rest: 1 for a constant volume."""
    tube = d.tube_dead_volume_L
    return (muscle_volume_L(strain, d) + tube) / (d.muscle_volume_L + tube)


def _next(x: np.ndarray, last: float | None) -> np.ndarray:
    """``x`` one tick on: ``x[k+1]``, and ``last`` (default ``x[-1]``) after the end."""
    out = np.empty(len(x))
    if len(x):
        out[:-1] = x[1:]
        out[-1] = x[-1] if last is None else last
    return out


class _Ticks:
    """One muscle's ticks, split so that any volume growth ``g`` costs one pass.

    The air volume over its rest value is ``r = 1 + (g - 1) q(eps)``, ``q`` the braid's
    shape scaled by the muscle's share of the volume. So the increment of ``p_abs r``
    over a tick, ``r[k+1] Δp + p_abs[k] Δr``, is ``Δp + (g - 1) b[k]`` with ``b = q[k+1]
    Δp + p_abs[k] Δq`` (the volume term left out while vented, :data:`VENTED_BAR`).
    At ``g = 1`` that is ``Δp`` to the last bit: the constant-volume model.
    """

    def __init__(self, p_bar: np.ndarray, dp_bar: np.ndarray, strain: np.ndarray,
                 strain_end: float | None, d: DeviceSettings,
                 p_cmd_bar: np.ndarray | None = None) -> None:
        self.p = np.asarray(p_bar, dtype=np.float64)
        self.p_cmd = None if p_cmd_bar is None else np.asarray(p_cmd_bar, dtype=np.float64)
        self.dp = np.asarray(dp_bar, dtype=np.float64)
        self.strain = np.asarray(strain, dtype=np.float64)
        self.strain_end = strain_end
        self.d = d
        self._b: dict[float, np.ndarray] = {}   # by braid angle: one b for a whole group

    def _b_for(self, growth: float) -> np.ndarray:
        d = self.d
        eps_max = d.muscle_max_contraction
        a0 = braid_angle_rad(growth, eps_max)
        if a0 not in self._b:
            share = d.muscle_volume_L / (d.muscle_volume_L + d.tube_dead_volume_L)
            q = share * _shape(self.strain, growth, eps_max)
            end = None if self.strain_end is None else float(
                share * _shape(self.strain_end, growth, eps_max))
            q_next = _next(q, end)
            pressurised = (np.maximum(self.p, self.p + self.dp) > VENTED_BAR
                           if self.p_cmd is None else self.p_cmd > VENTED_BAR)
            self._b[a0] = q_next * self.dp + np.where(
                pressurised, (self.p + d.p_atm_bar) * (q_next - q), 0.0)
        return self._b[a0]

    def rise_bar(self, growth: float) -> np.ndarray:
        """Positive increments of ``p_abs r`` over each tick, bar (of the rest volume)."""
        if growth == 1.0:
            return np.maximum(self.dp, 0.0)
        return np.maximum(self.dp + (growth - 1.0) * self._b_for(growth), 0.0)

    def air_NL(self, growth: float) -> np.ndarray:
        """Normal litres drawn at each tick at the volume growth ``growth``."""
        return np.asarray(normal_litres(air_mass_kg(self.rise_bar(growth), self.d), self.d))


def _growth(d: DeviceSettings) -> float:
    return d.muscle_volume_contracted_L / d.muscle_volume_L


def commanded_pressure_bar(u_N: np.ndarray, p: ModelParams) -> np.ndarray:
    """The valve's command, ``clip(u / k_nom, 0, p_supply)`` (a missing command: 0)."""
    u = np.nan_to_num(np.asarray(u_N, dtype=np.float64))
    return np.clip(u / p.muscle_nominal_gain_N_per_bar, 0.0, p.supply_pressure_bar)


def _muscle_ticks(p_bar: np.ndarray, theta_rad: np.ndarray, muscle: int, p: ModelParams,
                  d: DeviceSettings, end: tuple[float, float] | None,
                  p_cmd_bar: np.ndarray | None = None) -> _Ticks:
    pb = np.asarray(p_bar, dtype=np.float64)
    dp = _next(pb, None if end is None else float(end[0])) - pb
    eps_end = None if end is None else float(
        muscle_strain(np.array([end[1]]), muscle, p, d)[0])
    return _Ticks(pb, dp, muscle_strain(theta_rad, muscle, p, d), eps_end, d, p_cmd_bar)


def muscle_air_ticks_NL(p_bar: np.ndarray, theta_rad: np.ndarray, muscle: int,
                        p: ModelParams, d: DeviceSettings, *,
                        end: tuple[float, float] | None = None,
                        p_cmd_bar: np.ndarray | None = None) -> np.ndarray:
    """Normal litres one muscle draws at each tick from its pressure and the joint angle.

    Parameters
    ----------
    p_bar : the muscle's gauge pressure at each tick (noise-free or filtered).
    theta_rad : the joint angle at each tick (noise-free or filtered).
    muscle : 1 (flexor, M1) or 2 (extensor, M2).
    p : the model (the muscles' lever arms).
    d : the device (volumes, contraction, air).
    end : ``(p_bar, theta_rad)`` after the last tick, when known; else the last
        tick draws nothing.
    p_cmd_bar : the valve's commanded pressure at each tick, when known: it says
        when the muscle is vented (module docstring); else the pressure does.

    Returns
    -------
    The increment from tick ``k`` to ``k+1`` booked at tick ``k`` (the command of
    tick ``k`` drew it).
    """
    return _muscle_ticks(p_bar, theta_rad, muscle, p, d, end, p_cmd_bar).air_NL(_growth(d))


def muscle_ticks(p_bar: np.ndarray, theta_rad: np.ndarray, muscle: int, p: ModelParams,
                 d: DeviceSettings, *, p_cmd_bar: np.ndarray | None = None) -> _Ticks:
    """One muscle's ticks, whose ``air_NL(growth)`` gives its air per tick (NL) at any
    volume growth ``V_max / V_rest`` (the device's other settings kept): the traces
    are read once for every growth (:func:`muscle_air_ticks_NL`'s arguments)."""
    return _muscle_ticks(p_bar, theta_rad, muscle, p, d, None, p_cmd_bar)


def volume_growth(d: DeviceSettings) -> float:
    """The device's volume growth, ``V_max / V_rest``."""
    return _growth(d)


def muscle_air_NL(p_bar: np.ndarray, theta_rad: np.ndarray, muscle: int, p: ModelParams,
                  d: DeviceSettings, *, end: tuple[float, float] | None = None) -> float:
    """Total normal litres one muscle draws over the traces (:func:`muscle_air_ticks_NL`)."""
    return float(muscle_air_ticks_NL(p_bar, theta_rad, muscle, p, d, end=end).sum())


def trajectory_air_mass_kg(tr, d: DeviceSettings) -> np.ndarray:
    """Air mass per tick of both muscles ``(n, 2)``, kg, of a simulated run
    (:class:`exolog.dynamics.simulate.Trajectory`: its true pressures and angle).

    A tick's pressure rise is the kernel's own (summed over its substeps; within a
    tick the pressure moves one way), its fall the next tick's pressure less this
    one's: at a constant volume this is the kernel's air to the last bit. The angle
    after the last tick is the last one moved on at the last speed.
    """
    p = tr.params
    n = len(tr.theta_rad)
    out = np.zeros((n, 2))
    if n == 0:
        return out
    th_end = np.array([tr.theta_rad[-1] + tr.omega_rad_s[-1] * p.sample_time_s])
    for i in range(2):
        pb = np.asarray(tr.p_bar[:, i], dtype=np.float64)
        rise = np.asarray(tr.pressure_rise_bar[:, i], dtype=np.float64)
        dp = np.where(rise > 0.0, rise, np.minimum(_next(pb, None) - pb, 0.0))
        t = _Ticks(pb, dp, muscle_strain(tr.theta_rad, i + 1, p, d),
                   float(muscle_strain(th_end, i + 1, p, d)[0]), d,
                   commanded_pressure_bar(tr.u[:, i], p))
        out[:, i] = air_mass_kg(t.rise_bar(_growth(d)), d)
    return out


def trajectory_air_ticks_NL(tr, d: DeviceSettings) -> np.ndarray:
    """Normal litres per tick of both muscles ``(n, 2)`` of a simulated run
    (:func:`trajectory_air_mass_kg`)."""
    return np.asarray(normal_litres(trajectory_air_mass_kg(tr, d), d))
