"""The scorecard in memory: every row (task, controller, variant) with its status, reason and metrics,
each task's verdicts (thresholds, pass fraction), its ranking of the controllers and which baselines the
user's controller beats; ``data`` is what score.json holds, ``series`` the thinned time series the
report's figures draw."""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass, field
from typing import Any

from ..metrics import SCORE_UNITS
from .controllers import BASELINE_NAMES, BASELINES, USER
from .tasks import METRICS, Task

__all__ = ["Scorecard", "build_scorecard", "summary_table", "FORMAT"]

FORMAT = 1
#: the statuses of a row: the run's (cosim.outcome.Status) and skipped (a task the plant cannot run yet)
COMPLETED = "completed"


@dataclass
class Scorecard:
    data: dict                                   # score.json's content (NaN and inf as null)
    series: dict = field(default_factory=dict)   # (task, controller, variant) -> {"time", "lambda", ...}

    @property
    def tasks(self) -> list[dict]:
        return self.data["tasks"]

    def task(self, name: str) -> dict:
        return next(t for t in self.tasks if t["name"] == name)

    def rows(self, task: str | None = None, controller: str | None = None) -> list[dict]:
        return [r for t in self.tasks if task in (None, t["name"]) for r in t["rows"]
                if controller in (None, r["controller"])]


def _number(v):
    """A metric's value as JSON keeps it: a finite float or int, else None (NaN: undefined; inf: never
    settled, which the row lists under ``unsettled``)."""
    if isinstance(v, bool):
        return v
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return float(v) if math.isfinite(v) else None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _row(task: Task, raw: dict) -> dict:
    status = raw.get("status", "failed")
    metrics, unsettled = {}, []
    for m in METRICS:
        v = raw.get(m)
        if isinstance(v, float) and math.isinf(v):
            unsettled.append(m)
        metrics[m] = _number(v) if v is not None else None
    variant = next((v for v in task.variants if v.name == raw.get("variant")), None)
    failed = [th.text() for th in task.thresholds if not th.holds(raw.get(th.metric))]
    passed = status == COMPLETED and not failed
    return {"controller": raw["run"], "variant": raw.get("variant"),
            "seed": variant.seed if variant is not None else None,
            "values": dict(variant.values) if variant is not None and variant.values else {},
            "status": status, "reason": raw.get("message", "") or "",
            "passed": passed, "failed_thresholds": failed if status == COMPLETED else [],
            "metrics": metrics, "unsettled": unsettled,
            "diverged_at": _number(raw.get("diverged_at", math.nan)),
            "steps": int(raw.get("steps", 0) or 0), "wall_time_s": _number(raw.get("task_time_s", math.nan))}


def _aggregate(task: Task, rows: list[dict]) -> dict:
    """Per controller: runs, passes, failed runs, the verdict (the share of variants passing >= the task's
    pass_fraction), the mean and the worst (largest; smallest for a min threshold) of each metric over the
    completed runs."""
    out = {}
    for c in dict.fromkeys(r["controller"] for r in rows):
        rs = [r for r in rows if r["controller"] == c]
        done = [r for r in rs if r["status"] == COMPLETED]
        mean: dict[str, Any] = {}
        worst: dict[str, Any] = {}
        lower_is_better = {th.metric: not math.isinf(th.max) or math.isinf(th.min) for th in task.thresholds}
        for m in METRICS:
            vals = [r["metrics"][m] for r in done if r["metrics"][m] is not None]
            unset = [r for r in done if m in r["unsettled"]]
            if unset:
                mean[m] = worst[m] = None            # at least one never settled
            elif vals:
                mean[m] = sum(vals) / len(vals)
                worst[m] = max(vals) if lower_is_better.get(m, True) else min(vals)
            else:
                mean[m] = worst[m] = None
        n_pass = sum(r["passed"] for r in rs)
        skipped = all(r["status"] == "skipped" for r in rs)
        out[c] = {"runs": len(rs), "passed_runs": n_pass, "failed_runs": len(rs) - len(done),
                  "passed": (not skipped) and bool(rs) and n_pass >= task.pass_fraction * len(rs) - 1e-12,
                  "skipped": skipped, "mean": mean, "worst": worst,
                  "unsettled": sorted({m for r in done for m in r["unsettled"]})}
    return out


def _skipped(task: Task, rows: list[dict]):
    """Why the whole task was skipped (its scenario not installed, or an engine that could run none of its
    runs: the reasons of its rows), or None."""
    if not task.available():
        return task.skip_reason()
    if rows and all(r["status"] == "skipped" for r in rows):
        return "; ".join(dict.fromkeys(r["reason"] for r in rows))[:1000]
    return None


def _rank_key(task: Task, agg: dict, c: str):
    a = agg[c]
    v = a["mean"].get(task.rank_by)
    unsettled = task.rank_by in a["unsettled"]
    return (not a["passed"], a["failed_runs"], unsettled, math.inf if v is None else v)


def build_scorecard(tasks: list[Task], user, raw_rows: list[dict], meta: dict) -> Scorecard:
    """The scorecard of the rows (the executors' rows and the rows known without a run)."""
    from .. import __version__
    labels: dict[str, str] = {b["name"]: b["label"] for b in BASELINES}
    if user is not None:
        labels[USER] = user.model or user.path.stem
    series = {}
    out_tasks = []
    for task in tasks:
        mine = [r for r in raw_rows if r.get("task") == task.name]
        order: dict[Any, int] = {v.name: i for i, v in enumerate(task.variants)}
        names = [USER, *BASELINE_NAMES] + [r["name"] for r in task.runs]
        ctrl_order: dict[Any, int] = {n: i for i, n in enumerate(names)}
        mine.sort(key=lambda r: (ctrl_order.get(r["run"], 99), order.get(r.get("variant"), 0)))
        for r in task.runs:
            labels.setdefault(r["name"], r.get("label", r["name"]))
        for r in mine:
            if r.get("_series") is not None:
                series[(task.name, r["run"], r.get("variant"))] = r["_series"]
        rows = [_row(task, r) for r in mine]
        agg = _aggregate(task, rows)
        ranking = sorted((c for c in agg if not agg[c]["skipped"]), key=lambda c: _rank_key(task, agg, c))
        entry: dict[str, Any] = {"name": task.name, "description": task.description, "file": str(task.path),
                 "scenario": str(task.scenario), "overrides": list(task.overrides),
                 "variants": [v.name for v in task.variants], "metrics": list(task.metrics),
                 "rank_by": task.rank_by, "pass_fraction": task.pass_fraction,
                 "thresholds": [{"metric": th.metric, "max": _number(th.max), "min": _number(th.min),
                                 "text": th.text()} for th in task.thresholds],
                 "montecarlo": dict(task.montecarlo), "skipped": _skipped(task, rows),
                 "rows": rows, "results": agg, "ranking": ranking}
        if user is not None and USER in agg and not agg[USER]["skipped"]:
            pos = ranking.index(USER)
            entry["user_beats"] = [c for c in ranking[pos + 1:] if c in BASELINE_NAMES]
            entry["user_behind"] = [c for c in ranking[:pos] if c in BASELINE_NAMES]
        out_tasks.append(entry)
    summary: dict[str, Any] = {}
    if user is not None:
        ran = [t for t in out_tasks if not t["skipped"]]
        summary = {"tasks": len(out_tasks), "scored": len(ran),
                   "passed": [t["name"] for t in ran if t["results"].get(USER, {}).get("passed")],
                   "beats": {b: [t["name"] for t in ran if b in t.get("user_beats", [])] for b in BASELINE_NAMES}}
    data = {"kind": "subcontact score", "format": FORMAT, "subcontact": __version__,
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "controller": (None if user is None else
                           {"file": str(user.path), "model": user.model, "sha256": user.sha256,
                            "meets_role": user.fits, "problems": list(user.problems)}),
            "controllers": labels, "units": {m: SCORE_UNITS.get(m, "") for m in METRICS},
            "run": {k: (_number(v) if isinstance(v, float) else v) for k, v in meta.items()},
            "summary": summary, "tasks": out_tasks}
    return Scorecard(data, series)


def _cell(task: dict, c: str) -> str:
    a = task["results"].get(c)
    if a is None:
        return "-"
    if a["skipped"]:
        return "skipped"
    if a["failed_runs"] == a["runs"]:
        return "FAILED"
    v = a["mean"].get(task["rank_by"])
    unit = SCORE_UNITS.get(task["rank_by"], "")
    val = "not settled" if task["rank_by"] in a["unsettled"] else ("n/a" if v is None else f"{v:.3g} {unit}")
    verdict = "pass" if a["passed"] else "fail"
    extra = f" ({a['failed_runs']} failed)" if a["failed_runs"] else ""
    return f"{verdict} {val}{extra}"


def summary_table(card: Scorecard) -> str:
    """The terminal summary: one line per task, one column per controller (pass/fail and the mean of the
    task's ranking metric), the user's rank and which baselines it beats."""
    d = card.data
    ctrls = list(dict.fromkeys(c for t in d["tasks"] for c in t["results"]))
    head = ["task", "ranked by"] + [d["controllers"].get(c, c) for c in ctrls]
    lines = [head] + [[t["name"], t["rank_by"]] + [_cell(t, c) for c in ctrls] for t in d["tasks"]]
    widths = [max(len(x[i]) for x in lines) for i in range(len(head))]
    out = ["  ".join(s.ljust(w) for s, w in zip(row, widths)).rstrip() for row in lines]
    out.insert(1, "  ".join("-" * w for w in widths))
    if d.get("controller") is not None:
        s = d["summary"]
        out.append("")
        out.append(f"{d['controllers'][USER]}: passes {len(s['passed'])} of {s['scored']} tasks scored "
                   f"({s['tasks'] - s['scored']} skipped)")
        for b, names in s["beats"].items():
            out.append(f"  beats {d['controllers'][b]} on {len(names)}: {', '.join(names) if names else '-'}")
        if not d["controller"]["meets_role"]:
            out.append(f"  {d['controller']['file']}: does not meet the controller role: "
                       + "; ".join(d["controller"]["problems"]))
    return "\n".join(out)
