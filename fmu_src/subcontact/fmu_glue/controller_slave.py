"""Shared FMI glue of the controller FMUs (identical interface; only the law differs)."""

from __future__ import annotations

from abc import abstractmethod

import numpy as np
from pythonfmu.enums import Fmi2Status

from ..core._control_c import ForceCheck, LawError
from ..core.contact import Wall, WallError
from ..core.control import ControllerState, GainError, Sampler
from ..core.stability import force_loop_bound
from .slave import FastPath, FmuParameterError, SubcontactSlave

try:
    import cython
except ImportError:  # pure Python without Cython installed
    from ..core import cython_shim as cython
from .specs import ALGORITHM_CODES, Q_NAMES, U_NAMES, V_NAMES, fmu_wall_message

__all__ = ["ControllerSlave", "SupervisorSlave"]


class ControllerSlave(SubcontactSlave):
    """Sampled controller: at each communication point t_k it reads its inputs and outputs u_k,
    which it holds until its inputs change; doStep(t_k, h) commits the sample's integrals.

    Subclasses provide ``_make_law(wall, M_hat)`` returning a core control law (SlidingPD, PD or
    ApproachPush: its ``kernel``, the C law, runs the samples on the value list, core/_control_c.Sampler,
    which keeps the law's state in C), and set ``checks_force_bound``.
    """

    outputs_change_on_step = False
    checks_force_bound = False
    #: the record of the law's state in the FMU state (fmi2GetFMUstate / SetFMUstate)
    state_record = ControllerState
    #: value-list position of the output ``mode`` (the supervisor's), -1: none
    _imode = -1

    @abstractmethod
    def _make_law(self, wall, M_hat):
        """The core control law (SlidingPD, PD or ApproachPush) from this FMU's gain parameters."""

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
        iq = [idx[f"q.{n}"] for n in Q_NAMES]
        self._iq = iq
        iout = [idx[f"u.{n}"] for n in U_NAMES] + [idx[f"S_qp.{n}"] for n in Q_NAMES] + [idx["S_qF"]]
        if iout != list(range(iout[0], iout[0] + 13)):
            raise ValueError("the outputs u, S_qp, S_qF must be consecutive variables")
        #: the sample on the value list (_compute and _advance): the inputs read into C, the law run, u, S_qp,
        #: S_qF (and mode) written; at doStep the sample committed
        self._fast = ControllerSample(Sampler(
            self.law.kernel, iq, [idx[f"v.{n}"] for n in V_NAMES], idx["lambda"], [idx[f"q_d.{n}"] for n in Q_NAMES],
            [idx[f"q_dot_d.{n}"] for n in Q_NAMES], idx["lambda_d"], iout[0], self._imode,
            [idx[f"n.{c}"] for c in "xyz"] if "n.x" in idx else None))
        self._step_checked = False
        self._bound = None
        if self.checks_force_bound:
            q = [self._vals[i] for i in self._iq]
            if not all(np.isfinite(q)):
                q = [0.0] * 6
            code = self.value("expected_algorithm")
            algorithms = {c: a for a, c in ALGORITHM_CODES.items()}
            if code not in algorithms:
                raise FmuParameterError(f"'expected_algorithm' must be 0 (Gauss-Seidel) or 1 (Jacobi), got {code!r}")
            b = force_loop_bound(self.law.gains, np.diag(M_hat), wall, q, algorithms[code])
            # the bound and the rest of the importer's loop (expected_*: docs/force_loop_bound.md, "Generalised"),
            # checked by the C kernel as in the standalone controller FMUs (sc_control's sc_force_check)
            try:
                self._bound = ForceCheck(b.G, b.h_max, b.h_no_ringing, code, *self.values(
                    ("expected_plant_step", "expected_thruster_lag", "expected_sensor_period",
                     "expected_sensor_delay")))
            except LawError as exc:
                raise FmuParameterError(str(exc)) from None
            self._check_step(self.value("expected_step"), "expected_step")

    def _check_step(self, h, what):
        msg = None if self._bound is None else self._bound.step(h, what)
        if msg is not None:
            self.log(f"{self.instance_name}: {msg}", Fmi2Status.warning)

    def _compute(self):
        self._fast.compute(self, self._vals, self._time)

    def _advance(self, t, h):
        return self._fast.advance(self, self._vals, t, h)

    def _first_step(self, h):
        """At the first doStep: warn if its step breaks the force-loop bound (when it is not expected_step,
        which _configure checked)."""
        self._step_checked = True
        if abs(h - self.value("expected_step")) > 1e-12 * h:
            self._check_step(h, "the communication step")

    def _hidden_state(self):
        if self._fast is None:
            return {}
        return {"state": self._fast.sampler.state().to_dict(), "step_checked": self._step_checked}

    def _restore_hidden_state(self, state):
        if "state" in state:
            self._fast.sampler.set_state(self.state_record.from_dict(state["state"]))
            self._step_checked = state["step_checked"]


@cython.cclass
class ControllerSample(FastPath):
    """ControllerSlave._compute and _advance: the law's sample on the value list (core/_control_c.Sampler, the
    C law and its state); at doStep the sample at the slave's time committed, computed first if the inputs
    changed since (or it was never computed)."""

    def __init__(self, sampler):
        self.sampler = sampler

    def compute(self, slave, vals, t: float):
        self.sampler.compute(vals, t)

    def advance(self, slave, vals, t: float, h: float):
        s = self.sampler
        if not slave._step_checked:
            slave._first_step(h)
        if not s.pending or s.t_pending != slave._time:
            slave._check_inputs()
            s.compute(vals, slave._time)
        s.commit()
        return None


class SupervisorSlave(ControllerSlave):
    """A controller whose law is the approach-and-push supervisor (core/supervisor.py): the same inputs
    and outputs, plus the output ``mode``, and the supervisor's state as hidden state."""

    @property
    def state_record(self):
        from ..core.supervisor import SupervisorState
        return SupervisorState

    def _configure(self):
        self._imode = self._index["mode"]
        super()._configure()
