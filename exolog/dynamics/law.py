"""What a N·m costs each store: the prices behind the ``suboptimal`` law's weights.

The paper weighs its actuators by the size of their commands, ``Σ u' R u`` with
``R = I``: a newton of a muscle's force and a newton-metre of the motor's torque cost
the same. Neither measures what runs out. A muscle draws air when its pressure rises
(and, as it shortens, while its volume grows); holding a pressure costs nothing. The
motor draws charge while it carries a torque, ``(tau/K_T)^2 R_w / eta`` W of copper
losses. The two stores differ too: two 4 L tanks at 10 bar hold about 70 NL, the
battery 96 Wh.

exolog prices both on one duty: carry the reference torque ``tau_ref`` (the
session's gravity moment, the load's torque at 90°) with one actuator alone, one
lift every :data:`REFERENCE_CYCLE_S`, and ask how long each store lasts:

    T_air  = NL_usable / (air of one fill to tau_ref / T_cycle)
    T_batt = E_usable / P_copper(tau_ref)

The muscle's price per (N·m)^2 of joint torque against the motor's is
``T_batt / T_air``: the store that runs out sooner makes its actuator dearer (on the
default device and a 5 kg load about 30: the air runs out 30 times sooner). The
motor cannot carry what its heat does not allow: the price is capped where the
motor's share of ``tau_ref`` reaches its continuous rating (``thermal`` below), so
the muscles carry the rest. The law's weights ``r_*`` multiply these prices: 1 means
"as the resources say".
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from .params import ModelParams
from .device import DeviceSettings

#: The duty the prices assume: one fill of a muscle per this many seconds of carrying.
REFERENCE_CYCLE_S = 10.0


@dataclass(frozen=True)
class ResourcePrices:
    """The duty's figures and the muscle's price in motor N·m (see the module docstring)."""

    reference_torque_Nm: float
    fill_air_NL: float
    air_usable_NL: float
    air_h: float
    motor_copper_W: float
    battery_usable_J: float
    battery_h: float
    resource_ratio: float
    thermal_cap: float
    muscle_price: float
    limited_by: str

    def to_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and math.isinf(v) else v)
                for k, v in asdict(self).items()}


def _muscle_volumes_L(d: DeviceSettings) -> tuple[float, float]:
    """Air volume (muscle + tube) at rest and at the rated contraction, L: a muscle
    carrying the load has shortened, and its volume has grown."""
    return (d.muscle_volume_L + d.tube_dead_volume_L,
            d.muscle_volume_contracted_L + d.tube_dead_volume_L)


def resource_prices(d: DeviceSettings, p: ModelParams) -> ResourcePrices:
    """The price of a muscle's N·m in motor N·m on device ``d`` carrying ``p``'s load."""
    tau = max(p.gravity_torque_max_Nm, 1e-3)
    arm = max(*p.muscle_arms_m, 1e-6)
    p_gauge = tau / (p.muscle_nominal_gain_N_per_bar * arm)
    v0, v1 = _muscle_volumes_L(d)
    fill = ((p_gauge + d.p_atm_bar) * v1 - d.p_atm_bar * v0) / d.p_atm_bar
    min_supply = d.min_supply_bar if d.min_supply_bar is not None \
        else p_gauge + d.valve_margin_bar
    usable = d.usable_air_NL(min(min_supply, d.tank_start_pressure_bar))
    air_h = usable / fill * REFERENCE_CYCLE_S / 3600.0 if fill > 0 and usable > 0 else 0.0
    copper = ((tau / d.motor_torque_constant_Nm_per_A) ** 2
              * d.motor_winding_resistance_ohm / d.drive_efficiency)
    batt_h = d.battery_usable_J / copper / 3600.0 if copper > 0 else math.inf
    ratio = batt_h / air_h if air_h > 0 else math.inf
    share = min(1.0, d.motor_continuous_torque_Nm / tau)
    cap = share / (1.0 - share) if share < 1.0 else math.inf
    price = min(ratio, cap)
    if not math.isfinite(price):
        price = 1e6  # neither store limits: the motor carries all (a finite weight)
    return ResourcePrices(tau, fill, usable, air_h, copper, d.battery_usable_J, batt_h,
                          ratio, cap, price, "thermal" if cap < ratio else "resources")
