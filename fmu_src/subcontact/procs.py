"""Process supervision: temporary directories, a second interrupt, wall-clock limits, worker processes.

* **Temporary directories** (:func:`temp_dir`) are named ``subcontact-<kind>-<pid>-<random>`` in the
  system's temporary directory and removed at exit. A process killed without a chance to clean up
  (SIGKILL, a crash) leaves its directories; :func:`remove_stale` (called by every run, sweep and
  crosscheck) removes those whose process no longer exists, as the results stage of a killed run is removed.
* **A second SIGINT/SIGTERM** (:class:`Watchdog`): the first one is handled where it is safe (between
  steps, docs/results.md); a thread watches the signals (``signal.set_wakeup_fd``: the C-level handler
  writes the signal number even while the main thread is inside an FMU's C code) and, on the second,
  ends the process at once (:func:`hard_exit`): worker processes killed, temporary directories and the
  results stage removed, nothing published, exit 128 + the signal number.
* **Wall-clock limit** of a run (``experiment.timeout``, ``--timeout``): the same thread asks the master
  to stop at its next check (the run fails with "timeout after N s ..."); if the master does not get
  there within :data:`TIMEOUT_GRACE` (an FMU that never returns from a call), the process ends as above
  with exit status 1 and the message naming the instance and the call it is in.
* The Watchdog ends the process only in the command line's process (:data:`standalone`); in a caller's
  process (the Python API) it asks the run to stop and never ends the caller.
* **Worker processes** call :func:`die_with_parent`: the kernel kills them when their parent dies.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import os
import shutil
import signal
import stat
import sys
import tempfile
import threading
import time

__all__ = ["temp_dir", "remove_tree", "uninterrupted", "remove_stale", "hard_exit", "Watchdog", "die_with_parent", "add_child", "discard_child",
           "critical", "removing", "TIMEOUT_GRACE"]

#: seconds after a first SIGINT/SIGTERM that the process has not ended before it says why (an FMU's call)
HINT_AFTER = 2.0
#: seconds the master has, past a run's wall-clock limit, to reach its next check before the process ends
TIMEOUT_GRACE = 1.0

#: True in the command line's process (cli.main): the Watchdog may end the process. In a caller's process
#: (the Python API, a notebook) it only asks the run to stop: ending the caller's process is not ours to do
standalone = False

_PREFIX = "subcontact-"
_TEMP: set[str] = set()            # this process's temporary directories and stages, removed by hard_exit
_CHILDREN: set[int] = set()        # worker processes, killed by hard_exit
_CRITICAL = threading.RLock()      # held while a result file is published: hard_exit waits for it


@contextlib.contextmanager
def uninterrupted():
    """SIGINT and SIGTERM held back (in this thread) while inside: a removal that a second Ctrl-C would cut
    short (leaving part of a directory) completes; a signal that came meanwhile is delivered at the end
    (or, in a process with a :class:`Watchdog`, seen by its thread, which removes everything and exits)."""
    stop = {signal.SIGINT, signal.SIGTERM}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, stop)
    except (AttributeError, OSError, ValueError):  # pragma: no cover - no pthread_sigmask
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def remove_tree(path):
    """shutil.rmtree, not cut short by an interrupt (:func:`uninterrupted`), errors ignored."""
    with uninterrupted():
        shutil.rmtree(path, ignore_errors=True)


def _remove(path: str):
    _TEMP.discard(path)
    remove_tree(path)


def temp_dir(kind: str) -> str:
    """A new private temporary directory ``subcontact-<kind>-<pid>-XXXXXXXX``, removed at exit (also by
    :func:`hard_exit`), and by a later :func:`remove_stale` if this process is killed."""
    if "-" in kind or not kind:
        raise ValueError(f"temp_dir kind {kind!r}: letters and digits only")
    d = tempfile.mkdtemp(prefix=f"{_PREFIX}{kind}-{os.getpid()}-")
    _TEMP.add(d)
    atexit.register(_remove, d)
    return d


@contextlib.contextmanager
def removing(path):
    """Remove ``path`` (a directory) if the process ends at once (:func:`hard_exit`) while inside."""
    p = str(path)
    _TEMP.add(p)
    try:
        yield path
    finally:
        _TEMP.discard(p)


@contextlib.contextmanager
def critical():
    """A section that :func:`hard_exit` lets finish (e.g. publishing a result set: all or nothing)."""
    with _CRITICAL:
        yield


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def _owner_pid(name: str) -> int | None:
    """The pid in ``subcontact-<kind>-<pid>-<random>``, else None."""
    parts = name.split("-")
    if len(parts) == 4 and parts[0] == _PREFIX[:-1] and parts[1].isalnum() and parts[2].isdigit() and parts[3]:
        return int(parts[2])
    return None


def remove_stale(pids=None) -> int:
    """Remove our temporary directories (named by :func:`temp_dir`) whose process has ended: only the
    current user's, only directories, never one of a live process. ``pids``: only those processes'
    (e.g. worker processes just ended). Returns how many were removed."""
    where = tempfile.gettempdir()
    try:
        names = os.listdir(where)
    except OSError:
        return 0
    n = 0
    uid = os.getuid()
    for name in names:
        if not name.startswith(_PREFIX):
            continue
        pid = _owner_pid(name)
        if pid is None or pid == os.getpid() or (pids is not None and pid not in pids):
            continue
        p = os.path.join(where, name)
        try:
            st = os.lstat(p)
        except OSError:
            continue
        if not stat.S_ISDIR(st.st_mode) or st.st_uid != uid or _pid_alive(pid):
            continue
        shutil.rmtree(p, ignore_errors=True)
        n += 1
    return n


def add_child(pid: int):
    _CHILDREN.add(pid)


def discard_child(pid: int):
    _CHILDREN.discard(pid)


def hard_exit(code: int, message: str | None = None):
    """End the process now, from any thread: a publish in progress finishes first (:func:`critical`,
    at most 10 s), worker processes are killed, temporary directories and stages removed, the one-line
    ``message`` printed; no exit handler runs (an FMU may be inside a call that never returns)."""
    _CRITICAL.acquire(timeout=10.0)
    for pid in list(_CHILDREN):
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    if message:
        try:
            sys.stderr.flush()
        except Exception:  # noqa: BLE001 - the stream may be in use by the blocked thread
            pass
        os.write(2, f"\nsubcontact: error: {message}\n".encode(errors="replace"))
    try:                       # the message is the last line: what the main thread says while its files go is not
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.dup2(null, 2)
    except OSError:
        pass
    for d in list(_TEMP):
        shutil.rmtree(d, ignore_errors=True)
    os._exit(code)


_PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid: int):
    """In a worker process: the kernel sends SIGKILL when the parent (the thread that forked it) ends;
    if it has ended already, leave now."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - not Linux: the worker watches the pipe instead
        pass
    if os.getppid() != parent_pid:
        os._exit(1)


class Watchdog:
    """While active (``with Watchdog(what) as w:``), in the main thread: a thread sees SIGINT and SIGTERM
    even while the main thread is blocked in an FMU, and ends the process at once on the second one
    (the first is left to the main thread: the master stops at its next check). ``what`` completes the
    message (what is kept). ``w.limit(seconds, describe)`` / ``w.limit(None)`` arms / disarms the wall-
    clock limit of one run: at the deadline :func:`subcontact.cosim.runstate.request_stop` asks the run to
    stop with "timeout after N s"; TIMEOUT_GRACE later, if it has not returned, :func:`hard_exit(1)`
    with the message naming where the run is (``describe()``)."""

    def __init__(self, kept: str = "nothing was published"):
        self.kept = kept
        self._deadline = None
        self._seconds = None
        self._label = "the run"
        self._fired = False
        self._lock = threading.Condition()
        self._active = False

    def __enter__(self):
        if threading.current_thread() is not threading.main_thread():
            return self
        self._r, self._w = os.pipe()
        os.set_blocking(self._w, False)
        os.set_blocking(self._r, True)
        try:
            self._old_fd = signal.set_wakeup_fd(self._w, warn_on_full_buffer=False)
        except ValueError:                       # pragma: no cover - not the main thread of the interpreter
            os.close(self._r)
            os.close(self._w)
            return self
        self._active = True
        self._count = 0
        self._thread = threading.Thread(target=self._watch, name="subcontact-watchdog", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        if not self._active:
            return False
        self._active = False
        signal.set_wakeup_fd(self._old_fd)
        with self._lock:
            self._deadline = None
            self._lock.notify_all()
        try:
            os.write(self._w, b"\0")             # wake the thread: it sees _active False and leaves
        except OSError:
            pass
        self._thread.join(timeout=5.0)
        os.close(self._r)
        os.close(self._w)
        return False

    def limit(self, seconds: float | None, label: str = "the run"):
        """Arm (``seconds``) or disarm (None) the wall-clock limit of the run now starting."""
        from .cosim.runstate import clear_stop
        clear_stop()
        with self._lock:
            self._seconds = seconds
            self._label = label
            self._deadline = None if seconds is None else time.monotonic() + seconds
            self._fired = False
        if self._active:
            try:
                os.write(self._w, b"\0")
            except OSError:
                pass

    def _watch(self):
        import select
        hint_at = None
        while self._active:
            with self._lock:
                dl = self._deadline
            if hint_at is not None:
                dl = hint_at if dl is None else min(dl, hint_at)
            wait = None if dl is None else max(0.0, dl - time.monotonic())
            ready, _, _ = select.select([self._r], [], [], wait)
            if not self._active:
                return
            if ready:
                data = os.read(self._r, 64)
                for b in data:
                    if b in (signal.SIGINT, signal.SIGTERM):
                        self._count += 1
                        if self._count >= 2 and standalone:
                            name = "SIGTERM" if b == signal.SIGTERM else "SIGINT"
                            hard_exit(128 + b, f"{name} again: stopped at once; {self.kept}; temporary files removed")
                        hint_at = time.monotonic() + HINT_AFTER
                continue
            if hint_at is not None and time.monotonic() >= hint_at:
                hint_at = None
                if not standalone:
                    continue
                # the first signal has not ended the run: an FMU's call has not returned to the master
                os.write(2, b"\nsubcontact: waiting for an FMU's call to return before stopping; interrupt "
                            b"again to stop at once\n")
                continue
            self._timeout()

    def _timeout(self):
        from .cosim.runstate import current_call, request_stop
        with self._lock:
            seconds, label, fired = self._seconds, self._label, self._fired
            if seconds is None or self._deadline is None or time.monotonic() < self._deadline:
                return
            if not fired:
                self._fired = True
                self._deadline = time.monotonic() + TIMEOUT_GRACE
        if not fired:
            request_stop(f"{label}: timeout after {seconds:g} s")
            return
        with self._lock:
            self._deadline = None
        if not standalone:
            return
        where = current_call()
        what = (f"{where} did not return" if where else
                "the run had not reached its first step (its FMUs were loading or initializing)")
        hard_exit(1, f"{label}: timeout after {seconds:g} s: {what}; {self.kept}; temporary files removed")
