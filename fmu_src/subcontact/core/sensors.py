"""Sensors: sampling at a group's own rate, zero-order hold, delay in samples, noise, bias, quantisation.

A measurement channel c of group g (position, attitude, velocity, rate, force) at its sample instants
t_j = t_0 + j N_g h (h the communication step, N_g = period_g / h an integer, N_g = 1 for period 0):

    m_j   = Q_c( x_c(t_j) + b_c + sigma_c n_j ),       n_j ~ N(0, 1) independent, seeded
    Q_c(y) = q_c round(y / q_c)  (mid-tread quantiser; q_c = 0: none)
    y(t)  = m_{j - d_g}  for t_j <= t < t_{j+1}          (zero-order hold, delay d_g samples;
                                                           before d_g samples exist: the first, m_0)

With sigma = b = q = 0, period = h and d = 0 the output is x(t_k) itself, bit for bit (no arithmetic is
done on a channel without noise, bias or quantum).

Determinism: the noise of the next sample is drawn when the current one is committed (at doStep), from one
numpy PCG64 generator per sensor set; its state (``bit_generator.state``, plain integers) is part of the
state, so restoring a saved state replays the same noise. Setting the inputs several times at one
instant re-evaluates m_j with the same n_j.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import SubcontactError

__all__ = ["SensorError", "SensorGroup", "Sensors", "SensorState", "quantise"]


class SensorError(SubcontactError, ValueError):
    """A sensor parameter is invalid; the message names it."""


def quantise(y: float, q: float) -> float:
    """Mid-tread quantiser q round(y / q) (q = 0: y unchanged)."""
    return q * round(y / q) if q > 0.0 else y


@dataclass(frozen=True)
class SensorGroup:
    """One group of channels sampled together. period: s (0: every communication step); delay: samples;
    noise_std, bias, quantum: one per channel, in the channels' units."""

    name: str
    channels: tuple[str, ...]
    period: float = 0.0
    delay: int = 0
    noise_std: tuple[float, ...] | None = None
    bias: tuple[float, ...] | None = None
    quantum: tuple[float, ...] | None = None

    def __post_init__(self):
        n = len(self.channels)
        for key in ("noise_std", "bias", "quantum"):
            val = getattr(self, key)
            if val is None:
                object.__setattr__(self, key, (0.0,) * n)
            elif len(val) != n or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in val):
                raise SensorError(f"sensor group '{self.name}': '{key}' must be {n} finite numbers, got {val!r}")
        for key in ("noise_std", "quantum"):
            for c, x in zip(self.channels, getattr(self, key)):
                if x < 0.0:
                    raise SensorError(f"sensor '{c}': '{key}' must be >= 0, got {x!r}")
        if not (isinstance(self.period, (int, float)) and math.isfinite(self.period) and self.period >= 0.0):
            raise SensorError(f"sensor group '{self.name}': 'period' must be a finite number >= 0 s, got {self.period!r}")
        if isinstance(self.delay, bool) or not isinstance(self.delay, int) or self.delay < 0:
            raise SensorError(f"sensor group '{self.name}': 'delay' must be an integer >= 0 (samples), "
                              f"got {self.delay!r}")

    def steps_per_sample(self, h: float) -> int:
        """N_g = period / h, which must be an integer (to 1e-9); 1 for period 0."""
        if self.period == 0.0:
            return 1
        n = round(self.period / h)
        if n < 1 or abs(n * h - self.period) > 1e-9 * self.period:
            raise SensorError(f"sensor group '{self.name}': 'period' = {self.period!r} s is not an integer multiple "
                              f"of the communication step {h!r} s")
        return n


class SensorState:
    """Mutable state of a sensor set: step index, per group the committed samples (newest last, at most
    delay + 1), the held output, the next sample's noise; the generator; the last step h. ``to_dict`` / ``from_dict``
    give a JSON-safe copy."""

    __slots__ = ("k", "fifo", "held", "noise", "rng", "h")

    def __init__(self, k, fifo, held, noise, rng, h=None):
        self.k, self.fifo, self.held, self.noise, self.rng, self.h = k, fifo, held, noise, rng, h

    def to_dict(self) -> dict:
        return {"k": self.k, "h": self.h, "fifo": [[list(m) for m in f] for f in self.fifo],
                "held": [None if h is None else list(h) for h in self.held],
                "noise": [list(n) for n in self.noise], "rng": self.rng.bit_generator.state}

    @classmethod
    def from_dict(cls, d: dict) -> "SensorState":
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = d["rng"]
        return cls(d["k"], [[tuple(m) for m in f] for f in d["fifo"]],
                   [None if h is None else tuple(h) for h in d["held"]], [tuple(n) for n in d["noise"]], rng, d["h"])


class Sensors:
    """A set of sensor groups over one input vector x (channels in group order)."""

    def __init__(self, groups: tuple[SensorGroup, ...], seed: int = 0):
        self.groups = tuple(groups)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise SensorError(f"'seed' must be an integer >= 0, got {seed!r}")
        self.seed = seed
        self.slices = []
        i = 0
        for g in self.groups:
            self.slices.append(slice(i, i + len(g.channels)))
            i += len(g.channels)
        self.n = i
        self._N = None
        self._h = None

    def initial_state(self) -> SensorState:
        rng = np.random.Generator(np.random.PCG64(self.seed))
        return SensorState(0, [[] for _ in self.groups], [None] * len(self.groups),
                           [self._draw(rng, g) for g in self.groups], rng)

    @staticmethod
    def _draw(rng, g: SensorGroup) -> tuple:
        return tuple(rng.standard_normal(len(g.channels)).tolist()) if any(g.noise_std) else (0.0,) * len(g.channels)

    def set_step(self, h: float):
        """The communication step (the sample periods must be multiples of it)."""
        if h != self._h:
            self._N = tuple(g.steps_per_sample(h) for g in self.groups)
            self._h = h

    @staticmethod
    def _sample(g: SensorGroup, x, noise) -> tuple:
        out = []
        for xc, s, b, q, n in zip(x, g.noise_std, g.bias, g.quantum, noise):
            y: float = xc
            if b != 0.0:
                y = y + b
            if s != 0.0:
                y = y + s * n
            if q != 0.0:
                y = quantise(y, q)
            out.append(y)
        return tuple(out)

    def _group_output(self, gi: int, state: SensorState, x) -> tuple:
        """The output of group gi at step k: at a sample instant from the current sample, else held."""
        g = self.groups[gi]
        if state.h is not None:
            self.set_step(state.h)       # the step of the last doStep (a restored state brings its own)
        N = self._N[gi] if self._N is not None else 1
        if state.k % N == 0 or state.held[gi] is None:
            m = self._sample(g, x[self.slices[gi]], state.noise[gi])
            fifo = state.fifo[gi]
            if g.delay == 0:
                return m
            if len(fifo) >= g.delay:
                return fifo[-g.delay]
            return fifo[0] if fifo else m
        return state.held[gi]

    def measure(self, state: SensorState, x) -> tuple:
        """y(t_k) for the inputs x(t_k) (all channels, group order)."""
        out = []
        for gi in range(len(self.groups)):
            out.extend(self._group_output(gi, state, x))
        return tuple(out)

    def advance(self, state: SensorState, x, h: float) -> SensorState:
        """Commit step k (inputs x(t_k)) and move to k + 1: at a group's sample instant its sample joins
        the delay line, its output is held and the next sample's noise is drawn. Mutates and returns state."""
        self.set_step(h)
        state.h = h
        for gi, g in enumerate(self.groups):
            if state.k % self._N[gi] == 0 or state.held[gi] is None:
                y = self._group_output(gi, state, x)
                m = self._sample(g, x[self.slices[gi]], state.noise[gi])
                fifo = state.fifo[gi]
                fifo.append(m)
                if len(fifo) > g.delay + 1:
                    del fifo[0]
                state.held[gi] = y
                state.noise[gi] = self._draw(state.rng, g)
        state.k += 1
        return state
