"""Publishing a scorecard: ``score.json`` and ``report.html`` into a directory, all-or-nothing (staged
beside it and exchanged in, with the lock and the marker of a results directory: subcontact.results)."""

from __future__ import annotations

from pathlib import Path

from ..results import ResultsTarget, atomic_write, write_json_atomic
from .card import Scorecard
from .report import html_report

__all__ = ["publish", "SCORE_FILE", "REPORT_FILE"]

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
