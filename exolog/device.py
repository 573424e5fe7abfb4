"""The device's energy side (SPEC §6): motor drive, valves, board, battery, tanks, air.

The defaults are SPEC §6's default device; the ones the paper does not give are
assumptions and are marked so in SPEC. The simulator uses these to produce the
power topic of its logs; the energy and autonomy stages read the same settings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Normal conditions for normal litres (NL): 1.01325 bar, 20 °C.
P_ATM_BAR = 1.01325
T_AIR_K = 293.15
R_AIR_J_PER_KGK = 287.058


@dataclass(frozen=True)
class DeviceSettings:
    """Energy-related settings of one device, units in the names."""

    muscle_volume_L: float = 0.25
    tube_dead_volume_L: float = 0.02
    motor_torque_constant_Nm_per_A: float = 2.9
    motor_winding_resistance_ohm: float = 0.07
    drive_efficiency: float = 0.9
    motor_regeneration: bool = False
    valve_power_W: float = 3.0
    board_power_W: float = 5.0
    battery_voltage_V: float = 24.0
    battery_capacity_Ah: float = 5.0
    battery_usable_fraction: float = 0.8
    battery_internal_resistance_ohm: float = 0.12
    tank_volume_L: float = 4.0
    tank_count: int = 2
    tank_start_pressure_bar: float = 10.0
    p_atm_bar: float = P_ATM_BAR
    air_temperature_K: float = T_AIR_K
    r_air_J_per_kgK: float = R_AIR_J_PER_KGK

    @property
    def muscle_air_volume_m3(self) -> float:
        """Volume that fills with each muscle inflation: muscle plus tube, m^3."""
        return (self.muscle_volume_L + self.tube_dead_volume_L) * 1e-3


def motor_electrical_power_W(torque_Nm: np.ndarray, omega_rad_s: np.ndarray,
                             d: DeviceSettings) -> np.ndarray:
    """Battery power the motor drive draws: ``(I^2 R_w + tau omega) / eta``, ``I = tau/K_T``.

    Without regeneration, braking power does not flow back: the draw is at least 0.
    """
    current = np.asarray(torque_Nm) / d.motor_torque_constant_Nm_per_A
    power = (current**2 * d.motor_winding_resistance_ohm
             + np.asarray(torque_Nm) * np.asarray(omega_rad_s)) / d.drive_efficiency
    return power if d.motor_regeneration else np.maximum(power, 0.0)


def air_mass_kg(pressure_rise_bar: np.ndarray, d: DeviceSettings) -> np.ndarray:
    """Air mass drawn for positive pressure increments (bar) of one muscle, isothermal."""
    return np.asarray(pressure_rise_bar) * 1e5 * d.muscle_air_volume_m3 / (
        d.r_air_J_per_kgK * d.air_temperature_K)


def normal_litres(mass_kg: np.ndarray | float, d: DeviceSettings) -> np.ndarray | float:
    """Air mass as normal litres (1.01325 bar, 20 °C)."""
    return mass_kg * d.r_air_J_per_kgK * T_AIR_K / (P_ATM_BAR * 1e5) * 1e3
