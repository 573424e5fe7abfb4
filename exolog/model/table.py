"""Every parameter exolog knows, once, with its metadata: the one parameter table.

Each :class:`Parameter` row says a quantity's name (its unit in the name), unit,
default, physical range, fit bounds, kind, whether ``exolog identify`` fits it,
its description and its old names. The containers that hold the values are
built from these rows or checked against them (``tests/test_parameter_table.py``):

* :class:`exolog.dynamics.params.ModelParams` (rows ``"model" in containers``),
  its kernel layout (``kernel``: the slot in ``as_vector`` and
  ``exolog/_native/params.h``);
* :class:`exolog.dynamics.physics.DeviceParams`' ``SESSION_FACTS`` and ``PHYSICS``
  (the kinds), the parameters file's schema ``schemas/exolog.Params.json``;
* :class:`exolog.dynamics.device.DeviceSettings` (``"device" in containers``), its
  file comments (``_DOC``, built from :func:`device_doc`) and the schema
  ``schemas/exolog.Device.json``;
* the session's :class:`exolog.io.logformat.Geometry` and facts (``session_key``:
  the key in the log's ``/exo/session`` message, log format v1);
* :mod:`exolog.model.limits` (built from :func:`ranges`), identify's ``UNITS``,
  ``LOWER``, ``UPPER`` and ``TYPICAL`` (built from :func:`fit_table`);
* the controllers' settings, ``CONTROLLER_PARAMS`` (rows with ``controller``).

``python -m exolog.model`` writes the two schemas and ``docs/parameters.md`` from
this table; the test fails when a file on disk differs from what it would write.

Adding a parameter
------------------
Add one row below, in the group of its kind, then the field with the same name and
default to the dataclass that holds it, and run ``python -m exolog.model``. The
ranges, the device file's comments, identify's bounds, the schemas and the docs
follow from the row; ``pytest tests/test_parameter_table.py`` says what still
disagrees. A parameter identify fits gets ``fit=Fit(typical, lower, upper)`` and its
place in identify's ``PARAM_NAMES``. A value need not be a number: ``value_type="string"`` with ``choices``
(a chemistry), ``"boolean"``, ``"integer"``, or ``"pairs"`` (a list of
``(x, y)`` pairs, a curve), for example::

    Parameter("battery_ocv_curve", "V", ((0.0, 21.0), (1.0, 25.2)), DEVICE_SETTING,
              "open-circuit voltage against state of charge", value_type="pairs",
              containers=("device",), section="battery")
    Parameter("battery_chemistry", "", "li-ion", DEVICE_SETTING, "cell chemistry",
              value_type="string", choices=("li-ion", "lifepo4"), containers=("device",))

Renaming a parameter: give the row the new name and ``aliases=(Alias("old", where),)``
where ``where`` is the file table that still reads the old name (``"params"`` for a
parameters file's ``[model]``, ``"uncertainty"``, ``"device"``) or ``"attribute"``
for a Python property that names the same quantity. The readers map an old name
to the new one with a warning: :func:`file_aliases`.

The log's own keys (``geometry.L1_m`` for ``muscle1_arm_m``) belong to log format
v1, which loggers write; they are not old names but the format's, mapped to the one
name by ``session_key``. Renaming them is a new log format.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

from .range import Range

# -- kinds --------------------------------------------------------------------------------
#: A fact of one session, from its log (or task): never from a parameters file.
SESSION_FACT = "session fact"
#: A total that depends on the session's load; a parameters file holds its device part.
SESSION_TOTAL = "session total"
#: Physics of the device for any load: identified, or stated in a parameters file.
DEVICE_PHYSICS = "device physics"
#: A setting of the device's hardware, from a device file.
DEVICE_SETTING = "device setting"
#: A setting of a controller (a task's ``[controller.NAME]``, a log's controller_params).
CONTROLLER_SETTING = "controller setting"
KINDS = (SESSION_FACT, SESSION_TOTAL, DEVICE_PHYSICS, DEVICE_SETTING, CONTROLLER_SETTING)

#: Containers a row can be in: ModelParams, DeviceSettings, the log's session facts, a
#: controller's settings (exolog.dynamics.controllers.CONTROLLER_PARAMS).
CONTAINERS = ("model", "device", "session", "controller")
#: File tables that may still read an old name, and the Python attribute aliases.
ALIAS_PLACES = ("params", "uncertainty", "device", "attribute")
VALUE_TYPES = ("number", "integer", "boolean", "string", "pairs")
#: Marks "the same as the row's" for the device file's default and range.
SAME: Any = "__same__"


@dataclass(frozen=True)
class Fit:
    """Bounds and scale of a parameter ``exolog identify`` fits.

    ``lower`` / ``upper`` None: identify's defaults (0 and +inf); ``typical`` is the
    scale of the parameter's step and tolerance.
    """

    typical: float
    lower: float | None = None
    upper: float | None = None


@dataclass(frozen=True)
class Alias:
    """An old name of a parameter, and where it is still read (:data:`ALIAS_PLACES`)."""

    name: str
    where: str


@dataclass(frozen=True)
class Parameter:
    """One parameter: a row of the table.

    Attributes
    ----------
    name : the one name, unit in it (``load_arm_m``).
    unit : the unit as printed (``"kg·m²"``); ``"1"`` dimensionless, ``""`` not a number.
    default : the default value; None where it is derived (``none_means`` says how).
    kind : one of :data:`KINDS`.
    description : one line; for a device setting, the comment ``exolog device`` prints.
    limits : the physical range, without a unit (the row's is added by :attr:`range`).
    containers : where the value is held (:data:`CONTAINERS`).
    fit : identify's bounds, for a parameter it fits; :attr:`identifiable` follows.
    aliases : old names (:class:`Alias`).
    value_type, choices : a value that is not a float (:data:`VALUE_TYPES`).
    kernel : the slot name in the kernel parameter vector (``J`` for ``pv[J]``).
    session_key : the key in the log's ``/exo/session`` message (``geometry.L1_m``).
    symbol : the symbol of docs/model.md and the paper.
    assumed : a default the paper does not give (``*`` in the device file).
    section : the device file's section title that starts before this setting.
    device_default, device_range : the device file's, where they differ from the row's.
    words : strings the device file takes for this setting, and the value each means.
    none_means : what a None default stands for (docs and schemas).
    details : more words for the schemas and docs, after the description.
    device_part : for a session total, the device physics row it is stored as.
    controller : for a controller setting, the controller; the row's name is
        ``controller.setting`` (two laws may give one setting name different meanings).
    """

    name: str
    unit: str
    default: Any
    kind: str
    description: str
    limits: Range | None = None
    containers: tuple[str, ...] = ("model",)
    fit: Fit | None = None
    aliases: tuple[Alias, ...] = ()
    value_type: str = "number"
    choices: tuple[Any, ...] = ()
    kernel: str | None = None
    session_key: str | None = None
    symbol: str = ""
    assumed: bool = False
    section: str = ""
    device_default: Any = SAME
    device_range: Any = SAME
    words: Mapping[str, Any] = field(default_factory=dict)
    none_means: str = ""
    details: str = ""
    device_part: str | None = None
    controller: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"{self.name}: kind {self.kind!r} is not one of {KINDS}")
        if self.value_type not in VALUE_TYPES:
            raise ValueError(f"{self.name}: value_type {self.value_type!r} is not one of "
                             f"{VALUE_TYPES}")
        bad = set(self.containers) - set(CONTAINERS)
        if bad:
            raise ValueError(f"{self.name}: unknown containers {sorted(bad)}")
        for a in self.aliases:
            if a.where not in ALIAS_PLACES:
                raise ValueError(f"{self.name}: alias {a.name} in unknown place {a.where!r}")

    @property
    def setting(self) -> str:
        """The name within its controller's settings (the name, for other rows)."""
        return self.name.split(".", 1)[1] if self.controller else self.name

    @property
    def identifiable(self) -> bool:
        """Whether ``exolog identify`` fits it (it has fit bounds)."""
        return self.fit is not None

    @property
    def range_unit(self) -> str:
        """The unit a range message prints (none for a dimensionless value)."""
        return "" if self.unit == "1" else self.unit

    @property
    def range(self) -> Range | None:
        """The physical range, with the unit."""
        if self.limits is None:
            return None
        return dataclasses.replace(self.limits, unit=self.range_unit)

    @property
    def device_file_default(self) -> Any:
        """The default of the device file's setting."""
        return self.default if self.device_default is SAME else self.device_default

    @property
    def device_file_range(self) -> Range | None:
        """The device file's range of this setting."""
        if self.device_range is SAME:
            return self.range
        return dataclasses.replace(self.device_range, unit=self.range_unit)

    @property
    def comment(self) -> str:
        """The device file's comment: the description, ``*`` for an assumed default."""
        return self.description + (" *" if self.assumed else "")


def _r(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> Range:
    return Range(lo, hi, "", lo_open, hi_open)


# The shared ranges: every length, arm, mass, angle and sample time exolog reads.
LENGTH = _r(0.0, 2.0, lo_open=True)
ARM = _r(0.0, 0.5, lo_open=True)
MASS = _r(0.0, 50.0, lo_open=True)
ANGLE = _r(-math.pi, math.pi)
SAMPLE_TIME = _r(1e-4, 1.0)
#: A forearm's own inertia about the elbow is about 0.01-0.1 kg·m²; below 1e-4
#: (100 g at 3 cm) the joint is no arm, and its simulation diverges at any ts.
INERTIA = _r(1e-4, 1e3)
MOMENT = _r(-1e4, 1e4)
FRACTION = _r(0.0, 1.0, lo_open=True)

WEIGHT = _r(0.0, math.inf)
#: A weight that must be positive (an actuator with no cost has no finite command).
POSITIVE_WEIGHT = _r(0.0, math.inf, lo_open=True)


def _ctl(controller: str, setting: str, unit: str, default: Any, description: str,
         **kw: Any) -> Parameter:
    """A controller setting's row (controllers refuse a negative number)."""
    kw.setdefault("limits", WEIGHT if not kw.get("choices") else None)
    return Parameter(f"{controller}.{setting}", unit, default, CONTROLLER_SETTING, description,
                     containers=("controller",), controller=controller, **kw)
_IDENTIFY = {"identify": None}

#: The table. Order matters: the ranges are checked (and the first value outside
#: named) in this order, and docs/parameters.md lists the rows in it.
PARAMETERS: tuple[Parameter, ...] = (
    # -- session facts (the log's /exo/session, a task) ---------------------------------
    Parameter("load_kg", "kg", 5.0, SESSION_FACT, "mass of the load in the hand",
              _r(0.0, 50.0), ("model", "session"), session_key="load_kg", symbol="Mp"),
    Parameter("theta0_rad", "rad", math.radians(20.0), SESSION_FACT,
              "angle where the controller switches from one muscle to the other", ANGLE,
              ("model", "session"), kernel="THETA0", session_key="theta0_rad", symbol="θ0"),
    Parameter("sample_time_s", "s", 0.01, SESSION_FACT, "the controller's sample time",
              SAMPLE_TIME, ("model", "session"), kernel="TS", session_key="sample_time_s",
              symbol="ts"),
    Parameter("muscle1_arm_m", "m", 0.0532, SESSION_FACT, "lever arm of muscle 1 (flexor)",
              ARM, ("model", "session"), kernel="L1", session_key="geometry.L1_m",
              symbol="L1"),
    Parameter("muscle2_arm_m", "m", 0.0532, SESSION_FACT, "lever arm of muscle 2 (extensor)",
              ARM, ("model", "session"), kernel="L2", session_key="geometry.L2_m",
              symbol="L2"),
    Parameter("load_arm_m", "m", 0.35, SESSION_FACT, "distance from the elbow to the load",
              LENGTH, ("model", "session"), session_key="geometry.Lm_m", symbol="Lm"),
    Parameter("forearm_com_m", "m", 0.18, SESSION_FACT,
              "distance from the elbow to the forearm's centre of mass", LENGTH,
              ("model", "session"), session_key="geometry.l_m", symbol="l"),
    Parameter("forearm_mass_kg", "kg", 0.2, SESSION_FACT, "mass of the forearm (with the brace)",
              MASS, ("model", "session"), session_key="geometry.m_kg", symbol="m"),
    # -- session totals (derived from facts and physics, or fixed by identification) ----
    Parameter("inertia_kgm2", "kg·m²", None, SESSION_TOTAL,
              "the session's whole inertia about the joint: the forearm's plus load·Lm²",
              INERTIA, kernel="J", symbol="J", fit=Fit(0.01, lower=1e-5),
              aliases=(Alias("J_kgm2", "attribute"),), none_means="derived from the geometry",
              device_part="forearm_inertia_kgm2"),
    Parameter("gravity_moment_Nm", "N·m", None, SESSION_TOTAL,
              "the session's gravity moment at 90°, (Mp Lm + m l) g", MOMENT, kernel="TAUG",
              symbol="G", fit=Fit(0.1), aliases=(Alias("gravity_torque_max_Nm", "attribute"),),
              none_means="derived from the geometry", device_part="forearm_gravity_moment_Nm",
              details="the kernel's slot holds gravity_sign times it"),
    # -- device physics (a parameters file's [model]; identify) -------------------------
    Parameter("forearm_inertia_cm_kgm2", "kg·m²", 0.0469, DEVICE_PHYSICS,
              "the forearm's inertia about its centre of mass", _r(0.0, 10.0), symbol="I_cm"),
    Parameter("forearm_inertia_kgm2", "kg·m²", None, DEVICE_PHYSICS,
              "the forearm's own inertia about the joint, without the load", INERTIA,
              aliases=(Alias("inertia_kgm2", "uncertainty"),
                       Alias("forearm_own_inertia_kgm2", "attribute")),
              none_means="derived from the geometry"),
    Parameter("forearm_gravity_moment_Nm", "N·m", None, DEVICE_PHYSICS,
              "the forearm's own gravity moment at 90°, without the load", MOMENT,
              aliases=(Alias("gravity_moment_Nm", "uncertainty"),),
              none_means="derived from the geometry"),
    Parameter("viscous_friction_Nms", "N·m·s/rad", 0.010, DEVICE_PHYSICS, "viscous friction",
              _r(0.0, 1e3), kernel="B", symbol="b", fit=Fit(0.01)),
    Parameter("coulomb_friction_Nm", "N·m", 0.0, DEVICE_PHYSICS, "Coulomb friction",
              _r(0.0, 1e3), kernel="FC", symbol="f_c", fit=Fit(0.01, lower=-math.inf)),
    Parameter("torque_offset_Nm", "N·m", 0.0, DEVICE_PHYSICS,
              "constant torque on the side of friction (a sensor offset, cable preload)",
              _r(-1e3, 1e3), kernel="TAU0", symbol="τ0", fit=Fit(0.01, lower=-math.inf)),
    Parameter("muscle1_gain_N_per_bar", "N/bar", 500.0, DEVICE_PHYSICS,
              "muscle 1's force per gauge bar (at zero contraction)", _r(0.0, 1e5),
              kernel="K1", symbol="k1", fit=Fit(10.0)),
    Parameter("muscle2_gain_N_per_bar", "N/bar", 500.0, DEVICE_PHYSICS,
              "muscle 2's force per gauge bar (at zero contraction)", _r(0.0, 1e5),
              kernel="K2", symbol="k2", fit=Fit(10.0)),
    Parameter("muscle_model", "", "linear", DEVICE_PHYSICS,
              "muscle force: linear F = k p, or mckibben", value_type="string",
              choices=("linear", "mckibben"), kernel="MUSCLE_MODEL"),
    Parameter("pressure_time_constant_s", "s", 0.0, DEVICE_PHYSICS,
              "lag of a muscle's pressure behind its command", _r(0.0, 10.0), kernel="TAUP",
              symbol="τ_p", fit=Fit(0.001, lower=1e-4, upper=1.0)),
    Parameter("valve_dead_time_s", "s", 0.0, DEVICE_PHYSICS,
              "valve dead time before the pressure follows its command (whole ticks)",
              _r(0.0, 1.0), kernel="DEAD", fit=Fit(0.001)),
    Parameter("motor_gain", "1", 1.0, DEVICE_PHYSICS, "motor torque per commanded N·m",
              _r(0.0, 1e3), kernel="KM", symbol="k_m", fit=Fit(0.01)),
    Parameter("gravity_sign", "1", -1, DEVICE_PHYSICS,
              "-1: gravity opposes flexion; +1: the paper's eq. (3) literally",
              value_type="integer", choices=(-1, 1)),
    Parameter("gravity_m_s2", "m/s²", 9.80665, DEVICE_PHYSICS, "acceleration of gravity",
              _r(0.0, 100.0, lo_open=True), symbol="g"),
    # -- device settings (a device file) -------------------------------------------------
    Parameter("muscle_volume_L", "L", 0.25, DEVICE_SETTING,
              "inner volume of each muscle at rest (uncontracted), L",
              _r(0.0, 100.0, lo_open=True), ("device",), assumed=True, section="muscles"),
    Parameter("muscle_volume_at_max_contraction_L", "L", None, DEVICE_SETTING,
              'inner volume of each muscle at muscle_max_contraction, L, or "auto": 1.6 x '
              "muscle_volume_L", _r(0.0, 100.0, lo_open=True), ("device",), assumed=True,
              words={"auto": None}, none_means="auto",
              details="at least muscle_volume_L (equal: a constant volume); in between the "
                      "volume follows an ideal braid's shape (docs/energy.md)"),
    Parameter("tube_dead_volume_L", "L", 0.02, DEVICE_SETTING,
              "tube dead volume between valve and muscle, each, L", _r(0.0, 100.0),
              ("device",), assumed=True),
    Parameter("muscle_nominal_gain_N_per_bar", "N/bar", 500.0, DEVICE_SETTING,
              "nominal muscle gain k_nom (force per gauge bar), N/bar",
              _r(0.0, 1e5, lo_open=True), ("model", "device"), kernel="KNOM", symbol="k_nom",
              assumed=True),
    Parameter("supply_pressure_bar", "bar", 6.0, DEVICE_SETTING,
              "regulated supply pressure to the valves, gauge bar", _r(0.0, 50.0, lo_open=True),
              ("model", "device"), kernel="PSUP", symbol="p_sup", assumed=True),
    Parameter("muscle_max_pressure_bar", "bar", 6.0, DEVICE_SETTING,
              "rated pressure of a muscle (datasheet limit), gauge bar",
              _r(0.0, 50.0, lo_open=True), ("device",), assumed=True),
    Parameter("muscle_rest_length_m", "m", 0.25, DEVICE_SETTING,
              "length of a muscle at rest, uncontracted, m", LENGTH, ("device",), assumed=True),
    Parameter("muscle_max_contraction", "1", 0.25, DEVICE_SETTING,
              "largest rated contraction, fraction of the rest length", FRACTION, ("device",),
              assumed=True),
    Parameter("muscle_beta", "1", 0.0, DEVICE_PHYSICS,
              'McKibben beta, in [0, 1), or "identify" (params file or fit)',
              _r(0.0, 1.0, hi_open=True), ("model", "device"), kernel="BETA", symbol="β",
              fit=Fit(0.01, lower=0.0, upper=0.9), device_default=None, words=_IDENTIFY,
              details="the McKibben force F = k p ((1 - eps)^2 - beta)/(1 - beta); a device "
                      "file may fix it, else identify fits it"),
    Parameter("muscle_contraction_per_rad", "1/rad", 0.0, DEVICE_PHYSICS,
              'McKibben c, 1/rad of travel, "geometry" (arm / rest length) or "identify"',
              _r(0.0, 10.0), ("model", "device"), kernel="CPR", symbol="c",
              fit=Fit(0.01, lower=0.0, upper=1.0), device_default=None,
              device_range=_r(0.0, 1.0, lo_open=True),
              words={"geometry": "geometry", "identify": None},
              details="the muscle's contraction per radian of joint travel; \"geometry\": the "
                      "session's mean lever arm / muscle_rest_length_m"),
    Parameter("muscle_precontraction", "1", 0.0, DEVICE_PHYSICS,
              'McKibben contraction at theta0, in [0, 1), or "identify" (params file\'s)',
              _r(0.0, 1.0, hi_open=True), ("model", "device"), kernel="EPS0", symbol="ε0",
              fit=Fit(0.01, lower=0.0, upper=0.5), device_default=None, words=_IDENTIFY,
              details="identify holds it unless beta and c are both fixed"),
    Parameter("joint_geometry", "", "lever", DEVICE_SETTING,
              '"lever" (the paper\'s: arm L sin(theta), each muscle acting on its side of '
              'theta0) or "pulley" (radii R, both muscles always acting)', value_type="string",
              choices=("lever", "pulley"), containers=("model", "device"), kernel="JOINT",
              section="joint",
              details="how the muscles pull on the joint; a device file that does not state "
                      "it leaves the session's (a log recording a pulley)"),
    Parameter("pulley_radius_m", "m", 0.0532, DEVICE_SETTING,
              "pulley: radius both muscles pull over, m", ARM, ("device",), assumed=True,
              details="the paper's lever arm by default, so that a pulley's torque is the "
                      "lever's at 90°"),
    Parameter("muscle1_pulley_radius_m", "m", 0.0532, DEVICE_SETTING,
              'pulley: muscle 1\'s own radius, m, or "same": pulley_radius_m', ARM,
              ("model", "device"), kernel="R1", symbol="R1", device_default=None,
              words={"same": None}, none_means="pulley_radius_m"),
    Parameter("muscle2_pulley_radius_m", "m", 0.0532, DEVICE_SETTING,
              'pulley: muscle 2\'s own radius, m, or "same": pulley_radius_m', ARM,
              ("model", "device"), kernel="R2", symbol="R2", device_default=None,
              words={"same": None}, none_means="pulley_radius_m"),
    Parameter("motor_torque_constant_Nm_per_A", "N·m/A", 2.9, DEVICE_SETTING,
              "torque constant K_T at the output, N·m/A", _r(0.0, 1e3, lo_open=True),
              ("device",), section="motor (Harmonic Drive FHA-14C-100 class)"),
    Parameter("motor_winding_resistance_ohm", "Ω", 0.07, DEVICE_SETTING,
              "winding resistance R_w, ohm", _r(0.0, 1e3), ("device",)),
    Parameter("motor_torque_max_Nm", "N·m", 28.0, DEVICE_SETTING,
              "largest output torque tau_max, N·m", _r(0.0, 1e4, lo_open=True),
              ("model", "device"), kernel="TAUMAX", symbol="τ_max"),
    Parameter("motor_continuous_torque_Nm", "N·m", 9.0, DEVICE_SETTING,
              "rated continuous (RMS) output torque, N·m", _r(0.0, 1e4, lo_open=True),
              ("device",), assumed=True),
    Parameter("motor_thermal_time_constant_s", "s", 600.0, DEVICE_SETTING,
              "thermal time constant of the drive (RMS torque window), s", _r(1.0, 1e5),
              ("device",), assumed=True,
              details="the window of the output torque's RMS compared with "
                      "motor_continuous_torque_Nm: seconds for a bare winding, hours for a "
                      "large frame, minutes for an FHA-14C class actuator (docs/energy.md)"),
    Parameter("drive_efficiency", "1", 0.9, DEVICE_SETTING, "drive efficiency eta, 0..1",
              FRACTION, ("device",), assumed=True),
    Parameter("motor_regeneration", "", False, DEVICE_SETTING,
              "true if braking power flows back to the battery", containers=("device",),
              value_type="boolean"),
    Parameter("valve_power_W", "W", 3.0, DEVICE_SETTING,
              "coil power of each valve while it is driven, W", _r(0.0, 1e4), ("device",),
              assumed=True, section="valves"),
    Parameter("valve_deadband_bar", "bar", 0.02, DEVICE_SETTING,
              "dead band of the valves: a muscle command that moves less than this "
              "(pressure) is held, bar", _r(0.0, 1.0), ("device",), assumed=True),
    Parameter("board_power_W", "W", 5.0, DEVICE_SETTING,
              "controller board (myRIO-1900) constant draw, W", _r(0.0, 1e4), ("device",),
              assumed=True, section="electronics"),
    Parameter("battery_voltage_V", "V", 24.0, DEVICE_SETTING, "nominal voltage, V",
              _r(0.0, 1e3, lo_open=True), ("device",), section="battery"),
    Parameter("battery_capacity_Ah", "A·h", 5.0, DEVICE_SETTING, "capacity, A·h",
              _r(0.0, 1e3, lo_open=True), ("device",), assumed=True),
    Parameter("battery_usable_fraction", "1", 0.8, DEVICE_SETTING,
              "fraction of the capacity that may be used, 0..1", FRACTION, ("device",),
              assumed=True),
    Parameter("battery_internal_resistance_ohm", "Ω", 0.12, DEVICE_SETTING,
              "series resistance R0: the prior of the value identified from a log's bus "
              "voltage, ohm", _r(0.0, 1e3), ("device",), assumed=True, symbol="R0"),
    Parameter("battery_polarisation_resistance_ohm", "Ω", 0.04, DEVICE_SETTING,
              "RC pair's resistance R1 (polarisation), ohm", _r(0.0, 1e3), ("device",),
              assumed=True, symbol="R1"),
    Parameter("battery_polarisation_time_constant_s", "s", 30.0, DEVICE_SETTING,
              "RC pair's time constant R1 C1, s", _r(0.1, 1e5), ("device",), assumed=True,
              symbol="tau1"),
    Parameter("battery_chemistry", "", "nmc", DEVICE_SETTING,
              '"nmc", "lfp" or "lead-acid": the cells of the default OCV curve',
              containers=("device",), value_type="string", choices=("nmc", "lfp", "lead-acid")),
    Parameter("battery_cells_series", "1", 7, DEVICE_SETTING,
              "cells in series (the default curve is the cell's times this)", _r(1, 1000),
              ("device",), value_type="integer"),
    # not one number (pairs of a fraction and volts): no unit of its own in the name
    Parameter("battery_ocv_curve", "", None, DEVICE_SETTING,
              "open-circuit voltage: [[state_of_charge, volts], ...] from empty to full, "
              'or "chemistry" (the chemistry\'s curve)', containers=("device",),
              value_type="pairs", words={"chemistry": None}, none_means="chemistry",
              details="both columns ascending, the state of charge within 0..1"),
    Parameter("battery_cutoff_V", "V", 22.0, DEVICE_SETTING,
              "terminal voltage at which the device stops (the drive's under-voltage "
              "lockout), V", _r(0.0, 1e3, lo_open=True), ("device",), assumed=True),
    Parameter("tank_volume_L", "L", 4.0, DEVICE_SETTING, "volume of one tank, L",
              _r(0.0, 1e3, lo_open=True), ("device",), section="tanks"),
    Parameter("tank_count", "1", 2, DEVICE_SETTING, "number of tanks", _r(1, 100),
              ("device",), value_type="integer"),
    Parameter("tank_start_pressure_bar", "bar", 10.0, DEVICE_SETTING,
              "tank pressure at start, gauge bar", _r(0.0, 400.0, lo_open=True), ("device",)),
    Parameter("min_supply_bar", "bar", None, DEVICE_SETTING,
              'lowest usable tank pressure, gauge bar, or "auto": the task\'s highest muscle '
              "pressure + valve_margin_bar", _r(0.0, 400.0), ("device",),
              words={"auto": None}, none_means="auto"),
    Parameter("valve_margin_bar", "bar", 0.5, DEVICE_SETTING,
              "margin above the highest muscle pressure for 'auto', bar", _r(0.0, 50.0),
              ("device",)),
    Parameter("p_atm_bar", "bar", 1.01325, DEVICE_SETTING,
              "atmospheric pressure, bar (absolute)", _r(0.5, 1.5), ("device",), section="air"),
    Parameter("air_temperature_K", "K", 293.15, DEVICE_SETTING,
              "air temperature (isothermal model), K", _r(200.0, 400.0), ("device",)),
    Parameter("r_air_J_per_kgK", "J/(kg·K)", 287.058, DEVICE_SETTING,
              "specific gas constant of air, J/(kg·K)", _r(200.0, 400.0), ("device",)),
    # -- controller settings (a task's [controller.NAME]; a log's controller_params) -----
    _ctl("suboptimal-paper", "q_angle", "", 10.0, "Q's angle weight (SI units), eq. (24)"),
    _ctl("suboptimal-paper", "q_velocity", "", 15.0, "Q's velocity weight (SI units)"),
    _ctl("suboptimal-paper", "h_angle", "", 10.0,
         "H's angle weight, at the horizon's last step (eq. 19)"),
    _ctl("suboptimal-paper", "h_velocity", "", 15.0, "H's velocity weight"),
    _ctl("suboptimal-paper", "r_muscle1", "", 1.0, "R's weight of muscle 1's force (per N²)"),
    _ctl("suboptimal-paper", "r_muscle2", "", 1.0, "R's weight of muscle 2's force (per N²)"),
    _ctl("suboptimal-paper", "r_motor", "", 1.0, "R's weight of the motor torque (per (N·m)²)"),
    _ctl("suboptimal-paper", "horizon_steps", "1", 0,
         "the horizon N of eq. (14); 0: the session's length", limits=_r(0, 1e7),
         value_type="integer"),
    _ctl("suboptimal", "q_angle", "1", 10.0,
         "angle weight, per unit of (ts/J)² (and per second with resource weights)"),
    _ctl("suboptimal", "q_velocity", "1", 15.0,
         "velocity weight, per unit of (ts/J)² (and per second with resource weights: "
         "q ts is about the share of a velocity error removed a tick)"),
    _ctl("suboptimal", "r_muscle1", "1", 1.0,
         "cost of muscle 1 per (N·m)² of joint torque (times its resource price)",
         limits=POSITIVE_WEIGHT),
    _ctl("suboptimal", "r_muscle2", "1", 1.0,
         "cost of muscle 2 per (N·m)² of joint torque (times its resource price)",
         limits=POSITIVE_WEIGHT),
    _ctl("suboptimal", "r_motor", "1", 1.0, "cost of the motor per (N·m)² of joint torque",
         limits=POSITIVE_WEIGHT),
    _ctl("suboptimal", "position_gain_1_s", "1/s", 10.0,
         "lambda: the rate a position error becomes a velocity target"),
    _ctl("suboptimal", "r_muscle_rise", "1", 0.0,
         "cost of the rise of a muscle's command above its last, per (N·m)², like r_muscle*"),
    _ctl("suboptimal", "weights", "", "resources",
         "resources: muscle costs priced by what each store lasts, costs centred on the "
         "feedforward; absolute: the r_* as they are (exolog's law before)",
         value_type="string", choices=("resources", "absolute")),
    _ctl("pdg", "kp_Nm_per_rad", "N·m/rad", 60.0, "proportional gain Kp"),
    _ctl("pdg", "kd_Nms_per_rad", "N·m·s/rad", 8.0, "derivative gain Kd"),
    _ctl("pdg", "allocation", "", "split",
         "paper: the same signal to every actuator; split: a share to the motor, the rest "
         "to the muscle the gate allows", value_type="string", choices=("paper", "split")),
    _ctl("pdg", "motor_share", "1", 0.2, "the motor's share of the torque (split allocation)"),
)


def by_name(table: Iterable[Parameter] = PARAMETERS) -> dict[str, Parameter]:
    """The rows by name; a name given twice is a :class:`ValueError`."""
    out: dict[str, Parameter] = {}
    for p in table:
        if p.name in out:
            raise ValueError(f"parameter {p.name} is in the table twice")
        out[p.name] = p
    return out


BY_NAME: dict[str, Parameter] = by_name()


def rows(container: str | None = None, kind: str | None = None,
         table: Iterable[Parameter] = PARAMETERS) -> tuple[Parameter, ...]:
    """The rows in a container and/or of a kind, in table order."""
    return tuple(p for p in table if (container is None or container in p.containers)
                 and (kind is None or p.kind == kind))


def ranges(container: str, table: Iterable[Parameter] = PARAMETERS) -> dict[str, Range]:
    """``{name: Range}`` of a container (``"device"``: the device file's ranges).

    ``"session"`` gives the log's top-level facts, ``"geometry"`` the session's
    geometry, both by their log keys.
    """
    if container == "device":
        return {p.name: r for p in rows("device", table=table)
                if (r := p.device_file_range) is not None}
    if container in ("session", "geometry"):
        out = {}
        for p in rows("session", table=table):
            key = p.session_key or p.name
            nested = key.startswith("geometry.")
            if p.range is not None and nested == (container == "geometry"):
                out[key.split(".", 1)[-1]] = p.range
        return out
    return {p.name: r for p in rows(container, table=table) if (r := p.range) is not None}


def controller_settings(controller: str, table: Iterable[Parameter] = PARAMETERS
                        ) -> dict[str, Parameter]:
    """``{setting: row}`` of one controller."""
    return {p.setting: p for p in table if p.controller == controller}


def device_doc(table: Iterable[Parameter] = PARAMETERS) -> dict[str, tuple[str, str]]:
    """``{setting: (section title or "", comment)}`` for the device file."""
    return {p.name: (p.section, p.comment) for p in rows("device", table=table)}


def fit_table(names: Iterable[str], table: Iterable[Parameter] = PARAMETERS
              ) -> tuple[dict[str, str], dict[str, float], dict[str, float], dict[str, float]]:
    """identify's ``UNITS``, ``LOWER``, ``UPPER`` and ``TYPICAL`` of ``names``.

    Every name must be an identifiable row; ``LOWER`` / ``UPPER`` hold only the
    bounds that differ from identify's defaults (0 and +inf).
    """
    t = by_name(table)
    units, lower, upper, typical = {}, {}, {}, {}
    for n in names:
        if n not in t:
            raise ValueError(f"{n} is fitted by identify but has no row in the table")
        fit = t[n].fit
        if fit is None:
            raise ValueError(f"{n} is fitted by identify but has no fit bounds in the table")
        units[n] = t[n].unit
        typical[n] = fit.typical
        if fit.lower is not None:
            lower[n] = fit.lower
        if fit.upper is not None:
            upper[n] = fit.upper
    return units, lower, upper, typical


def file_aliases(where: str, table: Iterable[Parameter] = PARAMETERS) -> dict[str, str]:
    """``{old name: new name}`` a file table (``"params"``, ``"uncertainty"``, ``"device"``) reads."""
    return {a.name: p.name for p in table for a in p.aliases if a.where == where}


def alias_warning(where: str, old: str, new: str, source: str | None) -> str:
    """The deprecation warning for an old name read from a file."""
    table = {"params": "[model] ", "uncertainty": "[uncertainty] ", "device": ""}[where]
    return (f"{source or 'the file'}: {table}{old} is the old name of {new}; it is read as "
            f"{new} (rename it: the old name will stop being read)")


def uncertainty_keys(table: Iterable[Parameter] = PARAMETERS) -> dict[str, str]:
    """``{identification name: [uncertainty] key}`` where they differ (the totals' parts).

    ``exolog identify`` fits a session's whole inertia, but a parameters file holds
    the forearm's own; the load is known, so the two have the same standard deviation.
    """
    return {p.name: p.device_part for p in table if p.device_part is not None}
