"""A sweep's table (``table.parquet`` and ``table.csv``, one row per (point, run), each rewritten
atomically) and its journal (``rows.jsonl``: every row as it arrives, emptied at each checkpoint of the
table), read back to resume a sweep; a damaged journal line is skipped with a warning (its point runs
again)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from ..reader import toml_kind
from .spec import JOURNAL, TABLE, Sweep, SweepError, jsonable

__all__ = ["column_kinds", "row_problem", "read_table", "Journal", "write_table"]


def column_kinds(sweep: Sweep) -> dict:
    """{column: its TOML kind} for the varied keys of a sweep (what a journal line's values must be)."""
    kinds = {k: toml_kind(v[0]) for k, v in sweep.grid}
    kinds.update({k: "number" for k, _ in sweep.montecarlo})
    return kinds


_TEXT_COLUMNS = ("run", "hash", "status", "message")


def row_problem(row, kinds: dict) -> str | None:
    """Why a journal line's value is not a row of this sweep (None: it is one)."""
    if not isinstance(row, dict):
        return f"a JSON {type(row).__name__}, not an object"
    h = row.get("hash")
    if not (isinstance(h, str) and len(h) == 16 and all(c in "0123456789abcdef" for c in h)):
        return f"hash {h!r} is not 16 hex digits"
    if not (isinstance(row.get("point"), int) and not isinstance(row["point"], bool) and row["point"] >= 0):
        return f"point {row.get('point')!r} is not an integer >= 0"
    for c in _TEXT_COLUMNS:
        if not isinstance(row.get(c), str):
            return f"{c} {row.get(c)!r} is not a string"
    for c, v in row.items():
        kind = kinds.get(c)
        if kind is None and c not in _TEXT_COLUMNS and c != "point":
            kind = "metric"           # a metric, or thrust_max.<i>
        if kind in ("metric", "number"):
            if v is not None and not isinstance(v, (int, float)):
                return f"{c} {v!r} is not a number"
        elif kind is not None and c in kinds and toml_kind(v) != kind:
            return f"{c} {v!r} is not a {kind}"
    return None


def read_table(out: Path, kinds: dict | None = None, warn=None):
    """The rows of a previous invocation: the table, plus the journal's rows recorded after its last
    checkpoint (a sweep killed without a chance to write its table); None if there are none. A journal
    line that is not a row (cut short by a kill, or damaged: ``kinds`` are the varied keys' types) is
    skipped, with a ``warn`` naming it: that point simply runs again."""
    import pandas as pd
    p = out / f"{TABLE}.parquet"
    df: pd.DataFrame | None = None
    if p.is_file():
        try:
            df = pd.read_parquet(p)
        except Exception as exc:  # noqa: BLE001 - pyarrow raises several types for a damaged file
            raise SweepError(f"{p}: cannot read the existing table to resume ({exc}); move it away to start "
                             f"over") from None
    extra: list[dict] = []
    j = out / JOURNAL
    if j.is_file():
        have = set(df["hash"]) if df is not None and "hash" in df else set()
        bad = []
        lines = j.read_text(errors="replace").splitlines()
        for i, line in enumerate(lines, 1):
            if not line.strip():
                continue
            problem: str | None
            try:
                row = json.loads(line)
            except (ValueError, RecursionError):
                row, problem = None, "not JSON"
            else:
                problem = row_problem(row, kinds or {})
            if problem is not None:
                if not (i == len(lines) and problem == "not JSON"):   # the last line cut short by a kill: silent
                    bad.append(f"line {i}: {problem}")
                continue
            if row["hash"] not in have:
                have.add(row["hash"])
                extra.append(row)
        if bad and warn is not None:
            more = f" (and {len(bad) - 3} more)" if len(bad) > 3 else ""
            warn(f"{j}: skipped {len(bad)} damaged line(s), those points run again: {'; '.join(bad[:3])}{more}")
    if extra:
        df = pd.concat([df, pd.DataFrame(extra)], ignore_index=True) if df is not None else pd.DataFrame(extra)
    return df


class Journal:
    """Append-only record of each row as it arrives (one JSON line, flushed to the OS: ~0.1 ms, so a
    killed sweep loses no finished run), emptied at every checkpoint of the table."""

    def __init__(self, out: Path):
        self.path = out / JOURNAL
        self.fh = open(self.path, "a", encoding="utf-8")

    def add(self, row: dict):
        self.fh.write(json.dumps(row, default=jsonable) + "\n")
        self.fh.flush()

    def checkpointed(self):
        self.fh.truncate(0)
        self.fh.seek(0)

    def close(self, remove: bool):
        self.fh.close()
        if remove:
            self.path.unlink(missing_ok=True)


def write_table(out: Path, rows: list[dict], varied: list[str]):
    """table.parquet and table.csv, each written to a temporary file and renamed into place."""
    import pandas as pd
    df = pd.DataFrame(rows)
    if len(df):
        first = ["point", "run", *[k for k in varied if k in df.columns], "status", "diverged_at", "message"]
        df = df[first + [c for c in df.columns if c not in first]].sort_values(["point", "run"], kind="stable")
    from .. import procs
    for suffix, write in (("parquet", lambda f: df.to_parquet(f, index=False)),
                          ("csv", lambda f: df.to_csv(f, index=False))):
        p = out / f"{TABLE}.{suffix}"
        tmp = out / f".{TABLE}.{suffix}.{os.getpid()}.tmp"
        with procs.critical():          # a second Ctrl-C waits for the rename (procs.hard_exit)
            try:
                write(tmp)
                os.replace(tmp, p)
            finally:
                tmp.unlink(missing_ok=True)
    return df
