"""FMI glue of the Thrusters FMU: parameters -> core ThrusterSet and Allocator, inputs -> allocation and lag.

Adds no algorithm (allocation and the lag's exact discretisation are ``subcontact.core.thrusters``).
Timing: the output at t_k is the thrusters' state f(t_k): tau = B f. doStep(t_k, h) holds the allocated
command f_cmd(u_k) over [t_k, t_k + h] and advances f exactly; so tau has no direct feedthrough from u
(with T = 0 a thruster's f(t_k + h) = f_cmd(u_k): one communication step of delay). The diagnostics
f_cmd, residual and saturated_fraction are functions of the current u (direct feedthrough).
"""

from __future__ import annotations

import operator

from ..core.thrusters import Allocator, ThrusterError, lag_factor, lag_step, thrusters_from_flat, wrench
from .slave import FmuParameterError, SubcontactSlave
from .specs import ALLOCATION_CODES, U_NAMES

__all__ = ["ThrustersSlave"]

_METHODS = {code: name for name, code in ALLOCATION_CODES.items()}


class ThrustersSlave(SubcontactSlave):

    def _configure(self):
        idx = self._index
        n = sum(1 for s in self._specs if s.name.endswith(".f_max") and s.name.startswith("thruster"))
        flat = {s.name: self._vals[i] for i, s in enumerate(self._specs) if s.name.startswith("thruster")}
        try:
            ts = thrusters_from_flat(flat, n, name="FMU parameters", source="thruster* parameters")
        except ThrusterError as exc:
            raise FmuParameterError(str(exc)) from None
        code = self.value("allocation")
        if code not in _METHODS:
            raise FmuParameterError(f"'allocation' must be 0 (pinv-clip), 1 (pinv-scale) or 2 (lsq), got {code!r}")
        weights = self.values([f"thruster{i}.weight" for i in range(n)])
        dof_w = self.values([f"dof_weight.{c}" for c in U_NAMES])
        for name, w in [(f"thruster{i}.weight", w) for i, w in enumerate(weights)] + \
                [(f"dof_weight.{c}", w) for c, w in zip(U_NAMES, dof_w)]:
            if not w > 0.0:
                raise FmuParameterError(f"'{name}' must be > 0, got {w!r}")
        try:
            self.alloc = Allocator(ts, _METHODS[code], thruster_weights=weights, dof_weights=dof_w)
        except ThrusterError as exc:
            raise FmuParameterError(str(exc)) from None
        self.thrusters = ts
        self._n = n
        self._B = tuple(tuple(r) for r in ts.matrix().tolist())
        self._T = ts.time_constant
        self._factors_h = None
        self._factors = None
        self._get_u = operator.itemgetter(*[idx[f"u.{c}"] for c in U_NAMES])
        self._i_state = self.slots([idx[f"tau.{c}"] for c in U_NAMES] + [idx[f"f.{i}"] for i in range(n)])
        self._i_diag = self.slots([idx[f"f_cmd.{i}"] for i in range(n)] + [idx[f"residual.{c}"] for c in U_NAMES]
                                  + [idx["saturated_fraction"]])
        self._steady = self.value("steady_start") == 1
        self._cache = None
        self._diag_of = None    # the allocation whose diagnostics the value list holds
        if not hasattr(self, "f"):
            self.f = (0.0,) * n
            self._stepped = False

    def exit_initialization_mode(self):
        for a in ("f", "_stepped"):
            if hasattr(self, a):
                delattr(self, a)
        return super().exit_initialization_mode()

    def _allocation(self, u):
        if self._cache is None or self._cache[0] != u:
            self._cache = (u, self.alloc.allocate(u))
        return self._cache[1]

    def _write(self, a):
        f = self.f
        self.write(self._i_state, wrench(self._B, f) + f)
        if a is not self._diag_of:      # the diagnostics change only with the allocation (u)
            self.write(self._i_diag, a.f + a.residual + (a.saturated_fraction,))
            self._diag_of = a

    def _compute(self):
        a = self._allocation(self._get_u(self._vals))
        if self._steady and not self._stepped:
            self.f = a.f
        self._write(a)

    def _advance(self, t, h):
        a = self._allocation(self._get_u(self._vals))
        if self._steady and not self._stepped:
            self.f = a.f
        if self._factors_h != h:
            self._factors = tuple(lag_factor(h, T) for T in self._T)
            self._factors_h = h
        self.f = lag_step(self.f, a.f, self._factors)
        self._stepped = True
        self._write(a)
        return True

    def _hidden_state(self):
        if not hasattr(self, "f"):
            return {}
        last = self.alloc._last
        return {"f": list(self.f), "stepped": self._stepped,
                "lsq_last": None if last is None else [float(x) for x in last]}

    def _restore_hidden_state(self, state):
        if "f" in state:
            import numpy as np
            self.f = tuple(state["f"])
            self._stepped = state["stepped"]
            self.alloc._last = None if state["lsq_last"] is None else np.array(state["lsq_last"])
            self._cache = None
            self._diag_of = None
