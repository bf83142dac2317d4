"""Desired trajectories q_d(t), q_dot_d(t), lambda_d(t) from simple profiles (paper Sec. 4).

Every channel is ``value + amplitude * shape(t)`` with an analytic time derivative:

* ``constant``:    value                                               (rate 0)
* ``step``:        value, then value + amplitude for t >= t0           (rate 0: the impulse is not reported)
* ``smooth_step``: value + amplitude * s((t - t0)/duration), s(x) = 10x^3 - 15x^4 + 6x^5 on [0, 1]
                   (quintic: zero rate and acceleration at both ends)
* ``sinusoid``:    value + amplitude * sin(2 pi (t - t0)/period + phase)
* ``ramp``:        value + amplitude * clip((t - t0)/duration, 0, 1)   (rate amplitude/duration inside)
* ``smooth_sinusoid``: value + amplitude * sin(2 pi duration s((t - t0)/duration) / period + phase): the
                   sinusoid on the quintically smoothed time, its argument sweeping 2 pi duration / period
                   from phase, at rest at both ends. Two channels with phases 90 deg apart (and the same
                   t0, duration, period) move a point along a circle's arc: a path over a hull

The profiles are evaluated in C (core/c/sc_reference.c, the one implementation, which the standalone
ReferenceGenerator FMU compiles in too) through ``subcontact.core._control_c``; this module keeps the
parameters, their validation and the documentation.

The paper's cases: Sec. 4.1 z_d = 1.5 m, theta_d = 0 (constant), lambda_d = 170 N; Sec. 4.2
z_d = 1 + 0.5 sin(2 pi t / 5) m (1 m peak to peak, 5 s period), lambda_d = 170 N.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from . import _control_c
from .errors import SubcontactError

__all__ = ["Profile", "Reference", "ProfileError", "PROFILE_KINDS"]

#: in the order of their integer codes (sc_reference.h's SC_PROFILE_*, the FMU's ref.<channel>.kind)
PROFILE_KINDS = ("constant", "step", "smooth_step", "sinusoid", "ramp", "smooth_sinusoid")


class ProfileError(SubcontactError, ValueError):
    """Invalid reference profile (the message names the field)."""


@dataclass(frozen=True)
class Profile:
    kind: str = "constant"
    value: float = 0.0
    amplitude: float = 0.0
    t0: float = 0.0
    duration: float = 1.0
    period: float = 1.0
    phase: float = 0.0

    def __post_init__(self):
        if self.kind not in PROFILE_KINDS:
            raise ProfileError(f"profile 'kind' must be one of {', '.join(PROFILE_KINDS)}, got {self.kind!r}")
        for name in ("value", "amplitude", "t0", "duration", "period", "phase"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, (int, float)):
                raise ProfileError(f"profile '{name}' must be a finite number, got {val!r}")
        msg = _control_c.check_profile(self.code, self)      # finite numbers, duration, period (C)
        if msg is not None:
            raise ProfileError(msg)
        object.__setattr__(self, "_kernel", _control_c.ProfileKernel(self.code, self))

    @property
    def code(self) -> int:
        """The kind's integer code (sc_reference.h, the FMU's ref.<channel>.kind)."""
        return PROFILE_KINDS.index(self.kind)

    def evaluate(self, t: float) -> tuple[float, float]:
        """(value, rate) at time t."""
        return self._kernel.evaluate(t)  # type: ignore[attr-defined]  # set by __post_init__


def _zero6():
    return tuple(Profile() for _ in range(6))


@dataclass(frozen=True)
class Reference:
    """q_d (six profiles, SI: m and rad) and lambda_d (N)."""

    q: tuple[Profile, ...] = field(default_factory=_zero6)
    lam: Profile = field(default_factory=Profile)

    def __post_init__(self):
        if len(self.q) != 6:
            raise ProfileError(f"reference needs 6 position profiles, got {len(self.q)}")
        profiles = tuple(self.q) + (self.lam,)
        object.__setattr__(self, "_kernel", _control_c.ReferenceKernel([p.code for p in profiles], profiles))

    def evaluate(self, t: float):
        """(q_d, q_dot_d, lambda_d) at t."""
        return self._kernel.evaluate(t)  # type: ignore[attr-defined]  # set by __post_init__
