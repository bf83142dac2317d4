"""Sensors: sampling at a group's own rate, zero-order hold, delay in samples, noise, bias, quantisation.

A measurement channel c of group g (position, attitude, velocity, rate, force) at its sample instants
t_j = t_0 + j N_g h (h the communication step, N_g = period_g / h an integer, N_g = 1 for period 0):

    m_j   = Q_c( x_c(t_j) + b_c + sigma_c n_j ),       n_j ~ N(0, 1) independent, seeded
    Q_c(y) = q_c round(y / q_c)  (mid-tread quantiser; q_c = 0: none)
    y(t)  = m_{j - d_g}  for t_j <= t < t_{j+1}          (zero-order hold, delay d_g samples;
                                                           before d_g samples exist: the first, m_0)

With sigma = b = q = 0, period = h and d = 0 the output is x(t_k) itself, bit for bit (no arithmetic is
done on a channel without noise, bias or quantum).

The arithmetic is the C kernel ``core/c/sc_sensors.c`` (through ``subcontact.core._io_c``), the one
implementation that the standalone Sensors FMU compiles in too; this module keeps the Python API and the
validation with its messages.

Determinism: the noise of the next sample is drawn when the current one is committed (at doStep), from one
sc_rng generator per sensor set (``core/c/sc_rng.h``: xoshiro256** seeded by splitmix64, polar-method
normals; the same seed gives the same sequence in Python and in the FMUs), group by group in channel
order, only for groups with noise. The generator is part of the state, so restoring a saved state replays
the same noise. Setting the inputs several times at one instant re-evaluates m_j with the same n_j.
"""

from __future__ import annotations

from dataclasses import dataclass

from . import _io_c
from .errors import SubcontactError

__all__ = ["SensorError", "SensorGroup", "Sensors", "SensorState", "quantise", "MAX_DELAY"]

#: the longest delay line (samples) and the most channels of a sensor set (the C kernel's fixed sizes)
MAX_DELAY = _io_c.SENSOR_DELAY_MAX
MAX_CHANNELS = _io_c.SENSOR_CHANNELS_MAX


class SensorError(SubcontactError, ValueError):
    """A sensor parameter is invalid; the message names it."""


def quantise(y: float, q: float) -> float:
    """Mid-tread quantiser q round(y / q), half to even (q = 0: y unchanged)."""
    return _io_c.quantise(y, q)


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
            elif len(val) != n or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in val):
                raise SensorError(f"sensor group '{self.name}': '{key}' must be {n} numbers, got {val!r}")
        if isinstance(self.period, bool) or not isinstance(self.period, (int, float)):
            raise SensorError(f"sensor group '{self.name}': 'period' must be a number (s), got {self.period!r}")
        if isinstance(self.delay, bool) or not isinstance(self.delay, int):
            raise SensorError(f"sensor group '{self.name}': 'delay' must be an integer (samples), got {self.delay!r}")
        # the values (finite, period >= 0, delay 0..MAX_DELAY, noise and quantum >= 0): the C kernel's check,
        # the one the standalone Sensors FMU runs (sc_sensors_check), on this group alone
        try:
            _io_c.SensorModel([(self.name, self.channels, self.period, self.delay, self.noise_std, self.bias,
                                self.quantum)], 0)
        except _io_c.KernelError as exc:
            raise SensorError(str(exc)) from None
        except OverflowError:        # beyond the kernel's int32: out of its range too
            raise SensorError(f"sensor group '{self.name}': 'delay' = {self.delay!r} samples is out of range "
                              f"(0 to {MAX_DELAY})") from None

    def steps_per_sample(self, h: float) -> int:
        """N_g = period / h, which must be an integer (to 1e-9); 1 for period 0."""
        n = _io_c.steps_per_sample(self.period, h)
        if n is None:
            raise SensorError(f"sensor group '{self.name}': 'period' = {self.period!r} s is not an integer multiple "
                              f"of the communication step {h!r} s")
        return n


class SensorState:
    """Mutable state of a sensor set (the C kernel's plain data: step index, per group the committed samples,
    the held output, the next sample's noise; the generator; the last step h). ``to_dict`` / ``from_dict``
    give a JSON-safe copy."""

    __slots__ = ("_s",)

    def __init__(self, kernel_state):
        self._s = kernel_state

    @property
    def k(self) -> int:
        return self._s.k

    @property
    def h(self) -> float | None:
        return self._s.h

    def to_dict(self) -> dict:
        return {"kernel": self._s.to_bytes().hex()}

    @classmethod
    def from_dict(cls, d: dict) -> SensorState:
        if not isinstance(d, dict) or set(d) != {"kernel"} or not isinstance(d["kernel"], str):
            raise SensorError("a sensor state must be an object with the one key 'kernel' (hex string)")
        try:
            return cls(_io_c.SensorKernelState.from_bytes(bytes.fromhex(d["kernel"])))
        except (ValueError, _io_c.KernelError) as exc:
            raise SensorError(f"sensor state: {exc}") from None


class Sensors:
    """A set of sensor groups over one input vector x (channels in group order)."""

    def __init__(self, groups: tuple[SensorGroup, ...], seed: int = 0):
        self.groups = tuple(groups)
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2 ** 64:
            raise SensorError(f"'seed' must be an integer from 0 to 2**64 - 1, got {seed!r}")
        self.seed = seed
        self.slices = []
        i = 0
        for g in self.groups:
            self.slices.append(slice(i, i + len(g.channels)))
            i += len(g.channels)
        self.n = i
        if not self.groups or len(self.groups) > _io_c.SENSOR_GROUPS_MAX or i > MAX_CHANNELS:
            raise SensorError(f"a sensor set needs 1 to {_io_c.SENSOR_GROUPS_MAX} groups of at most {MAX_CHANNELS} "
                              f"channels in all, got {len(self.groups)} groups of {i} channels")
        try:
            self._kernel = _io_c.SensorModel([(g.name, g.channels, g.period, g.delay, g.noise_std, g.bias, g.quantum)
                                              for g in self.groups], seed)
        except _io_c.KernelError as exc:
            raise SensorError(str(exc)) from None
        self._h: float | None = None

    def initial_state(self) -> SensorState:
        return SensorState(self._kernel.initial_state())

    def set_step(self, h: float):
        """The communication step (the sample periods must be multiples of it; SensorError names the group)."""
        if h != self._h:
            for g in self.groups:
                g.steps_per_sample(h)
            self._h = h

    def check_state(self, state: SensorState):
        """SensorError unless ``state`` (e.g. deserialized) is one these sensors can have."""
        try:
            self._kernel.check_state(state._s)
        except _io_c.KernelError as exc:
            raise SensorError(str(exc)) from None

    def measure(self, state: SensorState, x) -> tuple:
        """y(t_k) for the inputs x(t_k) (all channels, group order)."""
        return self._kernel.measure(state._s, x)

    def advance(self, state: SensorState, x, h: float) -> SensorState:
        """Commit step k (inputs x(t_k)) and move to k + 1: at a group's sample instant its sample joins
        the delay line, its output is held and the next sample's noise is drawn. Mutates and returns state."""
        self.set_step(h)
        self._kernel.advance(state._s, x, h)
        return state
