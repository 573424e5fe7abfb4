"""The user's torque against the device's on the joint: how much the device assists.

The user's torque is the joystick's reading through the joystick's model
(:func:`exolog.dynamics.controllers.joystick_torque_Nm`); the device's is the
measured muscle pressures through the model's force law (linear or McKibben) and the
commanded motor torque (clipped to its limit, times the motor gain), on the joint
(:func:`exolog.dynamics.plant.joint_torque_Nm`).
"""

from __future__ import annotations

import numpy as np

from ..dynamics.controllers import JoystickParams, joystick_torque_Nm
from ..dynamics.params import ModelParams
from ..dynamics.plant import joint_torque_Nm, muscle_forces_N
from ..io import SessionLog

__all__ = ["ASSIST_SIGNALS", "assist_torques"]

#: The signals :func:`assist_torques` reads.
ASSIST_SIGNALS = ("joystick_rad", "angle_rad", "p1_bar", "p2_bar", "u3_Nm")


def assist_torques(log: SessionLog, p: ModelParams) -> tuple[np.ndarray, np.ndarray]:
    """The user's torque on the joystick and the actuators' on the joint, per tick (N·m).

    ``log`` must have every signal of :data:`ASSIST_SIGNALS`.
    """
    human = np.asarray(joystick_torque_Nm(log.signals["joystick_rad"], JoystickParams()))
    theta = log.signals["angle_rad"]
    f1, f2 = muscle_forces_N(theta, log.signals["p1_bar"], log.signals["p2_bar"], p)
    joint = joint_torque_Nm(theta, f1, f2,
                            p.motor_gain * np.clip(log.signals["u3_Nm"], -p.motor_torque_max_Nm,
                                                   p.motor_torque_max_Nm), p)
    return human, np.asarray(joint)
