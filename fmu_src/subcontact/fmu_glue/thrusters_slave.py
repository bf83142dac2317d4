"""FMI glue of the Thrusters FMU: parameters -> core ThrusterSet and Allocator, inputs -> allocation and lag.

Adds no algorithm (allocation and the lag's exact discretisation are ``subcontact.core.thrusters``).
Timing: the output at t_k is the thrusters' state f(t_k): tau = B f. doStep(t_k, h) holds the allocated
command f_cmd(u_k) over [t_k, t_k + h] and advances f exactly; so tau has no direct feedthrough from u
(with T = 0 a thruster's f(t_k + h) = f_cmd(u_k): one communication step of delay). The diagnostics
f_cmd, residual and saturated_fraction are functions of the current u (direct feedthrough).
"""

from __future__ import annotations

import operator

from ..core.thrusters import Allocator, ThrusterError, thrusters_from_flat
from .slave import FmuInputError, FmuParameterError, SubcontactSlave
from .specs import U_NAMES

__all__ = ["ThrustersSlave"]


class ThrustersSlave(SubcontactSlave):

    def _configure(self):
        idx = self._index
        n = sum(1 for s in self._specs if s.name.endswith(".f_max") and s.name.startswith("thruster"))
        flat = {s.name: self._vals[i] for i, s in enumerate(self._specs) if s.name.startswith("thruster")}
        # every value check is the C kernel's (sc_thr_init, through ThrusterSet and Allocator): the message the
        # standalone Thrusters FMU logs for the same parameter
        weights = self.values([f"thruster{i}.weight" for i in range(n)])
        dof_w = self.values([f"dof_weight.{c}" for c in U_NAMES])
        try:
            ts = thrusters_from_flat(flat, n, name="FMU parameters", source="")
            self.alloc = Allocator(ts, int(self.value("allocation")), thruster_weights=weights, dof_weights=dof_w)
        except ThrusterError as exc:
            raise FmuParameterError(str(exc)) from None
        self.thrusters = ts
        self._n = n
        self._get_u = operator.itemgetter(*[idx[f"u.{c}"] for c in U_NAMES])
        self._i_state = self.slots([idx[f"tau.{c}"] for c in U_NAMES] + [idx[f"f.{i}"] for i in range(n)])
        self._i_diag = self.slots([idx[f"f_cmd.{i}"] for i in range(n)] + [idx[f"residual.{c}"] for c in U_NAMES]
                                  + [idx["saturated_fraction"]])
        steady = self.value("steady_start") == 1
        kept = getattr(self, "unit", None)
        self.unit = self.alloc.unit()
        self.unit.steady_start = steady
        if kept is not None:     # parameters set again before initialization ends: the thrusts stay
            self.unit.set_state(kept.get_state(), same_model=False)

    def exit_initialization_mode(self):
        if hasattr(self, "unit"):
            del self.unit            # the thrusters start again from the parameters' model
        return super().exit_initialization_mode()

    def _write(self, tau, f, a):
        self.write(self._i_state, tau + f)
        self.write(self._i_diag, a.f + a.residual + (a.saturated_fraction,))

    def _thrust_outputs(self):
        try:
            return self.unit.outputs(self._get_u(self._vals))
        except ThrusterError as exc:
            self._failed = True
            raise FmuInputError(f"{self.instance_name}: {exc}; the instance will not step") from None

    def _compute(self):
        self._write(*self._thrust_outputs())

    def _advance(self, t, h):
        try:
            self.unit.step(self._get_u(self._vals), h)
        except ThrusterError as exc:
            self._failed = True
            raise FmuInputError(f"{self.instance_name}: {exc}; the instance will not step") from None
        self._write(*self._thrust_outputs())
        return True

    def _hidden_state(self):
        return {"thrusters": self.unit.get_state().hex()} if hasattr(self, "unit") else {}

    def _restore_hidden_state(self, state):
        if "thrusters" in state:
            try:
                self.unit.set_state(bytes.fromhex(state["thrusters"]))
            except (ThrusterError, ValueError, TypeError) as exc:
                raise ValueError(f"'hidden.thrusters': {exc}") from None
