"""The local executor of a sweep: worker processes on this machine (one per core by default), each with
its own pipe, its instance pool warmed up before its first run; a worker that dies or runs past a run's
limit makes that run a failed row and is replaced. The FMUs are unzipped once, in the parent, and
shared by the workers (members common to several FMUs unzipped once)."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from ..cosim.units import adopt_extracted, extracted_dirs
from .rows import failed_row, own_pool, run_task, warm_up

__all__ = ["LocalWorkers", "run_local", "pre_extract", "extract_deduplicated", "local_init"]


def local_init(extracted=None, warm=()):
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the parent's to handle
    if extracted:                                  # the parent's extraction of the FMUs (spawned workers)
        adopt_extracted(extracted)
    for scen, run_name, fmu_dir in warm:
        warm_up(scen, run_name, fmu_dir)


_SHARED_EXTRACTION: dict[str, str] = {}
_SHARED_MEMBERS: dict[tuple, str] = {}     # (name in the archive, CRC-32, size) -> a file already unzipped
#: the members that may be shared between FMUs' directories: our FMUs' private package and the pythonfmu they
#: bundle (never written; a hard-linked file edited in place would change in every FMU holding it). Not the
#: FMU's binary: byte-identical copies of one library at two paths are one inode, which the dynamic loader
#: returns as the first copy's handle (with the first copy's location), nor anything of a user's FMU.
_SHAREABLE = ("resources/_subcontact_", "resources/pythonfmu/")


def extract_deduplicated(path) -> str:
    """Unzip one FMU into a new directory (removed at exit). A member of our FMUs' private package (or of
    the pythonfmu they bundle, ``_SHAREABLE``) that an FMU unzipped before in this process holds too (same
    path in the archive, CRC-32 and size: ~3 MB of compiled modules each) is hard-linked to that copy
    instead of decompressed again; anything else, or where linking fails, is unzipped by fmpy (which
    checks every member's name)."""
    import zipfile

    from fmpy import extract

    from .. import procs
    ud = procs.temp_dir("fmu")
    with zipfile.ZipFile(path) as z:
        infos = [i for i in z.infolist() if not i.is_dir()]

    def plain(name):
        parts = name.split("/")
        return (name.startswith(_SHAREABLE) and all(x and x not in (".", "..") for x in parts)
                and "\\" not in name and ":" not in name)

    links = {i.filename: _SHARED_MEMBERS[k] for i in infos
             if plain(i.filename) and (k := (i.filename, i.CRC, i.file_size)) in _SHARED_MEMBERS}
    extract(str(path), unzipdir=ud, include=lambda n: n not in links)
    failed = []
    for name, src in links.items():
        dest = os.path.join(ud, *name.split("/"))
        try:
            os.makedirs(os.path.dirname(dest), exist_ok=True)
            os.link(src, dest)
        except OSError:
            failed.append(name)
    if failed:                                     # e.g. another file system: unzip those too
        with zipfile.ZipFile(path) as z:
            for name in failed:
                z.extract(name, ud)
    for i in infos:
        if plain(i.filename) and i.filename not in links:
            _SHARED_MEMBERS.setdefault((i.filename, i.CRC, i.file_size), os.path.join(ud, *i.filename.split("/")))
    return ud


def pre_extract(tasks, fmu_dir: Path) -> dict:
    """Unzip every FMU the tasks' systems use once, in this process, without loading any (and without
    touching this process's own extraction cache, cosim.units.extracted_dirs): the local workers share
    these directories (read only) instead of each decompressing its own copy (0.1-0.3 s per worker),
    and members the FMUs have in common are unzipped once (:func:`extract_deduplicated`).
    Returns {FMU sha256: directory}, what the workers put into their extraction cache."""
    from ..cosim.system import InvalidSystem, model_info
    from ..runner import fmu_path
    paths: set[Path] = set()
    for t in tasks:
        scen = t["scenario"]
        run = next(r for r in scen.runs if r.name == t["run"])
        paths.update(fmu_path(c, fmu_dir) for c in scen.system_of(run).components)
    out = {}
    for p in sorted(paths):
        try:
            info = model_info(p)
        except (InvalidSystem, OSError):
            continue                               # the run's own check reports it, as a row
        if info.sha256 not in _SHARED_EXTRACTION:
            try:
                ud = extract_deduplicated(p)
            except Exception:  # noqa: BLE001 - zipfile and OS errors: the workers extract (and report) it
                continue
            _SHARED_EXTRACTION[info.sha256] = ud
        out[info.sha256] = _SHARED_EXTRACTION[info.sha256]
    return out


#: seconds a worker has, past a run's limit (experiment.timeout), to report the timeout itself (naming the
#: instance and the call it is in) before the parent kills it
_KILL_GRACE = 2.0
#: and, for a worker that has not begun its first run yet, as long again as a warm-up may take when loaded
_WARM_UP_GRACE = 30.0


def _worker_main(conn, parent_pid: int, extracted, warm):
    """A local sweep worker: dies with its parent (procs.die_with_parent), warms up, then runs the tasks
    it is sent (``(task, fmu_dir)``; None ends it) and sends each row back. A run past its scenario's
    ``timeout``: a thread asks the master to stop (the row fails with "timeout after N s", naming where
    the run is); if the run is inside a call that never returns, the thread sends that row itself and
    the worker leaves at once (the parent starts another)."""
    import threading

    from .. import procs
    from ..cosim.master import clear_stop
    procs.die_with_parent(parent_pid)
    local_init(extracted, warm)
    lock = threading.Lock()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            break
        if msg is None:
            break
        task, fmu_dir = msg
        limit = getattr(task["scenario"], "timeout", None)
        done = threading.Event()
        timer = None
        if limit is not None:
            timer = threading.Timer(limit, _worker_timeout, (task, limit, conn, lock, done, time.perf_counter()))
            timer.daemon = True
            timer.start()
        clear_stop()
        if limit is not None:
            with lock:
                conn.send(("start",))       # the parent's clock for this run starts now (not at the warm-up)
        try:
            row = run_task(task, fmu_dir)
        except BaseException as exc:  # noqa: BLE001 - a row, whatever happened
            row = failed_row(task, f"{type(exc).__name__}: {exc}")
        if timer is not None:
            timer.cancel()
        with lock:
            done.set()
            conn.send(row)
    conn.close()


def _worker_timeout(task, limit, conn, lock, done, t_start):
    """In a worker, at a run's limit: ask the run to stop (its row then says "timeout after N s", where
    it was); if it has not returned within TIMEOUT_GRACE, send its failed row (naming where it is stuck)
    marked as the worker's last, and leave."""
    from .. import procs
    from ..cosim.master import current_call, request_stop
    if done.is_set():
        return
    request_stop(f"timeout after {limit:g} s")
    time.sleep(procs.TIMEOUT_GRACE)
    with lock:
        if done.is_set():
            return
        where = current_call() or "the FMUs"
        row = failed_row(task, f"timeout after {limit:g} s: {where} did not return (worker process replaced)")
        row["task_time_s"] = time.perf_counter() - t_start
        conn.send(("left", row))
        os._exit(0)


def _fmus_named(task) -> str:
    """The FMU files of a task's run, the users' first (a worker that died ran one of them)."""
    scen = task["scenario"]
    try:
        run = next(r for r in scen.runs if r.name == task["run"])
        comps = sorted(scen.system_of(run).components, key=lambda c: c.builtin)
        return ", ".join(f"{c.name}: {c.fmu if not c.builtin else c.fmu + '.fmu'}" for c in comps)
    except Exception:  # noqa: BLE001
        return "?"


def _death(exitcode) -> str:
    import signal
    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"was killed by {name}"
    return f"exited with status {exitcode}"


def _grace(slot) -> float:
    """How long past a run's limit the parent waits for its worker: _KILL_GRACE once the worker has
    begun a run, plus _WARM_UP_GRACE before (its first run is sent while it warms up)."""
    return _KILL_GRACE + (0.0 if slot.started else _WARM_UP_GRACE)


class _Slot:
    """One worker process, its pipe, the tasks sent to it (the first is running) and when it began."""

    def __init__(self, proc, conn):
        self.proc, self.conn = proc, conn
        self.tasks: list = []
        self.began = time.monotonic()
        self.started = False         # the worker said its first task began (it has warmed up)


class LocalWorkers:
    """The worker processes of a local sweep, started once the sweep's points are resolved: the FMUs of
    the base scenario's selected runs are extracted here, the workers are forked and each warms up
    (:func:`warm_up`) before its first run. Each worker has its own pipe: the parent knows which run
    each one is in, so a worker that dies (killed, a crash in an FMU, an FMU's ``os._exit``) or runs past
    the run's limit makes that run a failed row and is replaced; the sweep goes on."""

    def __init__(self, workers: int, fmu_dir: Path, warm_tasks=()):
        import multiprocessing as mp

        # fork starts a worker in milliseconds (spawn: ~1 s of imports each); it is safe while this process
        # has loaded no FMU (an FMU's embedded state must not be duplicated), else spawn
        self.ctx = (mp.get_context("fork") if sys.platform == "linux" and not extracted_dirs()
                    else mp.get_context("spawn"))
        self.extracted = pre_extract(warm_tasks, fmu_dir)
        self.warm = [(t["scenario"], t["run"], str(fmu_dir)) for t in warm_tasks]
        self.workers = workers
        self.ended: set[int] = set()
        self.slots = [self._start() for _ in range(workers)]

    def _start(self) -> _Slot:
        from .. import procs
        here, there = self.ctx.Pipe()
        p = self.ctx.Process(target=_worker_main, args=(there, os.getpid(), self.extracted, self.warm),
                             daemon=True, name="subcontact-sweep-worker")
        p.start()
        there.close()
        assert p.pid is not None            # set by start()
        procs.add_child(p.pid)
        return _Slot(p, here)

    def _end(self, slot: _Slot, kill: bool):
        from .. import procs
        if kill and slot.proc.exitcode is None:
            slot.proc.kill()
        slot.proc.join(timeout=10.0)
        slot.conn.close()
        procs.discard_child(slot.proc.pid)
        self.ended.add(slot.proc.pid)

    def replace(self, slot: _Slot, kill: bool) -> _Slot:
        self._end(slot, kill)
        new = self._start()
        self.slots[self.slots.index(slot)] = new
        return new

    def close(self, kill: bool = False):
        from .. import procs
        if not self.slots:
            return
        slots, self.slots = self.slots, []
        for s in slots:
            if not kill:
                try:
                    s.conn.send(None)
                except OSError:
                    pass
        for s in slots:
            if not kill:
                s.proc.join(timeout=10.0)
            self._end(s, kill=True)
        procs.remove_stale(self.ended)          # what a killed worker left in the temporary directory


def run_local(tasks, fmu_dir: Path, workers: int, started: LocalWorkers | None = None):
    """Yield rows as they finish, from a pool of ``workers`` processes (no FMU state is inherited;
    ``started``: the pool, already started by run_sweep); the FMUs are extracted once here and shared
    by the workers (each loads and instantiates its own). With one worker and no run limit
    (experiment.timeout), the runs are made in this process."""
    limited = any(getattr(t["scenario"], "timeout", None) is not None for t in tasks)
    if workers == 1 and started is None and not limited:
        # in this process: a pool for this sweep only, freed at its end (a caller's process keeps no FMU
        # instance alive after the sweep; worker processes keep theirs until they exit)
        adopt_extracted(pre_extract(tasks, fmu_dir))      # common members unzipped once
        with own_pool():
            for t in tasks:
                yield run_task(t, fmu_dir=fmu_dir)
        return
    from collections import deque
    from multiprocessing.connection import wait

    pool = started if started is not None else LocalWorkers(min(workers, len(tasks)), fmu_dir)
    extracted = pre_extract(tasks, fmu_dir)
    extra = {k: v for k, v in extracted.items() if pool.extracted.get(k) != v}
    if extra:                 # FMUs the workers were not given at their start: with every task
        tasks = [dict(t, extracted=extra) for t in tasks]
    todo = deque(tasks)
    ok = False
    try:
        def feed(slot, depth=2):
            # two tasks per worker: the next is there when one ends (no round trip between two runs), while
            # there are enough for every worker: the last ones never wait behind another worker's run
            while todo and len(slot.tasks) < (depth if len(todo) >= len(pool.slots) else 1):
                t = todo.popleft()
                if not slot.tasks:
                    slot.began = time.monotonic()
                slot.tasks.append(t)
                slot.conn.send((t, fmu_dir))

        def lost(slot, row):
            # the slot's first task gets ``row``; the others go back to the queue; a new worker takes over
            todo.extendleft(reversed(slot.tasks[1:]))
            new = pool.replace(slot, kill=True)
            feed(new)
            return row

        for depth in (1, 2):
            for s in pool.slots:
                feed(s, depth)
        while any(s.tasks for s in pool.slots):
            busy = [s for s in pool.slots if s.tasks]
            limits = [s.began + s.tasks[0]["scenario"].timeout + _grace(s) for s in busy
                      if s.tasks[0]["scenario"].timeout is not None]
            ready = wait([s.conn for s in busy] + [s.proc.sentinel for s in busy],
                         timeout=max(0.0, min(limits) - time.monotonic()) if limits else None)
            for s in busy:
                task = s.tasks[0]
                if s.conn in ready or (s.proc.sentinel in ready and s.conn.poll()):
                    try:
                        msg = s.conn.recv()
                    except (EOFError, OSError):
                        msg = None
                    if isinstance(msg, tuple) and msg[0] == "start":   # a limited run began
                        s.began, s.started = time.monotonic(), True
                        continue
                    if isinstance(msg, tuple):      # the worker's own timeout report: it has left
                        yield lost(s, msg[1])
                        continue
                    if msg is not None:
                        s.tasks.pop(0)
                        s.began = time.monotonic()
                        feed(s)
                        yield msg
                        continue
                if s.proc.sentinel in ready or s.conn in ready:      # died (or closed its pipe)
                    s.proc.join(timeout=1.0)
                    yield lost(s, failed_row(task, f"the worker process {_death(s.proc.exitcode)} during this "
                                                    f"run (FMUs {_fmus_named(task)}); worker replaced"))
                    continue
                lim = task["scenario"].timeout
                if lim is not None and time.monotonic() > s.began + lim + _grace(s):
                    yield lost(s, failed_row(task, f"timeout after {lim:g} s: the worker did not answer (FMUs "
                                                    f"{_fmus_named(task)}); worker killed and replaced"))
        ok = True
    finally:
        pool.close(kill=not ok)
