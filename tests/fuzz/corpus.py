"""The well-formed inputs the fuzz cases start from, built once a run.

Small on purpose (a few seconds of session each), so that one case costs a
fraction of a second: short simulated logs in each chunk compression exolog reads
(zstd, lz4, none), the bundled ``fig3.mcap`` (a single zstd block), a CSV log with
its mapping, and the example task, parameters and device files.
"""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


@dataclass
class Corpus:
    """Paths of the starting inputs, in ``root``."""

    root: Path
    logs: list[Path]
    csv: Path
    csv_mapping: Path
    task: Path
    params: Path
    device: Path
    messages: list[tuple[str, str, str, int, bytes]]
    """``(topic, schema name, schema text, log_time, JSON data)`` of one small log."""


def _csv(root: Path) -> tuple[Path, Path]:
    rows = ["t,angle,p1,p2"]
    for i in range(400):
        a = 0.35 + 0.3 * math.sin(i * 0.015)
        rows.append(f"{i * 0.01:.2f},{a:.5f},{2 + math.sin(i * 0.01):.3f},{1.0:.3f}")
    csv = root / "run.csv"
    csv.write_text("\n".join(rows) + "\n")
    mapping = root / "map.toml"
    mapping.write_text(
        'format = "csv"\ntime = "t"\ntime_unit = "s"\nstart_time = "2024-05-01T10:00:00Z"\n\n'
        '[session]\nload_kg = 2.0\ntheta0_deg = 15.0\nsample_time_s = 0.01\n'
        'controller = "suboptimal"\n\n'
        '[signals.angle_rad]\ncolumn = "angle"\n\n[signals.p1_bar]\ncolumn = "p1"\n\n'
        '[signals.p2_bar]\ncolumn = "p2"\n')
    return csv, mapping


def _messages(path: Path) -> list[tuple[str, str, str, int, bytes]]:
    from mcap.reader import make_reader

    out = []
    with open(path, "rb") as fh:
        for schema, channel, msg in make_reader(fh).iter_messages(log_time_order=False):
            out.append((channel.topic, schema.name, schema.data.decode(), msg.log_time,
                        bytes(msg.data)))
    return out


def build(root: Path) -> Corpus:
    """Write the corpus into ``root`` (an empty folder)."""
    from exolog.dynamics.scenarios import write_scenario

    root.mkdir(parents=True, exist_ok=True)
    logs = []
    for name, scen, dur, comp in (("lift_zstd.mcap", "lift", 4.0, "zstd"),
                                  ("exc_lz4.mcap", "excitation", 3.0, "lz4"),
                                  ("lift_none.mcap", "lift", 3.0, "none")):
        write_scenario(root / name, scen, seed=5, duration_s=dur, compression=comp)
        logs.append(root / name)
    shutil.copy(REPO / "sample_logs" / "fig3.mcap", root / "fig3.mcap")
    logs.append(root / "fig3.mcap")
    csv, mapping = _csv(root)
    task = root / "task.toml"
    task.write_text((REPO / "examples" / "tasks" / "hold_3kg.toml").read_text()
                    .replace("repetitions = 20", "repetitions = 2")
                    .replace("hold for 1 min", "hold for 2 s")
                    .replace("rest for 30 s", "rest for 1 s"))
    params = root / "params.toml"
    params.write_text("[model]\nviscous_friction_Nms = 0.02\nmuscle1_gain_N_per_bar = 480.0\n"
                      "pressure_time_constant_s = 0.03\n\n[uncertainty]\n"
                      "viscous_friction_Nms = 0.005\ninertia_kgm2 = 0.01\n")
    device = root / "device.toml"
    device.write_text("battery_capacity_Ah = 4.0\ntank_volume_L = 3.0\n"
                      "tank_start_pressure_bar = 9.0\nmotor_torque_max_Nm = 25.0\n")
    return Corpus(root, logs, csv, mapping, task, params, device,
                  _messages(root / "lift_none.mcap"))
