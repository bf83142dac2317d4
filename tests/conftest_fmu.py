"""Helpers for the FMU test suite (tests/test_fmu_*.py). Not a conftest: the test modules import it.

* ``BuiltFmus``: what the ``fmus`` session fixture of tests/conftest.py returns: the directory of our FMUs
  (registry.py), built once per test session from the current sources, with one extraction per FMU kept
  for the whole session (for fmpy ``FMU2Slave``).
* ``FmiLog``: an FMI logger callback that records (status, category, message).
* ``Slave``: a thin wrapper over fmpy's ``FMU2Slave`` addressing variables by name.
* the closed-loop wiring and the paper set-point objects of the core, used as independent references.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from subcontact.registry import MODELS, ROLES

#: the FMUs of the paper loop (those with a role: plant, controllers, reference), in build order
LOOP_MODELS = tuple(ROLES)

CONTROLLERS = ("SlidingPDController", "PDController")
H = 5e-5                                    # the paper's communication step
Q = ("x", "y", "z", "phi", "theta", "psi")
V = ("u", "v", "w", "p", "q", "r")
U = ("X", "Y", "Z", "K", "M", "N")
FC = ("fx", "fy", "fz", "mx", "my", "mz")
THETA0 = math.radians(5.0)                  # paper set-point initial pitch
PLANT_U = {"u.X": -300.0, "u.Y": 0.0, "u.Z": 500.0, "u.K": 0.0, "u.M": -50.0, "u.N": 0.0}

STATUS_OK, STATUS_WARNING, STATUS_DISCARD, STATUS_ERROR, STATUS_FATAL = 0, 1, 2, 3, 4

VENV_PYTHON = sys.executable


# ------------------------------------------------------------------------------------------------
# The session's FMUs (built once by the ``fmus`` fixture of tests/conftest.py)
# ------------------------------------------------------------------------------------------------

#: (directory, model) -> (unzip directory, fmpy ModelDescription), one extraction per FMU per session
_UNZIPPED: dict[tuple[str, str], tuple[str, object]] = {}
#: where this process extracts the session's FMUs (set by the ``fmus`` fixture to a directory of this
#: test process: pytest-xdist's workers share the FMUs, not their extractions); None: beside the FMUs
UNZIP_ROOT: Path | None = None


class BuiltFmus(type(Path())):
    """The directory of the session's FMUs: a Path (``fmus / "Sensors.fmu"``, ``--fmus str(fmus)``) that
    also names each model's FMU (``path``) and extracts each FMU once per session (``unzip``).

    It keeps no state of its own (paths derived from it are of this class too), and pickles as a plain
    Path so that worker processes never need this module."""

    __slots__ = ()

    @property
    def dir(self) -> Path:
        return Path(self)

    @property
    def path(self) -> dict[str, Path]:
        return {m: Path(self) / f"{m}.fmu" for m in MODELS}

    def unzip(self, model: str) -> tuple[str, object]:
        """(unzip directory, fmpy ModelDescription), extracted once and kept for the session."""
        key = (str(self), model)
        if key not in _UNZIPPED:
            from fmpy import extract, read_model_description
            fmu = str(self.path[model])
            root = UNZIP_ROOT if UNZIP_ROOT is not None else Path(self) / "_unzipped"
            _UNZIPPED[key] = (str(extract(fmu, unzipdir=root / model)), read_model_description(fmu))
        return _UNZIPPED[key]

    def __reduce__(self):
        return (Path, (str(self),))


# ------------------------------------------------------------------------------------------------
# fmpy helpers
# ------------------------------------------------------------------------------------------------

class FmiLog:
    """FMI 2 callbacks whose logger records every message (FINDINGS.md section 1). Through
    subcontact.cosim.fmilog, as the master's: fmpy's logger proxy is one pointer for the process, and a
    per-test ctypes callback freed after its test would be called by later tests' instances."""

    def __init__(self):
        from subcontact.cosim.fmilog import LogCallbacks

        self.messages: list[tuple[int, str, str]] = []
        self._cb = LogCallbacks(self._log)
        self.callbacks = self._cb.struct          # keep alive as long as the instances using it

    def _log(self, instance, status, category, message):
        self.messages.append((int(status), category, message))

    def with_status(self, *statuses) -> list[str]:
        return [m for s, _, m in self.messages if s in statuses]

    def text(self) -> str:
        return "\n".join(f"[{s}] {c}: {m}" for s, c, m in self.messages)

    def clear(self):
        self.messages.clear()


class Slave:
    """fmpy FMU2Slave on a session-extracted FMU, with variables addressed by name."""

    def __init__(self, fmus: BuiltFmus, model: str, name: str = "inst", log: FmiLog | None = None):
        from fmpy.fmi2 import FMU2Slave
        ud, md = fmus.unzip(model)
        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}
        self.log = log
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=ud, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        self.inputs = [v.name for v in md.modelVariables if v.causality == "input"]
        self.initialized = False

    def instantiate(self):
        if self.log is not None:
            self.fmu.instantiate(callbacks=self.log.callbacks, loggingOn=True)
        else:
            self.fmu.instantiate()
        return self

    def setup(self, start_values: dict | None = None, t0: float = 0.0, exit_init: bool = True):
        self.fmu.setupExperiment(startTime=t0)
        self.fmu.enterInitializationMode()
        if start_values:
            self.set(start_values)
        if exit_init:
            self.fmu.exitInitializationMode()
            self.initialized = True
        return self

    def set(self, values: dict):
        reals = {k: v for k, v in values.items() if self.vars[k].type == "Real"}
        ints = {k: v for k, v in values.items() if self.vars[k].type == "Integer"}
        if reals:
            self.fmu.setReal([self.vars[k].valueReference for k in reals], [float(v) for v in reals.values()])
        if ints:
            self.fmu.setInteger([self.vars[k].valueReference for k in ints], [int(v) for v in ints.values()])

    def get(self, names) -> list[float]:
        return self.fmu.getReal([self.vars[n].valueReference for n in names])

    def free(self, terminate: bool = True):
        """fmi2Terminate (when asked and the instance was initialized: FMI 2.0 allows it only after
        initialization) and fmi2FreeInstance."""
        if terminate and self.initialized:
            self.fmu.terminate()
        self.fmu.freeInstance()


# ------------------------------------------------------------------------------------------------
# Closed loop: wiring and the independent (core) reference
# ------------------------------------------------------------------------------------------------

def loop_connections(ctrl: str = "ctrl", ref: str = "ref", plant: str = "plant", drive: bool = True):
    """(src, dst) pairs "instance.variable" of reference -> controller <- plant (-> plant if drive)."""
    con = []
    for n in Q:
        con += [(f"{ref}.q_d.{n}", f"{ctrl}.q_d.{n}"), (f"{ref}.q_dot_d.{n}", f"{ctrl}.q_dot_d.{n}"),
                (f"{plant}.q.{n}", f"{ctrl}.q.{n}")]
    con += [(f"{plant}.v.{n}", f"{ctrl}.v.{n}") for n in V]
    con += [(f"{plant}.lambda", f"{ctrl}.lambda"), (f"{ref}.lambda_d", f"{ctrl}.lambda_d")]
    if drive:
        con += [(f"{ctrl}.u.{n}", f"{plant}.u.{n}") for n in U]
    return con


def paper_core():
    """(vehicle, wall, reference, x0) of the paper set-point case, from the core (no FMU)."""
    from subcontact.core.contact import Wall
    from subcontact.core.reference import Profile, Reference
    from subcontact.core.vehicle import load_vehicle
    veh = load_vehicle("rexrov")
    wall = Wall()
    ref = Reference(q=(Profile(value=2.0), Profile(), Profile(value=1.5), Profile(), Profile(), Profile()),
                    lam=Profile(value=170.0))
    x0 = (2.0, 0.0, 1.0, 0.0, THETA0, 0.0) + (0.0,) * 6
    return veh, wall, ref, x0


def core_law(model: str, veh, wall, M_hat=None):
    from subcontact.core.control import PD, PDGains, SlidingPD, SlidingPDGains
    M_hat = veh.M_hat() if M_hat is None else M_hat
    if model == "SlidingPDController":
        return SlidingPD(SlidingPDGains(M_hat=M_hat), wall)
    if model == "PDController":
        return PD(PDGains(M_hat=M_hat), wall)
    raise KeyError(model)


def controller_inputs(t: float) -> dict[str, float]:
    """Smooth, realistic controller inputs near the paper set-point (measurements and references)."""
    w = 2.0 * math.pi
    q = (2.0, 1e-4 * math.sin(w * 20 * t), 1.0 + 0.5 * t, 0.01 * math.sin(w * 10 * t),
         THETA0 - 0.2 * t, 1e-3 * t)
    v = (0.01 * math.cos(w * 5 * t), 1e-4 * math.cos(w * 20 * t), 0.5, 0.001, -0.2, 1e-3)
    d = {f"q.{n}": x for n, x in zip(Q, q)}
    d.update({f"v.{n}": x for n, x in zip(V, v)})
    # mean force error -10 N: the force integral S_F drifts away from 0, so that no sign function of the
    # law sits on a rounding-level zero (fmpy passes step sizes (k+1)h - kh, not exactly h)
    d["lambda"] = 160.0 + 40.0 * math.sin(w * 50 * t)
    d.update({f"q_d.{n}": x for n, x in zip(Q, (2.0, 0.0, 1.5, 0.0, 0.0, 0.0))})
    d.update({f"q_dot_d.{n}": 0.0 for n in Q})
    d["lambda_d"] = 170.0
    return d


def rel_err(a, b) -> float:
    """max |a - b| / max |b| (0 when both are all zero)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = float(np.max(np.abs(a - b))) if a.size else 0.0
    m = float(np.max(np.abs(b))) if b.size else 0.0
    if m == 0.0:
        return 0.0 if d == 0.0 else math.inf
    return d / m


def site_packages() -> list[str]:
    import sysconfig
    paths = sysconfig.get_paths()
    return sorted({paths["purelib"], paths["platlib"]})


def run_python(code: str, *args, timeout: float = 120.0, no_site: bool = False, cwd=None):
    """Run ``code`` in a fresh interpreter of the venv; returns (CompletedProcess, parsed last JSON line).

    With no_site the interpreter runs with -S (no site-packages, no .pth hooks such as the editable
    install's), and the code itself must extend sys.path.
    """
    import json
    import subprocess
    cmd = [VENV_PYTHON] + (["-S"] if no_site else []) + ["-c", code] + [str(a) for a in args]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=cwd)
    result = None
    for line in reversed(proc.stdout.strip().splitlines()):
        if line.startswith("{"):
            try:
                result = json.loads(line)
            except ValueError:
                continue
            break
    return proc, result
