"""`subcontact score --engine libcosim|ecos`: the battery's runs in the engines we cross-check with.

* A short task (the paper's set-point, 0.6 s) under libcosim gives the metrics of our engine in the same
  (Jacobi) scheme within the cross-check's tolerance (docs/crosscheck.md: every signal within 1e-9 of its
  scale; libcosim's residual is its step-time jitter): the engines run the same FMUs, so the scorecard
  does not depend on who orchestrates them.
* Under ecos the posture metrics are ours (its q is bit-identical, docs/crosscheck.md); λ and u are
  observed on ecos's convention (after the step's transfer), so the force and command metrics may differ.
* The real vehicle's multi-rate system (controller and sensors at 1 ms, plant and thrusters at 50 us) under
  libcosim, which takes each component's step from the SSP: the metrics of our engine's multi-rate Jacobi
  run within the same tolerance (docs/multirate.md's semantics, tests/test_multirate_libcosim.py).
* What an engine cannot run is a skipped row with the reason: the multi-rate system under ecos (one step for
  every FMU), a step beyond the Jacobi force-loop bound.
"""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.slow

REAL = ("[task]\nname = 'real'\nscenario = 'realistic_setpoint'\nseeds = [2]\n"
        "seed_keys = ['system.components.3.parameters.seed']\nset = [{sets}]\n")
TASK = ("[task]\nname = 'short'\nscenario = 'paper_setpoint'\nset = [{sets}]\n"
        "[thresholds]\nlambda_max_error = {{ max = 1.7 }}\n")
#: the signals' scales the metrics are made of: lambda up to ~220 N, positions of metres, angles of radians
SCALE = {"N": 250.0, "m": 1.0, "rad": 1.0, "s": 1.0}


def _task(d, name, *sets, text=TASK):
    p = d / f"{name}.toml"
    p.write_text(text.format(sets=", ".join(repr(s) for s in ("experiment.stop=0.6", "outputs.transient=0.2")
                                                   + sets)))
    return str(p)


@pytest.fixture(scope="module")
def cards(fmus, tmp_path_factory):
    import importlib.util
    if importlib.util.find_spec("libcosimpy") is None:
        pytest.skip("libcosimpy is not installed")
    from subcontact.score import score
    d = tmp_path_factory.mktemp("engines")
    short, real = _task(d, "short"), _task(d, "real", text=REAL)
    jacobi = 'experiment.algorithm="jacobi"'
    ours = score(None, [_task(d, "short_jacobi", jacobi), _task(d, "real_jacobi", jacobi, text=REAL)], workers=2,
                 fmu_dir=fmus, baselines_only=True)
    lc = score(None, [short, real, "step_robustness"], workers=2, fmu_dir=fmus, baselines_only=True,
               engine="libcosim")
    return {"ours": ours, "libcosim": lc, "short": short}


@pytest.mark.parametrize("task", ["short", "real"])
def test_libcosim_metrics_equal_ours(cards, task):
    """Every metric within 1e-9 of ours, relative or of its signal's scale (lambda's: 250 N, or the run's
    largest |lambda~| + 170 N where the paper's gains make the real vehicle's loop swing by kN)."""
    from subcontact.metrics import SCORE_UNITS
    ours = {r["controller"]: r for r in cards["ours"].rows(task)}
    theirs = {r["controller"]: r for r in cards["libcosim"].rows(task)}
    assert cards["libcosim"].data["run"]["engine"] == "libcosim"
    assert set(ours) == set(theirs) == {"sliding_pd_paper", "sliding_pd_retuned", "pd"}
    compared = 0
    for c, r in theirs.items():
        assert r["status"] == ours[c]["status"] == "completed", (c, r["reason"])
        assert r["passed"] == ours[c]["passed"]
        for m, v in r["metrics"].items():
            w = ours[c]["metrics"][m]
            if w is None:
                assert v is None, (c, m, v)
                continue
            unit = SCORE_UNITS.get(m, "")
            scale = SCALE.get(unit, 0.0)
            if unit == "N":
                scale = max(scale, (ours[c]["metrics"]["lambda_max_error"] or 0.0) + 170.0)
            if m in ("contact_losses",) or m.startswith("settling"):
                assert v == w, (c, m, v, w)          # counts and times on the same sample grid
            else:
                assert v == pytest.approx(w, rel=1e-9, abs=1e-9 * scale), (c, m, v, w)
            compared += 1
    assert compared > 30


def test_what_an_engine_cannot_run_is_skipped_with_the_reason(cards, fmus):
    from subcontact.score import score
    card = cards["libcosim"]
    step = card.rows("step_robustness")
    assert step and {r["status"] for r in step} == {"skipped"}
    assert all("Jacobi" in r["reason"] and "bound" in r["reason"] for r in step), step[0]["reason"]
    assert card.task("short")["skipped"] is None and card.task("real")["skipped"] is None
    # ecos steps every FMU at the base step: the real vehicle's multi-rate system is not run at all
    ec = score(None, ["realistic_1khz"], workers=1, fmu_dir=fmus, baselines_only=True, engine="ecos")
    real = ec.rows("realistic_1khz")
    assert len(real) == 9 and {r["status"] for r in real} == {"skipped"} and ec.data["run"]["runs"] == 0
    assert all("at its own step" in r["reason"] for r in real), real[0]["reason"]
    assert ec.task("realistic_1khz")["ranking"] == []
    assert "at its own step" in ec.task("realistic_1khz")["skipped"]      # the task, as a whole, was skipped


def test_ecos_posture_metrics_equal_ours(cards, fmus):
    import importlib.util
    if importlib.util.find_spec("ecospy") is None:      # (imported in the engine's own process only)
        pytest.skip("ecospy is not installed")
    from subcontact.score import score
    ec = score(None, [cards["short"]], workers=2, fmu_dir=fmus, baselines_only=True, engine="ecos")
    ours = {r["controller"]: r["metrics"] for r in cards["ours"].rows("short")}
    for r in ec.rows("short"):
        assert r["status"] == "completed", r["reason"]
        for m in ("position_rms_error", "attitude_rms_error", "z_rms_error", "theta_rms_error", "x_max_error"):
            assert r["metrics"][m] == pytest.approx(ours[r["controller"]][m], rel=1e-12, abs=1e-15), m
        assert r["metrics"]["settling_posture"] == ours[r["controller"]]["settling_posture"]
