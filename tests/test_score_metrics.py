"""The scorecard's own metrics (metrics.contact_metrics, posture_metrics, command_metrics) on signals whose
values are known in closed form, and the task files' reader: every shipped task loads, a bad one is
one line per problem naming the file and the key."""

from __future__ import annotations

import math

import numpy as np
import pytest


def test_contact_losses_and_time_off_surface_of_a_known_signal():
    """lambda: 0 until 0.1 s (before the first contact: not a loss), then in contact with two gaps of
    0.05 s and 0.02 s: 2 losses, 0.07 s off the surface after the first touch."""
    from subcontact.metrics import contact_metrics
    t = np.round(np.arange(0, 1.0 + 1e-12, 1e-3), 12)
    lam = np.full_like(t, 170.0)
    lam[t < 0.1] = 0.0
    lam[(t >= 0.3) & (t < 0.35)] = 0.0
    lam[(t >= 0.6) & (t < 0.62)] = -0.0
    m = contact_metrics({"time": t, "lambda": lam})
    assert m["contact_losses"] == 2
    assert m["time_off_surface"] == pytest.approx(0.07, abs=1e-9)
    assert m["first_contact"] == pytest.approx(0.1, abs=1e-12)
    never = contact_metrics({"time": t, "lambda": np.zeros_like(t)})
    assert never["contact_losses"] == 0 and never["time_off_surface"] == pytest.approx(1.0)


def test_command_effort_and_chattering_of_known_signals():
    """u_X = 3 sin(2 pi 10 t) N over 1 s: the time mean of |u_lin| is 3 * 2/pi N; its total variation is
    4 * 3 N per period (10 periods) = 120 N/s; a constant moment u_M = 2 N.m has effort 2 and no chattering."""
    from subcontact.metrics import command_metrics
    t = np.linspace(0.0, 1.0, 200001)
    col = {"time": t, **{f"u.{n}": np.zeros_like(t) for n in ("X", "Y", "Z", "K", "M", "N")}}
    col["u.X"] = 3.0 * np.sin(2 * math.pi * 10 * t)
    col["u.M"] = np.full_like(t, 2.0)
    m = command_metrics(col)
    assert m["effort_force"] == pytest.approx(6.0 / math.pi, rel=1e-4)
    assert m["chattering_force"] == pytest.approx(120.0, rel=1e-6)
    assert m["effort_moment"] == pytest.approx(2.0, rel=1e-12)
    assert m["chattering_moment"] == 0.0


def test_posture_rms_and_settling_of_known_errors():
    """Position error (0.03, 0, 0.04) m after the transient: RMS 0.05 m; attitude error 0.01 rad in pitch;
    the posture's settling time is the later of the coordinates' (z 1.2 s, theta 1.5 s); not settled if
    one is None/inf."""
    from subcontact.metrics import posture_metrics
    t = np.linspace(0.0, 2.0, 2001)
    col = {"time": t}
    for n in ("x", "y", "z", "phi", "theta", "psi"):
        col[f"q_d.{n}"] = np.zeros_like(t)
        col[f"q.{n}"] = np.zeros_like(t)
    col["q.x"][:] = 0.03
    col["q.z"][:] = 0.04
    col["q.theta"][:] = 0.01
    after = t >= 0.5
    m = posture_metrics(col, after, {"settling_time_2pct": {"q.z": 1.2, "q.theta": 1.5, "lambda": 0.3}})
    assert m["position_rms_error"] == pytest.approx(0.05, rel=1e-12)
    assert m["attitude_rms_error"] == pytest.approx(0.01, rel=1e-12)
    assert m["settling_posture"] == 1.5
    assert posture_metrics(col, after, {"settling_time_2pct": {"q.z": None}})["settling_posture"] == math.inf
    assert math.isnan(posture_metrics(col, after, {"settling_time_2pct": {"lambda": 0.2}})["settling_posture"])


def test_every_shipped_task_loads():
    from subcontact.score import load_tasks, shipped_tasks
    tasks = load_tasks()
    assert len(tasks) == len(shipped_tasks()) >= 12
    by = {t.name: t for t in tasks}
    assert len(by["model_uncertainty"].variants) == 50 and by["model_uncertainty"].nominal
    assert [v.seed for v in by["realistic_1khz"].variants] == [1, 2, 3]
    assert {v.name for v in by["current_onto"].variants} == {"onto_0.5", "onto_1.0"}


def test_a_bad_task_file_is_one_line_per_problem(tmp_path):
    from subcontact.score import TaskError, load_task
    p = tmp_path / "bad.toml"
    p.write_text('[task]\nscenario = "paper_setpoint"\nrank_by = "speed"\nseeds = [1, 1]\nbogus = 1\n'
                 '[thresholds]\nlambda_max_error = { max = "small" }\n')
    with pytest.raises(TaskError) as e:
        load_task(p)
    probs = e.value.problems
    assert any("task.bogus: unknown key" in x for x in probs), probs
    assert any("thresholds.lambda_max_error.max: must be a number" in x for x in probs), probs
    assert all(x.startswith(str(p)) for x in probs), probs
    p.write_text('[task]\nscenario = "paper_setpoint"\nset = ["experiment.stepp=1e-4"]\n')
    with pytest.raises(TaskError, match=r"variant nominal: .*experiment.stepp"):
        load_task(p)
