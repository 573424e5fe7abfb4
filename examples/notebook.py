"""exolog as a library, as a notebook would use it: read → identify → energy → plan.

Run from the project's folder: ``python examples/notebook.py``. It identifies the
device on the bundled 5 kg lift, then carries those parameters to a 2 kg session
and a 2 kg planned task: each runs at its own load's inertia.
"""

from pathlib import Path

import exolog

HERE = Path(__file__).resolve().parent.parent

# 1. read a session and identify the device's physics on it
lift = exolog.open_log(HERE / "sample_logs" / "lift_5kg.mcap")
ident = exolog.identify([lift])
params = ident.params  # device physics, for any load
print(f"identified on {lift.path.name}: forearm inertia "
      f"{params.values['forearm_inertia_kgm2']:.4f} kg·m², "
      f"muscle 1 gain {params.values['muscle1_gain_N_per_bar']:.1f} N/bar")

# 2. another session of the same device, with another load
joy = exolog.open_log(HERE / "sample_logs" / "joystick_2kg.mcap")
r = exolog.resimulate(joy, params=params)
print(f"{joy.path.name}: J = {r.to_dict()['model']['inertia_kgm2']:.4f} kg·m² at "
      f"{r.to_dict()['model']['load_kg']:g} kg, open-loop fit "
      f"{r.open_loop.score.angle_fit_percent:.1f} %")
e = exolog.energy(joy, params=params)
print(f"{joy.path.name}: battery {e.to_dict()['battery_Wh']:.3f} Wh, air "
      f"{e.to_dict()['air_NL']:.2f} NL")
a = exolog.autonomy(joy, params=params, energy=e)
print(f"{joy.path.name}: runs {a.result.operating_h:.2f} h, limited by {a.result.limiting}")

# 3. a planned task with those parameters and their uncertainty
task = exolog.load_task(HERE / "examples" / "tasks" / "shelf_2kg_until_empty.toml")
plan = exolog.plan(task, params=params, samples=20)
d = plan.to_dict()
print(f"{task.name}: J = {d['model']['inertia_kgm2']:.4f} kg·m², operating time "
      f"{d['operating_h']:.2f} h (p10-p90 {d['percentiles']['operating_h']['p10']:.2f}-"
      f"{d['percentiles']['operating_h']['p90']:.2f} h)")
