"""``subcontact score CONTROLLER.fmu``: the contact-work benchmark (docs/benchmark.md).

:func:`score` runs the task battery (tasks/*.toml: :mod:`.tasks`) with a user's controller FMU and the
baselines (:mod:`.controllers`), every run through the one run path on the sweep's executors
(:mod:`.battery`), and returns an in-memory :class:`Scorecard` (:mod:`.card`); :func:`publish` writes it
(score.json and the one-page HTML report, :mod:`.report`) all-or-nothing; :func:`summary_table` is the
terminal's table.
"""

from .battery import score
from .card import Scorecard, summary_table
from .controllers import BASELINE_NAMES, BASELINES, USER, ControllerError, user_controller
from .publish import REPORT_FILE, SCORE_FILE, publish, score_into
from .report import html_report
from .tasks import METRICS, Task, TaskError, load_task, load_tasks, shipped_tasks

__all__ = ["score", "Scorecard", "summary_table", "publish", "score_into", "html_report", "load_task", "load_tasks",
           "shipped_tasks", "Task", "TaskError", "ControllerError", "user_controller", "BASELINES",
           "BASELINE_NAMES", "USER", "METRICS", "SCORE_FILE", "REPORT_FILE"]
