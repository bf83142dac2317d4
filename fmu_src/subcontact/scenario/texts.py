"""The texts of a scenario that figures show (its description, its runs' labels) checked as matplotlib
lays them out. Separate from reading the scenario, which never imports matplotlib: the entry points
that will draw figures call :func:`check_figure_texts` before the run."""

from __future__ import annotations

from ..core.textfile import clip
from ..reader import Reader
from .model import Scenario, ScenarioError

__all__ = ["figure_texts", "check_figure_texts", "mathtext_problem"]


def figure_texts(scen: Scenario) -> list[tuple[str, str]]:
    """(key, text) of every text of the scenario a figure shows."""
    return [("scenario.description", scen.description)] + [(f"runs[{i}].label", r.label)
                                                           for i, r in enumerate(scen.runs)]


def mathtext_problem(text: str) -> str | None:
    """Why matplotlib cannot lay out ``text`` (its $...$ mathtext), or None; matplotlib is imported
    only for a text with two '$'."""
    if text.count("$") < 2:
        return None
    from matplotlib.mathtext import MathTextParser
    try:
        MathTextParser("path").parse(text)
    except Exception as exc:  # noqa: BLE001 - matplotlib raises ValueError or its parser's own errors
        return " ".join(str(exc).split())
    return None


def check_figure_texts(scen: Scenario) -> None:
    """ScenarioError listing every text of the scenario that is not valid mathtext (one line each)."""
    rd = Reader(scen.path, scen.overrides, error=ScenarioError)
    for key, text in figure_texts(scen):
        problem = mathtext_problem(text)
        if problem is not None:
            rd.add(rd.err(key, f"is not valid matplotlib mathtext ({clip(problem, 120)}); escape a literal "
                               f"dollar as \\$"))
    rd.done()
