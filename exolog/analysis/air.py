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


def _rise_bar(p_bar: np.ndarray, ratio: np.ndarray, d: DeviceSettings,
              p_end_bar: float | None, ratio_end: float | None) -> np.ndarray:
    """Positive increments of ``p_abs r`` per tick in bar (of the rest volume).

    ``Δ(p_abs r) = r[k+1] Δp + p_abs[k] Δr``: with ``r ≡ 1`` this is ``Δp`` to the
    last bit, the constant-volume model. The volume term is left out while the muscle
    is vented (see :data:`VENTED_BAR`).
    """
    p = np.asarray(p_bar, dtype=np.float64)
    r = np.asarray(ratio, dtype=np.float64)
    n = len(p)
    rise = np.zeros(n)
    if n == 0:
        return rise
    p_next = np.empty(n)
    r_next = np.empty(n)
    p_next[:-1], r_next[:-1] = p[1:], r[1:]
    p_next[-1] = p[-1] if p_end_bar is None else p_end_bar
    r_next[-1] = r[-1] if ratio_end is None else ratio_end
    dr = r_next - r
    pressurised = np.maximum(p, p_next) > VENTED_BAR
    d_m = r_next * (p_next - p) + np.where(pressurised, (p + d.p_atm_bar) * dr, 0.0)
    return np.maximum(d_m, 0.0)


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
    th = np.asarray(theta_rad, dtype=np.float64)
    ratio = volume_ratio(muscle_strain(th, muscle, p, d), d)
    p_end = r_end = None
    if end is not None:
        p_end = float(end[0])
        r_end = float(volume_ratio(muscle_strain(np.array([end[1]]), muscle, p, d), d)[0])
    rise = _rise_bar(p_bar, ratio, d, p_end, r_end)
    return np.asarray(normal_litres(air_mass_kg(rise, d), d))


def muscle_air_NL(p_bar: np.ndarray, theta_rad: np.ndarray, muscle: int, p: ModelParams,
                  d: DeviceSettings, *, end: tuple[float, float] | None = None) -> float:
    """Total normal litres one muscle draws over the traces (:func:`muscle_air_ticks_NL`)."""
    return float(muscle_air_ticks_NL(p_bar, theta_rad, muscle, p, d, end=end).sum())


def trajectory_air_ticks_NL(tr, d: DeviceSettings) -> np.ndarray:
    """Air per tick of both muscles ``(n, 2)``, NL, of a simulated run
    (:class:`exolog.dynamics.simulate.Trajectory`, its true pressures and angle).

    The state after the last tick is not stored; its pressure is the last one plus
    the kernel's own rise over that tick (a fall there is not seen), its angle the
    last one moved on at the last speed.
    """
    p = tr.params
    ts = p.sample_time_s
    n = len(tr.theta_rad)
    out = np.zeros((n, 2))
    if n == 0:
        return out
    th_end = float(tr.theta_rad[-1] + tr.omega_rad_s[-1] * ts)
    for i in range(2):
        pb = tr.p_bar[:, i]
        end = (float(pb[-1] + tr.pressure_rise_bar[-1, i]), th_end)
        out[:, i] = muscle_air_ticks_NL(pb, tr.theta_rad, i + 1, p, d, end=end)
    return out
