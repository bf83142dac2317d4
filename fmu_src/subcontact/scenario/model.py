"""What a scenario is, once read: the frozen dataclasses the loader makes (Scenario, its runs, its
system of components and connections) and the names and bounds of the schema (scenarios/README.md)."""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .. import registry
from ..core.contact import Wall
from ..core.current import Current
from ..core.reference import Reference
from ..core.vehicle import VehicleParams
from ..reader import InputError

if TYPE_CHECKING:
    from ..core.control import PDGains, SlidingPDGains

__all__ = ["ScenarioError", "ComponentSpec", "ConnectionSpec", "SystemSpec", "RunSpec", "Scenario", "DictOverride",
           "CONTROLLERS", "SLIDING_FORCE_LOOP", "BUILTIN_FMUS", "ROLES", "SLIDING_GAINS", "PD_GAINS", "CHANNELS",
           "ANGLES", "ALGORITHMS", "MAX_DESCRIPTION", "MAX_LABEL", "MAX_NAME", "MAX_RESULT_BYTES", "PITCH_LIMIT",
           "BUILDING"]

#: run.controller value -> controller model (registry.py)
CONTROLLERS = dict(registry.CONTROLLERS)
#: controllers whose force loop is the sliding PD's (the sampled force-loop bound applies)
SLIDING_FORCE_LOOP = ("sliding_pd", "approach_push")
#: our FMUs, by model name (built from the sources into the FMU directory; registry.py lists them)
BUILTIN_FMUS = registry.MODELS
#: roles of the paper loop (docs/interfaces.md): the runner sets the scenario's values on these
ROLES = ("reference", "controller", "plant")
SLIDING_GAINS = ("alpha", "beta", "gamma1", "gamma2", "k_d", "sigma", "eta", "mu")
PD_GAINS = ("k_p", "k_d", "sigma", "alpha")
CHANNELS = ("x", "y", "z", "phi", "theta", "psi", "lambda")
ANGLES = ("phi", "theta", "psi")
ALGORITHMS = ("gauss-seidel", "jacobi")

#: bounds on texts that end up in figures and tables (matplotlib lays out every character)
MAX_DESCRIPTION = 500
MAX_LABEL = 80
MAX_NAME = 100
#: a run's recorded samples at most (64 columns of doubles per row)
MAX_RESULT_BYTES = 4 * 2**30
PITCH_LIMIT = math.radians(89.0)

#: set while the loader constructs a Scenario (Scenario.__post_init__ refuses construction otherwise)
BUILDING = threading.local()


class ScenarioError(InputError):
    """Invalid scenario: one line per problem, each naming the file (or the ``--set`` that gave the
    value), the key and the problem (at most ~2000 characters a line: echoed values are shortened)."""


@dataclass(frozen=True)
class ComponentSpec:
    """One component of a system: a name (no '.'), an FMU (one of BUILTIN_FMUS, or the absolute path
    of a .fmu file, which is only read), an optional role, and parameter values by variable name."""

    name: str
    fmu: str
    role: str | None = None
    parameters: Mapping[str, Any] = field(default_factory=dict)   # a plain dict: Scenario objects pickle
    #: communication step of this component, s (an integer multiple of experiment.step; None: that step).
    #: docs/multirate.md
    step: float | None = None
    #: the FMI version of our FMU (2 or 3: build/fmus or build/fmus3; None: not given, 2, or in a run's
    #: replacement the replaced component's); a user's .fmu file has its own
    fmi: int | None = None

    @property
    def builtin(self) -> bool:
        return not self.fmu.endswith(".fmu")


@dataclass(frozen=True)
class ConnectionSpec:
    """``src`` -> ``dst`` ("component.variable"; a base name such as "plant.q" expands over q.x..q.psi).
    ``delayed``: read before the source's inputs are set at each step (tears an algebraic loop);
    ``optional``: dropped when either side lacks the variable (the default system's optional signals)."""

    src: str
    dst: str
    delayed: bool = False
    optional: bool = False


@dataclass(frozen=True)
class SystemSpec:
    components: tuple[ComponentSpec, ...]
    connections: tuple[ConnectionSpec, ...]
    unconnected: tuple[str, ...] = ()
    source: str = "paper_loop"       # where it came from: "paper_loop" (the default), a file, or "inline"

    def component(self, role: str) -> ComponentSpec | None:
        for c in self.components:
            if c.role == role:
                return c
        return None

    def with_components(self, replacements) -> SystemSpec:
        """The system with each replacement put in place of the component of the same role."""
        comps = list(self.components)
        for rep in replacements:
            for i, c in enumerate(comps):
                if c.role == rep.role:
                    fmi = rep.fmi if rep.fmi is not None else (c.fmi if not rep.fmu.endswith(".fmu") else None)
                    comps[i] = ComponentSpec(c.name, rep.fmu, c.role, rep.parameters, c.step, fmi)
                    break
        return SystemSpec(tuple(comps), self.connections, self.unconnected, self.source)

    def to_dict(self) -> dict:
        return {"source": self.source,
                "components": [{"name": c.name, "fmu": c.fmu, "role": c.role, "parameters": dict(c.parameters),
                                **({"step": c.step} if c.step is not None else {}),
                                **({"fmi": c.fmi} if c.fmi is not None else {})}
                               for c in self.components],
                "connections": [{"from": c.src, "to": c.dst, "delayed": c.delayed, "optional": c.optional}
                                for c in self.connections],
                "unconnected": list(self.unconnected)}


@dataclass(frozen=True)
class RunSpec:
    name: str
    controller: str                 # "sliding_pd" | "pd" (our controllers, with gains) | "fmu" (a user's)
    label: str
    gains: SlidingPDGains | PDGains | None     # None: a user's controller (controller = "fmu")
    style: str = "-"
    components: tuple[ComponentSpec, ...] = ()    # replacements by role (controller, plant, reference)


@dataclass(frozen=True)
class Scenario:
    path: Path
    name: str
    description: str
    start: float
    stop: float
    step: float
    algorithm: str
    decimation: int
    allow_unstable_step: bool
    vehicle: VehicleParams
    vehicle_preset: str
    vehicle_overrides: dict
    wall: Wall
    q0: tuple[float, ...]
    v0: tuple[float, ...]
    reference: Reference
    runs: tuple[RunSpec, ...]
    transient: float = 0.5
    figures: bool = True
    overrides: tuple = ()
    current: Current = Current()
    raw: dict = field(default_factory=dict, compare=False)
    system: SystemSpec | None = None     # None: the default system (systems/paper_loop.toml)
    timeout: float | None = None         # wall-clock limit of each run [s] (None: none)

    def __post_init__(self):
        if not getattr(BUILDING, "active", False):
            raise TypeError("a Scenario is made by load_scenario, scenario_from_data or with_overrides "
                            "(which validate it); dataclasses.replace or Scenario(...) would bypass the checks")

    def system_of(self, run: RunSpec) -> SystemSpec:
        """The system one run co-simulates: the scenario's (or the default) with the run's replacements."""
        return (self.system or DEFAULT_SYSTEM[0]()).with_components(run.components)

    def resolved(self) -> dict:
        """The scenario as resolved (SI units), for metadata.json."""
        def prof(p):
            return {"kind": p.kind, "value": p.value, "amplitude": p.amplitude, "t0": p.t0,
                    "duration": p.duration, "period": p.period, "phase": p.phase}
        return {
            "name": self.name, "description": self.description, "file": str(self.path),
            "overrides": list(self.overrides),
            "experiment": {"start": self.start, "stop": self.stop, "step": self.step,
                           "algorithm": self.algorithm, "decimation": self.decimation,
                           "allow_unstable_step": self.allow_unstable_step,
                           **({"timeout": self.timeout} if self.timeout is not None else {})},
            "vehicle": {"preset": self.vehicle_preset, "overrides": self.vehicle_overrides,
                        "parameters": self.vehicle.to_flat()},
            "wall": {"n": self.wall.n, "d": self.wall.d, "r_c": self.wall.r_c, "P": self.wall.P,
                     "D": self.wall.D, "mode": self.wall.mode, "mu_s": self.wall.mu_s, "mu_d": self.wall.mu_d,
                     "v_eps": self.wall.v_eps, "v_stribeck": self.wall.v_stribeck, "stiffness": self.wall.k,
                     "exponent": self.wall.exponent, "restitution": self.wall.restitution,
                     **({"surface": self.wall.surface, "center": self.wall.center, "axis": self.wall.axis,
                         "radius": self.wall.radius} if self.wall.surface != "plane" else {}),
                     **({"semi_axes": self.wall.semi_axes} if self.wall.surface == "hull" else {})},
            "current": {"velocity": self.current.velocity, "tau": self.current.tau, "sigma": self.current.sigma,
                        "seed": self.current.seed, "interval": self.current.interval},
            "initial": {"q": self.q0, "v": self.v0},
            "reference": {ch: prof(p) for ch, p in zip(CHANNELS, tuple(self.reference.q) + (self.reference.lam,))},
            "runs": [{"name": r.name, "controller": r.controller, "label": r.label, "style": r.style,
                      "gains": ({k: v for k, v in r.gains.__dict__.items()} if r.gains is not None else None),
                      "system": self.system_of(r).to_dict()} for r in self.runs],
            "outputs": {"transient": self.transient, "figures": self.figures},
        }


#: the function that gives the default system (systems/paper_loop.toml): scenario/systems.py registers it
#: when the package is imported (it reads system files, which need this module's dataclasses)
DEFAULT_SYSTEM: list = []


class DictOverride(str):
    """An override that came as a dict entry (``Scenario.with_overrides``, the API's ``overrides=``),
    recorded as ``KEY=repr(value)`` like a ``--set`` and named as a dict entry in messages."""

    __slots__ = ()

    def shown(self) -> str:
        key, _, value = self.partition("=")
        return f"overrides[{key.strip()!r}] = {value}"


