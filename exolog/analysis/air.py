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
    contraction (the device's geometry: :meth:`DeviceSettings.muscle_contraction`).
A vented muscle
    Below :data:`VENTED_BAR` (gauge) a muscle is open to the exhaust: a volume change
    there draws from (or vents to) the atmosphere, not the tanks, and is not counted.
    A pressure rise is always counted.

The traces given here are taken as noise-free (a simulation, or the energy
estimator's filtered pressure and angle): the positive increments of a noisy trace
count its noise as air.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ..dynamics.params import ModelParams
from .device import DeviceSettings, air_mass_kg, normal_litres

#: Braid angle at rest of the muscles' braided part (an ideal braid: 20-25 deg), deg.
BRAID_ANGLE_DEG = 22.5
#: Gauge pressure under which a muscle is open to the exhaust (its valve's dead zone and
#: the sensor's noise band), bar.
VENTED_BAR = 0.05


def _braid(eps: np.ndarray | float, cos_a0: float) -> np.ndarray | float:
    """``sin² α cos α`` of an ideal braid at contraction ``eps`` (unnormalised volume)."""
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

    The one place the air model asks the joint's geometry: ``p``'s lever arm of that
    muscle through :meth:`DeviceSettings.muscle_contraction`.
    """
    arm = p.muscle1_arm_m if muscle == 1 else p.muscle2_arm_m
    return d.muscle_contraction(np.asarray(theta_rad, dtype=np.float64), arm, muscle)


def muscle_volume_L(strain: np.ndarray | float, d: DeviceSettings) -> np.ndarray:
    """A muscle's inner volume (tube not included) at contraction ``strain``, L.

    See the module docstring: the braid's shape between the device's two volumes;
    the contraction clipped to ``[0, muscle_max_contraction]``.
    """
    v0, v1 = d.muscle_volume_L, d.muscle_volume_contracted_L
    eps = np.clip(np.asarray(strain, dtype=np.float64), 0.0, d.muscle_max_contraction)
    if v1 == v0:
        return np.full_like(eps, v0)
    c0 = math.cos(braid_angle_rad(v1 / v0, d.muscle_max_contraction))
    g0, g1 = float(_braid(0.0, c0)), float(_braid(d.muscle_max_contraction, c0))
    return v0 + (v1 - v0) * (_braid(eps, c0) - g0) / (g1 - g0)


def volume_ratio(strain: np.ndarray, d: DeviceSettings) -> np.ndarray:
    """Air volume (muscle plus tube) over its value at rest: 1 for a constant volume."""
    tube = d.tube_dead_volume_L
    return (muscle_volume_L(strain, d) + tube) / (d.muscle_volume_L + tube)


def _rise_bar(p_bar: np.ndarray, dp_bar: np.ndarray, ratio: np.ndarray,
              ratio_next: np.ndarray, d: DeviceSettings) -> np.ndarray:
    """Positive increments of ``p_abs r`` over each tick in bar (of the rest volume).

    ``Δ(p_abs r) = r[k+1] Δp + p_abs[k] Δr``: with ``r ≡ 1`` this is ``Δp`` to the
    last bit, the constant-volume model. The volume term is left out while the muscle
    is vented (see :data:`VENTED_BAR`).
    """
    p = np.asarray(p_bar, dtype=np.float64)
    dp = np.asarray(dp_bar, dtype=np.float64)
    dr = ratio_next - ratio
    pressurised = np.maximum(p, p + dp) > VENTED_BAR
    d_m = ratio_next * dp + np.where(pressurised, (p + d.p_atm_bar) * dr, 0.0)
    return np.maximum(d_m, 0.0)


def _next(x: np.ndarray, last: float | None) -> np.ndarray:
    """``x`` one tick on: ``x[k+1]``, and ``last`` (default ``x[-1]``) after the end."""
    out = np.empty(len(x))
    if len(x):
        out[:-1] = x[1:]
        out[-1] = x[-1] if last is None else last
    return out


def _ratios(theta_rad: np.ndarray, muscle: int, p: ModelParams, d: DeviceSettings,
            theta_end: float | None) -> tuple[np.ndarray, np.ndarray]:
    th = np.asarray(theta_rad, dtype=np.float64)
    r = volume_ratio(muscle_strain(th, muscle, p, d), d)
    r_end = None if theta_end is None else float(
        volume_ratio(muscle_strain(np.array([theta_end]), muscle, p, d), d)[0])
    return r, _next(r, r_end)


def muscle_air_ticks_NL(p_bar: np.ndarray, theta_rad: np.ndarray, muscle: int,
                        p: ModelParams, d: DeviceSettings, *,
                        end: tuple[float, float] | None = None) -> np.ndarray:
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

    Returns
    -------
    The increment from tick ``k`` to ``k+1`` booked at tick ``k`` (the command of
    tick ``k`` drew it).
    """
    pb = np.asarray(p_bar, dtype=np.float64)
    r, r_next = _ratios(theta_rad, muscle, p, d, None if end is None else end[1])
    dp = _next(pb, None if end is None else float(end[0])) - pb
    return np.asarray(normal_litres(air_mass_kg(_rise_bar(pb, dp, r, r_next, d), d), d))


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
    th_end = float(tr.theta_rad[-1] + tr.omega_rad_s[-1] * p.sample_time_s)
    for i in range(2):
        pb = np.asarray(tr.p_bar[:, i], dtype=np.float64)
        rise = np.asarray(tr.pressure_rise_bar[:, i], dtype=np.float64)
        dp = np.where(rise > 0.0, rise, np.minimum(_next(pb, None) - pb, 0.0))
        r, r_next = _ratios(tr.theta_rad, i + 1, p, d, th_end)
        out[:, i] = air_mass_kg(_rise_bar(pb, dp, r, r_next, d), d)
    return out


def trajectory_air_ticks_NL(tr, d: DeviceSettings) -> np.ndarray:
    """Normal litres per tick of both muscles ``(n, 2)`` of a simulated run
    (:func:`trajectory_air_mass_kg`)."""
    return np.asarray(normal_litres(trajectory_air_mass_kg(tr, d), d))
