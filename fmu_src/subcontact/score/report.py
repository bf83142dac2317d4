"""The scorecard as one self-contained HTML page: the tables and the figures (PNG as data: URIs), inline
CSS, no script, nothing fetched from the network."""

from __future__ import annotations

import base64
import html
import io
import math
from typing import Any

from ..metrics import SCORE_UNITS
from .card import Scorecard
from .controllers import USER

__all__ = ["html_report", "task_figure"]

_COLOURS = {USER: "#d62728", "sliding_pd_paper": "#1f77b4", "sliding_pd_retuned": "#2ca02c", "pd": "#7f7f7f"}
_CSS = """
body{font-family:sans-serif;margin:1.5em auto;max-width:1100px;color:#222;line-height:1.35}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:.6em 0;font-size:.8em}div.w{overflow-x:auto}
td,th{border:1px solid #ccc;padding:.25em .5em;text-align:right}th{background:#f3f3f3}
td.l,th.l{text-align:left}.pass{background:#e3f5e1}.fail{background:#fbe3e1}.skip{background:#eee;color:#666}
.note{color:#555;font-size:.9em}img{max-width:100%}code{background:#f3f3f3;padding:0 .2em}
"""


def _esc(x) -> str:
    return html.escape(str(x), quote=True)


def _fmt(v, m: str = "", unsettled: bool = False) -> str:
    if unsettled:
        return "not settled"
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if m == "contact_losses" and float(v).is_integer():
        return f"{int(v)}"
    return f"{v:.4g}"


def task_figure(card: Scorecard, task: dict) -> str | None:
    """A data: URI of the task's figure: lambda and the depth error over time, the first variant of each
    controller; None when no run has samples."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    variant = task["variants"][0] if task["variants"] else None
    curves: list[tuple[str, Any]] = [(c, card.series.get((task["name"], c, variant))) for c in task["results"]]
    curves = [(c, s) for c, s in curves if s]
    if not curves:
        return None
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.0), dpi=80)
    try:
        ref: Any = None
        for c, s in curves:
            col = _COLOURS.get(c)
            lam = [v if v is not None and math.isfinite(v) and abs(v) < 1e6 else math.nan for v in s["lambda"]]
            a1.plot(s["time"], lam, color=col, lw=1.1, label=card.data["controllers"].get(c, c))
            a2.plot(s["time"], s["z_error"], color=col, lw=1.1)
            ref = ref or s
        a1.plot(ref["time"], ref["lambda_d"], "k--", lw=0.8, label=r"$\lambda_d$")
        finite = [v for _, s in curves for v in s["lambda"] if v is not None and math.isfinite(v)]
        if finite:
            lo, hi = min(finite), max(finite)
            span = max(float(max(abs(x) for x in ref["lambda_d"])) * 3.0, 50.0)
            a1.set_ylim(max(lo, -span) - 5.0, min(hi, span) + 5.0)
        a1.set_xlabel("t [s]")
        a1.set_ylabel(r"$\lambda$ [N]")
        a2.set_xlabel("t [s]")
        a2.set_ylabel(r"$z - z_d$ [m]")
        a1.legend(fontsize=7, loc="best")
        a1.set_title(f"{task['name']}: contact force ({variant})", fontsize=9)
        a2.set_title("depth error", fontsize=9)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
    finally:
        plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _overview(card: Scorecard) -> str:
    d = card.data
    ctrls = list(dict.fromkeys(c for t in d["tasks"] for c in t["results"]))
    out = ["<table><tr><th class=l>task</th><th class=l>ranked by</th>"
           + "".join(f"<th>{_esc(d['controllers'].get(c, c))}</th>" for c in ctrls) + "</tr>"]
    for t in d["tasks"]:
        cells = []
        for c in ctrls:
            a = t["results"].get(c)
            if a is None:
                cells.append("<td>-</td>")
                continue
            if a["skipped"]:
                cells.append("<td class=skip>skipped</td>")
                continue
            v = a["mean"].get(t["rank_by"])
            rank = t["ranking"].index(c) + 1 if c in t["ranking"] else "-"
            txt = ("FAILED" if a["failed_runs"] == a["runs"] else
                   f"#{rank} {_fmt(v, t['rank_by'], t['rank_by'] in a['unsettled'])}")
            cls = "pass" if a["passed"] else "fail"
            cells.append(f"<td class={cls}>{_esc(txt)}</td>")
        out.append(f"<tr><td class=l><a href='#{_esc(t['name'])}'>{_esc(t['name'])}</a></td>"
                   f"<td class=l>{_esc(t['rank_by'])} [{_esc(SCORE_UNITS.get(t['rank_by'], ''))}]</td>"
                   + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _task_section(card: Scorecard, t: dict) -> str:
    d = card.data
    parts = [f"<h2 id='{_esc(t['name'])}'>{_esc(t['name'])}</h2>", f"<p>{_esc(t['description'])}</p>"]
    if t["skipped"]:
        parts.append(f"<p class=note>Skipped: {_esc(t['skipped'])}</p>")
        return "\n".join(parts)
    th = "; ".join(x["text"] for x in t["thresholds"]) or "none (every run completes)"
    parts.append(f"<p class=note>Scenario <code>{_esc(t['scenario'])}</code>"
                 + (f" with <code>{_esc(' '.join(t['overrides']))}</code>" if t["overrides"] else "")
                 + f"; {len(t['variants'])} variant(s); pass: {_esc(th)} in at least "
                 f"{100 * t['pass_fraction']:g} % of the variants.</p>")
    ms = t["metrics"]
    out = ["<table><tr><th class=l>rank</th><th class=l>controller</th><th>verdict</th><th>runs passed</th>"
           "<th>failed runs</th>"
           + "".join(f"<th>{_esc(m)}<br>[{_esc(SCORE_UNITS.get(m, ''))}]</th>" for m in ms) + "</tr>"]
    for i, c in enumerate(t["ranking"]):
        a = t["results"][c]
        cls = "pass" if a["passed"] else "fail"
        out.append(f"<tr><td class=l>{i + 1}</td><td class=l>{_esc(d['controllers'].get(c, c))}</td>"
                   f"<td class={cls}>{'pass' if a['passed'] else 'fail'}</td><td>{a['passed_runs']}/{a['runs']}</td>"
                   f"<td>{a['failed_runs']}</td>"
                   + "".join(f"<td>{_esc(_fmt(a['mean'].get(m), m, m in a['unsettled']))}"
                             + (f"<br><span class=note>worst {_esc(_fmt(a['worst'].get(m), m))}</span>"
                                if a["runs"] > 1 and a["worst"].get(m) is not None else "") + "</td>" for m in ms)
                   + "</tr>")
    out.append("</table>")
    parts.append("<div class=w>" + "\n".join(out) + "</div>")
    if "user_beats" in t:
        beats = ", ".join(d["controllers"][b] for b in t["user_beats"]) or "none of the baselines"
        parts.append(f"<p><b>{_esc(d['controllers'][USER])}</b> beats {_esc(beats)} here.</p>")
    fig = task_figure(card, t)
    if fig:
        parts.append(f"<img alt='{_esc(t['name'])}: contact force and depth error' src='{fig}'>")
    bad = [r for r in t["rows"] if r["status"] != "completed"]
    if bad:
        parts.append("<table><tr><th class=l>controller</th><th class=l>variant</th><th class=l>status</th>"
                     "<th class=l>reason</th></tr>"
                     + "".join(f"<tr><td class=l>{_esc(d['controllers'].get(r['controller'], r['controller']))}</td>"
                               f"<td class=l>{_esc(r['variant'])}</td><td class='l fail'>{_esc(r['status'])}</td>"
                               f"<td class=l>{_esc(r['reason'][:400])}</td></tr>" for r in bad[:30])
                     + "</table>")
    return "\n".join(parts)


def html_report(card: Scorecard) -> str:
    """The one-page report (UTF-8 text)."""
    d = card.data
    c = d.get("controller")
    who = "baselines only" if c is None else f"{c['model'] or c['file']}"
    head = [f"<h1>subcontact score: {_esc(who)}</h1>"]
    if c is not None:
        head.append(f"<p class=note>FMU <code>{_esc(c['file'])}</code>, sha256 {_esc(c['sha256'][:16])}...; "
                    f"subcontact {_esc(d['subcontact'])}; {_esc(d['created'])}; {d['run'].get('runs')} runs on "
                    f"{_esc(d['run'].get('executor'))} in {_fmt(d['run'].get('wall_time_s'))} s.</p>")
        if not c["meets_role"]:
            head.append(f"<p class=fail>The FMU does not meet the controller role: "
                        f"{_esc('; '.join(c['problems']))}</p>")
        s = d["summary"]
        head.append(f"<p>Passes <b>{len(s['passed'])}</b> of {s['scored']} tasks scored"
                    f" ({s['tasks'] - s['scored']} skipped).</p><ul>"
                    + "".join(f"<li>beats {_esc(d['controllers'][b])} on {len(n)}: {_esc(', '.join(n) or '-')}</li>"
                              for b, n in s["beats"].items()) + "</ul>")
    body = head + ["<h2>Overview</h2>", "<p class=note>Each cell: the rank and the mean of the task's ranking "
                   "metric over its variants; green: the controller passes the task's thresholds.</p>",
                   _overview(card)] + [_task_section(card, t) for t in d["tasks"]]
    return ("<!DOCTYPE html>\n<html lang=en><head><meta charset=utf-8><title>subcontact score: "
            f"{_esc(who)}</title><style>{_CSS}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")
