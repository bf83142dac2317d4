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
from ctypes import c_double, c_uint
from dataclasses import dataclass

import numpy as np

from . import fmpy_adapter
from ..timegrid import whole_steps
from .outcome import CosimResult, Status
from .plan import CallPlan, lean_phases, slice_getter
from .runstate import ACTIVE, PENDING, DeferredSignals, clear_stop, current_call, current_time, request_stop
from .system import InvalidSystem, ModelInfo, check_system, gauss_seidel_order, resolve
from .types import ALGORITHMS, FMI_STATUS, Connection, Instance, MasterError, RunTimeout
from .units import EXTRACTED, InstancePool, InstRef, ReadBuffer, Unit, extracted_dir, log_tail, status_error, who

__all__ = ["Instance", "Connection", "Master", "MasterError", "CosimResult", "Status", "CallPlan", "InvalidSystem",
           "InstancePool", "RunTimeout", "request_stop", "clear_stop", "current_call", "current_time", "lean_phases"]

#: the kinds of a plan's FMI 3.0 event-mode ops (beside True: a read, False: a write): fmi3EnterEventMode with
#: fmi3SetClock of the ticking clocks, the event iteration (fmi3UpdateDiscreteStates), fmi3EnterStepMode
ENTER, UPDATE, LEAVE = 2, 3, 4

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
            plan = self._plan(units, order_names)     # after instantiation: it holds the component handles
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
        """Instantiate (eventModeUsed when it has input clocks) and initialize an FMI 3.0 unit, read its
        clocks' intervals and put its ticks on the base grid, then its initial event iteration (an
        FMU with input clocks is in event mode after initialization) and step mode."""
        from . import fmilog
        clocked = bool(u.info.clocks)
        if clocked and not getattr(u.md.coSimulation, "hasEventMode", False):
            raise MasterError(f"{who(u)}: has input clocks but its modelDescription does not declare "
                              f"hasEventMode=\"true\": the master drives clocks in Co-Simulation event mode")
        if clocked and inst.step_multiple != 1:
            raise MasterError(f"{who(u)}: has input clocks ({', '.join(u.info.clocks)}), which schedule it; its "
                              f"step_multiple must be 1 (it steps at the base step), got {inst.step_multiple}")
        if not u.instantiated:
            if u.log3 is None:
                u.log3 = fmilog.fmi3_logger(self._log_owner, u.name)
            try:
                fmpy_adapter.instantiate3(u.slave, logging_on=self.logging_on, event_mode_used=clocked,
                                          environment=u.log3[1], log_message=u.log3[0])
            except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception here
                raise MasterError(f"{who(u)}: could not instantiate: {exc}" + log_tail(log_sink, u.name)) from None
            u.instantiated = True
            if self.pool is not None:
                self.pool.instantiations += 1
        u.initialized = False
        structural = {k: v for k, v in inst.start_values.items()
                      if (resolve(u.info, k) or (None,))[0] is not None
                      and resolve(u.info, k)[0].causality == "structuralParameter"}
        if structural:
            self._call3(u, "fmi3EnterConfigurationMode", u.slave.enterConfigurationMode)
            self._apply_start_values3(u, structural)
            self._call3(u, "fmi3ExitConfigurationMode", u.slave.exitConfigurationMode)
        self._call3(u, "fmi3EnterInitializationMode",
                    lambda: u.slave.enterInitializationMode(startTime=t0, stopTime=t_stop))
        self._apply_start_values3(u, {k: v for k, v in inst.start_values.items() if k not in structural})
        self._call3(u, "fmi3ExitInitializationMode", u.slave.exitInitializationMode)
        u.initialized = True
        if u.name in errors_seen:
            raise MasterError(f"{who(u)}: fmi3ExitInitializationMode reported an error: "
                              + " | ".join(errors_seen[u.name][-3:]))
        u.ticks = {}
        if clocked:
            u.ticks = self._clock_ticks(u, h)
            for _ in range(100):
                need, terminate, *_ = self._call3(u, "fmi3UpdateDiscreteStates", u.slave.updateDiscreteStates)
                if terminate:
                    raise MasterError(f"{who(u)}: asked to terminate the simulation (terminateSimulation) in its "
                                      f"initial event iteration at t = {t0:.9g} s")
                if not need:
                    break
            self._call3(u, "fmi3EnterStepMode", u.slave.enterStepMode)

    @staticmethod
    def _call3(u: Unit, name: str, fn):
        try:
            return fn()
        except Exception as exc:  # noqa: BLE001 - fmpy raises FMICallException
            raise status_error(u, name, getattr(exc, "status", 3)) from None

    def _clock_ticks(self, u: Unit, h: float) -> dict[str, tuple[int, int]]:
        """{clock: (m, s)}: each input clock ticks at t_k with k = s, s + m, s + 2m, ... The interval is
        the FMU's (fmi3GetIntervalDecimal) for a 'fixed' clock and the modelDescription's intervalDecimal for
        a 'constant' one; both it and the shift must be whole numbers of base steps."""
        from ctypes import c_double as d, c_int, c_uint as vr_t
        out = {}
        for name, ck in u.info.clocks.items():
            if ck.variability == "constant":
                interval, shift = ck.interval, ck.shift or 0.0
                if interval is None:
                    raise MasterError(f"{who(u)}: clock '{name}' is 'constant' but its modelDescription gives no "
                                      f"intervalDecimal")
            elif ck.variability == "fixed":
                vrs, vals, quals = (vr_t * 1)(ck.vr), (d * 1)(), (c_int * 1)()
                self._call3(u, "fmi3GetIntervalDecimal", lambda: u.slave.getIntervalDecimal(vrs, vals, quals))
                interval = vals[0]
                shift = ck.shift or 0.0
                try:
                    sh = (d * 1)()
                    u.slave.getShiftDecimal(vrs, sh)
                    shift = sh[0]
                except Exception:  # noqa: BLE001 - an FMU without fmi3GetShiftDecimal: the modelDescription's
                    pass
            else:
                raise MasterError(f"{who(u)}: clock '{name}' has intervalVariability '{ck.variability}'; the "
                                  f"master schedules time-based periodic input clocks ('constant' or 'fixed')")
            m = _whole(interval, h)
            if m is None or m < 1:
                raise MasterError(f"{who(u)}: clock '{name}' has the interval {interval!r} s, which is not a whole "
                                  f"number of base steps of {h!r} s: its ticks must fall on the communication grid "
                                  f"(choose a base step that divides it)")
            s_ = _whole(shift, h)
            if s_ is None or not 0 <= s_ < m:
                raise MasterError(f"{who(u)}: clock '{name}' has the shift {shift!r} s, which is not a whole number "
                                  f"of base steps of {h!r} s in [0, interval): its ticks must fall on the "
                                  f"communication grid")
            out[name] = (m, s_)
        return out

    def _apply_start_values3(self, u: Unit, values: dict) -> None:
        """Start values of an FMI 3.0 unit: scalars, whole arrays (lists) and array elements ("A[2]", the
        others keep their start values: an array is set whole), one call per variable."""
        whole: dict[str, list] = {}
        for name, val in values.items():
            found = resolve(u.info, name)
            if found is None:
                raise MasterError(f"{who(u)} ({u.md.modelName}) has no variable '{name}'")
            v, idx, base = found
            if v.causality not in ("parameter", "input", "structuralParameter"):
                raise MasterError(f"{who(u)}: '{name}' is a {v.causality}; only parameters and inputs take values")
            size = u.info.size(base)
            if base not in whole:
                start = (v.start or "").split() if v.type != "String" else [v.start]
                whole[base] = list(start) + [0] * (size - len(start)) if size > 1 else [v.start]
            if idx is not None:
                whole[base][idx - 1] = val
            elif isinstance(val, (list, tuple)):
                whole[base] = list(val)
            else:
                whole[base] = [val]
        for base, vals in whole.items():
            v = u.var(base)
            t = v.type
            try:
                if t in ("Float64", "Float32"):
                    getattr(u.slave, f"set{t}")([v.valueReference], [float(x) for x in vals])
                elif t in ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64", "Enumeration"):
                    fn = "setInt64" if t == "Enumeration" else f"set{t}"
                    getattr(u.slave, fn)([v.valueReference], [int(float(x)) for x in vals])
                elif t == "Boolean":
                    u.slave.setBoolean([v.valueReference], [x in (True, 1, "true", "1") for x in vals])
                elif t == "String":
                    u.slave.setString([v.valueReference], [str(x) for x in vals])
                else:
                    raise MasterError(f"{who(u)}: '{base}' is a {t}; the master sets Float, Int, Boolean and "
                                      f"String variables")
            except MasterError:
                raise
            except Exception as exc:  # noqa: BLE001
                raise status_error(u, f"setting '{base}' = {vals if len(vals) > 1 else vals[0]!r}",
                                   getattr(exc, "status", 3)) from None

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

    def _plan(self, units: dict[str, Unit], order_names: list[str]) -> CallPlan:
        """The flat call plan of one step (see CallPlan)."""
        order = [units[n] for n in order_names]
        position = {u.name: j for j, u in enumerate(order)}
        jacobi = self.algorithm == "jacobi"
        # dst -> [(read, first source value, number of values, dst variable, dst element or None, names)]
        inputs: dict[str, list] = {u.name: [] for u in order}
        for c in self.connections:
            si, sv = c.split("src")
            di, dv = c.split("dst")
            su, du = units[si], units[di]
            early = jacobi or c.delayed or position[si] >= position[di]
            s_var, s_idx, s_base = resolve(su.info, sv) or (su.var(sv), None, sv)
            d_var, d_idx, d_base = resolve(du.info, dv) or (du.var(dv), None, dv)
            size = su.info.size(s_base)
            rd = su.read_buffer("pre" if early else "post", su.info.clock_of(s_base) if su.fmi == 3 else None)
            off = rd.want(s_base, s_var.valueReference, size)
            n = 1 if s_idx is not None else size
            inputs[di].append((rd, off + (s_idx - 1 if s_idx is not None else 0), n, d_base, d_idx,
                               (dv, c.src, su)))
        rec = []
        for col, ref in self.record:
            inst, _, var = ref.partition(".")
            u = units[inst]
            v, idx, base = resolve(u.info, var) or (u.var(var), None, var)
            clock = u.info.clock_of(base) if u.fmi == 3 else None
            pre, post = u.read_buffer("pre", clock), u.read_buffer("post", clock)
            # the last read of the step: after the inputs are set, unless the unit is only read early
            rd = pre if (jacobi or (pre.names and not post.names)) else post
            rec.append((rd, rd.want(base, v.valueReference, u.info.size(base)) + (idx - 1 if idx else 0)))
        for u in order:
            u.bind()
            u.sources = []
        if any(u.fmi == 3 and u.calls3 is None for u in order):
            raise MasterError("this fmpy exposes no FMI 3.0 function table (FMU3Slave._functions): the master "
                              "cannot step FMI 3.0 FMUs with it")

        def read_op(rd: ReadBuffer):
            u = rd.unit
            return (u, u.reader(rd), u.slave.component, rd.vr, rd.n, rd.buf)

        def write_op(u: Unit, entries):
            # inputs grouped by source read (the order of the variables in one set call is free), so that
            # each source fills a contiguous slice of the set buffer with one C-level itemgetter
            p = sorted(entries, key=lambda e: (position[e[0].unit.name], e[0].phase == "post"))
            dvars: dict[str, int] = {}                   # dst variable -> its first slot
            nslots = 0
            for e in p:
                if e[3] not in dvars:
                    dvars[e[3]] = nslots
                    nslots += u.info.size(e[3]) if u.fmi == 3 else 1
            slot_src: list = [None] * nslots             # slot -> (read, source index)
            names: list = [None] * nslots
            for rd, first, n, dbase, didx, label in p:
                lo = dvars[dbase] + (didx - 1 if didx is not None else 0)
                for j in range(n):
                    slot_src[lo + j] = (rd, first + j)
                    names[lo + j] = (f"{label[0]}[{j + 1}]" if n > 1 else label[0], label[1], label[2])
            groups: list[list] = []
            for j, sj in enumerate(slot_src):
                if sj is None:
                    continue
                if groups and groups[-1][3] is sj[0] and groups[-1][1] == j:
                    groups[-1][1] = j + 1
                    groups[-1][2].append(sj[1])
                else:
                    groups.append([j, j + 1, [sj[1]], sj[0]])
            vr = (c_uint * max(len(dvars), 1))(*[u.var(d).valueReference for d in dvars])
            buf = (c_double * max(nslots, 1))()
            if u.fmi == 3 and None in slot_src:          # unconnected elements of an array keep their start
                for d, lo in dvars.items():
                    start = (u.var(d).start or "").split()
                    for j, x in enumerate(start[:u.info.size(d)]):
                        buf[lo + j] = float(x)
            u.sources.append((buf, names))
            return (u, u.writer(nslots), u.slave.component, vr, len(dvars), buf,
                    [(lo, hi, slice_getter(idx), rd.buf) for lo, hi, idx, rd in groups])

        # each unit's write ops, one per clock of its inputs (None: the unclocked ones), and its reads
        writes: dict[str, list] = {}
        for u in order:
            by_clock: dict = {}
            for e in inputs[u.name]:
                by_clock.setdefault(u.info.clock_of(e[3]) if u.fmi == 3 else None, []).append(e)
            writes[u.name] = [(clk, write_op(u, es)) for clk, es in by_clock.items()]
        reads = {(u.name, ph): [(rd.clock, read_op(rd)) for rd in u.read_buffers() if rd.phase == ph and rd.n]
                 for u in order for ph in ("pre", "post")}
        mult = {i.name: i.step_multiple for i in self.instances}
        period = 1
        for m in [*mult.values(), *(m for u in order for m, _ in u.ticks.values())]:
            period = period * m // math.gcd(period, m)
        event_ops: dict = {}

        def ticking(u: Unit, k: int) -> tuple:
            return tuple(c for c, (m, s0) in u.ticks.items() if k % m == s0 % m)

        def due(u: Unit, clock, k: int, tick: tuple) -> bool:
            return k % mult[u.name] == 0 and (clock is None or clock in tick)

        def events(u: Unit, tick: tuple):
            if tick not in event_ops.setdefault(u.name, {}):
                vrs = [u.info.clocks[c].vr for c in tick]
                from ctypes import c_bool
                c3 = u.calls3
                event_ops[u.name][tick] = (
                    (ENTER, (u, c3.enter, u.slave.component, (c_uint * len(vrs))(*vrs), len(vrs),
                             (c_bool * len(vrs))(*([True] * len(vrs))))),
                    (UPDATE, (u, c3.update, u.slave.component)),
                    (LEAVE, (u, c3.leave, u.slave.component)))
            return event_ops[u.name][tick]

        phases = []
        for k in range(period):
            tick = {u.name: ticking(u, k) for u in order}
            seq: list = []
            for u in order:
                seq += [(True, op) for clk, op in reads[(u.name, "pre")] if due(u, clk, k, tick[u.name])]
            for u in order:
                ws = [(False, op) for clk, op in writes[u.name] if due(u, clk, k, tick[u.name])]
                rs = [] if jacobi else [(True, op) for clk, op in reads[(u.name, "post")]
                                        if due(u, clk, k, tick[u.name])]
                if tick[u.name]:
                    enter, update, leave = events(u, tick[u.name])
                    seq += [enter, *ws, update, *rs, leave]
                else:
                    seq += ws + rs
            steps = [(u, u.do_step, u.slave.component, mult[u.name]) for u in order if k % mult[u.name] == 0]
            phases.append((seq, steps))
        phases = tuple(phases)
        by_read: dict[int, tuple[ReadBuffer, list, list]] = {}
        for j, (rd, i) in enumerate(rec):
            by_read.setdefault(id(rd), (rd, [], []))
            by_read[id(rd)][1].append(1 + j)
            by_read[id(rd)][2].append(i)
        rec_plan = [(rd, np.array(dst), np.array(src)) for rd, dst, src in by_read.values()]
        step_ops = [(u, u.do_step, u.slave.component) for u in order]
        if event_ops:           # the lean schedule is for plans of reads, writes and steps only
            lean, deferred = (), ()
        else:
            lean, deferred = lean_phases(phases, {id(rd.buf) for rd, _, _ in rec_plan})
        return CallPlan(phases[0][0], step_ops, rec_plan, order, phases, lean, deferred)

    def _apply_start_values(self, u: Unit, values: dict):
        reals = []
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
            exc.partial = CosimResult(columns=["time"] + cols, data=data[:state.row + state.pending].copy(),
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


def _whole(x: float, h: float) -> int | None:
    """x / h when it is a whole number (to 1e-9 relative), else None."""
    if not math.isfinite(x):
        return None
    q = x / h
    n = round(q)
    return n if abs(q - n) <= 1e-9 * max(1.0, abs(q)) else None


def _reads(ops, t) -> None:
    for u, fn, comp, vr, n, buf in ops:
        code = fn(comp, vr, n, buf)
        if code > 1:
            raise status_error(u, call_name(u, "get"), code, t)


_CALLS = {2: {"get": "fmi2GetReal", "set": "fmi2SetReal", "step": "fmi2DoStep"},
          3: {"get": "fmi3GetFloat64", "set": "fmi3SetFloat64", "step": "fmi3DoStep",
              ENTER: "fmi3EnterEventMode/fmi3SetClock", UPDATE: "fmi3UpdateDiscreteStates",
              LEAVE: "fmi3EnterStepMode"}}


def call_name(u, what) -> str:
    """The FMI function a plan's op of ``u`` calls ("get", "set", "step" or an event kind)."""
    return _CALLS[getattr(u, "fmi", 2)][what]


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
    interrupted: object
    bar: object = None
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
