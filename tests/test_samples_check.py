"""The sample logs' regeneration check: it accepts what another CPU changes, not more.

``sample_logs/make_samples.py --check`` compares a regeneration with the committed
logs within stated tolerances; these tests hold that a difference inside them
passes and one outside them fails, saying by how much.
"""

from __future__ import annotations

import copy
import importlib.util

import numpy as np
import pytest

from exolog.dynamics.scenarios import simulate_scenario
from exolog.io.writer import Stream, write_log

from conftest import REPO


@pytest.fixture(scope="module")
def ms():
    spec = importlib.util.spec_from_file_location(
        "make_samples", REPO / "sample_logs" / "make_samples.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def session():
    return simulate_scenario("excitation", seed=5, duration_s=3.0)


def write(path, sim, topic=None, field=None, change=None):
    streams = []
    for s in sim.streams:
        fields = dict(s.fields)
        if s.topic == topic:
            fields[field] = change(np.asarray(fields[field], dtype=float))
        streams.append(Stream(s.topic, s.log_time_ns, fields))
    return write_log(path, sim.info, streams, start_ns=sim.start_ns)


def test_the_same_log_has_no_difference(ms, session, tmp_path):
    a, b = write(tmp_path / "a.mcap", session), write(tmp_path / "b.mcap", session)
    assert ms.compare_logs(a, b) == ([], [])


@pytest.mark.parametrize("share, outside", [(0.005, False), (0.05, True)])
def test_a_series_moved_by_a_share_of_its_spread(ms, session, tmp_path, share, outside):
    old = write(tmp_path / "old.mcap", session)
    u3 = np.asarray(session.streams[2].fields["u3_Nm"], dtype=float)
    rng = np.random.default_rng(0)
    noise = rng.choice([-1.0, 1.0], len(u3)) * share * float(np.std(u3))
    new = write(tmp_path / "new.mcap", session, "/exo/command", "u3_Nm", lambda x: x + noise)
    bad, notes = ms.compare_logs(new, old)
    if outside:
        assert len(bad) == 1 and "/exo/command u3_Nm: RMS difference" in bad[0], bad
        assert "2.5x" in bad[0], bad  # 5 % of the spread against a limit of 2 %
    else:
        assert bad == [] and any("u3_Nm" in n and "25 % of its limit" in n for n in notes)


def test_a_missing_message_is_outside(ms, session, tmp_path):
    old = write(tmp_path / "old.mcap", session)
    short = copy.copy(session)
    short.streams = [Stream(s.topic, s.log_time_ns[:-1], {k: v[:-1] for k, v in s.fields.items()})
                     if s.topic == "/exo/joint" else s for s in session.streams]
    bad, _ = ms.compare_logs(write(tmp_path / "new.mcap", short), old)
    assert any(b.startswith("/exo/joint:") for b in bad), bad


@pytest.mark.parametrize("key, factor, outside", [
    ("motor_mechanical_J", 1 + 5e-4, False),     # an energy: 1e-3 relative
    ("motor_mechanical_J", 1 + 2e-3, True),
    ("air_NL_muscle1", 1 - 2e-3, True),
    ("inertia_kgm2", 1 + 1e-9, True),            # from the parameters: arithmetic only
])
def test_truth_tolerances(ms, session, key, factor, outside):
    old = {"x.mcap": session.truth}
    new = {"x.mcap": {**session.truth, key: session.truth[key] * factor}}
    bad, notes = ms.compare_truth(new, old)
    assert bool(bad) == outside, (bad, notes)
    assert any(key in line for line in bad + notes)
    if outside:
        assert "relative (limit" in bad[0]


def test_a_changed_parameter_or_count_is_outside(ms, session):
    old = {"x.mcap": session.truth}
    params = {**session.truth["params"], "load_kg": session.truth["params"]["load_kg"] + 1.0}
    bad, _ = ms.compare_truth({"x.mcap": {**session.truth, "params": params,
                                          "tank_swaps": 1}}, old)
    assert any("params.load_kg" in b for b in bad) and any("tank_swaps" in b for b in bad), bad
