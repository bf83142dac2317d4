"""Fixed-step co-simulation master on fmpy's FMU2Slave, for any system of FMI 2.0 co-simulation FMUs.

Time is integer-indexed, t_k = t0 + k h. Before anything is instantiated the system is checked
(:func:`.system.check_system`: variables, causality, types, units, unconnected inputs, start values),
all problems reported at once as :class:`.system.InvalidSystem`. At every communication point t_k:

* ``gauss-seidel`` (default): the components are ordered from the connection graph and each FMU's
  declared direct feedthrough (:func:`.system.gauss_seidel_order`). Along that order each component's
  inputs are set from its sources' outputs at t_k, then its outputs are read. A connection marked
  ``delayed`` (and any connection whose source comes later in the order, which the sort allows only
  for outputs without feedthrough from connected inputs) is read at the start of the step, before its
  source's inputs are set: a feedthrough output such as the plant's lambda is then the value produced
  with the input the source held over the previous step. Then every component does doStep(t_k, h).
* ``jacobi``: every component's outputs are read first, then all inputs are set, then all step, so
  each connection has one step of delay. This is exactly libcosim's and ecos's scheme, including the
  first step: at t0 every component's outputs are those it has after initialization.

The per-step work is a precomputed flat call plan (:class:`CallPlan`): a list of fmi2GetReal /
fmi2SetReal calls on preallocated ctypes arrays, then one fmi2DoStep per component. A component is
read at most twice per step (its delayed/early outputs before its inputs are set, the others after);
the recorded value of an output is the last one read in the step. FMUs are terminated and freed on
every exit path.
"""

from __future__ import annotations

import math
import operator
import os
import sys
import time as _time
from ctypes import c_double, c_uint
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, NamedTuple

import numpy as np

from ..timegrid import whole_steps
from .system import InvalidSystem, ModelInfo, check_system, gauss_seidel_order, model_info
from ..core.errors import SubcontactError

__all__ = ["Instance", "Connection", "Master", "MasterError", "CosimResult", "CallPlan", "InvalidSystem",
           "InstancePool", "RunTimeout", "request_stop", "clear_stop", "current_call"]

_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}
ALGORITHMS = ("gauss-seidel", "jacobi")


class MasterError(SubcontactError, RuntimeError):
    """A co-simulation failed: the message names the instance, the call, the time and the FMU's log.

    ``partial``: the samples recorded before the failure (a CosimResult), when stepping had begun;
    ``time``: the communication point of the failure.
    """

    partial = None
    time = None


class RunTimeout(MasterError):
    """A run stopped at its wall-clock limit (:func:`request_stop`): a failure, never a divergence."""


@dataclass(frozen=True)
class Instance:
    """One component: a name (no '.'), its FMU file, and start values of parameters/inputs by name."""

    name: str
    fmu: Path
    start_values: dict = field(default_factory=dict)
    #: this component's communication step in base steps (docs/multirate.md): it is read, has its inputs
    #: set and does doStep(t_k, step_multiple h) only at t_k with k a multiple of it; outputs held between
    step_multiple: int = 1


@dataclass(frozen=True)
class Connection:
    """src -> dst, each "instance.variable". ``delayed``: the value is read at the start of the step,
    before the source's inputs are set at t_k (it then does not constrain the Gauss-Seidel order)."""

    src: str
    dst: str
    delayed: bool = False

    def split(self, which: str) -> tuple[str, str]:
        s = self.src if which == "src" else self.dst
        inst, _, var = s.partition(".")
        return inst, var


@dataclass
class CosimResult:
    columns: list[str]
    data: np.ndarray
    wall_time: float = 0.0
    steps: int = 0
    #: what the run did differently from the plan, one line each (a pooled instance whose fmi2Reset
    #: failed and that a fresh instance replaced)
    notes: list = field(default_factory=list)

    def __getitem__(self, name):
        return self.data[:, self.columns.index(name)]


class _Read:
    """One fmi2GetReal call of a step: value references and the buffer the values land in."""

    def __init__(self, unit: "_Unit", phase: str):
        self.unit = unit
        self.phase = phase
        self.names: list[str] = []
        self.vrs: list[int] = []

    def want(self, name: str, vr: int) -> int:
        if name in self.names:
            return self.names.index(name)
        self.names.append(name)
        self.vrs.append(vr)
        return len(self.names) - 1

    def finalize(self):
        n = len(self.vrs)
        self.n = n
        self.vr = (c_uint * max(n, 1))(*self.vrs)
        self.buf = (c_double * max(n, 1))()
        self.view = np.frombuffer(self.buf, dtype=np.float64, count=max(n, 1))


class _Unit:
    """One instantiated FMU with its preallocated call buffers."""

    def __init__(self, inst: Instance, unzip_dir: str, info: ModelInfo, log_sink):
        from fmpy.fmi2 import FMU2Slave

        md = info.md
        self.name = inst.name
        self.fmu = inst.fmu
        self.md = md
        self.vars = info.variables
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir,
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=inst.name)
        self.unzip_dir = unzip_dir
        self.log_sink = log_sink
        self.fmu = inst.fmu
        self.where = ""                   # the run, for messages ("scenario.toml: run 'pd'")
        self.sources: list = []           # (set buffer, [(input, "source.output", source unit)]) per fmi2SetReal
        self.instantiated = False
        #: exitInitializationMode returned OK in this run: fmi2Terminate is allowed (FMI 2.0, 4.2.4)
        self.initialized = False
        self.pre = _Read(self, "pre")     # read before this unit's inputs are set at t_k
        self.post = _Read(self, "post")   # read after

    def rebind(self, log_sink):
        """Ready a pooled unit for a new run: no outputs registered yet, the run's log sink."""
        self.log_sink = log_sink
        self.pre = _Read(self, "pre")
        self.post = _Read(self, "post")

    def var(self, name: str):
        if name not in self.vars:
            raise MasterError(f"{_who(self)} ({self.md.modelName}) has no variable '{name}'")
        return self.vars[name]

    def bind(self):
        f = self.slave._functions if hasattr(self.slave, "_functions") else None
        self._get = f["fmi2GetReal"] if f else None
        self._set = f["fmi2SetReal"] if f else None
        self._step = f["fmi2DoStep"] if f else None
        for r in (self.pre, self.post):
            r.finalize()


class CallPlan(NamedTuple):
    """The per-step work, precomputed (what a compiled executor would run).

    ``seq``: (is_read, op) in call order. A read op is (unit, fmi2GetReal, component, vr array, n,
    value buffer); a write op is (unit, fmi2SetReal, component, vr array, n, value buffer,
    [(lo, hi, getter, source buffer)]) where ``buffer[lo:hi] = getter(source buffer)`` fills the
    values. ``step_ops``: (unit, fmi2DoStep, component) in order. ``rec_plan``: (read, destination
    columns, source indices) copying the recorded values out of the read buffers.
    """

    seq: list
    step_ops: list
    rec_plan: list
    order: list
    #: multi-rate (docs/multirate.md): per phase k mod P, the ops and (unit, fmi2DoStep, component, step
    #: multiple) of the components due then; P = lcm of the step multiples (1 for a single-rate system)
    phases: tuple = ()
    #: the same phases without the calls that cannot change what the run computes or records (see
    #: :func:`lean_phases`), and per phase the reads skipped there that feed the record, as (early, late):
    #: done before the phase's calls (a read that precedes every write of the step)
    #: or after them, just before the row is taken; the Python loop runs these
    lean: tuple = ()
    deferred: tuple = ()


def lean_phases(phases, recorded_bufs):
    """Drop from a multi-rate schedule the calls whose result nothing uses (same numbers, fewer calls).

    ``phases``: per phase k (0..P-1) the (seq, step_ops) of CallPlan.phases. Within a phase a read precedes
    every write that takes its values (the plan's order), and the schedule repeats with period P.

    * A read at phase k is needed iff a write that takes its buffer is due in the phases k, k+1, ... before
      the read is due again (cyclically): otherwise its values are overwritten unused. Skipped reads whose
      buffer is recorded are returned per phase, to be done for the step's sample: those that precede
      every write of the step (pre reads, Jacobi's reads, units without inputs) before the step's calls,
      the others after them (a unit's outputs do not change between its place in the step and the row:
      its inputs were set before, and no later call of the step sets them).
    * A write at phase k is needed iff one of its source reads was done in the phases after the write's
      previous due phase, up to k (cyclically): otherwise it would set the values the inputs already hold
      (an FMU's input keeps its value until set again, FMI 2.0 sec. 4.2.2).

    Phase 0 keeps every write and every read a write takes (every component is due at phase 0), so the
    first period equals the full schedule. Returns (lean phases, (early, late) deferred reads per phase)."""
    P = len(phases)
    if P <= 1:
        seq, steps = phases[0] if phases else ((), ())
        keep = {id(src) for is_read, op in seq if not is_read for *_, src in op[6]}
        lean = [(r, op) for r, op in seq if not r or id(op[5]) in keep]
        return ((lean, steps),), (_split_deferred(seq, lambda op: id(op[5]) not in keep, recorded_bufs),)

    reads, writes = {}, {}
    for k, (seq, _) in enumerate(phases):
        for is_read, op in seq:
            (reads if is_read else writes).setdefault(id(op), (op, []))[1].append(k)

    def window_after(k, ks):        # phases k, k+1, ... before the next of ks after k (cyclic)
        nxt = min((j for j in ks if j > k), default=min(ks) + P)
        return {j % P for j in range(k, nxt)}

    def window_before(k, ks):       # phases after the previous of ks before k, up to k (cyclic)
        prv = max((j for j in ks if j < k), default=max(ks) - P)
        return {j % P for j in range(prv + 1, k + 1)}

    consumers = {}                  # source buffer id -> [(write op, its due phases)]
    for op, ks in writes.values():
        for *_, src in op[6]:
            consumers.setdefault(id(src), []).append(ks)
    read_done = {}                  # source buffer id -> phases where its read is kept
    for op, ks in reads.values():
        b = id(op[5])
        read_done[b] = {k for k in ks
                        if any(window_after(k, ks) & set(wks) for wks in consumers.get(b, ()))}
    write_done = {}
    for op, ks in writes.values():
        srcs = [id(src) for *_, src in op[6]]
        write_done[id(op)] = {k for k in ks if any(window_before(k, ks) & read_done.get(b, set()) for b in srcs)}
    lean, deferred = [], []
    for k, (seq, steps) in enumerate(phases):
        keep = [(is_read, op) for is_read, op in seq
                if (k in read_done[id(op[5])] if is_read else k in write_done[id(op)])]
        lean.append((keep, steps))
        deferred.append(_split_deferred(seq, lambda op, k=k: k not in read_done[id(op[5])], recorded_bufs))
    return tuple(lean), tuple(deferred)


def _split_deferred(seq, skipped, recorded_bufs):
    """(early, late): the skipped reads of ``seq`` whose buffer is recorded, split at the first write."""
    early, late = [], []
    wrote = False
    for is_read, op in seq:
        if not is_read:
            wrote = True
        elif skipped(op) and id(op[5]) in recorded_bufs:
            (late if wrote else early).append(op)
    return early, late


class _deferred_sigint:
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
_ACTIVE: dict = {}


_PENDING: list = [None]     # a stop requested before the step loop began (FMUs still loading)


def request_stop(reason: str) -> bool:
    """Ask the run in progress to fail with ``reason`` at its next check (between chunks of steps, as
    for Ctrl-C); before its step loop has begun, at the loop's first check. True if a loop is running."""
    flag = _ACTIVE.get("interrupted")
    if flag is None:
        _PENDING[0] = reason
        return False
    where = current_call()
    flag.flag[0] = f"{reason}" + (f", stopped in {where}" if where else "")
    return True


def clear_stop():
    """Forget a stop requested for an earlier run (the next run starts with a new limit)."""
    _PENDING[0] = None


def current_time() -> float | None:
    """The communication point the run in progress has reached (None: no run)."""
    a = _ACTIVE
    if "t0" not in a:
        return None
    c = a.get("compiled")
    k = c.progress.cur_k if c is not None else a.get("k", 0)
    return a["t0"] + k * a["h"]


def current_call() -> str | None:
    """Where the run in progress is: "instance 'x' (file) in fmi2DoStep at t = ... s" (with the compiled
    loop; the Python loop names the instances only), or None when no run is in progress."""
    a = _ACTIVE
    if "t0" not in a:
        return None
    c = a.get("compiled")
    t = current_time()
    if c is not None and 0 <= c.progress.cur < len(c.units):
        u, call = c.units[c.progress.cur]
        return f"instance '{u.name}' ({u.fmu}) in {call} at t = {t:.9g} s"
    names = ", ".join(f"'{n}' ({f})" for n, f in a.get("units", ()))
    return f"one of the instances {names} at t >= {t:.9g} s"


_EXTRACTED: dict[str, str] = {}


def _extracted(info: ModelInfo) -> str:
    """Unzip an FMU once per process and keep it: a Python FMU's modules stay imported (and refer to
    their files) after the instance is freed, so the directory must outlive every run. The user's FMU
    file is only read."""
    from fmpy import extract

    if info.sha256 not in _EXTRACTED:
        from .. import procs
        ud = procs.temp_dir("fmu")                   # removal registered before unzipping: a Ctrl-C during
        extract(info.path, unzipdir=ud)              # the extraction leaves nothing in TMPDIR either
        _EXTRACTED[info.sha256] = ud
    return _EXTRACTED[info.sha256]


def _slice_getter(indices):
    """buffer -> tuple of buffer[i] for i in indices (C-level; a tuple even for one index)."""
    if len(indices) == 1:
        i = indices[0]
        return lambda buf: (buf[i],)
    return operator.itemgetter(*indices)


def _log_tail(log_sink, name) -> str:
    logs = log_sink.pop(name, [])
    return ("; FMU log: " + " | ".join(logs[-5:])) if logs else ""


def _who(unit) -> str:
    """'<run>: instance 'name' (FMU file)': who a message is about (the run, when the master knows it)."""
    head = f"{unit.where}: " if getattr(unit, "where", "") else ""
    return f"{head}instance '{unit.name}' ({unit.fmu})"


def _upstream(unit: _Unit) -> list:
    """[(source unit, ["controller.u.X = nan", ...])]: the components whose outputs put the non-finite
    values into the inputs that were just set on ``unit`` (the unit that refuses them is not the cause)."""
    by: dict = {}
    for buf, names in unit.sources:
        for j, (_, src, src_unit) in enumerate(names):
            if not math.isfinite(buf[j]):
                by.setdefault(src_unit.name, (src_unit, []))[1].append(f"{src} = {buf[j]}")
    return list(by.values())


def _status_error(unit: _Unit, call: str, status: int, t: float | None = None) -> MasterError:
    when = f" at t = {t:.9g} s" if t is not None else ""
    logs = unit.log_sink.pop(unit.name, [])
    detail = ("; FMU log: " + " | ".join(logs[-5:])) if logs else ""
    causes = _upstream(unit) if call in ("fmi2SetReal", "fmi2DoStep") else []
    if causes:
        head = f"{unit.where}: " if unit.where else ""
        culprits = "; ".join(f"instance '{su.name}' ({su.fmu}) output non-finite values: {', '.join(v[:4])}"
                             f"{' ...' if len(v) > 4 else ''}" for su, v in causes)
        return MasterError(f"{head}{culprits}{when}; instance '{unit.name}' ({unit.fmu}) refused them as inputs: "
                           f"{call} returned {_STATUS.get(status, status)}{detail}")
    return MasterError(f"{_who(unit)}: {call}{when} returned {_STATUS.get(status, status)}{detail}")


class _InstRef(NamedTuple):
    """An instance as messages name it (see _who) before it is loaded."""

    inst: Instance
    where: str

    @property
    def name(self):
        return self.inst.name

    @property
    def fmu(self):
        return self.inst.fmu


class InstancePool:
    """FMU instances kept between the runs of one process (a sweep's worker), so that a run reuses an
    instance of the same FMU file and instance name with fmi2Reset instead of loading and
    instantiating it again (benchmarks/sweep_scaling.py measures the difference). An instance goes
    back to the pool after fmi2Terminate only when its run ended without an error; otherwise it is
    freed. An instance whose fmi2Reset fails (FMI 2.0 lets an FMU refuse it) is freed and a fresh one
    instantiated in its place, counted in ``reset_fallbacks`` and noted in the run's result. The
    callbacks the instances were created with (:class:`.fmilog.LogCallbacks`) stay alive here and
    route the FMUs' log messages to the current run. ``close()`` frees every pooled instance."""

    def __init__(self):
        self._free: dict[tuple, list] = {}
        self.route: dict = {}
        self.callbacks = None       # fmilog.LogCallbacks of this pool's instances
        self.resets = 0
        self.instantiations = 0
        self.reset_fallbacks = 0

    def take(self, key):
        lst = self._free.get(key)
        return lst.pop() if lst else None

    def give(self, key, unit):
        self._free.setdefault(key, []).append(unit)

    def close(self):
        from . import fmilog
        fmilog.claim()      # an FMU may log while it is freed: never into a callback someone else freed
        for lst in self._free.values():
            for u in lst:
                try:
                    u.slave.freeInstance()
                except Exception:  # noqa: BLE001
                    pass
        self._free.clear()
        if self.callbacks is not None:
            self.callbacks.close()
            self.callbacks = None


class Master:
    """Fixed-step master. ``record``: list of (column name, "instance.variable"). ``pool``: an
    :class:`InstancePool` to reuse instances across runs (default: load and free them every run).
    ``where``: the run (e.g. "scenario.toml: run 'pd'"); every MasterError names it, the instance and
    the instance's FMU file, and a non-finite input refused by a component names the output it came from.

    ``allow_unconnected``: "instance.variable" inputs (or "instance.*") that may stay unconnected and
    keep their start values; any other unconnected input without a start value is an error.
    """

    def __init__(self, instances: list[Instance], connections: list[Connection],
                 record: list[tuple[str, str]], algorithm: str = "gauss-seidel",
                 logging_on: bool = True, warn=None, allow_unconnected: Iterable[str] = (),
                 pool: InstancePool | None = None, where: str = ""):
        self.pool = pool
        self.where = where              # the run, at the head of every error ("scenario.toml: run 'pd'")
        if algorithm not in ALGORITHMS:
            raise MasterError(f"algorithm must be 'gauss-seidel' or 'jacobi', got {algorithm!r}")
        self.instances = list(instances)
        self.connections = list(connections)
        self.record = list(record)
        self.algorithm = algorithm
        self.logging_on = logging_on
        self.warn = warn or (lambda msg: print(msg, file=sys.stderr))
        self.allow_unconnected = tuple(allow_unconnected)
        self._infos: dict[str, ModelInfo] | None = None
        self._order: list[str] | None = None

    def check(self) -> list[str]:
        """Check the system (raises InvalidSystem listing every problem); returns the step order."""
        if self._order is None:
            infos = check_system(self.instances, self.connections, self.record, self.allow_unconnected)
            if self.algorithm == "jacobi":
                order = [i.name for i in self.instances]
            else:
                order = gauss_seidel_order(self.instances, self.connections, infos)
            self._infos, self._order = infos, order
        return list(self._order)

    # ------------------------------------------------------------------------------------------
    def run(self, t0: float, t_stop: float, h: float, decimation: int = 1, progress: bool = False,
            progress_desc: str = "co-simulation") -> CosimResult:
        from . import fmilog

        if not (h > 0 and math.isfinite(h)):
            raise MasterError(f"step must be a finite number > 0, got {h!r}")
        n_steps = whole_steps(t0, t_stop, h)
        if n_steps is None or n_steps < 1:
            raise MasterError(f"stop - start = {t_stop - t0} s is not a positive whole number of steps of {h} s")
        if decimation < 1:
            raise MasterError(f"decimation must be >= 1, got {decimation}")
        for inst in self.instances:
            m = inst.step_multiple
            if isinstance(m, bool) or not isinstance(m, int) or m < 1:
                raise MasterError(f"{_who(_InstRef(inst, self.where))}: step_multiple must be an integer >= 1 (its "
                                  f"communication step in base steps of {h} s), got {m!r}")
            if n_steps % m:
                raise MasterError(f"{_who(_InstRef(inst, self.where))}: its communication step {m} x {h} s does not "
                                  f"divide stop - start = {t_stop - t0} s into whole steps")
        order_names = self.check()
        infos = self._infos

        log_sink: dict[str, list[str]] = {}
        errors_seen: dict[str, list[str]] = {}
        warn = self.warn

        # the logger writes to the current run's sinks (a pooled instance keeps the callbacks it was
        # instantiated with, so they look the sinks up through the route at each message)
        pool = self.pool
        route = pool.route if pool is not None else {}
        route.update(log_sink=log_sink, errors_seen=errors_seen, warn=warn)

        def _logger(name, status, category, msg):
            name = name or "?"
            route["log_sink"].setdefault(name, []).append(msg)
            if status in (3, 4):
                route["errors_seen"].setdefault(name, []).append(msg)
            if status in (1, 3, 4):  # warning, error, fatal: tell the user now
                # (our FMUs start their messages with the instance name: print it once)
                shown = msg[len(name) + 2:] if msg.startswith(f"{name}: ") else msg
                route["warn"](f"[{_STATUS.get(status, status)}] {name}: {shown}")

        # fmpy's logger proxy is one pointer for the process: point it at the dispatcher that lives as
        # long as the process (fmilog), whoever registered a target since; never at a per-run callback
        # that is freed after the run while pooled instances still log through the proxy (SIGSEGV/SIGILL)
        fmilog.claim()
        log_cb = pool.callbacks if pool is not None else None
        if log_cb is None:
            log_cb = fmilog.LogCallbacks(_logger)
            if pool is not None:
                pool.callbacks = log_cb
        callbacks = log_cb.struct

        units: dict[str, _Unit] = {}
        clean = False
        try:
            for inst in self.instances:
                info = infos[inst.name]
                ud = _extracted(info)
                pooled = pool.take((ud, inst.name)) if pool is not None else None
                if pooled is not None:
                    pooled.rebind(log_sink)
                    pooled.fmu, pooled.where = inst.fmu, self.where
                    units[inst.name] = pooled
                    continue
                try:
                    units[inst.name] = _Unit(inst, ud, info, log_sink)
                    units[inst.name].where = self.where
                except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception (e.g. no binary)
                    raise MasterError(f"{_who(_InstRef(inst, self.where))}: cannot load the FMU: {exc}") from None
            # instantiate and initialize (in the listed order: parameters only, no values flow yet)
            notes = []
            for inst in self.instances:
                u = units[inst.name]
                if u.instantiated:  # from the pool: back to the state after instantiation
                    try:
                        u.slave.reset()
                        pool.resets += 1
                    except Exception as exc:  # noqa: BLE001 - fmpy raises FMICallException
                        # the FMU refused the reset: free it and run on a fresh instance of the same file
                        failed = _status_error(u, "fmi2Reset", getattr(exc, "status", 3))
                        try:
                            u.slave.freeInstance()
                        except Exception:  # noqa: BLE001 - an instance in an error state
                            pass
                        u.instantiated = False
                        notes.append(f"{failed}; ran on a fresh instance instead")
                        pool.reset_fallbacks += 1
                        try:
                            u = units[inst.name] = _Unit(inst, u.unzip_dir, infos[inst.name], log_sink)
                        except Exception as exc2:  # noqa: BLE001 - fmpy raises a bare Exception
                            raise MasterError(f"{_who(_InstRef(inst, self.where))}: cannot load the FMU: "
                                              f"{exc2}") from None
                        u.where = self.where
                if not u.instantiated:
                    try:
                        u.slave.instantiate(callbacks=callbacks, loggingOn=self.logging_on)
                    except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception here
                        raise MasterError(f"{_who(u)}: could not instantiate: {exc}"
                                          + _log_tail(log_sink, u.name)) from None
                    u.instantiated = True
                    if pool is not None:
                        pool.instantiations += 1
                u.initialized = False
                u.slave.setupExperiment(startTime=t0, stopTime=t_stop)
                u.slave.enterInitializationMode()
                self._apply_start_values(u, inst.start_values)
                try:
                    u.slave.exitInitializationMode()
                except Exception as exc:  # fmpy raises FMICallException
                    raise _status_error(u, "fmi2ExitInitializationMode", getattr(exc, "status", 3)) from None
                u.initialized = True
                if u.name in errors_seen:
                    # an FMU that can only log (pythonfmu cannot return fmi2Error here) reported an error
                    raise MasterError(f"{_who(u)}: fmi2ExitInitializationMode reported an error: "
                                      + " | ".join(errors_seen[u.name][-3:]))
            plan = self._plan(units, order_names)     # after instantiation: it holds the component handles
            with _deferred_sigint() as interrupted:
                result = self._loop(plan, t0, h, n_steps, decimation, progress, progress_desc, interrupted)
            result.notes.extend(notes)
            clean = not errors_seen
            return result
        finally:
            for u in units.values():
                if u.instantiated:
                    # an instance that never finished initializing is freed, not terminated (fmi2Terminate is
                    # not allowed before initialization) nor pooled
                    keep = u.initialized
                    if keep:
                        try:
                            u.slave.terminate()
                        except Exception:  # noqa: BLE001 - the instance may already be in an error state
                            clean = False
                    if pool is not None and clean and keep:
                        pool.give((u.unzip_dir, u.name), u)
                        continue
                    try:
                        u.slave.freeInstance()
                    except Exception:  # noqa: BLE001
                        pass
            if pool is None:
                log_cb.close()

    def _plan(self, units: dict[str, _Unit], order_names: list[str]) -> CallPlan:
        """The flat call plan of one step (see CallPlan)."""
        order = [units[n] for n in order_names]
        position = {u.name: j for j, u in enumerate(order)}
        jacobi = self.algorithm == "jacobi"
        inputs: dict[str, list] = {u.name: [] for u in order}   # dst -> [(read, index, vr)]
        for c in self.connections:
            si, sv = c.split("src")
            di, dv = c.split("dst")
            su, du = units[si], units[di]
            early = jacobi or c.delayed or position[si] >= position[di]
            rd = su.pre if early else su.post
            inputs[di].append((rd, rd.want(sv, su.var(sv).valueReference), du.var(dv).valueReference,
                               (dv, c.src, su)))
        rec = []
        for col, ref in self.record:
            inst, _, var = ref.partition(".")
            u = units[inst]
            # the last read of the step: after the inputs are set, unless the unit is only read early
            rd = u.pre if (jacobi or (u.pre.names and not u.post.names)) else u.post
            rec.append((rd, rd.want(var, u.var(var).valueReference)))
        for u in order:
            u.bind()
            u.sources = []

        def read_op(rd: _Read):
            u = rd.unit
            return (u, u._get, u.slave.component, rd.vr, rd.n, rd.buf)

        def write_op(u: _Unit):
            # inputs grouped by source read (the order of one fmi2SetReal call's values is free), so
            # that each source fills a contiguous slice of the set buffer with one C-level itemgetter
            p = sorted(inputs[u.name], key=lambda e: (position[e[0].unit.name], e[0].phase == "post"))
            n = len(p)
            groups: list[list] = []
            for j, (rd, i, _, _) in enumerate(p):
                if groups and groups[-1][3] is rd:
                    groups[-1][1] = j + 1
                    groups[-1][2].append(i)
                else:
                    groups.append([j, j + 1, [i], rd])
            vr = (c_uint * max(n, 1))(*[v for _, _, v, _ in p])
            buf = (c_double * max(n, 1))()
            u.sources.append((buf, [names for *_, names in p]))
            return (u, u._set, u.slave.component, vr, n, buf,
                    [(lo, hi, _slice_getter(idx), rd.buf) for lo, hi, idx, rd in groups])

        seq: list = [(True, read_op(u.pre)) for u in order if u.pre.n]
        if jacobi:
            seq += [(False, write_op(u)) for u in order if inputs[u.name]]
        else:
            for u in order:
                if inputs[u.name]:
                    seq.append((False, write_op(u)))
                if u.post.n:
                    seq.append((True, read_op(u.post)))
        by_read: dict[int, tuple[_Read, list, list]] = {}
        for j, (rd, i) in enumerate(rec):
            by_read.setdefault(id(rd), (rd, [], []))
            by_read[id(rd)][1].append(1 + j)
            by_read[id(rd)][2].append(i)
        rec_plan = [(rd, np.array(dst), np.array(src)) for rd, dst, src in by_read.values()]
        step_ops = [(u, u._step, u.slave.component) for u in order]
        mult = {i.name: i.step_multiple for i in self.instances}
        period = 1
        for m in mult.values():
            period = period * m // math.gcd(period, m)
        phases = tuple(([op for op in seq if k % mult[op[1][0].name] == 0],
                        [(u, fn, comp, mult[u.name]) for u, fn, comp in step_ops if k % mult[u.name] == 0])
                       for k in range(period))
        lean, deferred = lean_phases(phases, {id(rd.buf) for rd, _, _ in rec_plan})
        return CallPlan(seq, step_ops, rec_plan, order, phases, lean, deferred)

    def _apply_start_values(self, u: _Unit, values: dict):
        reals = []
        for name, val in values.items():
            v = u.var(name)
            if v.causality not in ("parameter", "input"):
                raise MasterError(f"{_who(u)}: '{name}' is a {v.causality}; only parameters and inputs take values")
            if v.type == "Real" and reals is not None:
                try:
                    reals.append((v.valueReference, float(val)))
                except (TypeError, ValueError):
                    reals = None                # not a number: the call one by one below names it
        if reals is not None and len(reals) > 1:
            # the Real values in one fmi2SetReal call (a run sets ~150 parameters: 0.4 ms one by one); if the
            # FMU refuses it, one by one below, so that the error names the variable
            try:
                u.slave.setReal([r for r, _ in reals], [x for _, x in reals])
            except Exception:  # noqa: BLE001 - fmpy raises FMICallException
                pass
            else:
                values = {n: x for n, x in values.items() if u.var(n).type != "Real"}
        for name, val in values.items():
            v = u.var(name)
            try:
                if v.type == "Real":
                    u.slave.setReal([v.valueReference], [float(val)])
                elif v.type in ("Integer", "Enumeration"):
                    u.slave.setInteger([v.valueReference], [int(val)])
                elif v.type == "Boolean":
                    u.slave.setBoolean([v.valueReference], [bool(val)])
                else:
                    u.slave.setString([v.valueReference], [str(val)])
            except Exception as exc:  # noqa: BLE001
                raise _status_error(u, f"setting '{name}' = {val!r}", getattr(exc, "status", 3)) from None

    # ------------------------------------------------------------------------------------------
    #: "compiled" or "python": which step loop the last run used (see cosim/_executor.py)
    executor = "python"
    #: why the last run used the Python loop (None when it ran compiled)
    executor_reason: str | None = None
    #: the Python loop runs the lean schedule (lean_phases: the same numbers, fewer calls); False: the full one
    lean = True

    def _compiled_loop(self, phases, rec, t0, h, n_steps, decimation, data):
        """The compiled executor for this plan, or None (switched off, no C compiler, or a plan it cannot
        take: ``executor_reason`` says why)."""
        from ._executor import CompiledLoop, executor_library, executor_unavailable
        self.executor, self.executor_reason = "python", None
        lib = executor_library()
        if lib is None:
            self.executor_reason = executor_unavailable() or "the compiled step loop is not available"
            return None
        # every FMU's FMI layer is ours (it takes the GIL on every call anyway): keep the GIL for the chunk
        units = {op[1][0] for seq, _ in phases for op in seq} | {op[0] for _, st in phases for op in st}
        ours = all(os.path.isfile(os.path.join(u.unzip_dir, "resources", "subcontact_fmi2c.txt")) for u in units)
        try:
            loop = CompiledLoop(lib, phases, rec, t0, h, n_steps, decimation, data, hold_gil=ours)
        except (ValueError, TypeError, AttributeError, OverflowError) as exc:
            # e.g. an importer without fmpy's function pointers: the Python loop makes the same calls
            self.executor_reason = f"the plan cannot run compiled ({exc})"
            return None
        self.executor = "compiled"
        return loop

    def _loop(self, plan: CallPlan, t0, h, n_steps, decimation, progress, desc, interrupted):
        # every decimation-th sample, and always the last one (t_stop), also when decimation does not
        # divide the number of steps. Every communication point's sample is taken into the next row and
        # kept there (``pending``) until the next point's: a run that fails or diverges keeps its last
        # finite sample whatever the decimation; the first point with a recorded value that is not finite
        # ends the run (the simulation diverged)
        n_rows = n_steps // decimation + 1 + (1 if n_steps % decimation else 0)
        cols = [c for c, _ in self.record]
        data = np.empty((n_rows, 1 + len(cols)))
        phases = plan.phases or ((plan.seq, [(u, fn, comp, 1) for u, fn, comp in plan.step_ops]),)
        n_phases = len(phases)
        seq, step_ops = phases[0]
        rec_plan = [(rd.view, dst, src) for rd, dst, src in plan.rec_plan]
        compiled = self._compiled_loop(phases, rec_plan, t0, h, n_steps, decimation, data)
        deferred = (((), ()),) * n_phases
        if compiled is None and self.lean and plan.lean and len(plan.lean) == n_phases:
            phases, deferred = plan.lean, plan.deferred        # the same numbers with fewer calls
            seq, step_ops = phases[0]
        early, late = deferred[0]

        def sample(t):
            s = np.empty(1 + len(cols))
            s[0] = t
            for view, dst, src in rec_plan:
                s[dst] = view[src]
            return s

        owner = dict(self.record)
        by_name = {i.name: i for i in self.instances}

        def diverged(s, t):
            bad = [c for j, c in enumerate(["time"] + cols) if not np.isfinite(s[j])]
            insts = list(dict.fromkeys(owner[c].partition(".")[0] for c in bad if c in owner))
            whose = "; ".join(f"{', '.join(c for c in bad if owner.get(c, '').partition('.')[0] == n)} from "
                              f"{_who(_InstRef(by_name[n], ''))}" for n in insts[:3])
            return MasterError(f"{self.where + ': ' if self.where else ''}non-finite values in {', '.join(bad[:5])} "
                               f"at t = {t:.9g} s ({whose}): the simulation diverged")

        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=n_steps, desc=desc, unit="step", mininterval=0.5, file=sys.stderr,
                       dynamic_ncols=True)
        t_wall = _time.perf_counter()
        row = 0
        pending = False
        t = t0
        k = 0
        _ACTIVE.clear()
        _ACTIVE.update(interrupted=interrupted, compiled=compiled, t0=t0, h=h, k=0,
                       units=[(u.name, u.fmu) for u in plan.order])
        if _PENDING[0] and not interrupted.flag[0]:
            interrupted.pending, interrupted.flag[0], _PENDING[0] = _PENDING[0], True, None
        try:
            if compiled is not None:        # the same plan, run in C (cosim/_executor.py): same numbers
                from ._executor import NON_FINITE
                # chunks of 1000 communication points: the signal flag and the bar are looked at after
                # the doStep of k = 999, 1999, ... as in the Python loop below, never after the last sample
                while compiled.k <= n_steps:
                    st = compiled.run(compiled.k + 1000)
                    row, pending, k = compiled.row, compiled.pending, min(compiled.k, n_steps)
                    t = t0 + k * h
                    if st == NON_FINITE:
                        raise diverged(sample(t), t)
                    if st:
                        u, call = compiled.failed()
                        raise _status_error(u, call, st, t)
                    if compiled.k > n_steps:
                        break
                    if interrupted.flag[0]:
                        interrupted.raise_it()
                    if bar is not None:
                        bar.update(k - bar.n)
            for k in range(n_steps + 1) if compiled is None else ():
                t = t0 + k * h
                if n_phases > 1:
                    seq, step_ops = phases[k % n_phases]
                    early, late = deferred[k % n_phases]
                for u, fn, comp, vr, n, buf in early:      # reads only the record needs
                    st = fn(comp, vr, n, buf)
                    if st > 1:
                        raise _status_error(u, "fmi2GetReal", st, t)
                for is_read, op in seq:
                    if is_read:
                        u, fn, comp, vr, n, buf = op
                        st = fn(comp, vr, n, buf)
                        if st > 1:
                            raise _status_error(u, "fmi2GetReal", st, t)
                    else:
                        u, fn, comp, vr, n, buf, groups = op
                        for lo, hi, get, src in groups:
                            buf[lo:hi] = get(src)
                        st = fn(comp, vr, n, buf)
                        if st > 1:
                            raise _status_error(u, "fmi2SetReal", st, t)
                for u, fn, comp, vr, n, buf in late:      # reads only the record needs
                    st = fn(comp, vr, n, buf)
                    if st > 1:
                        raise _status_error(u, "fmi2GetReal", st, t)
                s = sample(t)
                if not np.isfinite(s).all():
                    raise diverged(s, t)
                data[row] = s
                if k % decimation == 0 or k == n_steps:
                    row += 1
                    pending = False
                else:
                    pending = True
                if k == n_steps:
                    break
                for u, fn, comp, m in step_ops:
                    st = fn(comp, t, h if m == 1 else m * h, 1)
                    if st > 1:
                        raise _status_error(u, "fmi2DoStep", st, t)
                if k % 1000 == 999:
                    _ACTIVE["k"] = k + 1
                    if interrupted.flag[0]:
                        interrupted.raise_it()
                    if bar is not None:
                        bar.update(1000)
            if bar is not None:
                bar.update(n_steps - bar.n)
        except MasterError as exc:
            exc.partial = CosimResult(columns=["time"] + cols, data=data[:row + pending].copy(),
                                      wall_time=_time.perf_counter() - t_wall, steps=k)
            exc.time = t
            raise
        finally:
            _ACTIVE.clear()
            if bar is not None:
                bar.close()
        wall = _time.perf_counter() - t_wall
        return CosimResult(columns=["time"] + cols, data=data[:row], wall_time=wall, steps=n_steps)
