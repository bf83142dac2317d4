"""PDPIController: a controller FMU written with plain pythonfmu (it does not import subcontact).

A template to copy: PD on posture plus PI on the contact force with lambda_d feed-forward, for the
`controller` role of docs/interfaces.md. Build and check it with

    subcontact build-fmu pdpi_controller.py --role controller --out build/

and run it against our plant from a scenario (examples/pdpi_scenario.toml):

    [[runs]]
    name = "pdpi"
    controller = { fmu = "build/PDPIController.fmu", parameters = { k_f = 0.5 } }

Control law (NED world frame, R = R_z(psi) R_y(theta) R_x(phi) the body-to-NED rotation, n the wall
normal pointing into free space, M_hat the diagonal inertia used to scale the gains):

    lambda_c = lambda_d + k_f (lambda_d - lambda) + k_i S,   S = integral of (lambda_d - lambda) dt
    F_pos    = P (M_lin (k_p (p_d - p) + k_d (p_dot_d - R v_lin)))      P = I - n n^T (tangent to the wall)
    u_lin    = R^T (F_pos - n lambda_c)                                 (thrust pushes into the wall)
    u_ang    = M_rot (k_p (eta_d - eta) + k_d (eta_dot_d - omega))      (small-angle posture PD)

The force loop is sampled: with the plant's lambda read one step late, k_f < 1 and k_i h << 1 keep it
stable (docs/force_loop_bound.md derives the bound for the paper's controller).
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

Q = ("x", "y", "z", "phi", "theta", "psi")
DOF = ("surge", "sway", "heave", "roll", "pitch", "yaw")     # M_hat.<dof>, as the runner names them
V = ("u", "v", "w", "p", "q", "r")
U = ("X", "Y", "Z", "K", "M", "N")


class PDPIController(Fmi2Slave):
    author = "subcontact example"
    description = "PD posture + PI force controller with lambda_d feed-forward (plain pythonfmu)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = {}
        ins = ([f"q.{n}" for n in Q] + [f"v.{n}" for n in V] + ["lambda"] + [f"q_d.{n}" for n in Q]
               + [f"q_dot_d.{n}" for n in Q] + ["lambda_d"])
        for name in ins:
            self._var(name, 0.0, Fmi2Causality.input)
        for name in (f"u.{n}" for n in U):
            self.x[name] = 0.0
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        getter=(lambda n=name: self._output(n))))
        params = {"k_p": 100.0, "k_d": 20.0, "k_f": 0.5, "k_i": 50.0,
                  # the runner sets M_hat.* and wall.n.* from the scenario (they are optional in the role
                  # contract: a controller that has them receives the vehicle's and the wall's values)
                  "M_hat.surge": 1000.0, "M_hat.sway": 1000.0, "M_hat.heave": 1000.0,
                  "M_hat.roll": 500.0, "M_hat.pitch": 500.0, "M_hat.yaw": 500.0,
                  "wall.n.x": 1.0, "wall.n.y": 0.0, "wall.n.z": 0.0}
        for name, start in params.items():
            self._var(name, start, Fmi2Causality.parameter, Fmi2Variability.fixed)
        self.S = 0.0          # integral of the force error (N.s)
        self.dirty = True

    def _var(self, name, start, causality, variability=None):
        self.x[name] = float(start)

        def setter(v, n=name):
            self.x[n] = float(v)
            self.dirty = True

        kw = {"variability": variability} if variability is not None else {}
        self.register_variable(Real(name, causality=causality, start=float(start),
                                    getter=(lambda n=name: self.x[n]), setter=setter, **kw))

    # -- state: the force integral is hidden state, so get/set FMU state must carry it
    def _get_fmu_state(self):
        return {"x": dict(self.x), "S": self.S}

    def _set_fmu_state(self, state):
        self.x = dict(state["x"])
        self.S = state["S"]
        self.dirty = True

    def _output(self, name):
        if self.dirty:
            self._compute()
        return self.x[name]

    def _compute(self):
        x = self.x
        phi, th, psi = x["q.phi"], x["q.theta"], x["q.psi"]
        cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
        # body -> NED rotation (roll-pitch-yaw)
        R = ((cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
             (sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
             (-st, ct * sf, ct * cf))
        vb = (x["v.u"], x["v.v"], x["v.w"])
        p_dot = [sum(R[i][j] * vb[j] for j in range(3)) for i in range(3)]
        n = (x["wall.n.x"], x["wall.n.y"], x["wall.n.z"])
        kp, kd = x["k_p"], x["k_d"]
        m = [x[f"M_hat.{d}"] for d in DOF]
        f = [m[i] * (kp * (x[f"q_d.{Q[i]}"] - x[f"q.{Q[i]}"]) + kd * (x[f"q_dot_d.{Q[i]}"] - p_dot[i]))
             for i in range(3)]
        fn = sum(f[i] * n[i] for i in range(3))
        f = [f[i] - fn * n[i] for i in range(3)]                 # posture force tangent to the wall
        e = x["lambda_d"] - x["lambda"]
        lam_c = x["lambda_d"] + x["k_f"] * e + x["k_i"] * self.S
        f = [f[i] - n[i] * lam_c for i in range(3)]              # push into the wall with lambda_c
        ub = [sum(R[j][i] * f[j] for j in range(3)) for i in range(3)]   # R^T f
        w = (x["v.p"], x["v.q"], x["v.r"])
        ua = [m[3 + i] * (kp * (x[f"q_d.{Q[3 + i]}"] - x[f"q.{Q[3 + i]}"]) + kd * (x[f"q_dot_d.{Q[3 + i]}"] - w[i]))
              for i in range(3)]
        for name, val in zip(U, ub + ua):
            x[f"u.{name}"] = val
        self.dirty = False

    def do_step(self, current_time, step_size):
        # the force integral advances with the error held over [t, t + h)
        self.S += (self.x["lambda_d"] - self.x["lambda"]) * step_size
        self.dirty = True
        return True
