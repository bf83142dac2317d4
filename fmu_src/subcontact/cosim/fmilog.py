"""FMI 2.0 callbacks for fmpy's FMU2Slave whose logger stays valid for the life of the process.

fmpy formats an FMU's variadic log message in C (``fmpy.logging.addLoggerProxy``): the callbacks'
``logger`` becomes fmpy's ``logMessage``, which calls ONE process-wide pointer, ``s_logger``, set to
the Python callback of the LAST ``addLoggerProxy`` call in the process. Every instance made with such
callbacks, whoever made it, logs to that one target. A master that registers a ctypes callback per run
leaves ``s_logger`` pointing at freed memory once that run's callbacks are collected; an instance
still alive (an :class:`~subcontact.cosim.master.InstancePool`'s, a test's) or made later with older
callbacks that logs then jumps into a freed libffi closure: SIGSEGV or SIGILL in the FMU's call
(seen in fmi2Instantiate and fmi2ExitInitializationMode; docs/performance.md, "The FMI layer").

Here one ctypes callback, made once and never freed, is the proxy's target; it routes each message
by the instance's ``componentEnvironment`` (a key per :class:`LogCallbacks`) to that owner's Python
function. :func:`claim` points the proxy at it again, as every master run does before it calls an FMU:
other code in the process (``fmpy.simulate_fmu``, fmpy's import) may have registered a short-lived
target since. A message whose key is unknown (a released owner, another library's instance) is
printed to stderr when it is a warning or an error, and otherwise dropped.
"""

from __future__ import annotations

import itertools
import sys
import threading
from collections.abc import Callable
from ctypes import byref

__all__ = ["LogCallbacks", "claim", "fmi3_logger"]

#: (instance name, status, category, message) -> None
Target = Callable[[str, int, str, str], None]

_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}
_targets: dict[int, Target] = {}
_keys = itertools.count(1)
_lock = threading.Lock()
_shared = None          # (logger, allocateMemory, freeMemory): ctypes callbacks never freed


def _text(b) -> str:
    return b.decode(errors="replace") if b else ""


def _dispatch(env, instance_name, status, category, message):
    try:
        target = _targets.get(env or 0)
        if target is not None:
            target(_text(instance_name), int(status), _text(category), _text(message))
        elif status in (1, 3, 4):
            print(f"[{_STATUS.get(status, status)}] {_text(instance_name)}: {_text(message)}", file=sys.stderr)
    except Exception:  # noqa: BLE001 - nothing may propagate into the FMU's C frame
        pass


def _callbacks():
    global _shared
    with _lock:
        if _shared is None:
            from fmpy.fmi1 import calloc, free
            from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackLoggerTYPE
            _shared = (fmi2CallbackLoggerTYPE(_dispatch), fmi2CallbackAllocateMemoryTYPE(calloc),
                       fmi2CallbackFreeMemoryTYPE(free))
        return _shared


def claim() -> None:
    """Point fmpy's process-wide logger proxy at this module's dispatcher (cheap: one C call)."""
    from fmpy.fmi2 import fmi2CallbackFunctions
    from fmpy.logging import addLoggerProxy
    cb = fmi2CallbackFunctions()
    cb.logger = _callbacks()[0]
    addLoggerProxy(byref(cb))      # sets s_logger; this throwaway struct is not used by any instance


class LogCallbacks:
    """fmi2CallbackFunctions (``.struct``, for ``FMU2Slave.instantiate(callbacks=...)``) whose messages go
    to ``target(instance_name, status, category, message)`` until :meth:`close`. Keep the object as long
    as any instance made with it lives (FMI 2.0: the callbacks must outlive the instance)."""

    def __init__(self, target: Target):
        from fmpy.fmi2 import fmi2CallbackFunctions
        logger, allocate, free = _callbacks()
        self.key = next(_keys)
        _targets[self.key] = target
        cb = fmi2CallbackFunctions()
        cb.logger = logger
        cb.allocateMemory = allocate
        cb.freeMemory = free
        cb.componentEnvironment = self.key
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(byref(cb))      # cb.logger: fmpy's formatting proxy; s_logger: the dispatcher
        self.struct = cb

    def close(self) -> None:
        """Stop routing (the instances made with these callbacks are freed)."""
        _targets.pop(self.key, None)


_shared3: list = []      # [the fmi3LogMessageCallback]: never freed
_names3: dict[int, tuple[int, str]] = {}     # instance environment -> (LogCallbacks key, instance name)


def _dispatch3(env, status, category, message):
    try:
        key, name = _names3.get(env or 0, (0, "?"))
        target = _targets.get(key)
        if target is not None:
            target(name, int(status), _text(category), _text(message))
        elif status in (1, 3, 4):
            print(f"[{_STATUS.get(status, status)}] {name}: {_text(message)}", file=sys.stderr)
    except Exception:  # noqa: BLE001 - nothing may propagate into the FMU's C frame
        pass


def fmi3_logger(callbacks: LogCallbacks, instance_name: str):
    """(fmi3LogMessageCallback, instance environment) for an FMI 3.0 instance whose messages go to
    ``callbacks``' target under ``instance_name`` (FMI 3.0 passes the environment, not the name). The
    callback lives as long as the process: an instance may log until it is freed."""
    with _lock:
        if not _shared3:
            from fmpy.fmi3 import fmi3LogMessageCallback
            _shared3.append(fmi3LogMessageCallback(_dispatch3))
        env = next(_keys)
        _names3[env] = (callbacks.key, instance_name)
    return _shared3[0], env
