"""The master's per-step work as a flat call plan (:class:`CallPlan`), and its lean form
(:func:`lean_phases`: the calls whose result nothing uses dropped, the same numbers)."""

from __future__ import annotations

import operator
from typing import NamedTuple

__all__ = ["CallPlan", "lean_phases", "split_deferred", "slice_getter", "ENTER", "UPDATE", "LEAVE", "call_name"]

#: the kinds of a plan's FMI 3.0 event-mode ops (beside True: a read, False: a write): fmi3EnterEventMode with
#: fmi3SetClock of the ticking clocks, the event iteration (fmi3UpdateDiscreteStates), fmi3EnterStepMode
ENTER, UPDATE, LEAVE = 2, 3, 4

#: the FMI 3.0 log categories the master asks for (where an FMU declares them): warnings and errors
_STATUS_CATEGORIES = ("logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal")

_CALLS: dict[int, dict] = {2: {"get": "fmi2GetReal", "set": "fmi2SetReal", "step": "fmi2DoStep"},
          3: {"get": "fmi3GetFloat64", "set": "fmi3SetFloat64", "step": "fmi3DoStep",
              ENTER: "fmi3EnterEventMode/fmi3SetClock", UPDATE: "fmi3UpdateDiscreteStates",
              LEAVE: "fmi3EnterStepMode"}}


def call_name(u, what) -> str:
    """The FMI function a plan's op of ``u`` calls ("get", "set", "step" or an event kind)."""
    return _CALLS[getattr(u, "fmi", 2)][what]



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
        return ((lean, steps),), (split_deferred(seq, lambda op: id(op[5]) not in keep, recorded_bufs),)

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
        deferred.append(split_deferred(seq, lambda op, k=k: k not in read_done[id(op[5])], recorded_bufs))
    return tuple(lean), tuple(deferred)


def split_deferred(seq, skipped, recorded_bufs):
    """(early, late): the skipped reads of ``seq`` whose buffer is recorded, split at the first write."""
    early, late = [], []
    wrote = False
    for is_read, op in seq:
        if not is_read:
            wrote = True
        elif skipped(op) and id(op[5]) in recorded_bufs:
            (late if wrote else early).append(op)
    return early, late



def slice_getter(indices):
    """buffer -> tuple of buffer[i] for i in indices (C-level; a tuple even for one index)."""
    if len(indices) == 1:
        i = indices[0]
        return lambda buf: (buf[i],)
    return operator.itemgetter(*indices)
