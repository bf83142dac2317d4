"""Shared FMI glue of the SubmarinePlant FMU: parameters -> core Plant, inputs -> step, outputs.

Adds no algorithm (the plant is ``subcontact.core.plant.Plant``); lives here rather than in the shell so
that it is compiled with the rest of the glue (subcontact.accel).
"""

from __future__ import annotations

import math
import operator

from ..core._plant_c import check_config
from ..core.contact import SURFACES, Wall, WallError
from ..core.current import Current, CurrentError, GaussMarkovCurrent
from ..core.plant import COMPLIANT, CURRENT, Plant
from ..core.vehicle import DOF_NAMES, VehicleError, vehicle_from_flat
from .slave import FastPath, FmuDivergedError, FmuParameterError, SubcontactSlave

try:
    import cython
except ImportError:  # pure Python without Cython installed
    from ..core import cython_shim as cython

from .specs import CONTACT_MODE_CODES, Q_NAMES, U_NAMES, V_NAMES, fmu_wall_message

__all__ = ["PlantSlave"]

_MODES = {code: name for name, code in CONTACT_MODE_CODES.items()}


class PlantSlave(SubcontactSlave):
    """The constrained vehicle as an FMU: the state x = (q, v) advances by Plant.step with u held."""

    def _config(self) -> dict:
        """The FMU's parameters as sc_plant_config's fields (sc_plant.h; the standalone shell's mapping)."""
        v = self.value
        flat = {s.name[len("vehicle."):]: self._vals[i] for i, s in enumerate(self._specs)
                if s.name.startswith("vehicle.")}
        I = [0.0] * 9
        MA = [0.0] * 36
        for i in range(3):
            for j in range(i, 3):
                I[3 * i + j] = I[3 * j + i] = flat[f"I_o_{i + 1}{j + 1}"]
        for i in range(6):
            for j in range(i, 6):
                MA[6 * i + j] = MA[6 * j + i] = flat[f"M_A_{i + 1}{j + 1}"]
        return dict(
            mass=flat["mass"], volume=flat["volume"], rho=flat["rho"], g=flat["g"],
            r_g=[flat[f"r_g.{c}"] for c in "xyz"], r_b=[flat[f"r_b.{c}"] for c in "xyz"], inertia=I, added_mass=MA,
            damping_linear=[flat[f"D_lin.{d}"] for d in DOF_NAMES],
            damping_quadratic=[flat[f"D_quad.{d}"] for d in DOF_NAMES],
            n=self.values(("wall.n.x", "wall.n.y", "wall.n.z")), d=v("wall.d"),
            r_c=self.values(("wall.r_c.x", "wall.r_c.y", "wall.r_c.z")), P=v("wall.P"), D=v("wall.D"),
            mode=v("wall.mode"), mu_s=v("wall.mu_s"), mu_d=v("wall.mu_d"), v_eps=v("wall.v_eps"),
            v_stribeck=v("wall.v_stribeck"), k=v("wall.k"), exponent=v("wall.exponent"),
            restitution=v("wall.restitution"), current_velocity=self.values(("current.n", "current.e", "current.d")),
            current_tau=v("current.tau"), current_sigma=v("current.sigma"), current_interval=v("current.interval"),
            current_seed=v("current.seed"), q0=self.values([f"q0.{n}" for n in Q_NAMES]),
            v0=self.values([f"v0.{n}" for n in V_NAMES]), surface=v("wall.surface"),
            surf_c=self.values(("wall.c.x", "wall.c.y", "wall.c.z")),
            surf_axis=self.values(("wall.axis.x", "wall.axis.y", "wall.axis.z")), surf_radius=v("wall.radius"),
            surf_semi=self.values(("wall.semi.x", "wall.semi.y", "wall.semi.z")))

    def _configure(self):
        # the parameters' checks: sc_plant_init's, as the standalone plant FMU (the same messages)
        msg = check_config(**self._config())
        if msg is not None:
            raise FmuParameterError(msg)
        flat = {s.name[len("vehicle."):]: self._vals[i] for i, s in enumerate(self._specs)
                if s.name.startswith("vehicle.")}
        try:
            veh = vehicle_from_flat(flat, name="FMU parameters", source="vehicle.* parameters")
        except VehicleError as exc:
            raise FmuParameterError(str(exc)) from None
        mode = self.value("wall.mode")
        surface = self.value("wall.surface")      # both in range: sc_plant_init checked them
        try:
            wall = Wall(n=self.values(("wall.n.x", "wall.n.y", "wall.n.z")), d=self.value("wall.d"),
                        r_c=self.values(("wall.r_c.x", "wall.r_c.y", "wall.r_c.z")),
                        P=self.value("wall.P"), D=self.value("wall.D"), mode=_MODES[mode],
                        mu_s=self.value("wall.mu_s"), mu_d=self.value("wall.mu_d"), v_eps=self.value("wall.v_eps"),
                        v_stribeck=self.value("wall.v_stribeck"), k=self.value("wall.k"),
                        exponent=self.value("wall.exponent"), restitution=self.value("wall.restitution"),
                        surface=SURFACES[surface], center=self.values(("wall.c.x", "wall.c.y", "wall.c.z")),
                        axis=self.values(("wall.axis.x", "wall.axis.y", "wall.axis.z")),
                        radius=self.value("wall.radius"),
                        semi_axes=self.values(("wall.semi.x", "wall.semi.y", "wall.semi.z")))
        except WallError as exc:
            raise FmuParameterError(fmu_wall_message(exc)) from None
        try:
            current = Current(velocity=self.values(("current.n", "current.e", "current.d")),
                              tau=self.value("current.tau"), sigma=self.value("current.sigma"),
                              seed=self.value("current.seed"), interval=self.value("current.interval"))
        except CurrentError as exc:
            raise FmuParameterError(str(exc)) from None
        x_names = [s.name for s in self._specs if s.name.startswith(("q0.", "v0."))]
        x0 = self.values(x_names)
        self.plant = Plant(veh, wall, current=current)
        #: environment held by the FMU (current, compliant contact): None for the paper's plant
        self._varying = bool(self.plant.flags & (CURRENT | COMPLIANT))
        idx = self._index
        self._get_u = operator.itemgetter(*[idx[f"u.{n}"] for n in U_NAMES])   # vals -> the input tuple u
        self._iout = self.slots([idx[f"q.{n}"] for n in Q_NAMES] + [idx[f"v.{n}"] for n in V_NAMES]
                                + [idx[f"q_dot.{n}"] for n in Q_NAMES] + [idx["lambda"], idx["varphi"]]
                                + [idx[f"F_c.{c}"] for c in ("fx", "fy", "fz", "mx", "my", "mz")]
                                + [idx["F_t"], idx["slip"]])
        #: the outputs are one slice of 28 in step_outputs' order (then _advance writes them in one go)
        self._iout_all = type(self._iout) is slice and self._iout.stop - self._iout.start == 28
        #: the contact normal's outputs n.x, n.y, n.z: constant on the plane (written here), per step on a pipe or hull
        self._in = [idx[name] for name in ("n.x", "n.y", "n.z")]
        self._curved = wall.surface != "plane"
        for i, c in zip(self._in, wall.n):
            self._vals[i] = c
        self._fast = None
        if not self._varying and self._iout_all and not self._curved and type(self)._advance is PlantSlave._advance:
            self._fast = PlantStep(self.plant, [idx[f"u.{n}"] for n in U_NAMES], self._iout.start)
        if getattr(self, "current", None) is None or self.current.current != current:
            # (also when an FMU state restores other parameters: its generator state is then set on this one)
            self.current = GaussMarkovCurrent(current)
        if not hasattr(self, "x"):
            self.x = tuple(float(c) for c in x0)
            #: the last communication step (s): the unilateral contact's tolerance (contact.varphi_tolerance)
            self._h_last = None
            try:
                V = self.current.value_at(self._start_time)
            except CurrentError as exc:
                raise FmuParameterError(f"'current.sigma' > 0 with the start time {self._start_time!r} s: "
                                        f"{exc}") from None
            self.env = self.plant.environment(self.x, V) if self._varying else None

    def exit_initialization_mode(self):
        if hasattr(self, "x"):
            del self.x  # re-read q0, v0
        return super().exit_initialization_mode()

    def _compute(self):
        self._write_outputs(self.x, self._get_u(self._vals), self.env, self._h_last)

    def _write_outputs(self, x, u, env, h):
        q_dot, lam, varphi, F_c, F_t, slip = self.plant.outputs(x, u, env, h)
        self.write(self._iout, x + q_dot + (lam, varphi) + F_c + (F_t, slip))
        if self._curved:
            self._write_normal(x)

    def _write_normal(self, x):
        for i, c in zip(self._in, self.plant.contact_normal(x)):
            self._vals[i] = c

    def _advance(self, t, h):
        u = self._get_u(self._vals)
        env = self.env
        if env is None and self._iout_all:
            # the paper's plant (no environment varying over the run): the step and the outputs at t + h
            # in one core call, written in one slice (the same numbers as the general path below)
            r = self.plant.step_outputs(self.x, u, h)
            x = r[:12]
            if not math.isfinite(sum(x)):
                raise FmuDivergedError(_diverged(x))
            self._vals[self._iout] = r
            if self._curved:
                self._write_normal(x)
            self.x = x
            self._h_last = h
            return True
        if env is not None:   # the current linear over the step, from its knot interpolation at t to that at t + h
            V0, A, V1 = self.current.over(t, h)
            env = self.plant.environment(None, V0, env[3], A)
        x, held = self.plant.step_env(self.x, u, h, env)
        if not math.isfinite(sum(x)):
            raise FmuDivergedError(_diverged(x))
        # the outputs at t + h with the input still held: what the master reads next (one pass over the
        # inputs and the pose instead of a second one in getReal); then commit the state
        if env is not None:   # the current at t + h (the step's acceleration: the left limit), the last impact's chi
            env = self.plant.environment(None, V1, held[3], A)
        self._write_outputs(x, u, env, h)
        self.x = x
        self.env = env
        self._h_last = h
        return True

    def _hidden_state(self):
        if not hasattr(self, "x"):
            return {}
        return {"x": list(self.x), "env": None if self.env is None else list(self.env),
                "current": self.current.state(), "h": self._h_last}

    def _restore_hidden_state(self, state):
        if "x" in state:
            self.x = tuple(state["x"])
            self.env = None if state.get("env") is None else tuple(state["env"])
            self._h_last = state.get("h")
            if "current" in state:
                self.current.set_state(state["current"])


@cython.cclass
class PlantStep(FastPath):
    """PlantSlave._advance of the plant without a varying environment (no current, no compliant contact):
    one kernel call (Plant.step_outputs: the step, then the outputs at the new state, the default
    environment), u read from and x(t + h) and the outputs written into the value list; x(t + h) also as
    the slave's x."""

    def __init__(self, plant, iu, i0: int):
        self.kernel = plant.kernel
        self.E = plant.default_env
        self.iu = tuple(iu)
        self.i0 = i0

    def compute(self, slave, vals, t: float):
        slave._compute()

    def advance(self, slave, vals, t: float, h: float):
        i0: cython.Py_ssize_t = self.i0
        j: cython.Py_ssize_t
        iu = self.iu
        u = (vals[iu[0]], vals[iu[1]], vals[iu[2]], vals[iu[3]], vals[iu[4]], vals[iu[5]])
        if not h > 0.0:
            raise ValueError(f"step size h must be > 0, got {h!r}")
        r = self.kernel.step_outputs(self.E, slave.x, u, h)
        xt = r[:12]
        if not math.isfinite(sum(xt)):
            raise FmuDivergedError(_diverged(xt))
        for j in range(28):
            vals[i0 + j] = r[j]
        slave.x = xt
        slave._h_last = h
        return True


def _diverged(x) -> str:
    return ("the state is no longer finite (q, v = " + ", ".join(f"{c:.3g}" for c in x) + "); a too large "
            "communication step for the controller's gains, or an unbounded input, is the usual cause (with wall "
            "friction also: a friction so large against the added-mass coupling that the rigid contact has no "
            "solution, Painleve's paradox)")
