"""Shared FMI glue for the subcontact FMUs (pythonfmu 0.7.0, FMI 2.0 co-simulation).

Adds no algorithm: it stores variables in one flat list indexed by value reference (fast
get/set without per-variable lambdas), validates inputs for NaN/inf, reports errors through the FMI
logger with the variable's name, and saves/restores the complete hidden state as JSON.

Subclasses define ``variables()`` (a list of :class:`~.specs.Var`), ``_configure()`` (build the core
objects from the parameters at exitInitializationMode; raise :class:`FmuParameterError` naming the
parameter), ``_compute()`` (outputs from inputs and state, lazily, when an input or the state
changed), ``_advance(t, h)`` (commit one communication step), and ``_hidden_state()`` /
``_restore_hidden_state()``.
"""

from __future__ import annotations

import math
import traceback
from abc import abstractmethod

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

try:
    import cython
except ImportError:  # pure Python without Cython installed
    from ..core import cython_shim as cython

if cython.compiled:  # C's floor (a double holding the same integer as Python's math.floor), isfinite
    from cython.cimports.libc.math import floor, isfinite
else:
    from math import floor, isfinite

__all__ = ["SubcontactSlave", "FastPath", "FmuParameterError", "FmuInputError"]


class FmuParameterError(ValueError):
    """A parameter is invalid; the message names it."""


class FmuInputError(ValueError):
    """An input is invalid (NaN or inf); the message names it."""


class FmuDivergedError(ArithmeticError):
    """The model's state left the finite numbers: the simulation diverged."""


_CAUSALITY = {"input": Fmi2Causality.input, "output": Fmi2Causality.output,
              "parameter": Fmi2Causality.parameter}


def _grid_time(t0: float, t: float, h: float) -> float:
    """t + h, snapped to t0 + n h when it is that up to rounding, so that the FMU's clock equals a
    master's integer-indexed t_k = t0 + k h exactly (no accumulation of t += h). (n is the nearest
    integer; how a tie x.5 rounds does not matter: t0 + n h is then h/2 away and not taken. Compiled, n is
    a C double holding that integer exactly, and n h the same product as a Python int times h.)"""
    n = floor((t + h - t0) / h + 0.5)
    tg = t0 + n * h
    return tg if abs(tg - (t + h)) <= 1e-9 * h else t + h


def _inputs_finite(vals, inputs) -> bool:
    """Whether the sum of vals[i] for i in inputs is finite (then every input is; if it is not, an input
    is not finite or the sum overflowed: the caller looks at each). Compiled, a C loop over doubles."""
    s = 0.0
    for i in inputs:
        x = vals[i]
        s += x
    return s - s == 0.0      # finite (inf - inf and nan - nan are nan)


class FastPath:
    """An FMU's communication step on plain numbers, beside its ``_compute`` and ``_advance`` methods, which it
    replaces where a slave sets one as ``_fast`` (at configuration; None otherwise). Compiled, it is a cdef
    class (slave.pxd): the glue's functions below call its methods in C, without a Python method call or
    attribute look-ups of the slave. It does what the methods do, number for number, with the same core
    functions."""

    def compute(self, slave, vals, t: float):
        """slave._compute() at the slave's time t: the outputs into vals (the slave's value list)."""
        raise NotImplementedError

    def advance(self, slave, vals, t: float, h: float):
        """slave._advance(t, h), the same return value (True: the outputs at t + h are written)."""
        raise NotImplementedError


class SubcontactSlave(Fmi2Slave):
    author = "subcontact developers"
    license = "MIT"
    #: whether the outputs change with time at doStep (False: a sampled controller holds its output
    #: until its inputs change)
    outputs_change_on_step = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        specs = self.variables(self.resources)
        self._specs = specs
        self._vals = [v.start for v in specs]
        self._index = {v.name: i for i, v in enumerate(specs)}
        self._inputs = [i for i, v in enumerate(specs) if v.causality == "input"]
        self._params = frozenset(i for i, v in enumerate(specs) if v.causality == "parameter")
        # the variable tables list the parameters last: then "any parameter among vrs" is max(vrs) >= first
        self._first_param = min(self._params, default=len(specs))
        if self._params != frozenset(range(self._first_param, len(specs))):
            raise ValueError("the parameters must be the last variables of the table")
        self._outputs = [i for i, v in enumerate(specs) if v.causality == "output"]
        self._dirty = True
        self._configured = False
        self._failed = False
        self._fast = None      # a FastPath standing for _compute and _advance (set by _configure)
        self._start_time = 0.0
        self._time = 0.0
        for i, v in enumerate(specs):
            cls = Integer if v.type == "Integer" else Real
            kw = dict(causality=_CAUSALITY[v.causality], description=v.description,
                      getter=(lambda i=i: self._vals[i]), setter=(lambda x, i=i: self._set_one(i, x)))
            if v.causality == "parameter":
                # fixed: read once, at exitInitializationMode (the vehicle, wall, gains and profiles
                # define the model; changing them mid-run is a new experiment)
                kw["variability"] = Fmi2Variability.fixed
            elif v.type == "Integer":
                kw["variability"] = Fmi2Variability.discrete
            self.register_variable(cls(v.name, **kw), nested=False)
        # what fmi2Reset restores in place (fmi2c_reset): the attributes as construction left them
        self._after_init = {k: x for k, x in self.__dict__.items() if k != "_vals"}

    def fmi2c_reset(self):
        """fmi2Reset in place: our FMI layer (fmi2c/fmi2c_entry.c) calls this and keeps the object when it returns
        True. Every attribute goes back to what construction left: what _configure or a run built goes,
        the start values come back, the registered variables and the log queue stay (the same objects).
        The instance is then what a new slave is, without registering its variables again."""
        fresh = self._after_init
        d = self.__dict__
        d.clear()
        d.update(fresh)
        d["_after_init"] = fresh
        self._vals = [v.start for v in self._specs]
        return True

    # -- to be provided by the FMUs ---------------------------------------------------------------
    @classmethod
    @abstractmethod
    def variables(cls, resources=None):
        """The FMU's variable table (list of specs.Var); ``resources`` is the FMU's resources/ dir."""

    @abstractmethod
    def _configure(self):
        """Build the core objects from the parameters; raise FmuParameterError naming a bad one."""

    @abstractmethod
    def _compute(self):
        """Write the outputs for the current inputs, state and time into the value list."""

    @abstractmethod
    def _advance(self, t: float, h: float):
        """Commit the communication step [t, t + h]. Return True if it also wrote the outputs at t + h
        for the current inputs (a master reads them next): they are then not computed again."""

    def _hidden_state(self) -> dict:
        return {}

    def _restore_hidden_state(self, state: dict):
        pass

    # -- helpers ----------------------------------------------------------------------------------
    def value(self, name: str):
        return self._vals[self._index[name]]

    def values(self, names) -> tuple:
        idx, vals = self._index, self._vals
        return tuple(vals[idx[n]] for n in names)

    def set_output(self, names, values):
        idx, vals = self._index, self._vals
        for n, x in zip(names, values):
            vals[idx[n]] = x

    @staticmethod
    def slots(indices):
        """The value-list positions ``indices`` in the form ``write`` takes fastest: a slice when they are
        consecutive (the outputs of every subcontact FMU are), else the list."""
        idx = list(indices)
        if idx and idx == list(range(idx[0], idx[0] + len(idx))):
            return slice(idx[0], idx[0] + len(idx))
        return idx

    def write(self, slots, values):
        """vals[slots] = values: a shell's outputs into the value list (slots from ``slots()``)."""
        if type(slots) is slice:
            if len(values) != slots.stop - slots.start:   # a slice assignment would resize the list
                raise ValueError(f"{len(values)} values for {slots.stop - slots.start} outputs")
            self._vals[slots] = values
            return
        vals = self._vals
        for i, x in zip(slots, values):
            vals[i] = x

    def _set_one(self, i, x):
        self._vals[i] = x
        self._dirty = True

    def _check_inputs(self):
        vals, specs = self._vals, self._specs
        # fast path: a sum of finite numbers is finite (unless it overflows: then the loop below decides)
        if _inputs_finite(vals, self._inputs):
            return
        for i in self._inputs:
            x = vals[i]
            if not math.isfinite(x):
                raise FmuInputError(f"{self.instance_name}: input '{specs[i].name}' is {x!r}; "
                                    f"inputs must be finite numbers")

    def _error(self, msg: str):
        self.log(msg, Fmi2Status.error)

    def _refresh(self):
        if self._dirty and self._configured and not self._failed:
            self._check_inputs()
            self._compute()
            self._dirty = False

    # -- FMI entry points -------------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._start_time = float(start_time)
        self._time = float(start_time)
        # pythonfmu puts resources/ at sys.path[0] on every fmi2Instantiate and never removes it; our
        # modules are all imported by now, so take it out again (it would shadow the host's modules)
        if self.resources:
            import contextlib
            import os
            import sys
            res = os.path.realpath(str(self.resources))
            # only entries named like it are resolved (a realpath of every entry cost 0.15 ms per FMU and run)
            names = {os.path.basename(res), os.path.basename(str(self.resources).rstrip("/\\"))}
            if not any(p and os.path.basename(p.rstrip("/\\")) in names for p in sys.path):
                return
            # under our FMI layer's lock (fmi2c/fmi2c_helpers.py), which other FMUs' slaves hold while importing with
            # their resources on sys.path (absent with pythonfmu's binary)
            lock = getattr(sys.modules.get("_subcontact_fmi2c_shared"), "create_lock", None)
            with lock or contextlib.nullcontext():
                sys.path[:] = [p for p in sys.path if not (p and os.path.realpath(p) == res)]

    def exit_initialization_mode(self):
        try:
            self._configure()
        except (FmuParameterError, ValueError) as exc:
            # pythonfmu 0.7.0 cannot return fmi2Error from exitInitializationMode (the return value is
            # ignored) and its Fatal path (an exception) releases the slave's Python objects twice,
            # which crashes the host after a few such errors. So: log the error here, naming the
            # parameter, and refuse every doStep (fmi2Discard). Our master stops on the logged error.
            self._failed = True
            self._error(f"{self.instance_name}: invalid parameter: {exc}; the instance will not step")
            for i in self._outputs:  # no plausible-looking zeros for an importer that ignores the log
                self._vals[i] = float("nan")
            return True
        self._configured = True
        self._dirty = True
        try:
            self._refresh()
        except FmuInputError as exc:
            self.log(f"{exc} (at initialization)", Fmi2Status.warning)
        return True

    def get_real(self, vrs):
        if self._dirty:
            try:
                self._refresh()
            except FmuInputError as exc:
                self._error(f"{exc}; outputs keep their last valid values")
        v = self._vals
        return [v[i] for i in vrs]

    get_integer = get_real

    def set_real(self, vrs, values):
        v = self._vals
        if self._configured and vrs and max(vrs) >= self._first_param:
            bad = [self._specs[i].name for i in vrs if i in self._params]
            self._error(f"{self.instance_name}: parameter(s) {', '.join(bad)} are fixed after initialization; "
                        f"the new value(s) are ignored")
            pairs = [(i, x) for i, x in zip(vrs, values) if i not in self._params]
        else:
            pairs = zip(vrs, values)
        for i, x in pairs:
            v[i] = x
        self._dirty = True

    set_integer = set_real

    def do_step(self, current_time, step_size):
        return _do_step(self, float(current_time), float(step_size))

    # -- FMU state: every variable plus the hidden state, JSON-safe -------------------------------
    def _get_fmu_state(self):
        return {"vals": list(self._vals), "time": self._time, "start_time": self._start_time,
                "dirty": self._dirty, "configured": self._configured, "failed": self._failed,
                "hidden": self._hidden_state()}

    _STATE_KEYS = frozenset({"vals", "time", "start_time", "dirty", "configured", "failed", "hidden"})

    def _check_fmu_state(self, state):
        """Raise ValueError unless ``state`` has the shape _get_fmu_state gives (a deserialized state is
        checked before it is used: fmi2DeSerializeFMUstate of a foreign JSON is then fmi2Error)."""
        if not isinstance(state, dict) or set(state) != self._STATE_KEYS:
            got = sorted(state) if isinstance(state, dict) else type(state).__name__
            raise ValueError(f"expected an object with the keys {sorted(self._STATE_KEYS)}, got {got}"[:500])
        vals = state["vals"]
        if not (isinstance(vals, list) and len(vals) == len(self._vals)
                and all(type(x) in (int, float) for x in vals)):
            raise ValueError(f"'vals' must be a list of {len(self._vals)} numbers")
        for k in ("time", "start_time"):
            if type(state[k]) not in (int, float):
                raise ValueError(f"'{k}' must be a number, got {state[k]!r}"[:200])
        for k in ("dirty", "configured", "failed"):
            if type(state[k]) is not bool:
                raise ValueError(f"'{k}' must be true or false, got {state[k]!r}"[:200])
        if not isinstance(state["hidden"], dict):
            raise ValueError("'hidden' must be an object")

    def _set_fmu_state(self, state):
        self._check_fmu_state(state)
        if not state["configured"]:
            # a state from before exitInitializationMode: nothing _configure or a run built may remain (the
            # instance stepped on from the last run's physical state with the start values' time, where a
            # fresh instance refuses doStep until it is initialized)
            self.fmi2c_reset()
        self._vals = list(state["vals"])
        self._time = state["time"]
        self._start_time = state["start_time"]
        self._failed = state["failed"]
        if state["configured"]:
            self._configure()
            self._configured = True
        self._restore_hidden_state(state["hidden"])
        self._dirty = True
        if not state["dirty"]:
            self._refresh()


def _do_step(self, t, h):
    """doStep(t, h) of a SubcontactSlave (the method and the C layer's fmi2c_do_step); True: fmi2OK."""
    # the instance attributes through the instance dict (none of them is a descriptor): compiled, a dict
    # look-up each instead of a type look-up and then a dict look-up
    d = self.__dict__
    if d["_failed"] or not d["_configured"]:
        self._error(f"{self.instance_name}: doStep refused: the instance failed or is not initialized "
                    f"(see the earlier error)")
        return False
    if not (h > 0.0 and isfinite(h)):
        self._error(f"{self.instance_name}: doStep with communicationStepSize = {h!r}: "
                    f"the step must be a finite number > 0")
        return False
    now = d["_time"]
    if abs(t - now) > 1e-6 * h + 1e-9 * abs(t):
        self._error(f"{self.instance_name}: doStep at currentCommunicationPoint = {t!r}, but the "
                    f"instance is at t = {self._time!r} (steps must follow each other; use "
                    f"setFMUstate to go back)")
        return False
    changes = self.outputs_change_on_step
    try:
        if not d["_dirty"]:
            pass
        elif changes:
            # the outputs are recomputed after the step anyway: validate the inputs, compute nothing
            # (_check_inputs's own fast path first, without the method call)
            if not _inputs_finite(d["_vals"], d["_inputs"]):
                self._check_inputs()
        else:
            self._refresh()
        fast = d["_fast"]
        fresh = self._advance(t, h) if fast is None else fast.advance(self, d["_vals"], t, h)
    except FmuInputError as exc:
        self._error(str(exc))
        return False
    except FmuDivergedError as exc:
        self._failed = True
        self._error(f"{self.instance_name}: the simulation diverged in the step from t = {t}: {exc}")
        return False
    except Exception as exc:  # noqa: BLE001 - any failure of the model must become an FMI status
        self._failed = True
        self._error(f"{self.instance_name}: doStep at t = {t} failed: {exc!r}\n"
                    f"{traceback.format_exc()}")
        return False
    d["_time"] = _grid_time(d["_start_time"], t, h)
    if changes:
        d["_dirty"] = not fresh
    return True


# -- the C interface of the FMI layer (subcontact/fmi2c/fmi2c_entry.c) ------------------------------
# Compiled, these are C functions (types in slave.pxd) that fmi2GetReal / fmi2SetReal / fmi2DoStep call
# with the host's arrays: no Python call and no list between the host and the value list. The C layer has
# checked that every value reference names a Real variable and that t and h are finite. Each returns an
# fmi2Status (0 OK, 2 Discard); messages go through the slave's log queue, whose worst status the C
# layer adds. They do what get_real / set_real / do_step do, number for number.

def fmi2c_get_real(slave, vr, nvr, value):
    d = slave.__dict__          # the instance attributes, as in _do_step
    if d["_dirty"]:
        try:
            # _refresh, without its and _check_inputs's method calls (the C layer uses this function only
            # where neither is overridden: _fmi2c_methods)
            if d["_configured"] and not d["_failed"]:
                if not _inputs_finite(d["_vals"], d["_inputs"]):
                    slave._check_inputs()
                fast = d["_fast"]
                if fast is None:
                    slave._compute()
                else:
                    fast.compute(slave, d["_vals"], d["_time"])
                d["_dirty"] = False
        except FmuInputError as exc:
            slave._error(f"{exc}; outputs keep their last valid values")
    vals = d["_vals"]
    for i in range(nvr):
        value[i] = vals[vr[i]]
    return 0


def fmi2c_set_real(slave, vr, nvr, value):
    d = slave.__dict__          # the instance attributes, as in _do_step
    vals = d["_vals"]
    if d["_configured"]:
        first = d["_first_param"]
        for i in range(nvr):
            if vr[i] >= first:   # a fixed parameter among them: the method reports it
                slave.set_real([vr[j] for j in range(nvr)], [value[j] for j in range(nvr)])
                return 0
    for i in range(nvr):
        vals[vr[i]] = value[i]
    d["_dirty"] = True
    return 0


def fmi2c_do_step(slave, t, h):
    return 0 if _do_step(slave, t, h) else 2


#: the C layer uses these functions when the slave's class exports them and does not override the
#: methods they stand for (compiled: Cython's capsules of the functions above; pure Python: none)
SubcontactSlave._fmi2c_capi = {k: v for k, v in (globals().get("__pyx_capi__") or {}).items()
                               if k.startswith("fmi2c_")}
SubcontactSlave._fmi2c_methods = ("get_real", "set_real", "do_step", "_refresh", "_check_inputs")
