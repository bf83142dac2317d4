"""The master's per-step call plan (:class:`.plan.CallPlan`) built from a system's instantiated units: reads,
writes and doSteps on preallocated buffers, per phase k mod P of the step multiples and the FMI 3.0 clocks'
ticks (docs/multirate.md). FMI 2.0 scalars take one value each; an FMI 3.0 array variable's values sit
contiguously in its read or set buffer (the order of fmi3GetFloat64/fmi3SetFloat64), a clock's variables get
read and set calls of their own, made at its ticks only, inside the unit's event mode."""

from __future__ import annotations

import math
from ctypes import c_bool, c_double, c_uint

import numpy as np

from .plan import ENTER, LEAVE, UPDATE, CallPlan, lean_phases, slice_getter
from .system import resolve
from .types import MasterError
from .units import ReadBuffer, Unit

__all__ = ["build_plan"]


def build_plan(units: dict[str, Unit], order_names: list[str], connections, record, mult: dict[str, int], *,
               jacobi: bool) -> CallPlan:
    """The plan of ``units`` in ``order_names`` (the step order); ``mult``: each unit's step multiple."""
    order = [units[n] for n in order_names]
    position = {u.name: j for j, u in enumerate(order)}
    # dst -> [(read, first source value, number of values, dst variable, dst element or None, names)]
    inputs: dict[str, list] = {u.name: [] for u in order}
    for c in connections:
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
    for _col, ref in record:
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

    if any(u.fmi == 3 and u.calls3 is None for u in order):
        raise MasterError("this fmpy exposes no FMI 3.0 function table (FMU3Slave._functions): the master "
                          "cannot step FMI 3.0 FMUs with it")
    # each unit's write ops, one per clock of its inputs (None: the unclocked ones), and its reads
    writes: dict[str, list] = {}
    for u in order:
        by_clock: dict = {}
        for e in inputs[u.name]:
            by_clock.setdefault(u.info.clock_of(e[3]) if u.fmi == 3 else None, []).append(e)
        writes[u.name] = [(clk, _write_op(u, es, position)) for clk, es in by_clock.items()]
    reads = {(u.name, ph): [(rd.clock, _read_op(rd)) for rd in u.read_buffers() if rd.phase == ph and rd.n]
             for u in order for ph in ("pre", "post")}
    phases, ticked = _phases(order, writes, reads, mult, jacobi)
    by_read: dict[int, tuple[ReadBuffer, list, list]] = {}
    for j, (rd, i) in enumerate(rec):
        by_read.setdefault(id(rd), (rd, [], []))
        by_read[id(rd)][1].append(1 + j)
        by_read[id(rd)][2].append(i)
    rec_plan = [(rd, np.array(dst), np.array(src)) for rd, dst, src in by_read.values()]
    step_ops = [(u, u.do_step, u.slave.component) for u in order]
    if ticked:           # the lean schedule is for plans of reads, writes and steps only
        lean, deferred = (), ()
    else:
        lean, deferred = lean_phases(phases, {id(rd.buf) for rd, _, _ in rec_plan})
    return CallPlan(phases[0][0], step_ops, rec_plan, order, phases, lean, deferred)



def _read_op(rd: ReadBuffer):
    u = rd.unit
    return (u, u.reader(rd), u.slave.component, rd.vr, rd.n, rd.buf)


def _write_op(u: Unit, entries, position: dict):
    """The set call of ``entries`` (inputs of ``u``): (unit, set, component, vr, nvr, buffer, copy groups)."""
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


def _phases(order: list, writes: dict, reads: dict, mult: dict, jacobi: bool) -> tuple[tuple, bool]:
    """Per phase k mod P, (ops, steps) of the due components, a ticking FMI 3.0 unit's writes and post reads
    inside its event mode (enter + setClock, update, step mode); True if any unit ticks."""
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
            c3 = u.calls3
            if c3 is None:
                raise MasterError(f"instance '{u.name}': no FMI 3.0 function table for its clock ticks")
            event_ops[u.name][tick] = (
                (ENTER, (u, c3.enter, u.slave.component, (c_uint * len(vrs))(*vrs), len(vrs),
                         (c_bool * len(vrs))(*([True] * len(vrs))))),
                (UPDATE, (u, c3.update, u.slave.component)),
                (LEAVE, (u, c3.leave, u.slave.component)))
        return event_ops[u.name][tick]

    phases: list = []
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
    return tuple(phases), bool(event_ops)
