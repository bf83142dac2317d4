"""FMI 3.0 units in a run: instantiation (eventModeUsed when the FMU has input clocks) and initialization,
start values (scalars, arrays, array elements, structural parameters in configuration mode), and the input
clocks' ticks on the base grid (docs/multirate.md, "Clocks (FMI 3.0)")."""

from __future__ import annotations

import math

from . import fmpy_adapter
from .system import resolve
from .types import Instance, MasterError
from .units import Unit, log_tail, status_error, who

__all__ = ["initialize3", "clock_ticks", "tick_step", "apply_start_values3", "whole", "STATUS_CATEGORIES"]

#: the FMI 3.0 log categories the master asks for (where an FMU declares them): warnings and errors
STATUS_CATEGORIES = ("logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal")


def initialize3(u: Unit, inst: Instance, *, log_owner, logging_on: bool, pool, log_sink, errors_seen, t0: float,
            t_stop: float, h: float) -> None:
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
            u.log3 = fmilog.fmi3_logger(log_owner, u.name)
        log_message, environment = u.log3
        try:
            fmpy_adapter.instantiate3(u.slave, logging_on=logging_on, event_mode_used=clocked,
                                      environment=environment, log_message=log_message)
        except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception here
            raise MasterError(f"{who(u)}: could not instantiate: {exc}" + log_tail(log_sink, u.name)) from None
        u.instantiated = True
        if pool is not None:
            pool.instantiations += 1
        if logging_on:
            # the standard's status categories only, where the FMU declares them: a clocked FMU's
            # debug messages of every tick (logEvents) would cost a Python callback per tick
            declared = {c.name for c in (u.md.logCategories or ())}
            wanted = [c for c in STATUS_CATEGORIES if c in declared]
            if wanted:
                _call3(u, "fmi3SetDebugLogging", lambda: u.slave.setDebugLogging(True, wanted))
    u.initialized = False
    structural = {k: v for k, v in inst.start_values.items()
                  if (resolve(u.info, k) or (None,))[0] is not None
                  and resolve(u.info, k)[0].causality == "structuralParameter"}
    if structural:
        _call3(u, "fmi3EnterConfigurationMode", u.slave.enterConfigurationMode)
        apply_start_values3(u, structural)
        _call3(u, "fmi3ExitConfigurationMode", u.slave.exitConfigurationMode)
    _call3(u, "fmi3EnterInitializationMode",
                lambda: u.slave.enterInitializationMode(startTime=t0, stopTime=t_stop))
    apply_start_values3(u, {k: v for k, v in inst.start_values.items() if k not in structural})
    _call3(u, "fmi3ExitInitializationMode", u.slave.exitInitializationMode)
    u.initialized = True
    if u.name in errors_seen:
        raise MasterError(f"{who(u)}: fmi3ExitInitializationMode reported an error: "
                          + " | ".join(errors_seen[u.name][-3:]))
    u.ticks = {}
    if clocked:
        u.ticks = clock_ticks(u, h)
        for _ in range(100):
            need, terminate, *_ = _call3(u, "fmi3UpdateDiscreteStates", u.slave.updateDiscreteStates)
            if terminate:
                raise MasterError(f"{who(u)}: asked to terminate the simulation (terminateSimulation) in its "
                                  f"initial event iteration at t = {t0:.9g} s")
            if not need:
                break
        _call3(u, "fmi3EnterStepMode", u.slave.enterStepMode)

def _call3(u: Unit, name: str, fn):
    try:
        return fn()
    except Exception as exc:  # noqa: BLE001 - fmpy raises FMICallException
        raise status_error(u, name, getattr(exc, "status", 3)) from None

def clock_ticks(u: Unit, h: float) -> dict[str, tuple[int, int]]:
    """{clock: (m, s)}: each input clock ticks at t_k with k = s, s + m, s + 2m, ... The interval is
    the FMU's (fmi3GetIntervalDecimal) for a 'fixed' clock and the modelDescription's intervalDecimal for
    a 'constant' one; both it and the shift must be whole numbers of base steps."""
    from ctypes import c_double as d
    from ctypes import c_int
    from ctypes import c_uint as vr_t
    out = {}
    for name, ck in u.info.clocks.items():
        if ck.variability == "constant":
            interval, shift = ck.interval, ck.shift or 0.0
            if interval is None:
                raise MasterError(f"{who(u)}: clock '{name}' is 'constant' but its modelDescription gives no "
                                  f"intervalDecimal")
        elif ck.variability == "fixed":
            vrs, vals, quals = (vr_t * 1)(ck.vr), (d * 1)(), (c_int * 1)()
            _call3(u, "fmi3GetIntervalDecimal",
                        lambda vrs=vrs, vals=vals, quals=quals: u.slave.getIntervalDecimal(vrs, vals, quals))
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
        m = whole(interval, h)
        if m is None or m < 1:
            raise MasterError(f"{who(u)}: clock '{name}' has the interval {interval!r} s, which is not a whole "
                              f"number of base steps of {h!r} s: its ticks must fall on the communication grid "
                              f"(choose a base step that divides it)")
        s_ = whole(shift, h)
        if s_ is None or not 0 <= s_ < m:
            raise MasterError(f"{who(u)}: clock '{name}' has the shift {shift!r} s, which is not a whole number "
                              f"of base steps of {h!r} s in [0, interval): its ticks must fall on the "
                              f"communication grid")
        out[name] = (m, s_)
    return out

def tick_step(u: Unit, used, n_steps: int) -> int:
    """The step multiple of an FMI 3.0 unit with input clocks: when every variable of it that the system uses
    (``used``: connected or recorded names) belongs to one of its clocks, nothing is read or set between its
    ticks, so it steps from tick to tick: g base steps, g the gcd of its clocks' intervals and shifts in base
    steps and of the run's ``n_steps`` (every tick on its communication grid); else 1 (the base step)."""
    if not u.ticks:
        return 1
    for name in used:
        found = resolve(u.info, name)
        if found is None or u.info.clock_of(found[2]) is None:
            return 1
    g = n_steps
    for m, s0 in u.ticks.values():
        g = math.gcd(g, math.gcd(m, s0))
    return max(g, 1)


def apply_start_values3(u: Unit, values: dict) -> None:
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


def whole(x: float, h: float) -> int | None:
    """x / h when it is a whole number (to 1e-9 relative), else None."""
    if not math.isfinite(x):
        return None
    q = x / h
    n = round(q)
    return n if abs(q - n) <= 1e-9 * max(1.0, abs(q)) else None
