"""SimplePlant: a plant FMU written with plain pythonfmu (it does not import subcontact).

A template to copy for the `plant` role of docs/interfaces.md: thrust u in; motion q, v and the
contact force lambda out. Build it with

    subcontact build-fmu simple_plant.py --role plant --out build/

(`--role plant` declares the role's output dependencies: q and v depend on no input within a step,
lambda on the thrust. pythonfmu alone declares none, which FMI 2.0 reads as every output depending on
every input: with any controller that is an algebraic loop, and the run is refused.) Run it under our
controller from a scenario:

    [[runs]]
    name = "simple"
    controller = "sliding_pd"
    plant = { fmu = "build/SimplePlant.fmu" }

Model (deliberately simple, to be replaced by yours): the rigid body with a diagonal inertia
M = diag(mass + M_A_11, mass + M_A_22, mass + M_A_33, I_o_11 + M_A_44, I_o_22 + M_A_55, I_o_33 + M_A_66)
and linear damping, no Coriolis, restoring or quadratic terms (neutral buoyancy, centre of gravity at
the centre of buoyancy):

    M v_dot = u + J^T n lambda - D_lin v          p_dot = R(eta) v_lin,  eta_dot = T(eta) omega

with R = R_z(psi) R_y(theta) R_x(phi) the body-to-NED rotation, T the roll-pitch-yaw rate matrix and
J^T n lambda the wall's normal force n lambda on the body's origin. The wall is compliant (a spring and
a damper along its normal n, which points into free space), so lambda follows from the state:

    varphi = n . p - d,   lambda = max(0, -k_wall varphi - c_wall n . p_dot)      (> 0: the wall pushes)

Integration: semi-implicit Euler over the communication step (velocity first, then position with the
new velocity), stable for h sqrt(k_wall / M) << 1.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

Q = ("x", "y", "z", "phi", "theta", "psi")
V = ("u", "v", "w", "p", "q", "r")
U = ("X", "Y", "Z", "K", "M", "N")
DOF = ("surge", "sway", "heave", "roll", "pitch", "yaw")


class SimplePlant(Fmi2Slave):
    author = "subcontact example"
    description = "6-DOF rigid body, diagonal inertia and linear damping, compliant wall (plain pythonfmu)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = {}
        for name in (f"u.{n}" for n in U):
            self._var(name, 0.0, Fmi2Causality.input)
        for name in [f"q.{n}" for n in Q] + [f"v.{n}" for n in V] + ["lambda", "varphi"]:
            self.x[name] = 0.0
            self.register_variable(Real(name, causality=Fmi2Causality.output, getter=(lambda n=name: self.x[n])))
        # the runner sets vehicle.*, wall.* and q0/v0 from the scenario when the FMU has a variable of
        # that name (docs/interfaces.md); the starts here are RexROV-like values
        params = {"vehicle.mass": 1862.87, "vehicle.I_o_11": 525.39, "vehicle.I_o_22": 794.2,
                  "vehicle.I_o_33": 691.23,
                  "vehicle.M_A_11": 779.79, "vehicle.M_A_22": 1222.0, "vehicle.M_A_33": 3659.9,
                  "vehicle.M_A_44": 534.9, "vehicle.M_A_55": 842.69, "vehicle.M_A_66": 224.32,
                  **{f"vehicle.D_lin.{d}": 0.0 for d in DOF},
                  "wall.n.x": 1.0, "wall.n.y": 0.0, "wall.n.z": 0.0, "wall.d": 2.0,
                  "k_wall": 1.0e6, "c_wall": 1.0e5,
                  **{f"q0.{n}": 0.0 for n in Q}, **{f"v0.{n}": 0.0 for n in V}}
        for name, start in params.items():
            self._var(name, start, Fmi2Causality.parameter, Fmi2Variability.fixed)

    def _var(self, name, start, causality, variability=None):
        self.x[name] = float(start)

        def setter(v, n=name):
            self.x[n] = float(v)

        kw = {"variability": variability} if variability is not None else {}
        self.register_variable(Real(name, causality=causality, start=float(start),
                                    getter=(lambda n=name: self.x[n]), setter=setter, **kw))

    def exit_initialization_mode(self):
        x = self.x
        self.q = [x[f"q0.{n}"] for n in Q]
        self.v = [x[f"v0.{n}"] for n in V]
        self._outputs()

    # -- the state (q, v) is hidden in self.q / self.v: get/set FMU state must carry it
    def _get_fmu_state(self):
        return {"x": dict(self.x), "q": list(self.q), "v": list(self.v)}

    def _set_fmu_state(self, state):
        self.x, self.q, self.v = dict(state["x"]), list(state["q"]), list(state["v"])

    def _rotation(self):
        phi, th, psi = self.q[3:]
        cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
        return ((cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
                (sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
                (-st, ct * sf, ct * cf))

    def _contact(self, R):
        """(varphi, lambda) of the current state."""
        x = self.x
        n = (x["wall.n.x"], x["wall.n.y"], x["wall.n.z"])
        p_dot = [sum(R[i][j] * self.v[j] for j in range(3)) for i in range(3)]
        varphi = sum(n[i] * self.q[i] for i in range(3)) - x["wall.d"]
        rate = sum(n[i] * p_dot[i] for i in range(3))
        return varphi, max(0.0, -x["k_wall"] * varphi - x["c_wall"] * rate)

    def _outputs(self):
        varphi, lam = self._contact(self._rotation())
        for i, n in enumerate(Q):
            self.x[f"q.{n}"] = self.q[i]
        for i, n in enumerate(V):
            self.x[f"v.{n}"] = self.v[i]
        self.x["lambda"], self.x["varphi"] = lam, varphi

    def do_step(self, current_time, step_size):
        x, h = self.x, step_size
        R = self._rotation()
        _, lam = self._contact(R)
        n = (x["wall.n.x"], x["wall.n.y"], x["wall.n.z"])
        f_wall = [sum(R[j][i] * n[j] for j in range(3)) * lam for i in range(3)]      # R^T n lambda
        m = x["vehicle.mass"]
        M = [m + x["vehicle.M_A_11"], m + x["vehicle.M_A_22"], m + x["vehicle.M_A_33"],
             x["vehicle.I_o_11"] + x["vehicle.M_A_44"], x["vehicle.I_o_22"] + x["vehicle.M_A_55"],
             x["vehicle.I_o_33"] + x["vehicle.M_A_66"]]
        tau = [x[f"u.{U[i]}"] + (f_wall[i] if i < 3 else 0.0) - x[f"vehicle.D_lin.{DOF[i]}"] * self.v[i]
               for i in range(6)]
        self.v = [self.v[i] + h * tau[i] / M[i] for i in range(6)]
        R = self._rotation()
        p_dot = [sum(R[i][j] * self.v[j] for j in range(3)) for i in range(3)]
        phi, th = self.q[3], self.q[4]
        p, q, r = self.v[3:]
        eta_dot = [p + math.sin(phi) * math.tan(th) * q + math.cos(phi) * math.tan(th) * r,
                   math.cos(phi) * q - math.sin(phi) * r,
                   (math.sin(phi) * q + math.cos(phi) * r) / math.cos(th)]
        self.q = [self.q[i] + h * (p_dot + eta_dot)[i] for i in range(6)]
        self._outputs()
        return True
