"""Typed results of an identification: estimates, checks, per-log figures."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...dynamics.params import ModelParams
from ...errors import LogContentError
from ...model.limits import MODEL as MODEL_RANGES
from ...dynamics.physics import DeviceParams
from ...dynamics.device import DeviceSettings
from ..resolve import model_dict

# -- results ---------------------------------------------------------------------------
@dataclass
class ParameterEstimate:
    """One parameter as reported: value, standard deviation and status."""

    name: str
    value: float
    std: float | None
    identifiable: bool
    fixed: bool
    reason: str | None = None

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"value": self.value, "std": self.std,
                             "identifiable": self.identifiable, "fixed": self.fixed}
        if self.reason:
            d["reason"] = self.reason
        return d


@dataclass
class Whiteness:
    """Ljung-Box test of residual autocorrelation at lags ``1..lags``."""

    residual: str
    samples: int
    lags: int
    max_abs_autocorrelation: float
    bound_99: float
    ljung_box_p: float
    white: bool
    autocorrelation: list[float] = field(default_factory=list)  # lags 1..lags, for plots


@dataclass
class MethodResult:
    """Estimate of one method."""

    method: str
    values: dict[str, float]
    stds: dict[str, float]
    covariance: np.ndarray = field(repr=False)
    free: list[str] = field(default_factory=list)
    condition_number: float = float("nan")
    naive_stds: dict[str, float] = field(default_factory=dict)
    fit_percent_train: float = float("nan")
    fit_percent_validation: float = float("nan")
    per_log_fit_percent: list[float] = field(default_factory=list)
    whiteness: Whiteness | None = None
    iterations: int = 0
    muscle_model: str = "linear"
    #: Lag-1 autocorrelation of the validation residuals (for :func:`checks.widen_std`).
    residual_rho: float = 0.0
    #: Bayesian information criterion on the training residuals (IDIM).
    information_criterion: float = float("nan")


@dataclass
class LogInfo:
    """What one log contributed."""

    path: str
    duration_s: float
    load_kg: float
    used_s: float
    train_rows: int
    validation_rows: int
    segments_train: int
    segments_validation: int
    inertia_kgm2: float
    gravity_moment_Nm: float
    fit_percent: dict[str, float]


@dataclass
class IdentificationResult:
    """Everything ``exolog identify`` reports."""

    method: str
    chosen: str
    parameters: dict[str, ParameterEstimate]
    fit_percent: dict[str, float]
    condition_number: float
    correlations: dict[str, Any]
    warnings: list[str]
    logs: list[LogInfo]
    estimates: dict[str, MethodResult]
    whiteness: dict[str, Whiteness]
    base_params: ModelParams
    validate: float
    filter: str
    muscle_model: str = "linear"
    muscle_model_reason: str = ""
    #: IDIM of each force model fitted: parameters, held-out fit, whiteness, BIC.
    model_comparison: dict[str, Any] = field(default_factory=dict)
    valve: Any = None
    #: Parameters whose std was widened for model error: from, to, why.
    std_widening: dict[str, Any] = field(default_factory=dict)
    actuators: list[dict[str, Any]] = field(default_factory=list)
    #: Device limits set with ``--fixed`` (they go into the parameters file).
    limits: dict[str, float] = field(default_factory=dict)
    device: DeviceSettings | None = None
    #: Parameters the device file fixes (held, not fitted): name -> why.
    device_fixed: dict[str, str] = field(default_factory=dict)
    #: Wall time of each stage, s (for benchmarks; not in the JSON, which must not
    #: change from run to run).
    timings_s: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` document."""
        est: dict[str, dict[str, Any]] = {}
        for m, r in self.estimates.items():
            est[m] = {n: {"value": r.values[n], "std": r.stds.get(n),
                          "naive_std": r.naive_stds.get(n)} for n in r.free}
            est[m]["_fit_percent_validation"] = r.fit_percent_validation
        return {
            "parameters": {n: p.to_dict() for n, p in self.parameters.items()},
            "fit_percent": self.fit_percent,
            "method": self.method,
            "reported_from": self.chosen,
            "muscle_model": self.muscle_model,
            "muscle_model_reason": self.muscle_model_reason,
            "model_comparison": self.model_comparison,
            "condition_number": self.condition_number,
            "correlations": self.correlations,
            "warnings": self.warnings,
            "estimates": est,
            "whiteness": {k: vars(w) for k, w in self.whiteness.items()},
            "std_widening": self.std_widening,
            "valve": self.valve.to_dict() if self.valve is not None else None,
            "actuators": self.actuators,
            "logs": [vars(li) for li in self.logs],
            "validate_fraction": self.validate,
            "filter": self.filter,
            "model": model_dict(self.model_params()),
            **({"device": self.device.to_dict()} if self.device is not None else {}),
            "fixed_by_device": list(self.device_fixed),
            "device_params": self.params.to_dict(),
        }

    def device_changes(self) -> dict[str, Any]:
        """The identified device physics as :class:`ModelParams` field changes.

        Friction, gains and lag are clipped at 0 (a slightly negative estimate of a
        parameter whose truth is 0 is noise); the offset keeps its sign.
        """
        v = {n: p.value for n, p in self.parameters.items()}
        return {
            "viscous_friction_Nms": max(v["viscous_friction_Nms"], 0.0),
            "coulomb_friction_Nm": max(v["coulomb_friction_Nm"], 0.0),
            "muscle1_gain_N_per_bar": max(v["muscle1_gain_N_per_bar"], 0.0),
            "muscle2_gain_N_per_bar": max(v["muscle2_gain_N_per_bar"], 0.0),
            "motor_gain": max(v["motor_gain"], 0.0),
            "pressure_time_constant_s": max(v["pressure_time_constant_s"], 0.0),
            "torque_offset_Nm": v["torque_offset_Nm"],
            "muscle_model": self.muscle_model,
            # a held beta (device file, --fixed) is written as given; an estimate is
            # kept inside the force curve's range
            "muscle_beta": (v["muscle_beta"] if self.parameters["muscle_beta"].fixed
                            else min(max(v["muscle_beta"], 0.0), 0.99)),
            "muscle_contraction_per_rad": max(v["muscle_contraction_per_rad"], 0.0),
            "muscle_precontraction": max(v["muscle_precontraction"], 0.0),
            "valve_dead_time_s": max(v["valve_dead_time_s"], 0.0),
            **self.limits,
        }

    @property
    def params(self) -> DeviceParams:
        """The identified device physics, for any session: pass it on to the analyses.

        The inertia and gravity moment become the forearm's own (the first log's
        totals less its load), so that each session adds its own load again. The
        device file's settings (nominal gain, supply pressure, motor limit) and the
        session facts are not part of it, unless a limit was set with ``--fixed``.
        """
        m = self.model_params()
        b = self.base_params
        values = {n: getattr(m, n) for n in self.device_changes()}
        own = m.J_kgm2 - b.load_kg * b.load_arm_m**2
        if own > 0:  # else the estimate is below the load's own inertia: not physics
            values["forearm_inertia_kgm2"] = own
        gp = self.parameters["gravity_moment_Nm"]
        g_default = b.gravity_torque_max_Nm
        if not gp.fixed or abs(gp.value - g_default) > 1e-9 * max(1.0, g_default):
            values["forearm_gravity_moment_Nm"] = (gp.value
                                                   - b.load_kg * b.load_arm_m * b.gravity_m_s2)
        std = {n: p.std for n, p in self.parameters.items()
               if p.std is not None and math.isfinite(p.std)}
        prov: dict[str, Any] = {
            "method": self.method, "validate_fraction": self.validate,
            "muscle_model": self.muscle_model, "muscle_model_reason": self.muscle_model_reason,
            "logs": [li.path for li in self.logs], "loads_kg": [li.load_kg for li in self.logs],
            "inertia_kgm2": [li.inertia_kgm2 for li in self.logs],
            "free": [n for n, p in self.parameters.items() if not p.fixed and p.identifiable],
            "not_identifiable": [n for n, p in self.parameters.items() if not p.identifiable],
            "fixed": [n for n, p in self.parameters.items() if p.fixed],
            "std_widened": list(self.std_widening),
        }
        if b.joint_geometry != "lever":  # the geometry the gains hold with
            prov["joint_geometry"] = b.joint_geometry
            prov["pulley_radii_m"] = list(b.muscle_arms_m)
        if self.device_fixed:
            prov["fixed_by_device"] = list(self.device_fixed)
            if self.device is not None and self.device.source:
                prov["device_file"] = self.device.source
        for k, val in self.fit_percent.items():
            if math.isfinite(val):
                prov[f"fit_percent_{k}"] = val
        if math.isfinite(self.condition_number):
            prov["condition_number"] = self.condition_number
        prov["warnings"] = len(self.warnings)
        return DeviceParams(values=values, std=std, provenance=prov)

    def model_params(self) -> ModelParams:
        """The first log's model with the identified values (``inertia_kgm2`` fixed)."""
        v = {n: p.value for n, p in self.parameters.items()}
        rng = MODEL_RANGES["inertia_kgm2"]
        if not rng.holds(v["inertia_kgm2"]):
            # Quote the estimate itself, not a value clipped into the range.
            raise LogContentError(f"the identified inertia_kgm2 = {v['inertia_kgm2']:.4g} "
                                  f"kg·m² is outside its physical range {rng}: no model "
                                  "to use or write; see the warnings",
                                  self.logs[0].path if self.logs else None)
        return self.base_params.replace(**self.device_changes(),
                                        inertia_kgm2=v["inertia_kgm2"],
                                        gravity_moment_Nm=v["gravity_moment_Nm"])
