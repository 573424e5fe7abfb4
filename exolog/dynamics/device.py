"""The device's energy side: motor drive, valves, board, battery, tanks, air.

The defaults are the default device's; the ones the paper does not give are
assumptions and are marked so. The simulator uses these to produce the
power topic of its logs; the energy, autonomy and plan stages read the same
settings, from a device file (TOML, schema ``schemas/exolog.Device.json``) when
one is given: :func:`load_device` reads it, :func:`default_device_toml` writes the
defaults as a file to start from (``exolog device``).

A device file is flat: one ``name = value`` line per setting, the unit in the
name (``tank_volume_L``, ``valve_power_W``). A key with a unit exolog does not
take (``tank_volume_mL``) is refused with the key to use instead, as is a value
written with its unit in a string (``"4 L"``).

A device file can also fix the shape of the McKibben muscles' force curve
(``muscle_beta``, ``muscle_contraction_per_rad``, ``muscle_precontraction``);
``muscle_contraction_per_rad = "geometry"`` derives ``c`` from the muscle's rest
length and each session's lever arms (:func:`contraction_from_geometry`). Fixed
values enter every model through :mod:`exolog.analysis.resolve` and are held, not
fitted, by ``exolog identify``.

A device file also says how the muscles pull on the joint (``joint_geometry``):
``"lever"``, the paper's, or ``"pulley"``, an antagonistic pair over pulleys of radius
``muscle1_pulley_radius_m``, ``muscle2_pulley_radius_m`` (``pulley_radius_m`` sets
both). :func:`contraction` is each muscle's contraction by the geometry.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .params import JOINT_GEOMETRIES
from ..errors import ConfigError
from ..model import alias_warning, device_doc, file_aliases
from ..model.limits import DEVICE as DEVICE_RANGES, first_outside, outside
from ..fileio import read_toml

#: Normal conditions for normal litres (NL): 1.01325 bar, 20 °C.
P_ATM_BAR = 1.01325
T_AIR_K = 293.15
R_AIR_J_PER_KGK = 287.058

#: The McKibben force curve's shape, which a device file may fix (else ``"identify"``:
#: the parameters file's value, or what ``exolog identify`` fits).
SHAPE_KEYS = ("muscle_beta", "muscle_contraction_per_rad", "muscle_precontraction")
#: ``muscle_contraction_per_rad = "geometry"``: lever arm / rest length.
GEOMETRY = "geometry"
#: How a device file says "not fixed here" for a shape key.
IDENTIFY = "identify"
#: ``muscle_volume_at_max_contraction_L = "auto"``: this many times the rest volume
#: (an assumption: an ideal braid from 20-25 deg grows 2-3 times by 25 % contraction;
#: end caps and fittings make it less).
VOLUME_GROWTH_DEFAULT = 1.6
#: ``battery_ocv_curve = "chemistry"``: the chemistry's curve times the cells in series.
CHEMISTRY = "chemistry"
#: Relative difference of the two muscles' lever arms beyond which the one ``c`` of
#: the plant (the mean arm's) is said to be an approximation.
ARM_MISMATCH = 0.01
#: A stated ``c`` beyond ``arm / rest length`` by more than this is impossible with
#: the stated rest length (see :func:`contraction_from_geometry`).
GEOMETRY_TOLERANCE = 0.02


#: The pulley radius of both muscles, and each muscle's own (``"same"``: the former's).
PULLEY_RADIUS_KEY = "pulley_radius_m"
PULLEY_RADIUS_KEYS = ("muscle1_pulley_radius_m", "muscle2_pulley_radius_m")


def contraction_from_geometry(arm_m: float, rest_length_m: float) -> float:
    """A muscle's contraction per radian of joint travel: ``c = arm / rest length``.

    The muscle pulls on a lever arm ``L`` with moment arm ``L sin(theta)`` (the
    plant's torque ``F L sin(theta)``), so it shortens by ``L sin(theta) dtheta``
    and its contraction (a fraction of the rest length ``l0``) grows at
    ``L sin(theta) / l0`` per radian. The plant takes the contraction linear in the
    travel; this is its slope where the moment arm is largest (90°), and an upper
    bound of the slope anywhere else. Over a pulley of radius ``R`` the muscle
    shortens by ``R dtheta``: ``c = R / l0`` is then exact at every angle.
    """
    return arm_m / rest_length_m


def contraction(theta_rad: np.ndarray | float, joint_geometry: str, arm_m: float,
                muscle: int, rest_length_m: float) -> np.ndarray:
    """Contraction of muscle 1 or 2 at ``theta_rad``, as a fraction of its rest length.

    ``arm_m`` is the muscle's lever arm ``L`` (``lever``) or pulley radius ``R``
    (``pulley``: :attr:`exolog.dynamics.params.ModelParams.muscle_arms_m` gives the
    one of a model). M1 is at rest with the elbow straight (``theta = 0``) and
    shortens as it flexes; M2 is at rest at full flexion (90°) and lengthens as the
    elbow flexes.

    * ``lever``: a moment arm ``L sin(theta)`` shortens a muscle by
      ``L sin(theta) dtheta``: M1 by ``L (1 - cos theta)``, M2 by ``L cos theta``;
    * ``pulley``: the rope winds ``R dtheta``: M1 by ``R theta``, M2 by
      ``R (pi/2 - theta)``.
    """
    th = np.asarray(theta_rad, dtype=np.float64)
    if joint_geometry == "pulley":
        dl = arm_m * (th if muscle == 1 else 0.5 * math.pi - th)
    else:
        dl = arm_m * ((1.0 - np.cos(th)) if muscle == 1 else np.cos(th))
    return dl / rest_length_m


@dataclass(frozen=True)
class DeviceSettings:
    """Energy-related settings of one device, units in the names.

    ``min_supply_bar`` is the lowest tank pressure (gauge) the task can still use;
    ``None`` means "auto": the task's highest muscle pressure plus
    ``valve_margin_bar``.
    """

    muscle_volume_L: float = 0.25
    muscle_volume_at_max_contraction_L: float | None = None
    tube_dead_volume_L: float = 0.02
    muscle_nominal_gain_N_per_bar: float = 500.0
    supply_pressure_bar: float = 6.0
    muscle_max_pressure_bar: float = 6.0
    muscle_rest_length_m: float = 0.25
    muscle_max_contraction: float = 0.25
    muscle_beta: float | None = None
    muscle_contraction_per_rad: float | str | None = None
    muscle_precontraction: float | None = None
    joint_geometry: str = "lever"
    pulley_radius_m: float = 0.0532
    muscle1_pulley_radius_m: float | None = None
    muscle2_pulley_radius_m: float | None = None
    motor_torque_constant_Nm_per_A: float = 2.9
    motor_winding_resistance_ohm: float = 0.07
    motor_torque_max_Nm: float = 28.0
    motor_continuous_torque_Nm: float = 9.0
    motor_thermal_time_constant_s: float = 600.0
    drive_efficiency: float = 0.9
    motor_regeneration: bool = False
    valve_power_W: float = 3.0
    valve_deadband_bar: float = 0.02
    board_power_W: float = 5.0
    battery_voltage_V: float = 24.0
    battery_capacity_Ah: float = 5.0
    battery_usable_fraction: float = 0.8
    battery_internal_resistance_ohm: float = 0.12
    battery_polarisation_resistance_ohm: float = 0.04
    battery_polarisation_time_constant_s: float = 30.0
    battery_chemistry: str = "nmc"
    battery_cells_series: int = 7
    battery_ocv_curve: tuple[tuple[float, float], ...] | None = None
    battery_cutoff_V: float = 22.0
    tank_volume_L: float = 4.0
    tank_count: int = 2
    tank_start_pressure_bar: float = 10.0
    min_supply_bar: float | None = None
    valve_margin_bar: float = 0.5
    p_atm_bar: float = P_ATM_BAR
    air_temperature_K: float = T_AIR_K
    r_air_J_per_kgK: float = R_AIR_J_PER_KGK
    #: The file the settings came from (named in errors and warnings); not a setting.
    source: str | None = field(default=None, compare=False, repr=False)
    #: Warnings from reading the file (an old key name); not a setting.
    notes: tuple[str, ...] = field(default=(), compare=False, repr=False)
    #: The keys that file stated (a stated ``joint_geometry`` wins over the log's).
    stated: frozenset = field(default=frozenset(), compare=False, repr=False)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name in ("source", "notes", "stated"):
                continue
            if f.name == "joint_geometry":
                if v not in JOINT_GEOMETRIES:
                    raise ConfigError(f"joint_geometry must be one of "
                                      f"{', '.join(map(repr, JOINT_GEOMETRIES))}, got {v!r}")
                continue
            if f.name == "motor_regeneration":
                if not isinstance(v, bool):
                    raise ConfigError(f"{f.name} must be true or false, got {v!r}")
                continue
            if f.name in _BATTERY_SHAPE:
                continue  # checked by _check_battery below
            if (f.name in _AUTO_KEYS or f.name in PULLEY_RADIUS_KEYS) and v is None:
                continue
            if f.name == "muscle_contraction_per_rad" and v == GEOMETRY:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"{f.name} must be a number, got {v!r}")
            if f.name in SHAPE_KEYS:
                pass  # their ranges below
            elif f.name in _NON_NEGATIVE:
                if v < 0:
                    raise ConfigError(f"{f.name} must be >= 0, got {v!r}")
            elif not v > 0:
                raise ConfigError(f"{f.name} must be positive, got {v!r}")
        if self.drive_efficiency > 1 or self.battery_usable_fraction > 1:
            raise ConfigError("drive_efficiency and battery_usable_fraction must be at most 1")
        vmax = self.muscle_volume_at_max_contraction_L
        if vmax is not None and vmax < self.muscle_volume_L:
            raise ConfigError(
                f"muscle_volume_at_max_contraction_L ({vmax:g} L) is below muscle_volume_L "
                f"({self.muscle_volume_L:g} L): a McKibben muscle's volume grows as it "
                "contracts; set it to at least the rest volume (equal: a constant volume)")
        if self.tank_count != int(self.tank_count):
            raise ConfigError(f"tank_count must be a whole number, got {self.tank_count!r}")
        msg = first_outside({n: getattr(self, n) for n in FIELDS
                             if not isinstance(getattr(self, n), (str, tuple))}, DEVICE_RANGES)
        if msg:
            raise ConfigError(msg)
        self._check_battery()

    def _check_battery(self) -> None:
        """The pack's chemistry, cells, OCV curve and cut-off: each possible, and together."""
        from .battery import CHEMISTRIES, curve_problem

        if self.battery_chemistry not in CHEMISTRIES:
            raise ConfigError(f"battery_chemistry must be one of {', '.join(CHEMISTRIES)}, "
                              f"got {self.battery_chemistry!r}")
        n = self.battery_cells_series
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 1000:
            raise ConfigError(f"battery_cells_series must be a whole number from 1 to 1000, "
                              f"got {n!r}")
        if self.battery_ocv_curve is not None:
            why = curve_problem(self.battery_ocv_curve)
            if why:
                raise ConfigError(f"battery_ocv_curve: {why}")
            # pairs of floats in a tuple, however given: the settings stay hashable
            object.__setattr__(self, "battery_ocv_curve", tuple(
                (float(a), float(b)) for a, b in self.battery_ocv_curve))
        full = self.ocv_curve[-1][1]
        if self.battery_cutoff_V >= full:
            raise ConfigError(
                f"battery_cutoff_V = {self.battery_cutoff_V:g} V is not below the pack's full "
                f"voltage {full:g} V (battery_ocv_curve's last point"
                f"{'' if self.battery_ocv_curve else ', from battery_chemistry and battery_cells_series'})"
                ": the device could never run; state the drive's real under-voltage lockout")

    @property
    def ocv_curve(self) -> tuple[tuple[float, float], ...]:
        """The pack's OCV curve: the stated one, else the chemistry's times the cells."""
        from .battery import chemistry_curve

        return self.battery_ocv_curve or chemistry_curve(self.battery_chemistry,
                                                         self.battery_cells_series)

    def muscle_contraction(self, theta_rad: np.ndarray, lever_arm_m: float,
                           muscle: int, joint_geometry: str = "lever") -> np.ndarray:
        """Contraction of muscle 1 or 2, as a fraction of its rest length.

        :func:`contraction` with this device's rest length: ``lever_arm_m`` is the
        muscle's lever arm, or its pulley radius when ``joint_geometry`` is
        ``"pulley"`` (a model's ``joint_geometry`` and ``muscle_arms_m``).
        """
        return contraction(theta_rad, joint_geometry, lever_arm_m, muscle,
                           self.muscle_rest_length_m)

    @property
    def muscle_volume_contracted_L(self) -> float:
        """A muscle's inner volume at ``muscle_max_contraction`` (tube not included), L:
        the setting, or :data:`VOLUME_GROWTH_DEFAULT` times the rest volume ("auto")."""
        v = self.muscle_volume_at_max_contraction_L
        return VOLUME_GROWTH_DEFAULT * self.muscle_volume_L if v is None else float(v)

    @property
    def muscle_air_volume_m3(self) -> float:
        """Volume that fills with each muscle inflation: muscle plus tube, m^3."""
        return (self.muscle_volume_L + self.tube_dead_volume_L) * 1e-3

    @property
    def battery_usable_J(self) -> float:
        """Usable battery energy: ``V_nom * capacity * usable fraction``, J."""
        return (self.battery_voltage_V * self.battery_capacity_Ah * 3600.0
                * self.battery_usable_fraction)

    def usable_air_NL(self, min_supply_bar: float) -> float:
        """``n V_tank (p_start - p_min) / p_atm`` in NL (gauge pressures, isothermal)."""
        return (self.tank_count * self.tank_volume_L
                * (self.tank_start_pressure_bar - min_supply_bar) / self.p_atm_bar)

    @property
    def exergy_J_per_kg(self) -> float:
        """Exergy of air at the supply pressure: ``R T ln(p_supply,abs / p_atm)``, J/kg."""
        return (self.r_air_J_per_kgK * self.air_temperature_K
                * math.log((self.supply_pressure_bar + self.p_atm_bar) / self.p_atm_bar))

    def model_changes(self) -> dict[str, float]:
        """The settings the model shares (:class:`exolog.dynamics.params.ModelParams` names)."""
        return {"muscle_nominal_gain_N_per_bar": float(self.muscle_nominal_gain_N_per_bar),
                "supply_pressure_bar": float(self.supply_pressure_bar),
                "motor_torque_max_Nm": float(self.motor_torque_max_Nm)}

    def joint_changes(self) -> dict[str, Any]:
        """The joint geometry this device states, by :class:`ModelParams` names.

        Empty when the device leaves it to the session: the default lever not stated
        in a file, so that a log recording a pulley keeps it. A pulley comes with its
        radii, and radii a file states are its own even where the log says pulley.
        """
        out: dict[str, Any] = {}
        if self.joint_geometry != "lever" or "joint_geometry" in self.stated:
            out["joint_geometry"] = self.joint_geometry
        if self.joint_geometry == "pulley" or self.stated & {PULLEY_RADIUS_KEY,
                                                             *PULLEY_RADIUS_KEYS}:
            r1, r2 = self.pulley_radii_m
            out.update(muscle1_pulley_radius_m=r1, muscle2_pulley_radius_m=r2)
        return out

    @property
    def pulley_radii_m(self) -> tuple[float, float]:
        """Each muscle's pulley radius: its own, else ``pulley_radius_m``."""
        return tuple(float(self.pulley_radius_m if r is None else r)  # type: ignore[return-value]
                     for r in (self.muscle1_pulley_radius_m, self.muscle2_pulley_radius_m))

    @property
    def fixed_shape(self) -> tuple[str, ...]:
        """The McKibben shape parameters this device fixes (a number, or ``"geometry"``)."""
        return tuple(n for n in SHAPE_KEYS if getattr(self, n) is not None)

    def muscle_shape(self, arm1_m: float, arm2_m: float, joint_geometry: str = "lever"
                     ) -> tuple[dict[str, float], list[str]]:
        """The shape values this device fixes for a session with these lever arms
        (or, on a ``pulley`` joint, pulley radii).

        ``"geometry"`` gives ``c`` from the muscles' rest length and the mean of the
        two arms (the plant has one ``c`` for both muscles). Returns the values by
        :class:`~exolog.dynamics.params.ModelParams` names and warnings: the arms
        differ, or a stated ``c`` is beyond what the rest length allows. A derived
        ``c`` outside its physical range is a :class:`ConfigError` naming the file.
        """
        arms = "pulley radii" if joint_geometry == "pulley" else "lever arms"
        arm_word = "pulley radius" if joint_geometry == "pulley" else "arm"
        out: dict[str, float] = {n: float(getattr(self, n)) for n in self.fixed_shape
                                 if getattr(self, n) != GEOMETRY}
        notes: list[str] = []
        where = self.source or "the device file"
        l0 = self.muscle_rest_length_m
        arm = 0.5 * (arm1_m + arm2_m)
        mismatch = abs(arm1_m - arm2_m) > ARM_MISMATCH * max(arm1_m, arm2_m)
        if self.muscle_contraction_per_rad == GEOMETRY:
            c = contraction_from_geometry(arm, l0)
            msg = outside("muscle_contraction_per_rad", c, DEVICE_RANGES[
                "muscle_contraction_per_rad"])
            if msg:
                raise ConfigError(
                    f"muscle_contraction_per_rad = \"geometry\" gives {arm_word} {arm:g} m / "
                    f"muscle_rest_length_m {l0:g} m = {c:.3g} 1/rad, which is outside its "
                    f"physical range {DEVICE_RANGES['muscle_contraction_per_rad']}; state the "
                    "muscle's real rest length, or c as a number", self.source)
            out["muscle_contraction_per_rad"] = c
            if mismatch:
                notes.append(f"{where}: the muscles' {arms} differ ({arm1_m:g} and "
                             f"{arm2_m:g} m) but the model has one contraction per radian: "
                             f"c = {c:.4g} 1/rad from their mean")
        elif "muscle_contraction_per_rad" in out:
            c = out["muscle_contraction_per_rad"]
            bound = contraction_from_geometry(max(arm1_m, arm2_m), l0)
            if c > bound * (1.0 + GEOMETRY_TOLERANCE):
                notes.append(
                    f"{where}: muscle_contraction_per_rad = {c:g} 1/rad is more than a muscle "
                    f"of muscle_rest_length_m = {l0:g} m on a {max(arm1_m, arm2_m):g} m "
                    f"{arm_word} "
                    f"can contract ({bound:.4g} 1/rad at most); the stated c is used: check "
                    "it or the rest length")
        return out, notes

    def to_dict(self) -> dict[str, Any]:
        """Every setting by name (units in the names), as JSON results carry it."""
        out = {n: getattr(self, n) for n in FIELDS}
        out["battery_ocv_curve"] = [list(p) for p in self.ocv_curve]
        return out

    def replace(self, **changes: Any) -> "DeviceSettings":
        """A copy with some settings changed (validated)."""
        return dataclasses.replace(self, **changes)


#: Settings whose ``None`` means "auto" or "identify" (written as a string in a file).
_AUTO_KEYS = frozenset({"min_supply_bar", "muscle_volume_at_max_contraction_L", *SHAPE_KEYS,
                        *PULLEY_RADIUS_KEYS})

#: The battery's settings that are not plain numbers (checked together).
_BATTERY_SHAPE = frozenset({"battery_chemistry", "battery_cells_series", "battery_ocv_curve"})

_NON_NEGATIVE = frozenset({"battery_polarisation_resistance_ohm", "tube_dead_volume_L",
                           "motor_winding_resistance_ohm",
                           "valve_power_W", "valve_deadband_bar", "board_power_W",
                           "battery_internal_resistance_ohm",
                           "valve_margin_bar", "min_supply_bar"})

#: Comment and unit of every setting, with a section title before the first setting
#: of each group, from the parameter table. ``*``: an assumption the paper does not give.
_DOC: dict[str, tuple[str, str]] = device_doc()

#: Old keys a device file still reads, as the new, with a warning (the parameter table's).
OLD_NAMES: dict[str, str] = file_aliases("device")

FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(DeviceSettings)
                                if f.name not in ("source", "notes", "stated"))
assert set(FIELDS) == set(_DOC), \
    "every device setting needs its row in exolog/model/table.py (containers=('device',))"

# A unit suffix: the part of a key after the quantity, used to spot a wrong unit.
_UNIT_RE = re.compile(
    r"_(L|mL|m3|cm3|l|N_per_bar|bar|kPa|Pa|MPa|psi|Nm_per_A|mNm_per_A|ohm|mohm|Nm|mNm|W|mW|kW|"
    r"V|mV|Ah|mAh|Wh|K|C|degC|J_per_kgK|s|ms|m|mm|cm)$")


def _stem(key: str) -> str:
    return _UNIT_RE.sub("", key)


def _unit(key: str) -> str:
    m = _UNIT_RE.search(key)
    return m.group(1) if m else ""


def _check_key(key: str, path: Path) -> None:
    if key in FIELDS:
        return
    stem = _stem(key)
    same = [f for f in FIELDS if _stem(f) == stem and _unit(f)]
    if same:
        raise ConfigError(
            f"key '{key}' has a unit exolog does not take; write {same[0]} "
            f"(in {_unit(same[0])})", path)
    close = difflib.get_close_matches(key, FIELDS, n=1, cutoff=0.75)
    hint = f"did you mean {close[0]}? " if close else ""
    raise ConfigError(f"unknown key '{key}'; {hint}`exolog device` prints every valid key",
                      path)


def _battery_value(key: str, value: Any, path: Path) -> Any:
    """A battery chemistry, cell count or OCV curve as the file states it, typed."""
    from .battery import CHEMISTRIES, curve_problem

    if key == "battery_chemistry":
        if value not in CHEMISTRIES:
            raise ConfigError(f"battery_chemistry must be one of "
                              f"{', '.join(repr(c) for c in CHEMISTRIES)}, got {value!r}", path)
        return value
    if key == "battery_cells_series":
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 1000:
            raise ConfigError(f"battery_cells_series must be a whole number from 1 to 1000, "
                              f"got {value!r}", path)
        return value
    if value == CHEMISTRY:
        return None
    if not isinstance(value, list):
        raise ConfigError(f"battery_ocv_curve must be a list of [state_of_charge, volts] "
                          f'pairs or "{CHEMISTRY}", got {value!r}', path)
    why = curve_problem(value)
    if why:
        raise ConfigError(f"battery_ocv_curve: {why}", path)
    return tuple((float(a), float(b)) for a, b in value)


def load_device(path: str | Path | None) -> DeviceSettings:
    """Read a device file (TOML); ``None`` gives the defaults.

    Every key is optional; a missing one keeps its default. An unknown key, a key
    with the wrong unit, a table, or a value of the wrong type is a
    :class:`ConfigError` naming the file, the key and the fix.
    """
    if path is None:
        return DeviceSettings()
    path = Path(path)
    doc = read_toml(path, "device")
    changes: dict[str, Any] = {}
    notes: list[str] = []
    for key, value in doc.items():
        if key in OLD_NAMES:
            new = OLD_NAMES[key]
            if new in doc:
                raise ConfigError(f"states both {key} and {new}, the old and the new name of "
                                  f"one setting; keep {new}", path)
            notes.append(alias_warning("device", key, new, str(path)))
            key = new
        if isinstance(value, dict):
            raise ConfigError(f"[{key}]: a device file has no tables; write each setting "
                              "as NAME = VALUE at the top level", path)
        _check_key(key, path)
        unit = _unit(key)
        if key == "motor_regeneration":
            if not isinstance(value, bool):
                raise ConfigError(f"{key} must be true or false, got {value!r}", path)
        elif key in _BATTERY_SHAPE:
            value = _battery_value(key, value, path)
        elif key in ("min_supply_bar", "muscle_volume_at_max_contraction_L") and value == "auto":
            value = None
        elif key in SHAPE_KEYS and value == IDENTIFY:
            value = None
        elif key in PULLEY_RADIUS_KEYS and value == "same":
            value = None
        elif key == "muscle_contraction_per_rad" and value == GEOMETRY:
            pass
        elif key == "joint_geometry":
            if value not in JOINT_GEOMETRIES:
                raise ConfigError(f"joint_geometry must be \"lever\" or \"pulley\", got "
                                  f"{value!r}", path)
        elif isinstance(value, str):
            number = re.match(r"^\s*([-+0-9.eE]+)\s*(\S.*)?$", value)
            fix = f"write {key} = {number.group(1)}" if number else f"write {key} = <number>"
            extra = ' or "auto"' if key in ("min_supply_bar",
                                            "muscle_volume_at_max_contraction_L") else (
                ', "geometry" or "identify"' if key == "muscle_contraction_per_rad" else
                ' or "identify"' if key in SHAPE_KEYS else "")
            raise ConfigError(
                f"{key} must be a number{' in ' + unit if unit else ''}{extra}, got the string "
                f"{value!r}; the unit is in the key's name: {fix}", path)
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key} must be a number, got {type(value).__name__} {value!r}",
                              path)
        elif key == "tank_count":
            if value != int(value):
                raise ConfigError(f"tank_count must be a whole number, got {value!r}", path)
            value = int(value)
        else:
            value = float(value)
        changes[key] = value
    _pulley_radii(changes, path)
    try:
        d = DeviceSettings(**changes, source=str(path), notes=tuple(notes),
                           stated=frozenset(doc))
    except ConfigError as exc:
        raise ConfigError(exc.message, path) from None
    ms = d.min_supply_bar
    if ms is not None and ms >= d.tank_start_pressure_bar:
        raise ConfigError(
            f"tank_start_pressure_bar ({d.tank_start_pressure_bar:g} bar) is not above "
            f"min_supply_bar ({ms:g} bar): no air would be usable; raise the tank pressure "
            "or lower min_supply_bar", path)
    return d


def _pulley_radii(changes: dict[str, Any], path: Path) -> None:
    """A pulley stated without any radius is an error: it has no default joint."""
    if changes.get("joint_geometry") == "pulley" and not any(
            changes.get(k) is not None for k in (PULLEY_RADIUS_KEY, *PULLEY_RADIUS_KEYS)):
        raise ConfigError(f"joint_geometry = \"pulley\" needs the pulleys' radii: write "
                          f"{PULLEY_RADIUS_KEY} = R (m, both muscles) or "
                          f"{' and '.join(PULLEY_RADIUS_KEYS)}", path)
    for k in PULLEY_RADIUS_KEYS:
        if changes.get("joint_geometry") == "pulley" and changes.get(k, 0) is None \
                and PULLEY_RADIUS_KEY not in changes:
            raise ConfigError(f"{k} = \"same\" needs {PULLEY_RADIUS_KEY}, which the file "
                              "does not state", path)


def _toml_value(v: Any, key: str = "") -> str:
    if key == "battery_ocv_curve":
        return f'"{CHEMISTRY}"' if v is None else (
            "[" + ", ".join(f"[{a!r}, {b!r}]" for a, b in v) + "]")
    if v is None:
        return (f'"{IDENTIFY}"' if key in SHAPE_KEYS else '"same"' if key in PULLEY_RADIUS_KEYS
                else '"auto"')
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v)


def default_device_toml(d: DeviceSettings | None = None) -> str:
    """The settings ``d`` (default: the defaults) as a device file :func:`load_device` reads."""
    d = d or DeviceSettings()
    lines = ["# exolog device file (schema: schemas/exolog.Device.json)",
             "# Units are in the key names; pressures are gauge unless marked absolute.",
             "# '*' marks an assumption the paper does not give.", ""]
    width = max(len(f"{k} = {_toml_value(getattr(d, k), k)}") for k in FIELDS
                if k != "battery_ocv_curve" or d.battery_ocv_curve is None)
    for key in FIELDS:
        section, comment = _DOC[key]
        if section:
            if lines[-1] != "":
                lines.append("")
            lines.append(f"# -- {section}")
        entry = f"{key} = {_toml_value(getattr(d, key), key)}"
        lines.append(f"{entry:<{width}}  # {comment}")
        if key == "battery_ocv_curve" and d.battery_ocv_curve is None:
            lines.append(f"#   {d.battery_cells_series} x {d.battery_chemistry}: "
                         f"{_toml_value(d.ocv_curve, key)}")
    return "\n".join(lines) + "\n"


def motor_electrical_power_W(torque_Nm: np.ndarray, omega_rad_s: np.ndarray,
                             d: DeviceSettings) -> np.ndarray:
    """Battery power the motor drive draws: ``(I^2 R_w + tau omega) / eta``, ``I = tau/K_T``.

    Without regeneration, braking power does not flow back: the draw is at least 0.
    With it, the drive returns ``eta (I^2 R_w + tau omega)`` while that is negative
    (the drive's losses act on the power flowing back too).
    """
    current = np.asarray(torque_Nm) / d.motor_torque_constant_Nm_per_A
    shaft = current**2 * d.motor_winding_resistance_ohm \
        + np.asarray(torque_Nm) * np.asarray(omega_rad_s)
    if d.motor_regeneration:
        return np.where(shaft > 0, shaft / d.drive_efficiency, shaft * d.drive_efficiency)
    return np.maximum(shaft / d.drive_efficiency, 0.0)


def air_mass_kg(pressure_rise_bar: np.ndarray | float, d: DeviceSettings) -> np.ndarray:
    """Air mass drawn for positive pressure increments (bar) of one muscle, isothermal."""
    return np.asarray(pressure_rise_bar) * 1e5 * d.muscle_air_volume_m3 / (
        d.r_air_J_per_kgK * d.air_temperature_K)


def normal_litres(mass_kg: np.ndarray | float, d: DeviceSettings) -> np.ndarray | float:
    """Air mass as normal litres (1.01325 bar, 20 °C)."""
    return mass_kg * d.r_air_J_per_kgK * T_AIR_K / (P_ATM_BAR * 1e5) * 1e3
