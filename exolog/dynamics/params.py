"""Parameters of the elbow joint model (docs/model.md) and their one kernel layout.

:class:`ModelParams` holds the physics of a joint with its load (units in every
field name); :meth:`ModelParams.as_vector` packs it for the compiled kernels at the
named positions below (``pv[J]``, never a bare number). The equations themselves
are in :mod:`exolog.dynamics.plant`.

Conventions (docs/model.md, where the paper is silent or inconsistent):

* ``J = I_cm + m l^2 + Mp Lm^2``: the load counts as a point mass at ``Lm``.
* ``tau_g = gravity_sign * (Mp Lm + m l) g sin(theta)`` with ``gravity_sign = -1``
  by default (gravity opposes flexion); ``+1`` reproduces eq. (3) literally.
* Muscles only pull, ``F_i = k_i p_i`` (or the McKibben model), with the gauge
  pressure following its command through a dead time and a first-order lag
  ``tau_p``; the motor applies ``k_m u3``, bounded by ``tau_max``.
* The joint's geometry (``joint_geometry``): ``lever``, the paper's, where muscle i
  pulls with the moment arm ``L_i sin(theta)`` and only on its side of ``theta0``;
  or ``pulley``, where both muscles pull over pulleys of radius ``R_i`` at every
  angle, torque ``R1 F1 - R2 F2``. :func:`exolog.dynamics.plant.muscle_geometry`
  is the one function of the angle and the geometry that every tier uses.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigError
from ..model import BY_NAME
from ..model.limits import MODEL as MODEL_RANGES, first_outside

if TYPE_CHECKING:
    from ..io.logformat import SessionInfo

G_M_S2 = 9.80665


@dataclass(frozen=True)
class ModelParams:
    """Physical parameters of one elbow joint with its load.

    Field names carry their units. Defaults are the paper's (section V-A) with the
    hardware's 10 ms sample time, and the default device for the muscles and
    the motor. ``inertia_kgm2`` and ``gravity_moment_Nm`` are ``None`` unless an
    identification fixed them; then they override the values derived from masses
    and lengths (only ``J`` is identifiable from motion, docs/model.md).
    """

    sample_time_s: float = 0.01
    forearm_inertia_cm_kgm2: float = 0.0469
    forearm_mass_kg: float = 0.2
    forearm_com_m: float = 0.18
    load_kg: float = 5.0
    load_arm_m: float = 0.35
    muscle1_arm_m: float = 0.0532
    muscle2_arm_m: float = 0.0532
    theta0_rad: float = math.radians(20.0)
    viscous_friction_Nms: float = 0.010
    coulomb_friction_Nm: float = 0.0
    muscle1_gain_N_per_bar: float = 500.0
    muscle2_gain_N_per_bar: float = 500.0
    muscle_nominal_gain_N_per_bar: float = 500.0
    supply_pressure_bar: float = 6.0
    pressure_time_constant_s: float = 0.0
    motor_gain: float = 1.0
    motor_torque_max_Nm: float = 28.0
    gravity_sign: int = -1
    gravity_m_s2: float = G_M_S2
    inertia_kgm2: float | None = None
    gravity_moment_Nm: float | None = None
    # Device physics for any load: the forearm's own inertia about the joint
    # (I_cm + m l^2) and its own gravity moment (m l g), when identified.
    forearm_inertia_kgm2: float | None = None
    forearm_gravity_moment_Nm: float | None = None
    # A constant torque the actuators supply on top of the load, on the side of
    # friction (a current-sensor offset, cable preload): J dω = … − τ0.
    torque_offset_Nm: float = 0.0
    # Muscle force: "linear" is the paper's F = k p; "mckibben" is
    # F = k p ((1 − ε)² − β)/(1 − β), ε = ε0 + c·(travel that shortens the muscle).
    muscle_model: str = "linear"
    muscle_beta: float = 0.0
    muscle_contraction_per_rad: float = 0.0
    muscle_precontraction: float = 0.0
    # Valve dead time before the pressure starts to follow its command (whole ticks).
    valve_dead_time_s: float = 0.0
    # The joint's geometry (JOINT_GEOMETRIES): "lever", the paper's (arms L_i sin θ,
    # each muscle gated at theta0), or "pulley" (radii R_i, both muscles always
    # acting). The radii serve a pulley only; by default the paper's lever arm, so
    # that a pulley's torque equals the lever's at 90°.
    joint_geometry: str = "lever"
    muscle1_pulley_radius_m: float = 0.0532
    muscle2_pulley_radius_m: float = 0.0532

    def __post_init__(self) -> None:
        positive = (
            "sample_time_s", "forearm_mass_kg", "forearm_com_m", "load_arm_m",
            "muscle1_arm_m", "muscle2_arm_m", "muscle1_pulley_radius_m",
            "muscle2_pulley_radius_m", "muscle_nominal_gain_N_per_bar",
            "supply_pressure_bar", "motor_torque_max_Nm", "gravity_m_s2",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be a positive number, got {value!r}")
        non_negative = (
            "forearm_inertia_cm_kgm2", "load_kg", "viscous_friction_Nms",
            "coulomb_friction_Nm", "muscle1_gain_N_per_bar", "muscle2_gain_N_per_bar",
            "pressure_time_constant_s", "motor_gain",
        )
        for name in non_negative:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} must be a number >= 0, got {value!r}")
        if not (isinstance(self.torque_offset_Nm, (int, float))
                and math.isfinite(self.torque_offset_Nm)):
            raise ConfigError(f"torque_offset_Nm must be a finite number, got {self.torque_offset_Nm!r}")
        if self.muscle_model not in MUSCLE_MODELS:
            raise ConfigError(
                f"muscle_model must be one of {', '.join(MUSCLE_MODELS)}, got {self.muscle_model!r}")
        for name in ("muscle_beta", "muscle_contraction_per_rad", "muscle_precontraction",
                     "valve_dead_time_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} must be a number >= 0, got {value!r}")
        if self.joint_geometry not in JOINT_GEOMETRIES:
            raise ConfigError(f"joint_geometry must be one of {', '.join(JOINT_GEOMETRIES)}, "
                              f"got {self.joint_geometry!r}")
        if not self.muscle_beta < 1.0:
            raise ConfigError(f"muscle_beta must be below 1, got {self.muscle_beta!r}")
        if self.gravity_sign not in (-1, 1):
            raise ConfigError(f"gravity_sign must be -1 or +1, got {self.gravity_sign!r}")
        for name in ("inertia_kgm2", "forearm_inertia_kgm2"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, (int, float))
                                          and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be positive, got {value!r}")
        for name in ("gravity_moment_Nm", "forearm_gravity_moment_Nm"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, (int, float))
                                          and math.isfinite(value)):
                raise ConfigError(f"{name} must be a finite number, got {value!r}")
        # Beyond the signs, the physical ranges: 1e300 m arms overflow every kernel.
        msg = first_outside({name: getattr(self, name) for name in MODEL_RANGES},
                            MODEL_RANGES)
        if msg:
            raise ConfigError(msg)

    # -- derived quantities -------------------------------------------------------
    @property
    def J_kgm2(self) -> float:
        """Total inertia about the joint axis, ``I_cm + m l^2 + Mp Lm^2`` unless fixed."""
        if self.inertia_kgm2 is not None:
            return float(self.inertia_kgm2)
        return self.forearm_own_inertia_kgm2 + self.load_kg * self.load_arm_m**2

    @property
    def forearm_own_inertia_kgm2(self) -> float:
        """The forearm's inertia about the joint, without the load."""
        if self.forearm_inertia_kgm2 is not None:
            return float(self.forearm_inertia_kgm2)
        return self.forearm_inertia_cm_kgm2 + self.forearm_mass_kg * self.forearm_com_m**2

    @property
    def gravity_torque_max_Nm(self) -> float:
        """``(Mp Lm + m l) g``, the gravity moment at 90°, unless fixed."""
        if self.gravity_moment_Nm is not None:
            return float(self.gravity_moment_Nm)
        own = (self.forearm_gravity_moment_Nm if self.forearm_gravity_moment_Nm is not None
               else self.forearm_mass_kg * self.forearm_com_m * self.gravity_m_s2)
        return own + self.load_kg * self.load_arm_m * self.gravity_m_s2

    @property
    def muscle_arms_m(self) -> tuple[float, float]:
        """Each muscle's arm constant: its lever arm ``L_i`` (lever) or pulley radius ``R_i``.

        The moment arm is this times the geometry's factor of the angle
        (:func:`exolog.dynamics.plant.muscle_geometry`): ``sin(theta)`` or 1.
        """
        if self.joint_geometry == "pulley":
            return float(self.muscle1_pulley_radius_m), float(self.muscle2_pulley_radius_m)
        return float(self.muscle1_arm_m), float(self.muscle2_arm_m)

    @property
    def muscle_force_max_N(self) -> float:
        """Largest force a muscle can be commanded: ``k_nom * p_supply``."""
        return self.muscle_nominal_gain_N_per_bar * self.supply_pressure_bar

    def replace(self, **changes: Any) -> "ModelParams":
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def paper(cls, **changes: Any) -> "ModelParams":
        """The paper's simulation set-up (section V-A): ``ts = 0.05 s``, instant muscles."""
        return cls(sample_time_s=0.05, theta0_rad=math.radians(20.0)).replace(**changes)

    def as_vector(self) -> np.ndarray:
        """Parameters packed for the compiled kernels, in the layout named below."""
        v = np.zeros(N_PARAMS, dtype=np.float64)
        v[TS] = self.sample_time_s
        v[J] = self.J_kgm2
        v[B] = self.viscous_friction_Nms
        v[FC] = self.coulomb_friction_Nm
        v[TAU0] = self.torque_offset_Nm
        v[TAUG] = self.gravity_sign * self.gravity_torque_max_Nm
        v[L1] = self.muscle1_arm_m
        v[L2] = self.muscle2_arm_m
        v[THETA0] = self.theta0_rad
        v[K1] = self.muscle1_gain_N_per_bar
        v[K2] = self.muscle2_gain_N_per_bar
        v[KNOM] = self.muscle_nominal_gain_N_per_bar
        v[PSUP] = self.supply_pressure_bar
        v[TAUP] = self.pressure_time_constant_s
        v[DEAD] = self.valve_dead_time_s
        v[KM] = self.motor_gain
        v[TAUMAX] = self.motor_torque_max_Nm
        v[MUSCLE_MODEL] = MUSCLE_MODELS.index(self.muscle_model)
        v[BETA] = self.muscle_beta
        v[CPR] = self.muscle_contraction_per_rad
        v[EPS0] = self.muscle_precontraction
        v[JOINT] = JOINT_GEOMETRIES.index(self.joint_geometry)
        v[R1] = self.muscle1_pulley_radius_m
        v[R2] = self.muscle2_pulley_radius_m
        return v


#: Muscle force models, in the order of their code in the kernel vector.
MUSCLE_MODELS = ("linear", "mckibben")
#: Joint geometries, in the order of their code in the kernel vector (``pv[JOINT]``): the
#: parameter table's choices, so a reader of logs (below this layer) checks the same list.
JOINT_GEOMETRIES: tuple[str, ...] = tuple(BY_NAME["joint_geometry"].choices or ())
#: The fields that describe the joint's geometry beyond the session's lever arms (the
#: device file's, or the log's ``/exo/session`` record of a pulley).
JOINT_FIELDS = ("joint_geometry", "muscle1_pulley_radius_m", "muscle2_pulley_radius_m")

# -- the kernel parameter layout ---------------------------------------------------------
# One vector, named positions: every compiled kernel indexes the parameters by these
# module constants (the C kernels by the same names in exolog/_native/params.h, which a
# test checks against these), never by bare numbers. JOINT holds the joint's geometry,
# R1 and R2 a pulley's radii (L1 and L2 a lever's arms).
(TS, J, B, FC, TAU0, TAUG, L1, L2, THETA0, K1, K2, KNOM, PSUP, TAUP, DEAD, KM, TAUMAX,
 MUSCLE_MODEL, BETA, CPR, EPS0, JOINT, R1, R2) = range(24)
N_PARAMS = 24

def session_params(info: "SessionInfo", base: ModelParams | None = None) -> ModelParams:
    """Model parameters with a session's load, geometry, ``theta0`` and sample time.

    Parameters
    ----------
    info : the log's session facts (``/exo/session``).
    base : the physics to put them on; the defaults if None.
    """
    g = info.geometry
    return (base or ModelParams()).replace(
        load_kg=info.load_kg, theta0_rad=info.theta0_rad, sample_time_s=info.sample_time_s,
        muscle1_arm_m=g.L1_m, muscle2_arm_m=g.L2_m, load_arm_m=g.Lm_m,
        forearm_com_m=g.l_m, forearm_mass_kg=g.m_kg,
        **(info.joint.model_changes() if info.joint is not None else {}),
    )


#: Field names a parameters file may set in its ``[model]`` table.
MODEL_FIELDS = tuple(f.name for f in dataclasses.fields(ModelParams))
