"""Publishing a scorecard: ``score.json`` and ``report.html`` into a directory, all-or-nothing (staged
beside it and exchanged in, with the lock and the marker of a results directory: subcontact.results)."""

from __future__ import annotations

from pathlib import Path

from ..results import ResultsTarget, atomic_write, write_json_atomic
from .card import Scorecard
from .report import html_report

__all__ = ["publish", "score_into", "SCORE_FILE", "REPORT_FILE"]

SCORE_FILE = "score.json"
REPORT_FILE = "report.html"


def publish(card: Scorecard, out_dir) -> dict[str, Path]:
    """Write the scorecard's files into ``out_dir`` (new, empty, or a directory subcontact wrote: another
    directory is refused, ResultsDirError); the previous content stays whole until the new one is complete.
    Returns {"score": path, "report": path}."""
    from .. import procs
    target = ResultsTarget(Path(out_dir))
    target.check()
    text = html_report(card)                       # everything that may fail before anything is written
    with target.locked():
        stage = target.new_stage()
        try:
            write_json_atomic(stage / SCORE_FILE, card.data)
            atomic_write(stage / REPORT_FILE, lambda fh: fh.write(text.encode("utf-8")), mode="wb")
            target.publish(stage)
        finally:
            procs.remove_tree(stage)
    return {"score": Path(out_dir) / SCORE_FILE, "report": Path(out_dir) / REPORT_FILE}


def score_into(controller, out_dir, tasks=None, **options) -> tuple[Scorecard, dict[str, Path]]:
    """``subcontact score``: refuse a controller FMU that does not meet the controller role (ControllerError
    naming what is missing), a bad task (TaskError) or an unusable ``out_dir`` (ResultsDirError) before any
    run; then :func:`~subcontact.score.battery.score` (``options``: its keyword arguments) and
    :func:`publish`. Returns (the scorecard, its files)."""
    from .battery import score
    from .controllers import ControllerError, user_controller
    from .tasks import load_tasks
    user = user_controller(controller)
    if not user.fits:
        raise ControllerError(user.reason())
    task_list = load_tasks(tasks)
    ResultsTarget(Path(out_dir)).check()
    card = score(controller, task_list, **options)
    return card, publish(card, out_dir)
