"""The shipped battery's verdicts on the baselines follow the claims they stand on: the paper's (§4: its
sliding PD holds the force within 1 % while the posture moves; "no force is induced with the PD"),
docs/realistic.md's (on the real vehicle the paper's gains saturate the thrusters and fail, the retuned ones
work), docs/force_loop_bound.md's (the sampled force loop of the paper's gains diverges beyond h = 151 µs),
and the approach task's (only a controller that approaches first reaches and keeps the wall). Every task
must be passable (some baseline passes it) and failable (some baseline fails it): thresholds nothing can
fail measure nothing.

Every shipped task but the Monte Carlo (50 draws), baselines only, through subcontact.score."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.slow

#: the tasks on which the paper's sliding PD with its own gains must pass: §4.1, §4.2 and the tasks that
#: are the paper's loop with one thing changed (a moving force reference, the step, a current, the surface)
PAPER_LOOP = ("paper_setpoint", "paper_tracking", "force_tracking", "step_robustness", "current_onto",
              "current_along", "pipe_hold", "hull_slide", "hull_slide_ellipsoid")
REALISTIC = ("realistic_1khz", "realistic_100hz")
LAMBDA_D = 170.0


@pytest.fixture(scope="module")
def card(fmus, tmp_path_factory):
    from subcontact.score import score
    d = tmp_path_factory.mktemp("beyond")
    beyond = d / "beyond_bound.toml"     # the paper's set-point at h = 160 us, beyond the 151 us bound
    beyond.write_text('[task]\nname = "beyond_bound"\nscenario = "paper_setpoint"\n'
                      'set = ["experiment.stop=2.4", "experiment.step=1.6e-4", "experiment.decimation=1", '
                      '"experiment.allow_unstable_step=true", "outputs.figures=false"]\n'
                      '[thresholds]\nlambda_max_error = { max = 1.7 }\n')
    return score(None, [*PAPER_LOOP, *REALISTIC, "approach_push", str(beyond)], workers=2, fmu_dir=fmus,
                 baselines_only=True)


def _res(card, task, ctrl):
    return card.task(task)["results"][ctrl]


@pytest.mark.parametrize("task", PAPER_LOOP)
def test_paper_sliding_pd_passes_and_the_pd_induces_no_force(card, task):
    spd = _res(card, task, "sliding_pd_paper")
    assert spd["passed"], (task, card.task(task)["rows"])
    assert spd["worst"]["lambda_max_error"] < 0.01 * LAMBDA_D          # the paper's 1 %
    pd = _res(card, task, "pd")
    assert not pd["passed"] and pd["failed_runs"] == 0
    assert pd["mean"]["lambda_rms_error"] > 0.5 * LAMBDA_D               # no force regulation at all
    assert card.task(task)["ranking"][0] == "sliding_pd_paper"


@pytest.mark.parametrize("task", REALISTIC)
def test_real_vehicle_needs_the_retuned_gains(card, task):
    paper = _res(card, task, "sliding_pd_paper")
    assert not paper["passed"] and paper["worst"]["saturation_fraction"] > 0.9
    assert paper["mean"]["lambda_rms_error"] > 100.0
    retuned = _res(card, task, "sliding_pd_retuned")
    assert retuned["passed"] and retuned["passed_runs"] == 3
    assert retuned["worst"]["saturation_fraction"] < 0.1
    assert not _res(card, task, "pd")["passed"]


def test_approach_needs_a_controller_that_approaches(card):
    t = card.task("approach_push")
    assert t["results"]["approach_push"]["passed"]
    for c in ("sliding_pd_paper", "sliding_pd_retuned", "pd"):
        assert not t["results"][c]["passed"], c
    # the PD never touches: the force error is the whole reference
    assert t["results"]["pd"]["mean"]["lambda_rms_error"] == pytest.approx(LAMBDA_D)


def test_beyond_the_sampled_bound_the_paper_gains_fail(card):
    rows = {r["controller"]: r for r in card.rows("beyond_bound")}
    assert rows["sliding_pd_paper"]["status"] in ("diverged", "unstable", "failed")
    assert not rows["sliding_pd_paper"]["passed"]


def test_every_task_is_passable_and_failable(card):
    for t in card.tasks:
        if t["name"] == "beyond_bound":
            continue
        verdicts = {c: a["passed"] for c, a in t["results"].items()}
        assert any(verdicts.values()) and not all(verdicts.values()), (t["name"], verdicts)
