"""Fixed-step co-simulation master on fmpy's FMU2Slave.

Time is integer-indexed, t_k = t0 + k h. At every communication point t_k:

* ``gauss-seidel`` (default): values flow along the instance order (e.g. reference -> controller ->
  plant) within the instant: each instance's inputs are set from the outputs its sources have at t_k
  (an instance later in the order is read before its own inputs change, so a feedthrough output such
  as the plant's lambda is the value produced with the input it held over the previous step); then
  every instance does doStep(t_k, h).
* ``jacobi``: every instance's outputs are read first, then all inputs are set, then all step, so each
  connection has one step of delay. This is exactly libcosim's and ecos's scheme, including the
  first step: at t0 every instance's outputs are those it has after initialization (a controller's
  output from its inputs' start values), so the plant holds that output over [t0, t0 + h).

Every instance's outputs are read exactly once per step (the values it gives its consumers), and
those are the values recorded. Calls go through fmpy's raw ctypes functions with preallocated arrays.
FMUs are terminated and freed on every exit path.
"""

from __future__ import annotations

import ctypes
import math
import operator
import sys
import time as _time
from ctypes import byref, c_double, c_uint
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..timegrid import whole_steps

__all__ = ["Instance", "Connection", "Master", "MasterError", "CosimResult", "InstancePool"]

_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}


class MasterError(RuntimeError):
    """A co-simulation failed: the message names the instance, the call, the time and the FMU's log.

    ``partial``: the samples recorded before the failure (a CosimResult), when stepping had begun;
    ``time``: the communication point of the failure.
    """

    partial = None
    time = None


@dataclass(frozen=True)
class Instance:
    name: str
    fmu: Path
    start_values: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    src: str      # "instance.variable"
    dst: str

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

    def __getitem__(self, name):
        return self.data[:, self.columns.index(name)]


class _Unit:
    """One instantiated FMU with its preallocated call buffers."""

    def __init__(self, inst: Instance, unzip_dir: str, md, log_sink):
        from fmpy.fmi2 import FMU2Slave

        self.name = inst.name
        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir,
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=inst.name)
        self.unzip_dir = unzip_dir
        self.log_sink = log_sink
        self.instantiated = False
        self.read_vrs: list[int] = []
        self.read_names: list[str] = []

    def rebind(self, log_sink):
        """Ready a pooled unit for a new run: no outputs registered yet, the run's log sink."""
        self.log_sink = log_sink
        self.read_vrs = []
        self.read_names = []

    def var(self, name: str):
        if name not in self.vars:
            raise MasterError(f"instance '{self.name}' ({self.md.modelName}) has no variable '{name}'")
        return self.vars[name]

    def want(self, name: str) -> int:
        """Register an output to read each step; returns its index in the read buffer."""
        if name in self.read_names:
            return self.read_names.index(name)
        v = self.var(name)
        if v.type != "Real":
            raise MasterError(f"'{self.name}.{name}' is {v.type}; only Real variables can be connected or recorded")
        self.read_names.append(name)
        self.read_vrs.append(v.valueReference)
        return len(self.read_names) - 1

    def finalize_buffers(self):
        n = len(self.read_vrs)
        self.n_read = n
        self.get_vr = (c_uint * max(n, 1))(*self.read_vrs)
        self.get_buf = (c_double * max(n, 1))()
        self.get_view = np.frombuffer(self.get_buf, dtype=np.float64, count=max(n, 1))
        f = self.slave._functions if hasattr(self.slave, "_functions") else None
        self._get = f["fmi2GetReal"] if f else None
        self._set = f["fmi2SetReal"] if f else None
        self._step = f["fmi2DoStep"] if f else None


class _deferred_sigint:
    """Ctrl-C during a run sets a flag that the loop checks between steps (every 1000), instead of
    raising inside an FMU's Python code (which pythonfmu would turn into an fmi2Fatal)."""

    def __enter__(self):
        import signal
        import threading
        self.flag = [False]
        self.old = None
        if threading.current_thread() is threading.main_thread():
            self.old = signal.signal(signal.SIGINT, lambda *a: self.flag.__setitem__(0, True))
        return self.flag

    def __exit__(self, *exc):
        import signal
        if self.old is not None:
            signal.signal(signal.SIGINT, self.old)
        return False


_EXTRACTED: dict[str, tuple[str, object]] = {}
_DIGESTS: dict[tuple, str] = {}


def _extracted(fmu_path: str):
    """Unzip an FMU once per process and keep it: a Python FMU's modules stay imported (and refer to
    their files) after the instance is freed, so the directory must outlive every run."""
    import atexit
    import hashlib
    import shutil

    from fmpy import extract, read_model_description

    # the digest of a file version (path, size, mtime) is computed once: hashing the four 3.6 MB FMUs
    # was ~2/3 of a run's fixed cost (measured, issue 15), which matters for sweeps of many short runs
    st = Path(fmu_path).stat()
    key = (str(fmu_path), st.st_size, st.st_mtime_ns, st.st_ino)
    digest = _DIGESTS.get(key)
    if digest is None:
        digest = _DIGESTS[key] = hashlib.sha256(Path(fmu_path).read_bytes()).hexdigest()
    if digest not in _EXTRACTED:
        md = read_model_description(fmu_path)
        ud = extract(fmu_path)
        atexit.register(shutil.rmtree, ud, True)
        _EXTRACTED[digest] = (ud, md)
    return _EXTRACTED[digest]


def _slice_getter(indices):
    """buffer -> tuple of buffer[i] for i in indices (C-level; a tuple even for one index)."""
    if len(indices) == 1:
        i = indices[0]
        return lambda buf: (buf[i],)
    return operator.itemgetter(*indices)


def _log_tail(log_sink, name) -> str:
    logs = log_sink.pop(name, [])
    return ("; FMU log: " + " | ".join(logs[-5:])) if logs else ""


def _status_error(unit: _Unit, call: str, status: int, t: float | None = None) -> MasterError:
    when = f" at t = {t:.9g} s" if t is not None else ""
    logs = unit.log_sink.pop(unit.name, [])
    detail = ("; FMU log: " + " | ".join(logs[-5:])) if logs else ""
    return MasterError(f"instance '{unit.name}': {call}{when} returned {_STATUS.get(status, status)}{detail}")


class InstancePool:
    """FMU instances kept between the runs of one process (a sweep's worker), so that a run reuses an
    instance of the same FMU file and instance name with fmi2Reset instead of loading and
    instantiating it again (benchmarks/sweep_scaling.py measures the difference). An instance goes
    back to the pool after fmi2Terminate only when its run ended without an error; otherwise it is
    freed. The callbacks the instances were created with stay alive here and route the FMUs' log
    messages to the current run. ``close()`` frees every pooled instance."""

    def __init__(self):
        self._free: dict[tuple, list] = {}
        self.route: dict = {}
        self.callbacks = None
        self.resets = 0
        self.instantiations = 0

    def take(self, key):
        lst = self._free.get(key)
        return lst.pop() if lst else None

    def give(self, key, unit):
        self._free.setdefault(key, []).append(unit)

    def close(self):
        for lst in self._free.values():
            for u in lst:
                try:
                    u.slave.freeInstance()
                except Exception:  # noqa: BLE001
                    pass
        self._free.clear()


class Master:
    """Fixed-step master. ``record``: list of (column name, "instance.variable"). ``pool``: an
    :class:`InstancePool` to reuse instances across runs (default: load and free them every run)."""

    def __init__(self, instances: list[Instance], connections: list[Connection],
                 record: list[tuple[str, str]], algorithm: str = "gauss-seidel",
                 logging_on: bool = True, warn=None, pool: InstancePool | None = None):
        self.pool = pool
        if algorithm not in ("gauss-seidel", "jacobi"):
            raise MasterError(f"algorithm must be 'gauss-seidel' or 'jacobi', got {algorithm!r}")
        self.instances = list(instances)
        self.connections = list(connections)
        self.record = list(record)
        self.algorithm = algorithm
        self.logging_on = logging_on
        self.warn = warn or (lambda msg: print(msg, file=sys.stderr))

    # ------------------------------------------------------------------------------------------
    def run(self, t0: float, t_stop: float, h: float, decimation: int = 1, progress: bool = False,
            progress_desc: str = "co-simulation") -> CosimResult:
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy.fmi1 import calloc, free
        from fmpy.logging import addLoggerProxy

        if not (h > 0 and math.isfinite(h)):
            raise MasterError(f"step must be a finite number > 0, got {h!r}")
        n_steps = whole_steps(t0, t_stop, h)
        if n_steps is None or n_steps < 1:
            raise MasterError(f"stop - start = {t_stop - t0} s is not a positive whole number of steps of {h} s")
        if decimation < 1:
            raise MasterError(f"decimation must be >= 1, got {decimation}")

        log_sink: dict[str, list[str]] = {}
        errors_seen: dict[str, list[str]] = {}
        warn = self.warn

        # the logger writes to the current run's sinks (a pooled instance keeps the callbacks it was
        # instantiated with, so they look the sinks up through the route at each message)
        pool = self.pool
        route = pool.route if pool is not None else {}
        route.update(log_sink=log_sink, errors_seen=errors_seen, warn=warn)

        def _logger(env, instance_name, status, category, message):
            name = instance_name.decode(errors="replace") if instance_name else "?"
            msg = message.decode(errors="replace") if message else ""
            route["log_sink"].setdefault(name, []).append(msg)
            if status in (3, 4):
                route["errors_seen"].setdefault(name, []).append(msg)
            if status in (1, 3, 4):  # warning, error, fatal: tell the user now
                # (our FMUs start their messages with the instance name: print it once)
                shown = msg[len(name) + 2:] if msg.startswith(f"{name}: ") else msg
                route["warn"](f"[{_STATUS.get(status, status)}] {name}: {shown}")

        callbacks = pool.callbacks if pool is not None else None
        if callbacks is None:
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(_logger)
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(byref(callbacks))
            if pool is not None:
                pool.callbacks = callbacks

        unzip: dict[str, tuple[str, object]] = {}
        units: dict[str, _Unit] = {}
        clean = False
        try:
            for inst in self.instances:
                key = str(Path(inst.fmu).resolve())
                if key not in unzip:
                    if not Path(key).is_file():
                        raise MasterError(f"instance '{inst.name}': FMU file not found: {inst.fmu}")
                    unzip[key] = _extracted(key)
                ud, md = unzip[key]
                if inst.name in units:
                    raise MasterError(f"duplicate instance name '{inst.name}'")
                pooled = pool.take((ud, inst.name)) if pool is not None else None
                if pooled is not None:
                    pooled.rebind(log_sink)
                    units[inst.name] = pooled
                    continue
                try:
                    units[inst.name] = _Unit(inst, ud, md, log_sink)
                except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception (e.g. no binary)
                    raise MasterError(f"instance '{inst.name}': cannot load {inst.fmu}: {exc}") from None
            # plan: connections grouped per destination, reads per source
            order = [units[i.name] for i in self.instances]
            plans = {u.name: [] for u in order}
            for c in self.connections:
                si, sv = c.split("src")
                di, dv = c.split("dst")
                for inst in (si, di):
                    if inst not in units:
                        raise MasterError(f"connection {c.src} -> {c.dst}: no instance named '{inst}'")
                su, du = units[si], units[di]
                var = du.var(dv)
                if var.causality != "input":
                    raise MasterError(f"connection {c.src} -> {c.dst}: '{dv}' of '{di}' is not an input")
                svar = su.var(sv)
                if svar.causality != "output":
                    raise MasterError(f"connection {c.src} -> {c.dst}: '{sv}' of '{si}' is not an output")
                plans[di].append((su, su.want(sv), var.valueReference))
            rec = []
            for col, ref in self.record:
                inst, _, var = ref.partition(".")
                if inst not in units:
                    raise MasterError(f"record '{col}': no instance named '{inst}'")
                rec.append((units[inst], units[inst].want(var)))
            for u in order:
                u.finalize_buffers()
            set_plans = {}
            position = {u.name: j for j, u in enumerate(order)}
            for u in order:
                # inputs grouped by source (the order of one fmi2SetReal call's values is free), so that each
                # source fills a contiguous slice of the set buffer with one C-level itemgetter call
                p = sorted(plans[u.name], key=lambda e: position[e[0].name])
                n = len(p)
                groups = []
                for j, (su, i, _) in enumerate(p):
                    if groups and groups[-1][3] is su:
                        groups[-1][1] = j + 1
                        groups[-1][2].append(i)
                    else:
                        groups.append([j, j + 1, [i], su])
                set_plans[u.name] = (
                    [(su, i) for su, i, _ in p],
                    (c_uint * max(n, 1))(*[vr for _, _, vr in p]),
                    (c_double * max(n, 1))(),
                    n,
                    [(lo, hi, _slice_getter(idx), su) for lo, hi, idx, su in groups],
                )
            # instantiate and initialize
            for inst in self.instances:
                u = units[inst.name]
                if u.instantiated:  # from the pool: back to the state after instantiation
                    try:
                        u.slave.reset()
                    except Exception as exc:  # noqa: BLE001 - fmpy raises FMICallException
                        raise _status_error(u, "fmi2Reset", getattr(exc, "status", 3)) from None
                    pool.resets += 1
                else:
                    try:
                        u.slave.instantiate(callbacks=callbacks, loggingOn=self.logging_on)
                    except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception here
                        raise MasterError(f"instance '{u.name}': could not instantiate {inst.fmu}: {exc}"
                                          + _log_tail(log_sink, u.name)) from None
                    u.instantiated = True
                    if pool is not None:
                        pool.instantiations += 1
                u.slave.setupExperiment(startTime=t0, stopTime=t_stop)
                u.slave.enterInitializationMode()
                self._apply_start_values(u, inst.start_values)
                try:
                    u.slave.exitInitializationMode()
                except Exception as exc:  # fmpy raises FMICallException
                    raise _status_error(u, "fmi2ExitInitializationMode", getattr(exc, "status", 3)) from None
                if u.name in errors_seen:
                    # an FMU that can only log (pythonfmu cannot return fmi2Error here) reported an error
                    raise MasterError(f"instance '{u.name}': fmi2ExitInitializationMode reported an error: "
                                      + " | ".join(errors_seen[u.name][-3:]))
            with _deferred_sigint() as interrupted:
                result = self._loop(order, set_plans, rec, t0, h, n_steps, decimation, progress, progress_desc,
                                    interrupted)
            clean = not errors_seen
            return result
        finally:
            for u in units.values():
                if u.instantiated:
                    try:
                        u.slave.terminate()
                    except Exception:  # noqa: BLE001 - the instance may already be in an error state
                        clean = False
                    if pool is not None and clean:
                        pool.give((u.unzip_dir, u.name), u)
                        continue
                    try:
                        u.slave.freeInstance()
                    except Exception:  # noqa: BLE001
                        pass

    def _apply_start_values(self, u: _Unit, values: dict):
        for name, val in values.items():
            v = u.var(name)
            if v.causality not in ("parameter", "input"):
                raise MasterError(f"'{u.name}.{name}' is a {v.causality}; only parameters and inputs take values")
            try:
                if v.type == "Real":
                    u.slave.setReal([v.valueReference], [float(val)])
                elif v.type == "Integer":
                    u.slave.setInteger([v.valueReference], [int(val)])
                elif v.type == "Boolean":
                    u.slave.setBoolean([v.valueReference], [bool(val)])
                else:
                    u.slave.setString([v.valueReference], [str(val)])
            except Exception as exc:  # noqa: BLE001
                raise _status_error(u, f"setting '{name}' = {val!r}", getattr(exc, "status", 3)) from None

    # ------------------------------------------------------------------------------------------
    def _loop(self, order, set_plans, rec, t0, h, n_steps, decimation, progress, desc, interrupted):
        n_rows = n_steps // decimation + 1
        cols = [c for c, _ in self.record]
        data = np.empty((n_rows, 1 + len(cols)))
        rec_by_unit = {}
        for j, (u, i) in enumerate(rec):
            rec_by_unit.setdefault(u.name, ([], []))
            rec_by_unit[u.name][0].append(1 + j)
            rec_by_unit[u.name][1].append(i)
        rec_plan = [(units_u, np.array(dst), np.array(src))
                    for units_u in order for name, (dst, src) in rec_by_unit.items() if name == units_u.name]
        jacobi = self.algorithm == "jacobi"

        # The per-step work as flat, precomputed call lists (no per-step dict lookups or attribute chains).
        # A read: (unit, fmi2GetReal, component, vr array, n, value buffer). A write: (unit, fmi2SetReal,
        # component, vr array, n, value buffer, [(lo, hi, getter, source buffer)]).
        def read_op(u):
            return (u, u._get, u.slave.component, u.get_vr, u.n_read, u.get_buf)

        def write_op(u):
            _, vr, buf, n, groups = set_plans[u.name]
            return (u, u._set, u.slave.component, vr, n, buf, [(lo, hi, g, su.get_buf) for lo, hi, g, su in groups])

        # Gauss-Seidel: along the instance order, read each source (once) before writing its consumer
        gs_seq, done = [], set()
        for u in order:
            for su, _ in set_plans[u.name][0]:
                if su.name not in done:
                    done.add(su.name)
                    if su.n_read:
                        gs_seq.append((True, read_op(su)))
            if set_plans[u.name][3]:
                gs_seq.append((False, write_op(u)))
            if u.name not in done:
                done.add(u.name)
                if u.n_read:
                    gs_seq.append((True, read_op(u)))
        # Jacobi: read everyone, then write everyone
        jac_seq = ([(True, read_op(u)) for u in order if u.n_read]
                   + [(False, write_op(u)) for u in order if set_plans[u.name][3]])
        seq = jac_seq if jacobi else gs_seq
        step_ops = [(u, u._step, u.slave.component) for u in order]

        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=n_steps, desc=desc, unit="step", mininterval=0.5, file=sys.stderr,
                       dynamic_ncols=True)
        t_wall = _time.perf_counter()
        row = 0
        t = t0
        try:
            for k in range(n_steps + 1):
                t = t0 + k * h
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
                if k % decimation == 0:
                    r = data[row]
                    r[0] = t
                    for u, dst, src in rec_plan:
                        r[dst] = u.get_view[src]
                    row += 1
                if k == n_steps:
                    break
                for u, fn, comp in step_ops:
                    st = fn(comp, t, h, 1)
                    if st > 1:
                        raise _status_error(u, "fmi2DoStep", st, t)
                if k % 1000 == 999:
                    if interrupted[0]:
                        raise KeyboardInterrupt
                    if bar is not None:
                        bar.update(1000)
            if bar is not None:
                bar.update(n_steps - bar.n)
        except MasterError as exc:
            good = row
            finite = np.all(np.isfinite(data[:row]), axis=1)
            if not finite.all():
                good = int(np.argmin(finite))
            exc.partial = CosimResult(columns=["time"] + cols, data=data[:good].copy(),
                                      wall_time=_time.perf_counter() - t_wall, steps=k)
            exc.time = t
            raise
        finally:
            if bar is not None:
                bar.close()
        wall = _time.perf_counter() - t_wall
        finite = np.all(np.isfinite(data[:row]), axis=1)
        if not finite.all():
            first = int(np.argmin(finite))
            bad = [c for j, c in enumerate(["time"] + cols) if not np.isfinite(data[first, j])]
            exc = MasterError(f"non-finite values in {', '.join(bad[:5])} at t = {data[first, 0]:.9g} s: "
                              f"the simulation diverged")
            exc.partial = CosimResult(columns=["time"] + cols, data=data[:first].copy(), wall_time=wall,
                                      steps=n_steps)
            exc.time = float(data[first, 0])
            raise exc
        return CosimResult(columns=["time"] + cols, data=data[:row], wall_time=wall, steps=n_steps)
