"""Desired trajectories q_d(t), q_dot_d(t), lambda_d(t) from simple profiles (paper Sec. 4).

Every channel is ``value + amplitude * shape(t)`` with an analytic time derivative:

* ``constant``:    value                                               (rate 0)
* ``step``:        value, then value + amplitude for t >= t0           (rate 0: the impulse is not reported)
* ``smooth_step``: value + amplitude * s((t - t0)/duration), s(x) = 10x^3 - 15x^4 + 6x^5 on [0, 1]
                   (quintic: zero rate and acceleration at both ends)
* ``sinusoid``:    value + amplitude * sin(2 pi (t - t0)/period + phase)
* ``ramp``:        value + amplitude * clip((t - t0)/duration, 0, 1)   (rate amplitude/duration inside)

The paper's cases: Sec. 4.1 z_d = 1.5 m, theta_d = 0 (constant), lambda_d = 170 N; Sec. 4.2
z_d = 1 + 0.5 sin(2 pi t / 5) m (1 m peak to peak, 5 s period), lambda_d = 170 N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .errors import SubcontactError

__all__ = ["Profile", "Reference", "ProfileError", "PROFILE_KINDS"]

PROFILE_KINDS = ("constant", "step", "smooth_step", "sinusoid", "ramp")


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
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
                raise ProfileError(f"profile '{name}' must be a finite number, got {val!r}")
        if self.kind in ("smooth_step", "ramp") and not self.duration > 0.0:
            raise ProfileError(f"profile 'duration' must be > 0 for {self.kind}, got {self.duration}")
        if self.kind == "sinusoid" and not self.period > 0.0:
            raise ProfileError(f"profile 'period' must be > 0 for a sinusoid, got {self.period}")

    def evaluate(self, t: float) -> tuple[float, float]:
        """(value, rate) at time t."""
        k = self.kind
        if k == "constant":
            return self.value, 0.0
        if k == "step":
            return (self.value + self.amplitude if t >= self.t0 else self.value), 0.0
        if k == "sinusoid":
            w = 2.0 * math.pi / self.period
            arg = w * (t - self.t0) + self.phase
            return self.value + self.amplitude * math.sin(arg), self.amplitude * w * math.cos(arg)
        x = (t - self.t0) / self.duration
        if x <= 0.0:
            return self.value, 0.0
        if x >= 1.0:
            return self.value + self.amplitude, 0.0
        if k == "ramp":
            return self.value + self.amplitude * x, self.amplitude / self.duration
        s = x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
        ds = 30.0 * x * x * (1.0 - x) * (1.0 - x)
        return self.value + self.amplitude * s, self.amplitude * ds / self.duration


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

    def evaluate(self, t: float):
        """(q_d, q_dot_d, lambda_d) at t."""
        vals = [p.evaluate(t) for p in self.q]
        return tuple(v for v, _ in vals), tuple(r for _, r in vals), self.lam.evaluate(t)[0]
