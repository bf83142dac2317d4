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
import os
import sys
import time as _time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..timegrid import whole_steps
from .outcome import CosimResult, Status
from .plan import ENTER, CallPlan, call_name, lean_phases
from .runstate import ACTIVE, PENDING, DeferredSignals, clear_stop, current_call, current_time, request_stop
from .system import InvalidSystem, ModelInfo, check_system, gauss_seidel_order
from .types import ALGORITHMS, FMI_STATUS, Connection, Instance, MasterError, RunTimeout
from .units import EXTRACTED, InstancePool, InstRef, Unit, extracted_dir, log_tail, status_error, who

__all__ = ["Instance", "Connection", "Master", "MasterError", "CosimResult", "Status", "CallPlan", "InvalidSystem",
           "InstancePool", "RunTimeout", "request_stop", "clear_stop", "current_call", "current_time", "lean_phases"]

#: the unzipped FMUs of this process (units.extracted_dirs / adopt_extracted are the interface)
_EXTRACTED = EXTRACTED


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
        self._infos: dict[str, ModelInfo] = {}         # filled by the check (_order then not None)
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

    def adopt_check(self, infos: dict, order: list) -> None:
        """Take the result of a check already made of this very system (:func:`assemble`)."""
        self._infos, self._order = dict(infos), list(order)

    def infos(self) -> dict:
        """Each instance's modelDescription as the check read it (after :meth:`check`)."""
        self.check()
        return dict(self._infos)

    # ------------------------------------------------------------------------------------------
    def run(self, t0: float, t_stop: float, h: float, decimation: int = 1, progress: bool = False,
            progress_desc: str = "co-simulation") -> CosimResult:
        """Co-simulate from t0 to t_stop with base step h, every ``decimation``-th point recorded (and
        the last). Raises MasterError (``partial``: the samples before the failure; ``time``; ``status``:
        DIVERGED or FAILED) when the run cannot complete."""
        n_steps = self._steps(t0, t_stop, h, decimation)
        order_names = self.check()
        log_sink: dict[str, list[str]] = {}
        errors_seen: dict[str, list[str]] = {}
        callbacks, log_cb = self._log_callbacks(log_sink, errors_seen)
        self._log_owner = log_cb
        units: dict[str, Unit] = {}
        clean = False
        try:
            self._load(units, log_sink)
            notes = self._initialize(units, log_sink, errors_seen, callbacks, t0, t_stop, h)
            plan = self._plan(units, order_names, n_steps)   # after instantiation: it holds the component handles
            with DeferredSignals() as interrupted:
                result = self._loop(plan, t0, h, n_steps, decimation, progress, progress_desc, interrupted)
            result.notes.extend(notes)
            clean = not errors_seen
            return result
        finally:
            self._release(units, clean, log_cb)

    def _steps(self, t0: float, t_stop: float, h: float, decimation: int) -> int:
        """The number of base steps from t0 to t_stop (MasterError if the grid or a step multiple is wrong)."""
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
                raise MasterError(f"{who(InstRef(inst, self.where))}: step_multiple must be an integer >= 1 (its "
                                  f"communication step in base steps of {h} s), got {m!r}")
            if n_steps % m:
                raise MasterError(f"{who(InstRef(inst, self.where))}: its communication step {m} x {h} s does not "
                                  f"divide stop - start = {t_stop - t0} s into whole steps")
        return n_steps

    def _log_callbacks(self, log_sink: dict, errors_seen: dict):
        """(fmi2CallbackFunctions, their owner) routing the FMUs' messages to this run's sinks."""
        from . import fmilog
        # the logger writes to the current run's sinks (a pooled instance keeps the callbacks it was
        # instantiated with, so they look the sinks up through the route at each message)
        pool = self.pool
        route = pool.route if pool is not None else {}
        route.update(log_sink=log_sink, errors_seen=errors_seen, warn=self.warn)

        def _logger(name, status, category, msg):
            name = name or "?"
            route["log_sink"].setdefault(name, []).append(msg)
            if status in (3, 4):
                route["errors_seen"].setdefault(name, []).append(msg)
            if status in (1, 3, 4):  # warning, error, fatal: tell the user now
                # (our FMUs start their messages with the instance name: print it once)
                shown = msg[len(name) + 2:] if msg.startswith(f"{name}: ") else msg
                route["warn"](f"[{FMI_STATUS.get(status, status)}] {name}: {shown}")

        # fmpy's logger proxy is one pointer for the process: point it at the dispatcher that lives as
        # long as the process (fmilog), whoever registered a target since; never at a per-run callback
        # that is freed after the run while pooled instances still log through the proxy (SIGSEGV/SIGILL)
        fmilog.claim()
        log_cb = pool.callbacks if pool is not None else None
        if log_cb is None:
            log_cb = fmilog.LogCallbacks(_logger)
            if pool is not None:
                pool.callbacks = log_cb
        return log_cb.struct, log_cb

    def _new_unit(self, inst: Instance, unzip_dir: str, log_sink: dict) -> Unit:
        try:
            u = Unit(inst, unzip_dir, self._infos[inst.name], log_sink)
        except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception (e.g. no binary)
            raise MasterError(f"{who(InstRef(inst, self.where))}: cannot load the FMU: {exc}") from None
        u.where = self.where
        return u

    def _load(self, units: dict, log_sink: dict) -> None:
        """Load every instance's FMU (or take it from the pool) into ``units``."""
        pool = self.pool
        for inst in self.instances:
            ud = extracted_dir(self._infos[inst.name])
            pooled = pool.take((ud, inst.name)) if pool is not None else None
            if pooled is not None:
                pooled.rebind(log_sink)
                pooled.fmu, pooled.where = inst.fmu, self.where
                units[inst.name] = pooled
                continue
            units[inst.name] = self._new_unit(inst, ud, log_sink)

    def _reset_pooled(self, units: dict, inst: Instance, log_sink: dict, notes: list) -> Unit:
        """A pooled unit back to the state after instantiation, or a fresh instance if it refuses fmi2Reset."""
        u, pool = units[inst.name], self.pool
        assert pool is not None             # only a pooled unit is reset
        try:
            u.slave.reset()
            pool.resets += 1
            return u
        except Exception as exc:  # noqa: BLE001 - fmpy raises FMICallException
            # the FMU refused the reset: free it and run on a fresh instance of the same file
            failed = status_error(u, "fmi2Reset", getattr(exc, "status", 3))
        try:
            u.slave.freeInstance()
        except Exception:  # noqa: BLE001 - an instance in an error state
            pass
        u.instantiated = False
        notes.append(f"{failed}; ran on a fresh instance instead")
        pool.reset_fallbacks += 1
        u = units[inst.name] = self._new_unit(inst, u.unzip_dir, log_sink)
        return u

    def _initialize(self, units, log_sink, errors_seen, callbacks, t0: float, t_stop: float, h: float) -> list:
        """Instantiate and initialize every unit in the listed order (parameters only, no values flow
        yet); returns the run's notes (pooled instances replaced)."""
        notes: list = []
        for inst in self.instances:
            u = units[inst.name]
            if u.instantiated:  # from the pool: back to the state after instantiation
                u = self._reset_pooled(units, inst, log_sink, notes)
            if u.fmi == 3:
                self._initialize3(u, inst, log_sink, errors_seen, t0, t_stop, h)
                continue
            if not u.instantiated:
                try:
                    u.slave.instantiate(callbacks=callbacks, loggingOn=self.logging_on)
                except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception here
                    raise MasterError(f"{who(u)}: could not instantiate: {exc}"
                                      + log_tail(log_sink, u.name)) from None
                u.instantiated = True
                if self.pool is not None:
                    self.pool.instantiations += 1
            u.initialized = False
            u.slave.setupExperiment(startTime=t0, stopTime=t_stop)
            u.slave.enterInitializationMode()
            self._apply_start_values(u, inst.start_values)
            try:
                u.slave.exitInitializationMode()
            except Exception as exc:  # fmpy raises FMICallException
                raise status_error(u, "fmi2ExitInitializationMode", getattr(exc, "status", 3)) from None
            u.initialized = True
            if u.name in errors_seen:
                # an FMU that can only log (pythonfmu cannot return fmi2Error here) reported an error
                raise MasterError(f"{who(u)}: fmi2ExitInitializationMode reported an error: "
                                  + " | ".join(errors_seen[u.name][-3:]))
        return notes

    def _initialize3(self, u: Unit, inst: Instance, log_sink, errors_seen, t0: float, t_stop: float,
                     h: float) -> None:
        """An FMI 3.0 unit's instantiation and initialization, its clocks on the base grid (cosim/fmi3.py)."""
        from .fmi3 import initialize3
        initialize3(u, inst, log_owner=self._log_owner, logging_on=self.logging_on, pool=self.pool,
                    log_sink=log_sink, errors_seen=errors_seen, t0=t0, t_stop=t_stop, h=h)

    def _release(self, units: dict, clean: bool, log_cb) -> None:
        """Terminate and free (or pool) every unit, on every exit path."""
        pool = self.pool
        for u in units.values():
            if not u.instantiated:
                continue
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

    def _plan(self, units: dict[str, Unit], order_names: list[str], n_steps: int) -> CallPlan:
        """The flat call plan of one step (see CallPlan and cosim/schedule.py). An FMI 3.0 unit whose used
        variables are all clocked steps from tick to tick (fmi3.tick_step), the others by their step multiple."""
        from .fmi3 import tick_step
        from .schedule import build_plan
        mult = {i.name: i.step_multiple for i in self.instances}
        used: dict[str, set] = {n: set() for n in units}
        for c in self.connections:
            for end in ("src", "dst"):
                inst, var = c.split(end)
                used[inst].add(var)
        for _, ref in self.record:
            inst, _, var = ref.partition(".")
            used[inst].add(var)
        for name, u in units.items():
            if u.fmi == 3 and u.ticks:
                mult[name] = tick_step(u, used[name], n_steps)
        return build_plan(units, order_names, self.connections, self.record, mult, jacobi=self.algorithm == "jacobi")

    def _apply_start_values(self, u: Unit, values: dict):
        reals: list[tuple[int, float]] | None = []
        for name, val in values.items():
            v = u.var(name)
            if v.causality not in ("parameter", "input"):
                raise MasterError(f"{who(u)}: '{name}' is a {v.causality}; only parameters and inputs take values")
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
                raise status_error(u, f"setting '{name}' = {val!r}", getattr(exc, "status", 3)) from None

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
        rec_plan = [(rd.view, dst, src) for rd, dst, src in plan.rec_plan]
        compiled = self._compiled_loop(phases, rec_plan, t0, h, n_steps, decimation, data)
        deferred = (((), ()),) * len(phases)
        if compiled is None and self.lean and plan.lean and len(plan.lean) == len(phases):
            phases, deferred = plan.lean, plan.deferred        # the same numbers with fewer calls
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=n_steps, desc=desc, unit="step", mininterval=0.5, file=sys.stderr,
                       dynamic_ncols=True)
        state = _LoopState(t0=t0, h=h, n_steps=n_steps, decimation=decimation, data=data, rec_plan=rec_plan,
                           n_cols=len(cols), interrupted=interrupted, bar=bar)
        t_wall = _time.perf_counter()
        ACTIVE.clear()
        ACTIVE.update(interrupted=interrupted, compiled=compiled, t0=t0, h=h, k=0,
                      units=[(u.name, u.fmu) for u in plan.order])
        if PENDING[0] and not interrupted.flag[0]:
            interrupted.pending, interrupted.flag[0], PENDING[0] = PENDING[0], True, None
        try:
            if compiled is not None:        # the same plan, run in C (cosim/_executor.py): same numbers
                self._run_compiled(compiled, state)
            else:
                self._run_python(phases, deferred, state)
            if bar is not None:
                bar.update(n_steps - bar.n)
        except MasterError as exc:
            exc.partial = CosimResult(columns=["time"] + cols, data=data[:state.row + state.pending].copy(),
                                      wall_time=_time.perf_counter() - t_wall, steps=state.k,
                                      status=exc.status, reason=str(exc), time=state.t)
            exc.time = state.t
            raise
        except KeyboardInterrupt as exc:      # Ctrl-C (or SIGINT) between steps: the samples so far go with it
            exc.partial = CosimResult(  # type: ignore[attr-defined]
                columns=["time"] + cols, data=data[:state.row + state.pending].copy(),
                                      wall_time=_time.perf_counter() - t_wall, steps=state.k,
                                      status=Status.INTERRUPTED, reason="interrupted (SIGINT)", time=state.t)
            raise
        finally:
            ACTIVE.clear()
            if bar is not None:
                bar.close()
        wall = _time.perf_counter() - t_wall
        return CosimResult(columns=["time"] + cols, data=data[:state.row], wall_time=wall, steps=n_steps)

    def _diverged(self, s, t) -> MasterError:
        """The error of a sample ``s`` at ``t`` with non-finite values: which columns, from which instances."""
        cols = ["time"] + [c for c, _ in self.record]
        owner = dict(self.record)
        by_name = {i.name: i for i in self.instances}
        bad = [c for j, c in enumerate(cols) if not np.isfinite(s[j])]
        insts = list(dict.fromkeys(owner[c].partition(".")[0] for c in bad if c in owner))
        whose = "; ".join(f"{', '.join(c for c in bad if owner.get(c, '').partition('.')[0] == n)} from "
                          f"{who(InstRef(by_name[n], ''))}" for n in insts[:3])
        exc = MasterError(f"{self.where + ': ' if self.where else ''}non-finite values in {', '.join(bad[:5])} "
                          f"at t = {t:.9g} s ({whose}): the simulation diverged")
        exc.status = Status.DIVERGED
        return exc

    def _run_compiled(self, compiled, st: _LoopState) -> None:
        from ._executor import NON_FINITE
        # chunks of 1000 communication points: the signal flag and the bar are looked at after
        # the doStep of k = 999, 1999, ... as in the Python loop, never after the last sample
        while compiled.k <= st.n_steps:
            code = compiled.run(compiled.k + 1000)
            st.row, st.pending, st.k = compiled.row, compiled.pending, min(compiled.k, st.n_steps)
            st.t = st.t0 + st.k * st.h
            if code == NON_FINITE:
                raise self._diverged(st.sample(st.t), st.t)
            if code:
                u, call = compiled.failed()
                raise status_error(u, call, code, st.t)
            if compiled.k > st.n_steps:
                break
            if st.interrupted.flag[0]:
                st.interrupted.raise_it()
            if st.bar is not None:
                st.bar.update(st.k - st.bar.n)

    def _run_python(self, phases, deferred, st: _LoopState) -> None:
        n_phases = len(phases)
        seq, step_ops = phases[0]
        early, late = deferred[0]
        t0, h, n_steps, decimation, data = st.t0, st.h, st.n_steps, st.decimation, st.data
        for k in range(n_steps + 1):
            st.k = k
            st.t = t = t0 + k * h
            if n_phases > 1:
                seq, step_ops = phases[k % n_phases]
                early, late = deferred[k % n_phases]
            _reads(early, t)                       # reads only the record needs
            for is_read, op in seq:
                if is_read is True:
                    u, fn, comp, vr, n, buf = op
                    code = fn(comp, vr, n, buf)
                    if code > 1:
                        raise status_error(u, call_name(u, "get"), code, t)
                elif is_read is False:
                    u, fn, comp, vr, n, buf, groups = op
                    for lo, hi, get, src in groups:
                        buf[lo:hi] = get(src)
                    code = fn(comp, vr, n, buf)
                    if code > 1:
                        raise status_error(u, call_name(u, "set"), code, t)
                else:
                    _event(is_read, op, t)
            _reads(late, t)                        # reads only the record needs
            s = st.sample(t)
            if not np.isfinite(s).all():
                raise self._diverged(s, t)
            data[st.row] = s
            if k % decimation == 0 or k == n_steps:
                st.row += 1
                st.pending = False
            else:
                st.pending = True
            if k == n_steps:
                break
            for u, fn, comp, m in step_ops:
                code = fn(comp, t, h if m == 1 else m * h, 1)
                if code > 1:
                    raise status_error(u, call_name(u, "step"), code, t)
            if k % 1000 == 999:
                ACTIVE["k"] = k + 1
                if st.interrupted.flag[0]:
                    st.interrupted.raise_it()
                if st.bar is not None:
                    st.bar.update(1000)


def _reads(ops, t) -> None:
    for u, fn, comp, vr, n, buf in ops:
        code = fn(comp, vr, n, buf)
        if code > 1:
            raise status_error(u, call_name(u, "get"), code, t)


def _event(kind, op, t) -> None:
    """One FMI 3.0 event-mode op of a tick (see ENTER, UPDATE, LEAVE)."""
    if kind == ENTER:
        u, fn, comp, vr, n, vals = op
        code = fn(comp, vr, n, vals)
    else:
        u, fn, comp = op
        code = fn(comp)
    if code > 1:
        raise status_error(u, call_name(u, kind), code, t)


@dataclass
class _LoopState:
    """Where a step loop is: the row being filled, whether it holds an unrecorded sample, k and t_k."""

    t0: float
    h: float
    n_steps: int
    decimation: int
    data: np.ndarray
    rec_plan: list
    n_cols: int
    interrupted: Any                      # runstate.DeferredSignals
    bar: Any = None                       # a tqdm progress bar
    row: int = 0
    pending: bool = False
    k: int = 0
    t: float = 0.0

    def __post_init__(self):
        self.t = self.t0

    def sample(self, t) -> np.ndarray:
        s = np.empty(1 + self.n_cols)
        s[0] = t
        for view, dst, src in self.rec_plan:
            s[dst] = view[src]
        return s
