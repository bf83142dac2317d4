"""The master's step loop, compiled (``_executor.c``): runs the master's precomputed call plan in C.

The master builds its per-step work as flat lists of calls on preallocated ctypes arrays (reads: one
fmi2GetReal per component; writes: the set buffer filled from source buffers, then fmi2SetReal; then one
fmi2DoStep per component; then the recorded values). :class:`CompiledLoop` hands exactly that plan to
``subcontact_run_plan``, which makes the same calls in the same order through the FMI function pointers
fmpy loaded: the results are bit-identical (tests/test_executor.py), and no Python runs between the FMUs'
own calls. It is the default; the master runs it 1000 communication points at a time (Ctrl-C, SIGTERM and
the progress bar are handled between chunks exactly where the Python loop handles them) and falls back to
its Python loop, saying why (``Master.executor_reason``), when the C compiler is missing or the plan cannot
be handed over. ``SUBCONTACT_COMPILED_LOOP=0`` (or ``SUBCONTACT_PYTHON_LOOP=1``) forces the Python loop.
"""

from __future__ import annotations

import ctypes
import os
from ctypes import POINTER, Structure, c_double, c_int, c_long, c_size_t, c_uint, c_void_p
from pathlib import Path

__all__ = ["CompiledLoop", "executor_library", "executor_unavailable", "NON_FINITE"]

SOURCE = Path(__file__).resolve().parent / "_executor.c"


class _Op(Structure):
    _fields_ = [("kind", c_int), ("fn", c_void_p), ("comp", c_void_p), ("vr", POINTER(c_uint)),
                ("n", c_size_t), ("buf", POINTER(c_double)), ("ncopy", c_int), ("copy_dst", POINTER(c_int)),
                ("copy_src", POINTER(c_void_p)), ("nvalues", c_size_t), ("fn2", c_void_p), ("clocks", c_void_p)]


#: the C loop's op kinds (K_SET2 ... K_LEAVE3); the master's event kinds ENTER, UPDATE, LEAVE map on the last three
K_SET2, K_GET2, K_SET3, K_GET3, K_ENTER3, K_UPDATE3, K_LEAVE3 = range(7)


class _StepOp(Structure):
    _fields_ = [("fn", c_void_p), ("comp", c_void_p), ("h", c_double), ("fmi3", c_int),
                ("enter_event", c_void_p), ("update", c_void_p), ("enter_step", c_void_p)]


class _Phase(Structure):
    _fields_ = [("op0", c_int), ("nops", c_int), ("step0", c_int), ("nsteps", c_int)]


class _Plan(Structure):
    _fields_ = [("ops", POINTER(_Op)), ("nops", c_int), ("steps", POINTER(_StepOp)), ("nsteps", c_int),
                ("phases", POINTER(_Phase)), ("nphases", c_int),
                ("t0", c_double), ("h", c_double), ("n_steps", c_long), ("decimation", c_long),
                ("data", POINTER(c_double)), ("nrec", c_int), ("rec_dst", POINTER(c_int)),
                ("rec_src", POINTER(c_void_p))]


class _Progress(Structure):
    _fields_ = [("k", c_long), ("row", c_long), ("where", c_int), ("status", c_int), ("pending", c_int),
                ("cur", c_int), ("cur_k", c_long)]


#: what ``run`` returns when a recorded value is NaN or infinite (the C loop's NON_FINITE)
NON_FINITE = -1

_LIB: list = []          # [CDLL] once loaded, [None] if it cannot be
_WHY: list = []          # why it cannot be loaded (the compiler's message)

_OFF = ("0", "false", "no", "off")


def _switched_off() -> str | None:
    """Why the environment switches the compiled loop off (None: it does not)."""
    v = os.environ.get("SUBCONTACT_COMPILED_LOOP", "").strip().lower()
    if v in _OFF:
        return f"SUBCONTACT_COMPILED_LOOP={v}"
    if os.environ.get("SUBCONTACT_PYTHON_LOOP", "").strip().lower() not in ("", *_OFF):
        return "SUBCONTACT_PYTHON_LOOP is set"
    return None


def executor_unavailable() -> str | None:
    """Why the compiled loop is not used (None: it is)."""
    off = _switched_off()
    if off:
        return off
    executor_library()
    return _WHY[0] if _WHY else None


def executor_library():
    """The compiled executor (ctypes CDLL), or None when it is switched off (SUBCONTACT_COMPILED_LOOP=0 or
    SUBCONTACT_PYTHON_LOOP=1) or cannot be compiled here (no C compiler: ``executor_unavailable()`` says
    why)."""
    if _switched_off():
        return None
    if not _LIB:
        from ..fmi2c import LayerError, compile_shared
        try:
            path = str(compile_shared(SOURCE, "executor"))
            lib = ctypes.CDLL(path)
            # the same library through PyDLL: its calls keep the GIL (see CompiledLoop, hold_gil)
            lib.with_gil = ctypes.PyDLL(path)
            for fn in (lib.subcontact_run_plan, lib.with_gil.subcontact_run_plan):
                fn.argtypes = [POINTER(_Plan), c_long, POINTER(_Progress)]
                fn.restype = c_int
            _LIB.append(lib)
        except (LayerError, OSError, AttributeError) as exc:
            _LIB.append(None)
            _WHY.append(f"the compiled step loop is not available ({exc})")
    return _LIB[0]


def _address(obj) -> int:
    """The address of a ctypes array / function pointer / FMI component (int or c_void_p)."""
    if obj is None:
        return 0
    if isinstance(obj, int):
        return obj
    if isinstance(obj, c_void_p):
        return obj.value or 0
    # the base class of every ctypes function type (typeshed does not export it)
    if isinstance(obj, ctypes._CFuncPtr):  # type: ignore[attr-defined]  # noqa: SLF001 - the function's address
        return ctypes.cast(obj, c_void_p).value or 0
    if hasattr(obj, "__array_interface__"):        # a numpy view of a buffer: where its first element is
        if obj.dtype.itemsize != 8 or not obj.flags["C_CONTIGUOUS"]:
            raise ValueError("recorded views must be contiguous float64")
        return obj.__array_interface__["data"][0]
    return ctypes.addressof(obj)


class CompiledLoop:
    """One run's plan for the compiled loop.

    ``phases``: per phase k mod P, (seq, step_ops) as the master builds them. ``seq``: (is_read, op): a
    read op (unit, fmi2GetReal, component, vr array, n, buffer), a write op (unit, fmi2SetReal, component,
    vr array, n, buffer, [(lo, hi, getter, source buffer)]) where ``buffer[lo:hi] = getter(source
    buffer)``; ``step_ops``: (unit, fmi2DoStep, component, step multiple m), called with the step
    ``h if m == 1 else m * h`` as the Python loop does; ``rec``: (source buffer, destination columns, source
    indices); ``data``: the result array (C-contiguous float64, rows of 1 + recorded columns).

    ``hold_gil``: call the loop without releasing the GIL (ctypes.PyDLL). For FMUs whose FMI layer takes
    the GIL itself on every call (ours, and pythonfmu's), this saves a release and a take of the GIL per
    FMI call; for other FMUs the GIL is released for the whole chunk (ctypes.CDLL), as fmpy's calls do.
    """

    def __init__(self, lib, phases, rec, t0: float, h: float, n_steps: int, decimation: int, data,
                 hold_gil: bool = False):
        self._fn = (lib.with_gil if hold_gil else lib).subcontact_run_plan
        self.hold_gil = hold_gil
        self._keep = [data]
        all_seq = [op for seq, _ in phases for op in seq]
        all_steps = [op for _, steps in phases for op in steps]
        self.units = []                        # (unit, call name) per op, then per doStep
        ops = (_Op * max(len(all_seq), 1))()
        from .plan import ENTER, LEAVE, UPDATE, call_name
        for j, (is_read, op) in enumerate(all_seq):
            o = ops[j]
            u, fn, comp = op[:3]
            o.comp = _address(comp)
            if is_read not in (True, False):         # an FMI 3.0 event-mode op of a tick
                c3 = u.calls3
                if is_read == ENTER:
                    _, _, _, vr, n, clocks = op
                    o.kind, o.fn, o.fn2 = K_ENTER3, _address(c3.enter_event), _address(c3.set_clock)
                    o.vr, o.n, o.clocks = ctypes.cast(vr, POINTER(c_uint)), n, ctypes.addressof(clocks)
                    self._keep += [vr, clocks]
                elif is_read == UPDATE:
                    o.kind, o.fn = K_UPDATE3, _address(c3.update_fn)
                elif is_read == LEAVE:
                    o.kind, o.fn = K_LEAVE3, _address(c3.enter_step)
                else:
                    raise ValueError(f"unknown op kind {is_read!r}")
                self._keep.append(c3)
                self.units.append((u, call_name(u, is_read)))
                continue
            vr, n, buf = op[3:6]
            fmi3 = getattr(fn, "raw", None) is not None
            if fmi3:
                o.kind = K_GET3 if is_read else K_SET3
                o.fn, o.nvalues = _address(fn.raw), fn.nvalues
            else:
                o.kind = K_GET2 if is_read else K_SET2
                o.fn = _address(fn)
            o.vr = ctypes.cast(vr, POINTER(c_uint))
            o.n = n
            o.buf = ctypes.cast(buf, POINTER(c_double))
            if not is_read:
                dst, src = [], []
                for lo, hi, get, source in op[6]:
                    indices = get(range(len(source)))     # the getter applied to 0..n-1: its indices
                    if len(indices) != hi - lo:
                        raise ValueError(f"write group {lo}:{hi} has {len(indices)} source values")
                    base = _address(source)
                    for d, i in enumerate(indices):
                        dst.append(lo + d)
                        src.append(base + 8 * int(i))
                cd, cs = (c_int * max(len(dst), 1))(*dst), (c_void_p * max(len(src), 1))(*src)
                self._keep += [cd, cs]
                o.ncopy, o.copy_dst, o.copy_src = len(dst), cd, cs
            self._keep += [vr, buf, fn]
            self.units.append((u, call_name(u, "get" if is_read else "set")))
        steps = (_StepOp * max(len(all_steps), 1))()
        for j, (u, fn, comp, m) in enumerate(all_steps):
            c3 = getattr(u, "calls3", None) if getattr(u, "fmi", 2) == 3 else None
            if c3 is not None:
                steps[j].fn, steps[j].fmi3 = _address(c3.step), 1
                steps[j].enter_event, steps[j].update = _address(c3.enter_event), _address(c3.update_fn)
                steps[j].enter_step = _address(c3.enter_step)
                self._keep.append(c3)
            else:
                steps[j].fn = _address(fn)
            steps[j].comp = _address(comp)
            steps[j].h = h if m == 1 else m * h           # exactly the Python loop's step argument
            self._keep.append(fn)
            self.units.append((u, call_name(u, "step")))
        table = (_Phase * max(len(phases), 1))()
        o0 = s0 = 0
        for j, (seq, st) in enumerate(phases):
            table[j].op0, table[j].nops, table[j].step0, table[j].nsteps = o0, len(seq), s0, len(st)
            o0, s0 = o0 + len(seq), s0 + len(st)
        rd, rs = [], []
        for source, dst, src in rec:
            base = _address(source)
            for d, i in zip(dst, src):
                rd.append(int(d))
                rs.append(base + 8 * int(i))
        rec_dst, rec_src = (c_int * max(len(rd), 1))(*rd), (c_void_p * max(len(rs), 1))(*rs)
        if not (data.flags["C_CONTIGUOUS"] and data.dtype.itemsize == 8 and data.shape[1] == 1 + len(rd)
                or len(rd) == 0):
            raise ValueError("the result array must be C-contiguous float64 with 1 + recorded columns")
        self._keep += [ops, steps, table, rec_dst, rec_src]
        self.plan = _Plan(ops, len(all_seq), steps, len(all_steps), table, len(phases), float(t0), float(h),
                          int(n_steps), int(decimation), data.ctypes.data_as(POINTER(c_double)), len(rd),
                          rec_dst, rec_src)
        self.progress = _Progress(0, 0, -1, 0, 0, -1, 0)

    @property
    def k(self) -> int:
        """The next communication point to run (the failing one after a failure)."""
        return self.progress.k

    @property
    def row(self) -> int:
        return self.progress.row

    @property
    def pending(self) -> bool:
        """True when the row after the last kept one holds the last finite sample of a step that the
        decimation does not record (kept when the run fails)."""
        return bool(self.progress.pending)

    def run(self, k_end: int) -> int:
        """Run communication points up to k_end - 1; 0, or the status of the call that failed
        (``failed()`` says which), or NON_FINITE when a recorded value at point ``k`` is not finite."""
        return self._fn(ctypes.byref(self.plan), int(k_end), ctypes.byref(self.progress))

    def failed(self):
        """(unit, FMI call name) of the call that failed."""
        return self.units[self.progress.where]
