"""Thrusters: configuration matrix, control allocation with limits, first-order thrust lag.

All quantities are SI, in the NED/SNAME body frame (x forward, y starboard, z down) like the plant. The
arithmetic is the C kernel ``core/c/sc_thrusters.c`` (through ``subcontact.core._io_c``), the one
implementation that the standalone Thrusters FMU compiles in too; this module keeps the Python API, the
validation with its messages and the thruster files (``vehicles/thrusters/*.toml``).

Configuration matrix (Fossen 2021, Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed.,
Sec. 11.2, eq. (11.11) ff.): thruster i at r_i (body frame) pushing along the unit axis a_i with thrust
f_i (N, > 0 forward) contributes the column

    t_i = [ a_i ; r_i x a_i ]          tau = B f,   B = [t_1 ... t_n]  (6 x n)

Allocation: given the commanded body wrench u (6), find per-thruster thrusts f within
f_min,i <= f_i <= f_max,i (asymmetric: a propeller pushes less in reverse). Methods:

* ``"pinv-clip"``: f = clip(B_W^+ u), each thruster clipped on its own. What uuv_simulator's thruster
  manager does (thruster_manager.py, compute_thruster_forces); beyond capability the wrench changes
  direction (leaks into other axes).
* ``"pinv-scale"``: f = s B_W^+ u with one common factor s in (0, 1] (the largest that keeps every
  thruster within its limit): the wrench keeps its direction and loses magnitude.
* ``"lsq"``: the box-constrained least-squares wrench
      min || Q^(1/2) (B f - u) ||^2   subject to  f_min <= f <= f_max,
  the best wrench within the limits (Q = diag(dof_weights)). With more thrusters than degrees of
  freedom the minimiser f is not unique (its wrench B f is); ties are broken by the smallest
  ||W^(1/2) f|| in a second stage (among the thrusts within the limits that make the first stage's
  wrench, the least-norm one: a least-distance problem in the null space of B W^(-1/2), solved exactly as
  Lawson and Hanson's LDP through NNLS, 1974 ch. 23), so the thrusts do not depend on the history of u.
  The first stage is a bounded-variable least-squares active-set method (Stark and Parker 1995, the
  method of scipy's ``lsq_linear(method="bvls")``) with a Tikhonov term eps ||W^(1/2) f||^2,
  eps = 1e-14 ||Q^(1/2) B||_2^2, that keeps its subproblems of full rank (the wrench moves by ~1e-10 N
  on RexROV; measured against scipy.optimize.lsq_linear in the tests), warm-started from the previous
  solution's active set. Beyond capability the least-squares wrench is not pure either: it may trade
  one axis for another (RexROV at 1.5 x the surge limit: X 5610 N with M -455 N m, residual 2728
  against 2852 for pinv-clip and 2767 for pinv-scale); only pinv-scale keeps the direction.

B_W^+ = W^(-1/2) (B W^(-1/2))^+ is the weighted pseudo-inverse (Fossen 2021 eq. (11.43); MSS
allocPseudoinverse.m): among the f with B f = u the one with the smallest f^T W f, W = diag(thruster
weights). When B_W^+ u is within the limits all three methods return it, so tau = u exactly.

Thrust dynamics: first order, T f_dot = f_cmd - f (uuv_simulator's ThrusterDynamicsFirstOrder), with
f_cmd held over a step h its exact discretisation is

    f_{k+1} = f_cmd + (f_k - f_cmd) exp(-h / T)          (T = 0: f_{k+1} = f_cmd).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import _io_c
from .errors import SubcontactError

__all__ = [
    "ThrusterError", "ThrusterSet", "Allocation", "Allocator", "ThrusterUnit", "METHODS", "MAX_THRUSTERS",
    "configuration_matrix", "axis_from_rpy", "bounded_lsq", "lag_factor", "lag_step", "wrench", "load_thrusters",
    "thruster_preset_names", "thrusters_from_mapping", "saturation_capability",
]

THRUSTER_DIR = Path(__file__).resolve().parent.parent / "vehicles" / "thrusters"
METHODS = ("pinv-clip", "pinv-scale", "lsq")
_T3 = np.diag([1.0, -1.0, -1.0])   # ROS/FLU body axes -> SNAME/FRD (a rotation by pi about x)
_FRAMES = ("ros_flu", "ned_frd")
#: thrusters in one set at most (the C kernel's fixed-size arrays)
MAX_THRUSTERS = _io_c.THRUSTERS_MAX


class ThrusterError(SubcontactError, ValueError):
    """A thruster file, parameter or allocation setting is invalid; the message names it."""


def axis_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The local x axis of a frame rotated by roll-pitch-yaw (URDF/xacro convention,
    R = R_z(yaw) R_y(pitch) R_x(roll)): R e_x = (cos y cos p, sin y cos p, -sin p)."""
    return np.array(_io_c.axis_from_rpy(roll, pitch, yaw))


def configuration_matrix(positions, axes) -> np.ndarray:
    """B (6 x n): column i = [a_i; r_i x a_i] (Fossen 2021 Sec. 11.2), any consistent frame."""
    return np.array([_io_c.column(r, a) for r, a in zip(positions, axes)]).T


@dataclass(frozen=True)
class ThrusterSet:
    """n thrusters, SNAME body frame, SI. ``B``: 6 rows of n (X Y Z K M N per unit thrust of each
    thruster); ``f_max`` > 0 >= ``f_min`` per thruster (N); ``time_constant`` per thruster (s, >= 0)."""

    name: str
    B: tuple[tuple[float, ...], ...]
    f_max: tuple[float, ...]
    f_min: tuple[float, ...]
    time_constant: tuple[float, ...]
    positions: tuple[tuple[float, float, float], ...] | None = None
    axes: tuple[tuple[float, float, float], ...] | None = None
    description: str = ""
    source: str = "<parameters>"
    sources: Mapping[str, str] = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self):
        pre = f"{self.source}: " if self.source else ""    # the FMU's parameters have no file to name
        B = np.array(self.B, dtype=float)
        if B.ndim != 2 or B.shape[0] != 6 or B.shape[1] < 1:
            raise ThrusterError(f"{pre}the configuration matrix must be 6 rows of n numbers, got shape {B.shape}")
        n = B.shape[1]
        for key in ("f_max", "f_min", "time_constant"):
            val = getattr(self, key)
            if len(val) != n or not all(isinstance(x, (int, float)) for x in val):
                raise ThrusterError(f"{pre}'{key}' must be {n} numbers (one per thruster), got {val!r}")
        if n > MAX_THRUSTERS:
            raise ThrusterError(f"{pre}{n} thrusters, at most {MAX_THRUSTERS} are supported")
        # the values (finite, f_min <= 0 <= f_max, time constants >= 0): the C kernel's check, the one the
        # standalone Thrusters FMU runs (sc_thr_init), with unit weights
        try:
            _io_c.ThrusterModel(self.B, self.f_min, self.f_max, self.time_constant, [1.0] * n, [1.0] * 6,
                                _CODES["lsq"])
        except _io_c.KernelError as exc:
            raise ThrusterError(f"{pre}{exc}") from None

    @property
    def n(self) -> int:
        return len(self.f_max)

    def matrix(self) -> np.ndarray:
        return np.array(self.B, dtype=float)

    # -- flat parameters (FMU): thruster<i>.X .. .N, .f_max, .f_min, .T ---------------------------
    def to_flat(self, n_slots: int | None = None) -> dict[str, float]:
        """Every number as ``{name: value}``; ``n_slots`` > n pads with idle thrusters (zero column,
        zero limits)."""
        n_slots = self.n if n_slots is None else n_slots
        if n_slots < self.n:
            raise ThrusterError(f"{self.source}: {self.n} thrusters do not fit in {n_slots} slots")
        B = self.matrix()
        flat: dict[str, float] = {}
        for i in range(n_slots):
            col = B[:, i] if i < self.n else np.zeros(6)
            for k, c in enumerate(WRENCH_NAMES):
                flat[f"thruster{i}.{c}"] = float(col[k])
            on = i < self.n
            flat[f"thruster{i}.f_max"] = float(self.f_max[i]) if on else 0.0
            flat[f"thruster{i}.f_min"] = float(self.f_min[i]) if on else 0.0
            flat[f"thruster{i}.T"] = float(self.time_constant[i]) if on else 0.0
        return flat


#: body wrench component names (SNAME), the rows of B
WRENCH_NAMES = ("X", "Y", "Z", "K", "M", "N")


def thrusters_from_flat(flat: Mapping[str, float], n_slots: int, name: str = "custom",
                        source: str = "<parameters>") -> ThrusterSet:
    """Inverse of :meth:`ThrusterSet.to_flat` (all slots kept; idle ones have zero column and limits)."""
    def get(k):
        if k not in flat:
            raise ThrusterError(f"{source}: missing thruster parameter '{k}'")
        return float(flat[k])
    B = [[get(f"thruster{i}.{c}") for i in range(n_slots)] for c in WRENCH_NAMES]
    return ThrusterSet(name=name, B=tuple(tuple(r) for r in B),
                       f_max=tuple(get(f"thruster{i}.f_max") for i in range(n_slots)),
                       f_min=tuple(get(f"thruster{i}.f_min") for i in range(n_slots)),
                       time_constant=tuple(get(f"thruster{i}.T") for i in range(n_slots)), source=source)


# ------------------------------------------------------------------------------------------------
# Allocation
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Allocation:
    """Result of one allocation: thrust commands f (n, N), the wrench they make tau = B f (6),
    residual = u - tau (6), and the fraction of the (active) thrusters at a limit."""

    f: tuple[float, ...]
    tau: tuple[float, ...]
    residual: tuple[float, ...]
    saturated_fraction: float


def _vector(x, n, what) -> np.ndarray:
    a = np.asarray(x, dtype=float).ravel()
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ThrusterError(f"'{what}' must be {n} finite numbers, got {x!r}")
    return a


_CODES = {name: code for code, name in enumerate(METHODS)}


class Allocator:
    """Maps a commanded wrench u to thrusts within limits by ``method`` (one of METHODS).

    ``thruster_weights`` (n, > 0): W of the weighted pseudo-inverse (and of the lsq tie-break);
    ``dof_weights`` (6, > 0): Q of the lsq residual (e.g. favour the contact-normal axis).
    """

    def __init__(self, thrusters: ThrusterSet, method: str | int = "lsq", thruster_weights=None, dof_weights=None):
        # ``method`` is a name of METHODS or its code (the Thrusters FMU's 'allocation' parameter: 0, 1, 2); a
        # code the kernel does not know is refused by the kernel's check, as in the standalone FMU
        if isinstance(method, int) and not isinstance(method, bool):
            code, method = method, (METHODS[method] if 0 <= method < len(METHODS) else str(method))
        elif method in METHODS:
            code = _CODES[method]
        else:
            raise ThrusterError(f"allocation method must be one of {', '.join(METHODS)}, got {method!r}")
        self.thrusters = thrusters
        self.method = method
        n = thrusters.n
        w = np.ones(n) if thruster_weights is None else _vector(thruster_weights, n, "thruster_weights")
        q = np.ones(6) if dof_weights is None else _vector(dof_weights, 6, "dof_weights")
        self.B = thrusters.matrix()
        self.lo = np.array(thrusters.f_min, dtype=float)
        self.hi = np.array(thrusters.f_max, dtype=float)
        try:
            self._model = _io_c.ThrusterModel(thrusters.B, thrusters.f_min, thrusters.f_max,
                                              thrusters.time_constant, w.tolist(), q.tolist(), code)
        except _io_c.KernelError as exc:    # the weights' and the method's checks are the kernel's
            raise ThrusterError(f"{thrusters.source}: {exc}" if thrusters.source else str(exc)) from None
        self.active = np.array(self._model.active)
        #: weighted pseudo-inverse B_W^+ = W^-1/2 (B W^-1/2)^+ (n x 6)
        self.B_pinv = np.array(self._model.B_pinv)
        self.full_rank = self._model.full_rank

    def allocate(self, u) -> Allocation:
        try:
            f, tau, residual, frac = self._model.allocate(u if type(u) in (tuple, list) else
                                                          np.asarray(u, dtype=float).ravel().tolist())
        except _io_c.KernelInputError:
            raise ThrusterError(f"'u' must be 6 finite numbers, got {u!r}") from None
        except _io_c.KernelError as exc:
            raise ThrusterError(str(exc)) from None
        except (TypeError, ValueError):     # not numbers
            raise ThrusterError(f"'u' must be 6 finite numbers, got {u!r}") from None
        return Allocation(f=f, tau=tau, residual=residual, saturated_fraction=frac)

    def unit(self) -> ThrusterUnit:
        """A thruster set's state with this allocation (the Thrusters FMU's behaviour)."""
        return ThrusterUnit(self)


class ThrusterUnit:
    """The thrusters' state f (after the lag) driven by commands u through an :class:`Allocator`: what
    the Thrusters FMU does. ``outputs(u)`` at the current instant, ``step(u, h)`` holds the allocation of u
    over h; ``steady_start``: before the first step the thrusts are the allocation's (no start-up
    transient). The state is plain data (``get_state`` / ``set_state``: bytes)."""

    def __init__(self, allocator: Allocator, steady_start: bool = False):
        self.allocator = allocator
        self.steady_start = bool(steady_start)
        self._unit = _io_c.ThrusterUnit(allocator._model)

    def outputs(self, u) -> tuple[tuple, tuple, Allocation]:
        """(tau = B f, f, the allocation of u)."""
        try:
            tau, f, f_cmd, tau_cmd, residual, frac = self._unit.outputs(u, self.steady_start)
        except _io_c.KernelError as exc:
            raise ThrusterError(str(exc)) from None
        return tau, f, Allocation(f=f_cmd, tau=tau_cmd, residual=residual, saturated_fraction=frac)

    def step(self, u, h: float):
        try:
            self._unit.step(u, h, self.steady_start)
        except _io_c.KernelError as exc:
            raise ThrusterError(str(exc)) from None

    @property
    def f(self) -> tuple:
        return self._unit.f

    def get_state(self) -> bytes:
        return self._unit.get_state()

    def set_state(self, data: bytes, same_model: bool = True):
        """Restore a state of :meth:`get_state`; ``same_model=False``: it came from another allocator (its
        cached allocation is dropped)."""
        try:
            self._unit.set_state(bytes(data))
        except _io_c.KernelError as exc:
            raise ThrusterError(str(exc)) from None
        if not same_model:
            self._unit.forget()


def bounded_lsq(A, b, lo, hi, x0=None) -> np.ndarray:
    """min ||A x - b|| subject to lo <= x <= hi, for A of full column rank (unique solution): the
    allocation's first stage (bounded-variable least squares, Stark and Parker 1995); ``x0`` warm-starts it
    (its variables at a bound start held there; any feasible start gives the same solution)."""
    try:
        return np.array(_io_c.bvls(np.asarray(A, dtype=float).tolist(), np.asarray(b, dtype=float).tolist(),
                                   np.asarray(lo, dtype=float).tolist(), np.asarray(hi, dtype=float).tolist(),
                                   None if x0 is None else np.asarray(x0, dtype=float).tolist()))
    except _io_c.KernelError as exc:
        raise ThrusterError(str(exc)) from None


def saturation_capability(thrusters: ThrusterSet, axis: int, method: str, sign: float = 1.0) -> float:
    """Largest pure wrench along body axis ``axis`` (0..5: X..N, direction ``sign``) that ``method``
    delivers exactly (|residual| <= 1e-9 of it), found by bisection on the command's magnitude.
    pinv-scale and pinv-clip: min_i limit_i / |(B_W^+ e)_i|; lsq: the largest pure wrench within the
    box (a linear programme's optimum)."""
    alloc = Allocator(thrusters, method)
    e = np.zeros(6)
    e[axis] = sign
    lo, hi = 0.0, float(np.abs(alloc.hi - alloc.lo).sum()) * float(np.abs(alloc.B).max()) + 1.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        res = alloc.allocate(mid * e).residual
        if max(abs(c) for c in res) <= 1e-9 * mid:
            lo = mid
        else:
            hi = mid
    return lo


# ------------------------------------------------------------------------------------------------
# First-order lag
# ------------------------------------------------------------------------------------------------

def lag_factor(h: float, T: float) -> float:
    """exp(-h/T), the weight of the old thrust after a step h (0 for T = 0: no lag)."""
    return _io_c.lag_factor(h, T)


def wrench(B_rows, f) -> tuple:
    """tau = B f for B given as 6 row tuples (the delivered wrench of thrusts f), each row summed left to
    right from 0.0."""
    return _io_c.wrench(B_rows, f)


def lag_step(f, f_cmd, factors):
    """f_{k+1} = f_cmd + (f_k - f_cmd) exp(-h/T) per thruster (``factors`` from :func:`lag_factor`)."""
    return _io_c.lag_step(f, f_cmd, factors)


# ------------------------------------------------------------------------------------------------
# Loading data files (subcontact/vehicles/thrusters/*.toml)
# ------------------------------------------------------------------------------------------------

def thruster_preset_names() -> list[str]:
    return sorted(p.stem for p in THRUSTER_DIR.glob("*.toml"))


def load_thrusters(name_or_path: str | Path = "rexrov") -> ThrusterSet:
    """A thruster set by preset name ("rexrov", "bluerov2_heavy") or TOML file path."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = THRUSTER_DIR / f"{name_or_path}.toml"
        if not path.is_file():
            raise ThrusterError(f"unknown thruster preset '{name_or_path}'; available: "
                                f"{', '.join(thruster_preset_names())}")
    from .textfile import InputFileError, load_toml
    try:
        data = load_toml(path)
    except InputFileError as exc:
        raise ThrusterError(f"{path}: {'thruster file not found' if 'not found' in str(exc) else exc}") from None
    return thrusters_from_mapping(data, source=str(path))


_TOP = {"name", "description", "vehicle", "source_frame", "deg_to_rad", "f_max", "f_min", "time_constant",
        "thruster", "matrix"}
_PER = {"position", "rpy_deg", "axis", "f_max", "f_min", "time_constant"}


def _number(d, key, where, src, default=None):
    if key not in d:
        if default is None:
            raise ThrusterError(f"{src}: missing key '{where}{key}'")
        return default
    x = d[key]
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise ThrusterError(f"{src}: '{where}{key}' must be a finite number, got {x!r}")
    return float(x)


def _numbers(d, key, n, where, src):
    x = d.get(key)
    if (not isinstance(x, list) or len(x) != n
            or any(isinstance(c, bool) or not isinstance(c, (int, float)) for c in x)):
        raise ThrusterError(f"{src}: '{where}{key}' must be a list of {n} numbers, got {x!r}")
    return [float(c) for c in x]


def thrusters_from_mapping(data: Mapping, source: str = "<mapping>") -> ThrusterSet:
    """Build a ThrusterSet from a parsed thruster file: either ``[[thruster]]`` entries (position and
    rpy_deg or axis, in ``source_frame``) or a ``matrix`` (6 rows X..N, one column per thruster)."""
    src = source
    bad = sorted(set(data) - _TOP)
    if bad:
        raise ThrusterError(f"{src}: unknown key(s) {', '.join(bad)}; allowed: {', '.join(sorted(_TOP))}")
    frame = data.get("source_frame", "ned_frd")
    if frame not in _FRAMES:
        raise ThrusterError(f"{src}: 'source_frame' must be one of {', '.join(_FRAMES)}, got {frame!r}")
    T3 = _T3 if frame == "ros_flu" else np.eye(3)
    d2r = _number(data, "deg_to_rad", "", src, math.pi / 180.0)
    f_max0 = data.get("f_max")
    f_min0 = data.get("f_min")
    T0 = data.get("time_constant")
    if ("thruster" in data) == ("matrix" in data):
        raise ThrusterError(f"{src}: needs exactly one of '[[thruster]]' entries or 'matrix'")
    positions = axes = None
    if "thruster" in data:
        entries = data["thruster"]
        if not isinstance(entries, list) or not entries or not all(isinstance(e, dict) for e in entries):
            raise ThrusterError(f"{src}: 'thruster' must be an array of tables ([[thruster]])")
        pos, ax, fmax, fmin, tc = [], [], [], [], []
        for i, e in enumerate(entries):
            where = f"thruster[{i}]."
            extra = sorted(set(e) - _PER)
            if extra:
                raise ThrusterError(f"{src}: unknown key(s) {', '.join(where + k for k in extra)}; "
                                    f"allowed: {', '.join(sorted(_PER))}")
            r = np.array(_numbers(e, "position", 3, where, src))
            if ("rpy_deg" in e) == ("axis" in e):
                raise ThrusterError(f"{src}: '{where}' needs exactly one of 'rpy_deg' or 'axis'")
            if "rpy_deg" in e:
                a = axis_from_rpy(*(d2r * c for c in _numbers(e, "rpy_deg", 3, where, src)))
            else:
                a = np.array(_numbers(e, "axis", 3, where, src))
                norm = float(np.linalg.norm(a))
                if not norm > 0.0:
                    raise ThrusterError(f"{src}: '{where}axis' must not be zero")
                a = a / norm
            pos.append(tuple((T3 @ r).tolist()))
            ax.append(tuple((T3 @ a).tolist()))
            fmax.append(_number(e, "f_max", where, src, None if f_max0 is None else _number(data, "f_max", "", src)))
            fmin.append(_number(e, "f_min", where, src, None if f_min0 is None else _number(data, "f_min", "", src)))
            tc.append(_number(e, "time_constant", where, src,
                              None if T0 is None else _number(data, "time_constant", "", src)))
        positions, axes = tuple(pos), tuple(ax)
        B = configuration_matrix(positions, axes)
    else:
        rows = data["matrix"]
        if not isinstance(rows, list) or len(rows) != 6 or not all(isinstance(r, list) for r in rows):
            raise ThrusterError(f"{src}: 'matrix' must be 6 rows (X Y Z K M N) of one number per thruster")
        n = len(rows[0])
        B = np.array([_numbers({"row": r}, "row", n, f"matrix[{k}].", src) for k, r in enumerate(rows)])
        if frame == "ros_flu":
            B = np.diag([1.0, -1.0, -1.0, 1.0, -1.0, -1.0]) @ B
        fmax = [_number(data, "f_max", "", src)] * n
        fmin = [_number(data, "f_min", "", src)] * n
        tc = [_number(data, "time_constant", "", src)] * n
    return ThrusterSet(name=str(data.get("name", Path(source).stem)), description=str(data.get("description", "")),
                       B=tuple(tuple(float(c) for c in row) for row in B), f_max=tuple(fmax), f_min=tuple(fmin),
                       time_constant=tuple(tc), positions=positions, axes=axes, source=src)
