"""SubmarinePlant FMU (FMI 2.0 co-simulation): the constrained vehicle of paper Sec. 2.

A thin pythonfmu shell: every formula lives in ``subcontact.core`` (bundled into the FMU under a
private package name by ``subcontact build``). See README.md in this folder.
"""

import importlib
import operator

PACKAGE = "subcontact"  # rewritten by `subcontact build` to the FMU's private copy of the package

_core = importlib.import_module(PACKAGE + ".core")
_vehicle = importlib.import_module(PACKAGE + ".core.vehicle")
_contact = importlib.import_module(PACKAGE + ".core.contact")
_plant = importlib.import_module(PACKAGE + ".core.plant")
_specs = importlib.import_module(PACKAGE + ".fmu_glue.specs")
_slave = importlib.import_module(PACKAGE + ".fmu_glue.slave")


_MODES = {code: name for name, code in _specs.CONTACT_MODE_CODES.items()}


class SubmarinePlant(_slave.SubcontactSlave):
    """Underwater vehicle in contact with a rigid wall (Olguin-Diaz & Parra-Vega, Sec. 2)."""

    description = ("6-DOF underwater vehicle (Fossen model, default RexROV) constrained by a rigid plane; "
                   "contact force by constraint stabilization, paper eqs. (1)-(19)")

    @classmethod
    def variables(cls, resources=None):
        return _specs.variable_table("SubmarinePlant", lambda: _specs.plant_variables(
            _vehicle.load_vehicle(_specs.default_vehicle_file(resources, PACKAGE)), _contact.Wall()))

    def _configure(self):
        flat = {s.name[len("vehicle."):]: self._vals[i] for i, s in enumerate(self._specs)
                if s.name.startswith("vehicle.")}
        try:
            veh = _vehicle.vehicle_from_flat(flat, name="FMU parameters", source="vehicle.* parameters")
        except _vehicle.VehicleError as exc:
            raise _slave.FmuParameterError(str(exc).replace("'", "'vehicle.", 1)) from None
        mode = self.value("wall.mode")
        if mode not in _MODES:
            raise _slave.FmuParameterError(f"'wall.mode' must be 0, 1 or 2, got {mode!r}")
        try:
            wall = _contact.Wall(n=self.values(("wall.n.x", "wall.n.y", "wall.n.z")), d=self.value("wall.d"),
                                 r_c=self.values(("wall.r_c.x", "wall.r_c.y", "wall.r_c.z")),
                                 P=self.value("wall.P"), D=self.value("wall.D"), mode=_MODES[mode])
        except _contact.WallError as exc:
            raise _slave.FmuParameterError(_specs.fmu_wall_message(exc)) from None
        x0 = self.values([s.name for s in self._specs if s.name.startswith(("q0.", "v0."))])
        for s, x in zip([s for s in self._specs if s.name.startswith(("q0.", "v0."))], x0):
            if not _core_finite(x):
                raise _slave.FmuParameterError(f"initial state '{s.name}' must be finite, got {x!r}")
        if abs(self.value("q0.theta")) >= 1.5533430342749532:  # 89 deg: roll-pitch-yaw is singular at 90
            raise _slave.FmuParameterError(f"'q0.theta' = {self.value('q0.theta')!r} rad: the pitch must be within "
                                           f"+-89 deg (the roll-pitch-yaw singularity is at 90 deg)")
        self.plant = _plant.Plant(veh, wall)
        idx = self._index
        self._iu = [idx[f"u.{n}"] for n in _specs.U_NAMES]
        self._get_u = operator.itemgetter(*self._iu)     # vals -> the input tuple u
        self._iout = ([idx[f"q.{n}"] for n in _specs.Q_NAMES] + [idx[f"v.{n}"] for n in _specs.V_NAMES]
                      + [idx[f"q_dot.{n}"] for n in _specs.Q_NAMES] + [idx["lambda"], idx["varphi"]]
                      + [idx[f"F_c.{c}"] for c in ("fx", "fy", "fz", "mx", "my", "mz")])
        if not hasattr(self, "x"):
            self.x = tuple(float(c) for c in x0)

    def exit_initialization_mode(self):
        if hasattr(self, "x"):
            del self.x  # re-read q0, v0
        return super().exit_initialization_mode()

    def _compute(self):
        x = self.x
        q_dot, lam, varphi, F_c = self.plant.outputs(x, self._get_u(self._vals))
        self.write(self._iout, x + q_dot + (lam, varphi) + F_c)

    def _advance(self, t, h):
        x = self.plant.step(self.x, self._get_u(self._vals), h)
        if not _core_finite(sum(x)):
            raise _slave.FmuDivergedError(
                "the state is no longer finite (q, v = " + ", ".join(f"{c:.3g}" for c in x) + "); a too large "
                "communication step for the controller's gains, or an unbounded input, is the usual cause")
        self.x = x

    def _hidden_state(self):
        return {"x": list(self.x)} if hasattr(self, "x") else {}

    def _restore_hidden_state(self, state):
        if "x" in state:
            self.x = tuple(state["x"])


def _core_finite(x):
    return isinstance(x, (int, float)) and x == x and x not in (float("inf"), float("-inf"))
