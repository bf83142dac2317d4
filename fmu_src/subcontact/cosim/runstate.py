"""The run in progress in this process: deferred Ctrl-C/SIGTERM (:class:`DeferredSignals`), and the
view another thread (procs.Watchdog, a sweep worker's limit) has of it (:func:`current_call`,
:func:`request_stop`)."""

from __future__ import annotations

from .types import RunTimeout

__all__ = ["DeferredSignals", "request_stop", "clear_stop", "current_time", "current_call", "ACTIVE", "PENDING"]


class DeferredSignals:
    """Ctrl-C (SIGINT) or SIGTERM during a run sets a flag that the loop checks between steps (every
    1000), instead of raising inside an FMU's Python code (which pythonfmu would turn into an fmi2Fatal);
    the loop then raises KeyboardInterrupt, or calls the SIGTERM handler that was installed before. A
    signal the process ignores (a sweep worker's SIGINT) stays ignored. :func:`request_stop` (a wall-clock
    limit, from another thread) sets the flag to its reason: the loop then raises MasterError."""

    def __enter__(self):
        import signal
        import threading
        self.flag = [False]
        self.old = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                if signal.getsignal(sig) == signal.SIG_IGN:
                    continue
                self.old[sig] = signal.signal(sig, lambda signum, frame: self.flag.__setitem__(0, signum))
        return self

    def __exit__(self, *exc):
        import signal
        for sig, old in self.old.items():
            signal.signal(sig, old)
        return False

    def raise_it(self):
        """Raise what the deferred signal would have raised."""
        import signal
        signum = self.flag[0]
        if isinstance(signum, str):          # request_stop: the run fails with this reason
            raise RunTimeout(signum)
        if signum is True:                   # requested before the loop began (see request_stop)
            raise RunTimeout(f"{self.pending}, stopped at t = {current_time():.9g} s")
        old = self.old.get(signum)
        if signum == signal.SIGTERM:
            if old == signal.SIG_IGN:
                self.flag[0] = False
                return
            if callable(old):        # the handler installed before (e.g. the CLI's, which raises); one that
                self.flag[0] = False  # returns lets the run go on, as Python would (a sweep's sends SIGINT)
                old(signum, None)
                return
            raise SystemExit(128 + signal.SIGTERM)
        raise KeyboardInterrupt


#: the run in progress in this process (at most one: runs are in the main thread), for another thread
#: (procs.Watchdog, a sweep worker's limit) to ask where it is and to stop it
ACTIVE: dict = {}


PENDING: list = [None]     # a stop requested before the step loop began (FMUs still loading)


def request_stop(reason: str) -> bool:
    """Ask the run in progress to fail with ``reason`` at its next check (between chunks of steps, as
    for Ctrl-C); before its step loop has begun, at the loop's first check. True if a loop is running."""
    flag = ACTIVE.get("interrupted")
    if flag is None:
        PENDING[0] = reason
        return False
    where = current_call()
    flag.flag[0] = f"{reason}" + (f", stopped in {where}" if where else "")
    return True


def clear_stop():
    """Forget a stop requested for an earlier run (the next run starts with a new limit)."""
    PENDING[0] = None


def current_time() -> float | None:
    """The communication point the run in progress has reached (None: no run)."""
    a = ACTIVE
    if "t0" not in a:
        return None
    c = a.get("compiled")
    k = c.progress.cur_k if c is not None else a.get("k", 0)
    return a["t0"] + k * a["h"]


def current_call() -> str | None:
    """Where the run in progress is: "instance 'x' (file) in fmi2DoStep at t = ... s" (with the compiled
    loop; the Python loop names the instances only), or None when no run is in progress."""
    a = ACTIVE
    if "t0" not in a:
        return None
    c = a.get("compiled")
    t = current_time()
    if c is not None and 0 <= c.progress.cur < len(c.units):
        u, call = c.units[c.progress.cur]
        return f"instance '{u.name}' ({u.fmu}) in {call} at t = {t:.9g} s"
    names = ", ".join(f"'{n}' ({f})" for n, f in a.get("units", ()))
    return f"one of the instances {names} at t >= {t:.9g} s"

