"""The motor's battery energy, measured and modelled, and its heat.

Measured ``∫ V I dt`` from ``/exo/power`` (each 10 Hz sample's current is the
mean over the period before it) and modelled from torque and speed,
``I = tau / K_T``, ``P = (I^2 R_w + tau omega) / eta``, no regeneration unless
the device allows it, with their difference. The torque is the commanded one
(clipped to ``tau_max``, times ``k_m``), the speed the mean over each tick
from the encoder angle smoothed at 10 Hz (zero phase). The mechanical work is
``Σ tau Δtheta``; the losses split into copper ``I^2 R_w``, the drive's
``(1 - eta)`` share and the braking power a drive without regeneration burns;
electrical = mechanical + losses.

Heat: the commanded output torque's RMS over the drive's thermal time constant
(:mod:`exolog.analysis.heat`), the session taken as repeating from a cold start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...dynamics.device import DeviceSettings
from ...dynamics.params import ModelParams
from ...filters import lowpass_sos, sosfiltfilt
from ...io import SessionLog
from ..heat import MotorHeat, motor_heat
from ..session import hold_gaps

__all__ = ["SPEED_CUTOFF_HZ", "MotorEnergy", "MotorTicks", "motor_model_ticks",
           "measured_motor_ticks", "session_motor_heat", "motor_energy"]


#: Angle smoothing for the motor's speed, Hz.
SPEED_CUTOFF_HZ = 10.0


@dataclass
class MotorEnergy:
    """The motor's battery energy, measured and modelled, and where it goes."""

    electrical_J: float
    source: str
    mechanical_J: float
    measured_J: float | None
    modelled_J: float | None
    copper_loss_J: float
    drive_loss_J: float
    braking_loss_J: float
    measured_coverage: float | None = None

    @property
    def losses_J(self) -> float:
        """Modelled electrical energy minus the mechanical work."""
        return self.copper_loss_J + self.drive_loss_J + self.braking_loss_J

    @property
    def difference_J(self) -> float | None:
        """Measured minus modelled."""
        if self.measured_J is None or self.modelled_J is None:
            return None
        return self.measured_J - self.modelled_J

    def to_dict(self) -> dict:
        diff = self.difference_J
        pct = None if diff is None or not self.modelled_J else 100.0 * diff / self.modelled_J
        return {"electrical_J": self.electrical_J, "electrical_Wh": self.electrical_J / 3600.0,
                "mechanical_J": self.mechanical_J, "source": self.source,
                "measured_J": self.measured_J, "modelled_J": self.modelled_J,
                "difference_J": diff, "difference_percent": pct,
                "losses_J": self.losses_J, "copper_loss_J": self.copper_loss_J,
                "drive_loss_J": self.drive_loss_J, "braking_loss_J": self.braking_loss_J,
                "measured_coverage": self.measured_coverage}


@dataclass
class MotorTicks:
    """Per-tick modelled motor energy and its parts (J)."""

    electrical_J: np.ndarray
    mechanical_J: np.ndarray
    copper_J: np.ndarray
    drive_J: np.ndarray
    braking_J: np.ndarray


def motor_model_ticks(torque_Nm: np.ndarray, work_J: np.ndarray, ts: float,
                      d: DeviceSettings) -> MotorTicks:
    """Modelled motor energy per tick from the applied torque and the work it did.

    ``work_J = tau * Δtheta`` over the tick, so ``tau omega = work / ts`` with
    ``omega`` the tick's mean speed (what the simulator's power topic uses).
    ``P_in = (I^2 R + tau omega) / eta`` while positive, else 0 (no regeneration) or
    ``eta (I^2 R + tau omega)`` (regeneration): ``P_in ts = work + copper + drive +
    braking`` exactly.
    """
    tau = np.asarray(torque_Nm, dtype=np.float64)
    work = np.asarray(work_J, dtype=np.float64)
    copper = (tau / d.motor_torque_constant_Nm_per_A) ** 2 * d.motor_winding_resistance_ohm * ts
    shaft = copper + work
    eta = d.drive_efficiency
    if d.motor_regeneration:
        elec = np.where(shaft > 0, shaft / eta, shaft * eta)
        braking = np.zeros_like(shaft)
    else:
        elec = np.maximum(shaft / eta, 0.0)
        braking = np.where(shaft > 0, 0.0, -shaft)
    drive = elec - shaft - braking
    return MotorTicks(elec, work, copper, drive, braking)


def measured_motor_ticks(log: SessionLog, n: int) -> tuple[np.ndarray, float] | None:
    """Measured ``V I`` energy per tick from the raw 10 Hz power samples, and coverage.

    Each sample's current is the mean over the period before it, so its energy
    ``V I Δt`` is spread evenly over the ticks of that period. Periods longer than
    0.25 s (dropped samples) are not measured: NaN.
    """
    pr = log.power_raw
    if pr is None or "bus_voltage_V" not in pr or "motor_current_A" not in pr:
        return None
    t = np.asarray(pr["t_s"], dtype=np.float64)
    pw = np.asarray(pr["bus_voltage_V"], dtype=np.float64) * np.asarray(
        pr["motor_current_A"], dtype=np.float64)
    good = np.isfinite(pw) & np.isfinite(t)
    t, pw = t[good], pw[good]
    if len(t) < 2:
        return None
    period = float(np.median(np.diff(t)))
    ts = log.sample_time_s
    tick_t = np.arange(n) * ts
    # sample j covers (t[j-1], t[j]]; the first one the nominal period before it.
    j = np.searchsorted(t, tick_t + 0.5 * ts - 1e-9, side="left")
    out = np.full(n, np.nan)
    inside = j < len(t)
    jj = j[inside]
    prev = np.where(jj > 0, t[np.maximum(jj - 1, 0)], t[0] - period)
    span = t[jj] - prev
    ok = span <= 0.25 + 1e-9
    vals = np.where(ok, pw[jj] * ts, np.nan)
    # ticks before the first sample's period are not covered either
    vals = np.where(tick_t[inside] + 0.5 * ts >= prev - 1e-9, vals, np.nan)
    out[inside] = vals
    return out, float(np.isfinite(out).mean())


def _mean_speed_work(theta: np.ndarray, tau: np.ndarray, ts: float) -> np.ndarray:
    """``tau_k (theta_{k+1} - theta_k)``: the motor's work over each tick (last: 0).

    The angle is first smoothed (zero-phase 2nd-order Butterworth, 10 Hz): the
    encoder's 0.8 mrad steps make the raw tick speed jump by 0.08 rad/s, and with
    no regeneration the positive half of that noise would count as energy (+4 % on
    a simulated lift; 0.02 % with the filter).
    """
    th, _ = hold_gaps(theta)
    if len(th) > 12 and SPEED_CUTOFF_HZ < 0.5 / ts:
        th = sosfiltfilt(lowpass_sos(2, SPEED_CUTOFF_HZ, ts), th)
    dth = np.zeros(len(th))
    if len(th) > 1:
        dth[:-1] = np.diff(th)
    return tau * dth


def session_motor_heat(log: SessionLog, p: ModelParams, d: DeviceSettings) -> MotorHeat | None:
    """The motor's heat over the session's commanded output torque, repeated from cold."""
    if not log.has("u3_Nm"):
        return None
    u3, _ = hold_gaps(log.signals["u3_Nm"])
    tau = p.motor_gain * np.clip(u3, -p.motor_torque_max_Nm, p.motor_torque_max_Nm)
    return motor_heat(tau, log.sample_time_s, d)


def _modelled_motor(log: SessionLog, p: ModelParams, d: DeviceSettings) -> MotorTicks:
    """The motor model's energy per tick from the logged torque command."""
    u3, _ = hold_gaps(log.signals["u3_Nm"])
    tau = p.motor_gain * np.clip(u3, -p.motor_torque_max_Nm, p.motor_torque_max_Nm)
    ts = log.sample_time_s
    return motor_model_ticks(tau, _mean_speed_work(log.signals["angle_rad"], tau, ts), ts, d)


def motor_energy(log: SessionLog, p: ModelParams, d: DeviceSettings, warnings: list[str],
                 ruled_out: dict[str, str]) -> tuple[np.ndarray, np.ndarray, MotorEnergy]:
    """The motor's electrical and mechanical energy per tick (J), and its totals.

    Its temporaries (the torque, the model's loss terms, the measured ticks) die
    on return: at 8 h each is 23 MB.
    """
    n, ts, where = len(log.t_s), log.sample_time_s, str(log.path)
    mech = np.zeros(n)
    modelled: MotorTicks | None = None
    if log.has("u3_Nm") and log.has("angle_rad"):
        modelled = _modelled_motor(log, p, d)
        mech = modelled.mechanical_J
    else:
        ruled_out["modelled motor energy"] = "the log has no /exo/command (motor torque)"
    meas = measured_motor_ticks(log, n)
    if meas is None:
        ruled_out["measured motor energy"] = ("the log has no /exo/power bus voltage and "
                                              "motor current")
    measured_J: float | None = None
    coverage: float | None = None
    if meas is not None:
        m_ticks, coverage = meas
        measured_J = float(np.nansum(m_ticks))
        if (1.0 - coverage) * n * ts > 0.25:  # more than the edges' partial periods
            warnings.append(f"{where}: /exo/power covers {100 * coverage:.1f} % of the "
                            "session; the measured motor energy leaves the rest out")
    if meas is not None and meas[1] > 0.5:
        m_ticks = meas[0]
        source = "measured"
        if modelled is not None:
            motor_ticks = np.where(np.isfinite(m_ticks), m_ticks, modelled.electrical_J)
            if (1.0 - meas[1]) * n * ts > 0.25:
                source = "measured, modelled in its gaps"
        else:
            motor_ticks = np.nan_to_num(m_ticks)
    elif modelled is not None:
        motor_ticks = modelled.electrical_J
        source = "modelled"
    else:
        motor_ticks = np.zeros(n)
        source = "none"
    z = np.zeros(n)
    mt = modelled or MotorTicks(z, z, z, z, z)
    motor = MotorEnergy(
        electrical_J=float(motor_ticks.sum()), source=source,
        mechanical_J=float(mech.sum()), measured_J=measured_J,
        modelled_J=float(mt.electrical_J.sum()) if modelled is not None else None,
        copper_loss_J=float(mt.copper_J.sum()), drive_loss_J=float(mt.drive_J.sum()),
        braking_loss_J=float(mt.braking_J.sum()), measured_coverage=coverage)
    return motor_ticks, mech, motor
