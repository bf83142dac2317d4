"""The FMUs of a run as the master holds them: an instantiated FMU with its call buffers (:class:`Unit`),
the process's cache of unzipped FMUs, the pool of instances a sweep worker reuses
(:class:`InstancePool`), and the messages that name an instance (:func:`who`, :func:`status_error`)."""

from __future__ import annotations

import math
from ctypes import c_double, c_uint
from typing import NamedTuple

import numpy as np

from . import fmpy_adapter
from .outcome import Status
from .system import ModelInfo
from .types import FMI_STATUS, Instance, MasterError

__all__ = ["ReadBuffer", "Fmi3Calls", "Unit", "InstRef", "InstancePool", "EXTRACTED", "extracted_dir", "extracted_dirs",
           "adopt_extracted", "who", "status_error", "log_tail", "upstream_causes", "reports_divergence"]


class ReadBuffer:
    """One fmi2GetReal (fmi3GetFloat64) call of a step: value references and the buffer the values land
    in. ``clock``: the FMI 3.0 input clock whose variables it reads (read at its ticks only), or None."""

    def __init__(self, unit: Unit, phase: str, clock: str | None = None):
        self.unit = unit
        self.phase = phase
        self.clock = clock
        self.names: list[str] = []
        self.vrs: list[int] = []
        self.offsets: list[int] = []
        self.nvalues = 0

    def want(self, name: str, vr: int, size: int = 1) -> int:
        """The offset in the buffer of variable ``name``'s first value (an array holds ``size``)."""
        if name in self.names:
            return self.offsets[self.names.index(name)]
        self.names.append(name)
        self.vrs.append(vr)
        self.offsets.append(self.nvalues)
        self.nvalues += size
        return self.offsets[-1]

    def finalize(self):
        n = len(self.vrs)
        self.n = n
        self.vr = (c_uint * max(n, 1))(*self.vrs)
        self.buf = (c_double * max(self.nvalues, 1))()
        self.view = np.frombuffer(self.buf, dtype=np.float64, count=max(self.nvalues, 1))


class _Values3:
    """fmi3GetFloat64 or fmi3SetFloat64 of a known number of values as a (component, vr, nvr, values) call,
    the signature of the FMI 2.0 calls (the compiled loop takes ``raw`` and ``nvalues``)."""

    __slots__ = ("raw", "nvalues")

    def __init__(self, raw, nvalues: int):
        self.raw, self.nvalues = raw, nvalues

    def __call__(self, comp, vr, n, buf):
        return self.raw(comp, vr, n, buf, self.nvalues)


class Fmi3Calls:
    """The FMI 3.0 calls of one unit's step loop on the ctypes functions of its binary, with the flags
    they return preallocated: fmi3GetFloat64/fmi3SetFloat64 as (component, vr, nvr, values) calls of a
    known number of values (:meth:`getter`, :meth:`setter`), fmi3DoStep with the event iteration it may
    ask for (:meth:`do_step`), and a tick's event mode (:meth:`enter`, :meth:`update`, :meth:`leave`).
    Each returns an FMI status; :data:`TERMINATED` when the FMU asks to end the simulation."""

    #: what a call returns when the FMU set terminateSimulation (above every FMI status: the loops stop on it)
    TERMINATED = 99
    #: fmi3UpdateDiscreteStates calls of one event iteration at most (discreteStatesNeedUpdate)
    MAX_ITERATIONS = 100

    def __init__(self, fns):
        from ctypes import byref, c_bool
        (self.get, self.set, self.step, self.enter_event, self.set_clock, self.update_fn,
         self.enter_step) = fns
        self.flag_values = [c_bool() for _ in range(5)]
        self.last = c_double()
        self.refs = [byref(f) for f in self.flag_values]
        self.last_ref = byref(self.last)

    def getter(self, nvalues: int) -> _Values3:
        return _Values3(self.get, nvalues)

    def setter(self, nvalues: int) -> _Values3:
        return _Values3(self.set, nvalues)

    def update(self, comp) -> int:
        r, f = self.refs, self.flag_values
        for _ in range(self.MAX_ITERATIONS):
            code = self.update_fn(comp, r[0], r[1], r[2], r[3], r[4], self.last_ref)
            if code > 1:
                return code
            if f[1].value:
                return self.TERMINATED
            if not f[0].value:
                return code
        return 3

    def enter(self, comp, vr, n, values) -> int:
        code = self.enter_event(comp)
        if code > 1:
            return code
        return self.set_clock(comp, vr, n, values)

    def leave(self, comp) -> int:
        return self.enter_step(comp)

    def do_step(self, comp, t, h, no_set_prior) -> int:
        r, f = self.refs, self.flag_values
        code = self.step(comp, t, h, no_set_prior, r[0], r[1], r[2], self.last_ref)
        if code > 1:
            return code
        if f[1].value:
            return self.TERMINATED
        if f[0].value:                 # eventHandlingNeeded: the event iteration at the end of the step
            code = self.enter_event(comp)
            if code > 1:
                return code
            code = self.update(comp)
            if code > 1:
                return code
            return self.enter_step(comp)
        return code


class Unit:
    """One instantiated FMU with its preallocated call buffers."""

    def __init__(self, inst: Instance, unzip_dir: str, info: ModelInfo, log_sink):
        md = info.md
        self.name = inst.name
        self.fmu = inst.fmu
        self.md = md
        self.info = info
        self.fmi = info.fmi
        self.vars = info.variables
        if self.fmi == 3:
            self.slave = fmpy_adapter.new_slave3(md, unzip_dir, inst.name)
        else:
            self.slave = fmpy_adapter.new_slave(md, unzip_dir, inst.name)
        self.unzip_dir = unzip_dir
        self.log_sink = log_sink
        self.fmu = inst.fmu
        self.where = ""                   # the run, for messages ("scenario.toml: run 'pd'")
        self.sources: list = []           # (set buffer, [(input, "source.output", source unit)]) per fmi2SetReal
        self.instantiated = False
        #: exitInitializationMode returned OK in this run: fmi2Terminate is allowed (FMI 2.0, 4.2.4)
        self.initialized = False
        self.pre = ReadBuffer(self, "pre")     # read before this unit's inputs are set at t_k
        self.post = ReadBuffer(self, "post")   # read after
        self.clocked_reads: dict = {}          # (phase, clock) -> ReadBuffer of an FMI 3.0 clock's outputs
        #: FMI 3.0: {input clock name: (ticks every m base steps, first tick at base step s)} of this run
        self.ticks: dict[str, tuple[int, int]] = {}
        self.calls3: Fmi3Calls | None = None
        self.log3: tuple | None = None    # FMI 3.0: (log callback, instance environment)

    def rebind(self, log_sink):
        """Ready a pooled unit for a new run: no outputs registered yet, the run's log sink."""
        self.log_sink = log_sink
        self.pre = ReadBuffer(self, "pre")
        self.post = ReadBuffer(self, "post")
        self.clocked_reads = {}

    def var(self, name: str):
        if name not in self.vars:
            raise MasterError(f"{who(self)} ({self.md.modelName}) has no variable '{name}'")
        return self.vars[name]

    def read_buffer(self, phase: str, clock: str | None) -> ReadBuffer:
        """The read of this unit's outputs before (``pre``) or after (``post``) its inputs are set, of the
        outputs of ``clock`` (FMI 3.0: read at its ticks) or of the unclocked ones (None)."""
        if clock is None:
            return self.pre if phase == "pre" else self.post
        key = (phase, clock)
        if key not in self.clocked_reads:
            self.clocked_reads[key] = ReadBuffer(self, phase, clock)
        return self.clocked_reads[key]

    def read_buffers(self) -> list[ReadBuffer]:
        return [self.pre, self.post, *self.clocked_reads.values()]

    def bind(self):
        """Take the FMU's C functions for the step loop and allocate the read buffers."""
        if self.fmi == 3:
            fns = fmpy_adapter.step_functions3(self.slave)
            self.calls3 = Fmi3Calls(fns) if fns else None
            self.get_real = self.set_real = self.do_step = None
            if self.calls3 is not None:
                self.do_step = self.calls3.do_step
        else:
            self.get_real, self.set_real, self.do_step = fmpy_adapter.step_functions(self.slave) or (None, None, None)
        for r in self.read_buffers():
            r.finalize()

    def reader(self, rd: ReadBuffer):
        """The read call of ``rd``: (component, vr, nvr, values) -> status."""
        if self.calls3 is not None:
            return self.calls3.getter(rd.nvalues)
        return self.get_real

    def writer(self, nvalues: int):
        """The write call of ``nvalues`` values: (component, vr, nvr, values) -> status."""
        if self.calls3 is not None:
            return self.calls3.setter(nvalues)
        return self.set_real


EXTRACTED: dict[str, str] = {}


def extracted_dir(info: ModelInfo) -> str:
    """Unzip an FMU once per process and keep it: a Python FMU's modules stay imported (and refer to
    their files) after the instance is freed, so the directory must outlive every run. The user's FMU
    file is only read."""
    if info.sha256 not in EXTRACTED:
        from .. import procs
        ud = procs.temp_dir("fmu")                   # removal registered before unzipping: a Ctrl-C during
        fmpy_adapter.extract(info.path, ud)             # the extraction leaves nothing in TMPDIR either
        EXTRACTED[info.sha256] = ud
    return EXTRACTED[info.sha256]


def extracted_dirs() -> dict[str, str]:
    """{FMU sha256: its unzipped directory} of this process (a copy), e.g. for worker processes to reuse."""
    return dict(EXTRACTED)


def adopt_extracted(dirs: dict[str, str]) -> None:
    """Reuse another process's unzipped FMUs (:func:`extracted_dirs`) where this one has none yet."""
    for k, v in dirs.items():
        EXTRACTED.setdefault(k, v)


def log_tail(log_sink, name) -> str:
    logs = log_sink.pop(name, [])
    return ("; FMU log: " + " | ".join(logs[-5:])) if logs else ""


def who(unit) -> str:
    """'<run>: instance 'name' (FMU file)': who a message is about (the run, when the master knows it)."""
    head = f"{unit.where}: " if getattr(unit, "where", "") else ""
    return f"{head}instance '{unit.name}' ({unit.fmu})"


def upstream_causes(unit: Unit) -> list:
    """[(source unit, ["controller.u.X = nan", ...])]: the components whose outputs put the non-finite
    values into the inputs that were just set on ``unit`` (the unit that refuses them is not the cause)."""
    by: dict = {}
    for buf, names in unit.sources:
        for j, entry in enumerate(names):
            if entry is None:
                continue
            _, src, src_unit = entry
            if not math.isfinite(buf[j]):
                by.setdefault(src_unit.name, (src_unit, []))[1].append(f"{src} = {buf[j]}")
    return list(by.values())


def status_error(unit: Unit, call: str, status: int, t: float | None = None) -> MasterError:
    when = f" at t = {t:.9g} s" if t is not None else ""
    logs = unit.log_sink.pop(unit.name, [])
    detail = ("; FMU log: " + " | ".join(logs[-5:])) if logs else ""
    causes = upstream_causes(unit) if call in ("fmi2SetReal", "fmi2DoStep", "fmi3SetFloat64", "fmi3DoStep") else []
    if causes:
        head = f"{unit.where}: " if unit.where else ""
        culprits = "; ".join(f"instance '{su.name}' ({su.fmu}) output non-finite values: {', '.join(v[:4])}"
                             f"{' ...' if len(v) > 4 else ''}" for su, v in causes)
        exc = MasterError(f"{head}{culprits}{when}; instance '{unit.name}' ({unit.fmu}) refused them as inputs: "
                          f"{call} returned {FMI_STATUS.get(status, status)}{detail}")
    else:
        exc = MasterError(f"{who(unit)}: {call}{when} returned {FMI_STATUS.get(status, status)}{detail}")
    if causes or any(reports_divergence(m) for m in logs[-5:]):
        exc.status = Status.DIVERGED
    return exc


def reports_divergence(message: str) -> bool:
    """True if an FMU's log message says its state left the finite numbers. FMI 2.0 has no status for
    a divergence (an FMU returns fmi2Error): its log line is the only place it can say so (our FMUs
    write "the simulation diverged ..." or "non-finite ...")."""
    return "diverg" in message or "non-finite" in message


class InstRef(NamedTuple):
    """An instance as messages name it (see who) before it is loaded."""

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

