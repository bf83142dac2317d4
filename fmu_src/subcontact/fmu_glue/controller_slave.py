"""Shared FMI glue of the two controller FMUs (identical interface; only the law differs)."""

from __future__ import annotations

from abc import abstractmethod

import operator

import numpy as np
from pythonfmu.enums import Fmi2Status

from ..core.contact import Wall, WallError
from ..core.control import ControllerState, GainError, Measurement, SlidingPD, _next_state, _sliding_pd_flat, \
    new_record
from ..core.stability import force_loop_bound
from .slave import FastPath, FmuParameterError, SubcontactSlave

try:
    import cython
except ImportError:  # pure Python without Cython installed
    from ..core import _cython_pure as cython
from .specs import ALGORITHM_CODES, Q_NAMES, U_NAMES, V_NAMES, fmu_wall_message

__all__ = ["ControllerSlave", "SupervisorSlave"]


class ControllerSlave(SubcontactSlave):
    """Sampled controller: at each communication point t_k it reads its inputs and outputs u_k,
    which it holds until its inputs change; doStep(t_k, h) commits the sample's integrals.

    Subclasses provide ``_make_law(wall, M_hat)`` returning a core control law, and set
    ``checks_force_bound``.
    """

    outputs_change_on_step = False
    checks_force_bound = False

    @abstractmethod
    def _make_law(self, wall, M_hat):
        """The core control law (SlidingPD or PD) from this FMU's gain parameters."""

    def _configure(self):
        M_hat = self.values([s.name for s in self._specs if s.name.startswith("M_hat.")])
        try:
            wall = Wall(n=self.values(("wall.n.x", "wall.n.y", "wall.n.z")), d=self.value("wall.d"),
                        r_c=self.values(("wall.r_c.x", "wall.r_c.y", "wall.r_c.z")))
        except WallError as exc:
            raise FmuParameterError(fmu_wall_message(exc)) from None
        try:
            self.law = self._make_law(wall, M_hat)
        except GainError as exc:
            raise FmuParameterError(str(exc)) from None
        self.wall = wall
        idx = self._index
        self._iq = [idx[f"q.{n}"] for n in Q_NAMES]
        self._iv = [idx[f"v.{n}"] for n in V_NAMES]
        self._ilam = idx["lambda"]
        self._iqd = [idx[f"q_d.{n}"] for n in Q_NAMES]
        self._iqdd = [idx[f"q_dot_d.{n}"] for n in Q_NAMES]
        self._ilamd = idx["lambda_d"]
        # vals -> the input tuples (itemgetter: one C call each)
        self._get_q, self._get_v, self._get_qd, self._get_qdd = (
            operator.itemgetter(*ix) for ix in (self._iq, self._iv, self._iqd, self._iqdd))
        self._iout = self.slots([idx[f"u.{n}"] for n in U_NAMES] + [idx[f"S_qp.{n}"] for n in Q_NAMES]
                                + [idx["S_qF"]])
        self.state = self.law.initial_state()
        #: the law is the sliding PD itself, the outputs one slice (u, S_qp, S_qF) and the methods ours: the
        #: sample on plain numbers (SlidingPDSample: the function SlidingPD.output calls, no records)
        self._fast = None
        if (type(self.law) is SlidingPD and type(self._iout) is slice and self._iout.stop - self._iout.start == 13
                and type(self)._compute is ControllerSlave._compute and type(self)._advance is ControllerSlave._advance):
            self._fast = SlidingPDSample(self.law, self._iq, self._iv, self._ilam, self._iqd, self._iqdd,
                                         self._ilamd, self._iout.start)
        self._pending = None
        self._step_checked = False
        self._bound = None
        self._loop_params = None
        if self.checks_force_bound:
            q = [self._vals[i] for i in self._iq]
            if not all(np.isfinite(q)):
                q = [0.0] * 6
            code = self.value("expected_algorithm")
            algorithms = {c: a for a, c in ALGORITHM_CODES.items()}
            if code not in algorithms:
                raise FmuParameterError(f"'expected_algorithm' must be 0 (Gauss-Seidel) or 1 (Jacobi), got {code!r}")
            self._bound = force_loop_bound(self.law.gains, np.diag(M_hat), wall, q, algorithms[code])
            self._loop_params = self._generalised_loop()
            self._check_step(self.value("expected_step"), "expected_step")

    def _generalised_loop(self):
        """(base step, lag, sensor period, sensor delay) from the expected_* parameters when the loop has
        more than this controller at the base step (docs/force_loop_bound.md, "Generalised"); else None."""
        h0, lag, T_s = self.values(("expected_plant_step", "expected_thruster_lag", "expected_sensor_period"))
        d = self.value("expected_sensor_delay")
        for name, x in (("expected_plant_step", h0), ("expected_thruster_lag", lag),
                        ("expected_sensor_period", T_s)):
            if not (x >= 0.0 and np.isfinite(x)):
                raise FmuParameterError(f"'{name}' must be a finite number >= 0 s, got {x!r}")
        if isinstance(d, bool) or not isinstance(d, int) or d < 0:
            raise FmuParameterError(f"'expected_sensor_delay' must be an integer >= 0 (samples), got {d!r}")
        if h0 == 0.0 and lag == 0.0 and T_s == 0.0 and d == 0:
            return None
        return h0, lag, T_s, d

    @staticmethod
    def _multiple(T, h0):
        n = round(T / h0)
        return n if n >= 1 and abs(n * h0 - T) <= 1e-9 * T else None

    def _check_generalised(self, h, what):
        from ..core.stability import sampled_force_loop
        h0, lag, T_s, d = self._loop_params
        h0 = h0 or h
        n_c = self._multiple(h, h0)
        n_s = self._multiple(T_s, h0) if T_s > 0.0 else 1
        if n_c is None or n_s is None:
            bad, val = ("expected_sensor_period", T_s) if n_c is not None else (what, h)
            self.log(f"{self.instance_name}: {bad} = {val:.6g} s is not an integer multiple of "
                     f"expected_plant_step = {h0:.6g} s: the force-loop stability bound was not checked",
                     Fmi2Status.warning)
            return
        loop = sampled_force_loop(self._bound.G, h0, n_c=n_c, lag=lag, n_s=n_s, sensor_delay=d,
                                  extra_delay=1 if self._bound.algorithm == "jacobi" else 0)
        if not loop.stable:
            self.log(f"{self.instance_name}: with {what} = {h:.6g} s and the expected_* parameters, "
                     f"{loop.describe()}; see docs/force_loop_bound.md", Fmi2Status.warning)

    def _check_step(self, h, what):
        b = self._bound
        if b is None or not h > 0.0:
            return
        if self._loop_params is not None:
            self._check_generalised(h, what)
            return
        if h >= b.h_max:
            G = b.G
            self.log(f"{self.instance_name}: {what} = {h:.6g} s breaks the sampled force-loop stability "
                     f"bound h < {b.h_max:.6g} s for a {b.algorithm} master (Jacobi, e.g. libcosim and ecos: "
                     f"h < 1/G = {1.0 / G:.6g} s; Gauss-Seidel: h < 2/G = {2.0 / G:.6g} s; G = {G:.6g} 1/s); "
                     f"see docs/force_loop_bound.md", Fmi2Status.warning)

    def _compute(self):
        if self._fast is not None:
            self._fast.compute(self, self._vals, self._time)
            return
        v = self._vals
        meas = new_record(Measurement, (self._get_q(v), self._get_v(v), v[self._ilam]))
        out, nxt = self.law.output(self.state, self._time, meas, self._get_qd(v), self._get_qdd(v),
                                   v[self._ilamd])
        self.write(self._iout, out.u + out.S_qp + (out.S_qF,))
        self._pending = (self._time, nxt)

    def _advance(self, t, h):
        if self._fast is not None:
            return self._fast.advance(self, self._vals, t, h)
        if not self._step_checked:
            self._first_step(h)
        if self._pending is None or self._pending[0] != self._time:
            self._check_inputs()
            self._compute()
        self.state = self._pending[1]
        self._pending = None

    def _first_step(self, h):
        """At the first doStep: warn if its step breaks the force-loop bound (when it is not expected_step,
        which _configure checked)."""
        self._step_checked = True
        if abs(h - self.value("expected_step")) > 1e-12 * h:
            self._check_step(h, "the communication step")

    def _hidden_state(self):
        if not hasattr(self, "state"):
            return {}
        return {"state": self.state.to_dict(), "step_checked": self._step_checked}

    def _restore_hidden_state(self, state):
        if "state" in state:
            self.state = ControllerState.from_dict(state["state"])
            self._step_checked = state["step_checked"]
            self._pending = None
            if self._fast is not None:
                self._fast.reset()


@cython.cclass
class SlidingPDSample(FastPath):
    """ControllerSlave._compute and _advance of the sliding PD on plain numbers: the inputs read from the value
    list, SlidingPD.output_flat's function (_sliding_pd_flat) on them and the slave's state, u, S_qp, S_qF
    written; at doStep the sample committed (_next_state, as SlidingPD.next_state) as the slave's state."""

    def __init__(self, law, iq, iv, ilam: int, iqd, iqdd, ilamd: int, i0: int):
        self.K = law._K
        self.alpha = law.gains.alpha
        self.iq, self.iv, self.iqd, self.iqdd = tuple(iq), tuple(iv), tuple(iqd), tuple(iqdd)
        self.ilam, self.ilamd, self.i0 = ilam, ilamd, i0
        self.pending = False
        self.t_pending = 0.0
        self.r = (0.0,) * 33
        self.st = None

    def reset(self):
        """Forget the computed sample (the state was restored)."""
        self.pending = False

    def _load(self, st):
        """The fields of the slave's ControllerState st, kept until the slave holds another state object."""
        fields = cython.cast(tuple, st)     # a named tuple: its items as a tuple's, without the iterator
        self.k, self.t0, self.t_prev, self.S_p0, self.S_F, self.I_p, self.I_F = fields
        self.st = st

    def compute(self, slave, vals, t: float):
        i0: cython.Py_ssize_t = self.i0
        st = slave.state
        if st is not self.st:
            self._load(st)
        iq, iv, iqd, iqdd = self.iq, self.iv, self.iqd, self.iqdd
        r = _sliding_pd_flat(self.K, self.alpha, self.k, self.t0, self.t_prev, self.S_p0, self.S_F, self.I_p,
                             self.I_F, t,
                             (vals[iq[0]], vals[iq[1]], vals[iq[2]], vals[iq[3]], vals[iq[4]], vals[iq[5]]),
                             (vals[iv[0]], vals[iv[1]], vals[iv[2]], vals[iv[3]], vals[iv[4]], vals[iv[5]]),
                             vals[self.ilam],
                             (vals[iqd[0]], vals[iqd[1]], vals[iqd[2]], vals[iqd[3]], vals[iqd[4]], vals[iqd[5]]),
                             (vals[iqdd[0]], vals[iqdd[1]], vals[iqdd[2]], vals[iqdd[3]], vals[iqdd[4]],
                              vals[iqdd[5]]),
                             vals[self.ilamd])
        # u, S_qp, S_qF: r[0:13]
        vals[i0], vals[i0 + 1], vals[i0 + 2], vals[i0 + 3], vals[i0 + 4], vals[i0 + 5] = \
            r[0], r[1], r[2], r[3], r[4], r[5]
        vals[i0 + 6], vals[i0 + 7], vals[i0 + 8], vals[i0 + 9], vals[i0 + 10], vals[i0 + 11] = \
            r[6], r[7], r[8], r[9], r[10], r[11]
        vals[i0 + 12] = r[12]
        self.r = r
        self.t_pending = t
        self.pending = True

    def advance(self, slave, vals, t: float, h: float):
        if not slave._step_checked:
            slave._first_step(h)
        if not self.pending or self.t_pending != slave._time:
            slave._check_inputs()
            self.compute(slave, vals, slave._time)
        st = _next_state(slave.state, self.t_pending, self.r)
        slave.state = st
        self._load(st)
        self.pending = False
        return None


class SupervisorSlave(ControllerSlave):
    """A controller whose law is the approach-and-push supervisor (core/supervisor.py): the same inputs
    and outputs, plus the output ``mode``, and the supervisor's state as hidden state."""

    def _configure(self):
        super()._configure()
        self._imode = self._index["mode"]

    def _compute(self):
        super()._compute()
        self._vals[self._imode] = float(self._pending[1].mode)

    def _restore_hidden_state(self, state):
        if "state" in state:
            from ..core.supervisor import SupervisorState
            self.state = SupervisorState.from_dict(state["state"])
            self._step_checked = state["step_checked"]
            self._pending = None
