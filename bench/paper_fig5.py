#!/usr/bin/env python3
"""The paper's Fig. 3 task and Fig. 5 comparison, printed as a table.

    python bench/paper_fig5.py

Paper parameters (section V-A), ts = 0.05 s, 20° → 70° (min-jerk, 2 s), hold 5 s,
back to 20°, rest 2 s. For each controller: final and largest angle error, the
paper's control effort ts Σ u'Ru (R = I) and the effort of the joint torque
ts Σ tau². The README quotes the PD + G / suboptimal ratio from this script.
"""

from __future__ import annotations

import math

import numpy as np

from exolog.dynamics.params import ModelParams
from exolog.dynamics.plant import joint_torque_Nm
from exolog.dynamics.reference import hold, move, profile
from exolog.analysis.resim import control_effort
from exolog.dynamics.simulate import closed_loop

STEPS = [hold(1.0), move(70, 2.0), hold(5.0), move(20, 2.0), hold(2.0)]


def main() -> None:
    p = ModelParams.paper()
    th, om, _ = profile(math.radians(20), STEPS, p.sample_time_s)
    scale = (p.J_kgm2 / p.sample_time_s) ** 2
    runs = [
        ("suboptimal", "suboptimal", {}),
        ("pdg (split)", "pdg", {"allocation": "split"}),
        ("pdg (paper: same signal)", "pdg", {"allocation": "paper"}),
        ("suboptimal-paper (R=I, Q=diag(10,15))", "suboptimal-paper", {}),
        ("suboptimal-paper (Q x (J/ts)^2)", "suboptimal-paper",
         {"q_velocity": 15 * scale, "h_velocity": 15 * scale}),
    ]
    print(f"{'controller':<40} {'final °':>9} {'max err °':>10} {'effort':>12} {'torque effort':>14}")
    efforts = {}
    for label, name, settings in runs:
        tr = closed_loop(p, name, th, om, settings=settings)
        err = np.degrees(tr.theta_rad - th)
        tau = joint_torque_Nm(tr.theta_rad, np.maximum(tr.u[:, 0], 0), np.maximum(tr.u[:, 1], 0),
                              tr.motor_torque_Nm, p)
        e = control_effort(tr.u, p.sample_time_s)
        efforts[label] = e
        print(f"{label:<40} {err[-1]:9.3f} {np.abs(err).max():10.2f} {e:12.4g} "
              f"{p.sample_time_s * np.sum(tau**2):14.4g}")
    ratio = efforts["pdg (split)"] / efforts["suboptimal"]
    print(f"\nFig. 5: effort of PD + G / suboptimal, same split allocation = {ratio:.3f}")


if __name__ == "__main__":
    main()
