"""ReferenceGenerator FMU: q_d(t), q_dot_d(t), lambda_d(t) from one profile per channel.

A thin pythonfmu shell over ``subcontact.core.reference``. See README.md in this folder.
"""

import importlib

PACKAGE = "subcontact"  # rewritten by `subcontact build` to the FMU's private copy of the package

_reference = importlib.import_module(PACKAGE + ".core.reference")
_specs = importlib.import_module(PACKAGE + ".fmu_glue.specs")
_slave = importlib.import_module(PACKAGE + ".fmu_glue.slave")

_KINDS = {code: name for name, code in _specs.PROFILE_CODES.items()}
_FIELDS = ("value", "amplitude", "t0", "duration", "period", "phase")


def paper_setpoint_reference():
    """Default: paper Sec. 4.1 (x_d = 2 m on the wall, z_d = 1.5 m, theta_d = 0, lambda_d = 170 N)."""
    P = _reference.Profile
    return _reference.Reference(q=(P(value=2.0), P(), P(value=1.5), P(), P(), P()), lam=P(value=170.0))


class ReferenceGenerator(_slave.SubcontactSlave):
    """Desired trajectories; defaults reproduce the paper's set-point case (Sec. 4.1)."""

    description = "Reference trajectories q_d, q_dot_d, lambda_d (constant, step, smooth_step, sinusoid, ramp)"

    @classmethod
    def variables(cls, resources=None):
        return _specs.variable_table("ReferenceGenerator",
                                     lambda: _specs.reference_variables(paper_setpoint_reference()))

    def _configure(self):
        profiles = []
        for ch in _specs.REFERENCE_CHANNELS:
            kind = self.value(f"ref.{ch}.kind")
            if kind not in _KINDS:
                raise _slave.FmuParameterError(f"'ref.{ch}.kind' must be an integer 0-4, got {kind!r}")
            try:
                profiles.append(_reference.Profile(kind=_KINDS[kind],
                                                   **{f: self.value(f"ref.{ch}.{f}") for f in _FIELDS}))
            except _reference.ReferenceError_ as exc:
                raise _slave.FmuParameterError(f"channel 'ref.{ch}': {exc}") from None
        self.reference = _reference.Reference(q=tuple(profiles[:6]), lam=profiles[6])
        # constant references (the paper's set-point case) do not change with time: nothing to
        # recompute after a step
        self.outputs_change_on_step = any(p.kind != "constant" for p in profiles)
        idx = self._index
        self._iout = self.slots([idx[f"q_d.{n}"] for n in _specs.Q_NAMES]
                                + [idx[f"q_dot_d.{n}"] for n in _specs.Q_NAMES] + [idx["lambda_d"]])

    def _compute(self):
        q_d, qd_d, lam_d = self.reference.evaluate(self._time)
        self.write(self._iout, q_d + qd_d + (lam_d,))

    def _advance(self, t, h):
        pass
