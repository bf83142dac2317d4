"""Thrusters: configuration matrix, control allocation with limits, first-order thrust lag.

All quantities are SI, in the NED/SNAME body frame (x forward, y starboard, z down) like the plant.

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
  ||W^(1/2) f|| in a second stage (:func:`least_norm_tie_break`: among the thrusts within the limits
  that make the first stage's wrench, the least-norm one, a least-distance problem solved exactly), so
  the thrusts do not depend on the history of u. The first stage is a bounded-variable least-squares
  active-set method (Stark and Parker 1995, the method of scipy's ``lsq_linear(method="bvls")``) with
  a Tikhonov term eps ||W^(1/2) f||^2, eps = 1e-14 ||Q^(1/2) B||_2^2, that keeps its subproblems of full
  rank (the wrench moves by ~1e-10 N on RexROV; measured against scipy.optimize.lsq_linear in the
  tests), warm-started from the previous solution's active set (it may stop anywhere on the optimal
  face: the tolerance of its optimality test exceeds the Tikhonov term's gradient); hand-written because it runs at every change of u inside the FMU (RexROV, a saturated
  trajectory: ~50-100 us per allocation against ~120-430 us for scipy's lsq_linear, noisy shared
  machine). Beyond capability the least-squares wrench is not pure either: it may trade one axis for
  another (RexROV at 1.5 x the surge limit: X 5610 N with M -455 N m, residual 2728 against 2852 for
  pinv-clip and 2767 for pinv-scale); only pinv-scale keeps the direction.

B_W^+ = W^(-1/2) (B W^(-1/2))^+ is the weighted pseudo-inverse (Fossen 2021 eq. (11.43); MSS
allocPseudoinverse.m): among the f with B f = u the one with the smallest f^T W f, W = diag(thruster
weights). When B_W^+ u is within the limits all three methods return it, so tau = u exactly.

Thrust dynamics: first order, T f_dot = f_cmd - f (uuv_simulator's ThrusterDynamicsFirstOrder), with
f_cmd held over a step h its exact discretisation is

    f_{k+1} = f_cmd + (f_k - f_cmd) exp(-h / T)          (T = 0: f_{k+1} = f_cmd).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from .errors import SubcontactError

try:
    import cython
except ImportError:  # pure Python without Cython installed
    from . import _cython_pure as cython

__all__ = [
    "ThrusterError", "ThrusterSet", "Allocation", "Allocator", "METHODS", "configuration_matrix",
    "axis_from_rpy", "bounded_lsq", "lag_factor", "lag_step", "wrench", "load_thrusters", "thruster_preset_names",
    "thrusters_from_mapping", "saturation_capability",
]

THRUSTER_DIR = Path(__file__).resolve().parent.parent / "vehicles" / "thrusters"
METHODS = ("pinv-clip", "pinv-scale", "lsq")
_T3 = np.diag([1.0, -1.0, -1.0])   # ROS/FLU body axes -> SNAME/FRD (a rotation by pi about x)
_FRAMES = ("ros_flu", "ned_frd")
#: relative size of the lsq tie-break term (see the module docstring)
LSQ_EPS = 1e-14


class ThrusterError(SubcontactError, ValueError):
    """A thruster file, parameter or allocation setting is invalid; the message names it."""


def axis_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The local x axis of a frame rotated by roll-pitch-yaw (URDF/xacro convention,
    R = R_z(yaw) R_y(pitch) R_x(roll)): R e_x = (cos y cos p, sin y cos p, -sin p)."""
    cp = math.cos(pitch)
    return np.array([math.cos(yaw) * cp, math.sin(yaw) * cp, -math.sin(pitch)])


def configuration_matrix(positions, axes) -> np.ndarray:
    """B (6 x n): column i = [a_i; r_i x a_i] (Fossen 2021 Sec. 11.2), any consistent frame."""
    cols = []
    for r, a in zip(positions, axes):
        a = np.asarray(a, dtype=float)
        cols.append(np.concatenate([a, np.cross(np.asarray(r, dtype=float), a)]))
    return np.array(cols).T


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
        src = self.source
        B = np.array(self.B, dtype=float)
        if B.ndim != 2 or B.shape[0] != 6 or B.shape[1] < 1 or not np.all(np.isfinite(B)):
            raise ThrusterError(f"{src}: the configuration matrix must be 6 rows of n finite numbers, "
                                f"got shape {B.shape}")
        n = B.shape[1]
        for key in ("f_max", "f_min", "time_constant"):
            val = getattr(self, key)
            if len(val) != n or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in val):
                raise ThrusterError(f"{src}: '{key}' must be {n} finite numbers (one per thruster), got {val!r}")
        for i, (lo, hi, T) in enumerate(zip(self.f_min, self.f_max, self.time_constant)):
            if not (lo <= 0.0 <= hi):
                raise ThrusterError(f"{src}: thruster {i}: the limits must satisfy f_min <= 0 <= f_max "
                                    f"(N; f_min is the reverse limit, negative), got f_min = {lo!r}, f_max = {hi!r}")
            if T < 0.0:
                raise ThrusterError(f"{src}: thruster {i}: 'time_constant' must be >= 0 s, got {T!r}")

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


class Allocator:
    """Maps a commanded wrench u to thrusts within limits by ``method`` (one of METHODS).

    ``thruster_weights`` (n, > 0): W of the weighted pseudo-inverse (and of the lsq tie-break);
    ``dof_weights`` (6, > 0): Q of the lsq residual (e.g. favour the contact-normal axis).
    """

    def __init__(self, thrusters: ThrusterSet, method: str = "lsq", thruster_weights=None, dof_weights=None):
        if method not in METHODS:
            raise ThrusterError(f"allocation method must be one of {', '.join(METHODS)}, got {method!r}")
        self.thrusters = thrusters
        self.method = method
        n = thrusters.n
        B = thrusters.matrix()
        w = np.ones(n) if thruster_weights is None else _vector(thruster_weights, n, "thruster_weights")
        q = np.ones(6) if dof_weights is None else _vector(dof_weights, 6, "dof_weights")
        if np.any(w <= 0.0):
            raise ThrusterError(f"'thruster_weights' must all be > 0, got {w.tolist()}")
        if np.any(q <= 0.0):
            raise ThrusterError(f"'dof_weights' must all be > 0, got {q.tolist()}")
        self.B = B
        self.lo = np.array(thrusters.f_min, dtype=float)
        self.hi = np.array(thrusters.f_max, dtype=float)
        self.active = (self.hi > self.lo) & np.any(B != 0.0, axis=0)
        w_is = 1.0 / np.sqrt(w)
        #: weighted pseudo-inverse B_W^+ = W^-1/2 (B W^-1/2)^+ (n x 6)
        self.B_pinv = w_is[:, None] * np.linalg.pinv(B * w_is[None, :])
        self.full_rank = np.linalg.matrix_rank(B) == 6
        sq = np.sqrt(q)
        QB = sq[:, None] * B
        self._sq = sq
        eps = LSQ_EPS * np.linalg.norm(QB, 2) ** 2
        self._A = np.vstack([QB, np.diag(math.sqrt(eps) * np.sqrt(w))])    # [Q^1/2 B; sqrt(eps) W^1/2]
        self._last = None   # the last lsq solution: the next one starts from its active set
        self._sw = np.sqrt(w)
        #: the tie-break's null space: orthonormal columns spanning {g : B W^-1/2 g = 0} over the thrusters
        #: that can move (g = W^1/2 f); None when the least-squares thrusts are unique
        self._B_w = B * w_is[None, :]
        self._null = _null_space(self._B_w, self.hi > self.lo)

    def allocate(self, u) -> Allocation:
        u = _vector(u, 6, "u")
        f0 = self.B_pinv @ u
        feasible = bool(np.all((f0 <= self.hi) & (f0 >= self.lo)))
        if feasible and (self.full_rank or self.method != "lsq"):
            f = f0
        elif self.method == "pinv-clip":
            f = np.minimum(np.maximum(f0, self.lo), self.hi)
        elif self.method == "pinv-scale":
            f = scale_factor(f0, self.lo, self.hi) * f0
        else:
            b = np.concatenate([self._sq * u, np.zeros(self.thrusters.n)])
            f = bounded_lsq(self._A, b, self.lo, self.hi, x0=self._last)
            self._last = f
            if self._null is not None:
                f = least_norm_tie_break(f, self._null, self._B_w, self._sw, self.lo, self.hi)
        tau = self.B @ f
        at = (np.abs(f - self.hi) <= 1e-9 * np.abs(self.hi)) | (np.abs(f - self.lo) <= 1e-9 * np.abs(self.lo))
        at &= self.active
        frac = float(np.count_nonzero(at)) / max(1, int(np.count_nonzero(self.active)))
        return Allocation(f=tuple(f.tolist()), tau=tuple(tau.tolist()), residual=tuple((u - tau).tolist()),
                          saturated_fraction=frac if not feasible else 0.0)


def scale_factor(f0: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """The largest s in [0, 1] with lo <= s f0 <= hi (pinv-scale)."""
    s = 1.0
    for x, l, h in zip(f0.tolist(), lo.tolist(), hi.tolist()):
        if x > h:
            s = min(s, h / x)
        elif x < l:
            s = min(s, l / x)
    return s


def bounded_lsq(A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_iter: int | None = None,
                x0: np.ndarray | None = None):
    """min ||A x - b|| subject to lo <= x <= hi, for A of full column rank (unique solution).

    Active-set method of bounded-variable least squares (Stark and Parker, Computational Statistics 10
    (1995) 129-141): variables are free or held at a bound; the free ones solve the unconstrained
    problem with the others fixed; a step that leaves the box is cut where the first variable reaches
    its bound, which becomes held; when the free solution is inside the box, the held variable whose
    gradient most wants to enter the box is freed; stop when none does (the KKT conditions hold).
    ``x0`` (a previous solution) warm-starts it: its variables at a bound start held there. Any feasible
    start gives the same, unique, solution.
    """
    n = A.shape[1]
    max_iter = max_iter or 10 * n + 10
    if x0 is None:
        x = np.minimum(np.maximum(np.zeros(n), lo), hi)
        free = hi > lo
    else:
        x = np.minimum(np.maximum(np.array(x0, dtype=float), lo), hi)
        free = (hi > lo) & (x > lo) & (x < hi)
    scale = float(np.abs(A).max()) * max(float(np.abs(b).max()), float(np.abs(A).max()) * float(np.abs(hi - lo).max()))
    tol = 1e-13 * scale
    blocked = np.zeros(n, dtype=bool)
    for _ in range(max_iter):
        # inner loop: move the free variables towards their unconstrained solution
        for _ in range(n + 1):
            F = np.flatnonzero(free)
            if F.size == 0:
                break
            r = b - A[:, ~free] @ x[~free]
            z = np.linalg.lstsq(A[:, F], r, rcond=None)[0]
            lo_F, hi_F, x_F = lo[F], hi[F], x[F]
            out = (z > hi_F) | (z < lo_F)
            if not out.any():
                x[F] = z
                break
            bound = np.where(z > hi_F, hi_F, lo_F)
            with np.errstate(divide="ignore", invalid="ignore"):
                alphas = np.where(out, (bound - x_F) / (z - x_F), np.inf)
            alpha = float(np.clip(alphas.min(), 0.0, 1.0))
            x[F] = x_F + alpha * (z - x_F)
            hit = out & (alphas <= alpha + 1e-15)
            for i, j in enumerate(F):
                if hit[i]:
                    x[j] = bound[i]
                    free[j] = False
        x = np.minimum(np.maximum(x, lo), hi)
        # KKT: w = -gradient; held at lo wants to rise if w > 0, held at hi wants to fall if w < 0
        w = A.T @ (b - A @ x)
        want = ~free & ~blocked & (hi > lo) & (((x <= lo) & (w > tol)) | ((x >= hi) & (w < -tol)))
        if not want.any():
            return x
        j = int(np.argmax(np.where(want, np.abs(w), -1.0)))
        free[j] = True
        # a freed variable must move into the box (else rounding: keep it held and look no more at it)
        F = np.flatnonzero(free)
        z = np.linalg.lstsq(A[:, F], b - A[:, ~free] @ x[~free], rcond=None)[0]
        zj = z[np.searchsorted(F, j)]
        if (x[j] <= lo[j] and zj <= lo[j]) or (x[j] >= hi[j] and zj >= hi[j]):
            free[j] = False
            blocked[j] = True
        else:
            blocked[:] = False
    raise ThrusterError(f"bounded least squares did not converge in {max_iter} iterations")


def _null_space(BW: np.ndarray, movable: np.ndarray) -> np.ndarray | None:
    """Orthonormal basis (n x k) of the null space of ``BW`` restricted to the ``movable`` columns (rows of
    the other thrusters are zero), or None when it is {0}. Rank by the SVD with numpy's default tolerance."""
    cols = np.flatnonzero(movable)
    if cols.size == 0:
        return None
    _, s, Vt = np.linalg.svd(BW[:, cols])
    tol = max(BW.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0)
    rank = int(np.count_nonzero(s > tol))
    if rank >= cols.size:
        return None
    N = np.zeros((BW.shape[1], cols.size - rank))
    N[cols] = Vt[rank:].T
    return N


def least_norm_tie_break(f1: np.ndarray, N: np.ndarray, B_w: np.ndarray, sw: np.ndarray, lo: np.ndarray,
                         hi: np.ndarray) -> np.ndarray:
    """Among the thrusts within the limits that make the same wrench as ``f1``, the one with the least
    ||W^(1/2) f|| (the lsq tie-break, exact whatever f1 is).

    In g = W^(1/2) f the thrusts with B f = B f1 are g1 + N z (``N``: orthonormal null space of
    ``B_w`` = B W^(-1/2), ``sw`` = diag(W)^(1/2)), so this is the least-distance problem min ||g1 + N z|| subject to
    lo <= (g1 + N z) / sw <= hi in k = n - rank(B) variables (2 for RexROV): with x = z - z_u, z_u = -N^T g1,
    min ||x|| subject to G x >= h, solved as Lawson and Hanson's LDP (Solving Least Squares Problems, 1974,
    ch. 23) through their non-negative least squares (ch. 23, algorithm NNLS), which is robust to the
    nearly parallel limits of thruster pairs. Its solution is unique, so the result depends on f1 only
    through its wrench. Thrusters whose row of N is zero keep f1's value."""
    g1 = sw * f1
    j = np.flatnonzero(np.linalg.norm(N, axis=1) > 1e-12)
    Nj = N[j]
    z_u = -(N.T @ g1)                 # the unconstrained minimiser (the weighted pseudo-inverse's thrusts)
    # limits as G x >= h: upper  -N_j x >= N_j z_u + g1_j - sw_j hi_j,  lower  N_j x >= sw_j lo_j - g1_j - N_j z_u
    base = Nj @ z_u + g1[j]
    G = np.vstack([-Nj, Nj])
    h = np.concatenate([base - sw[j] * hi[j], sw[j] * lo[j] - base])
    if np.all(h <= 0.0):
        x = np.zeros(N.shape[1])      # z_u is within the limits
    else:
        scale = float(np.abs(h).max())
        E = np.vstack([G.T, (h / scale)[None, :]])
        e = np.zeros(E.shape[0])
        e[-1] = 1.0
        u = nnls(E, e)
        r = E @ u - e
        if not r[-1] < 0.0:
            raise ThrusterError("the lsq tie-break found no thrusts within the limits (rounding)")
        # the limits that hold at the solution are those with a positive dual; x is the least-norm point of
        # their intersection (to rounding, where -r[:-1] / r[-1] loses digits when r[-1] is small)
        act = u > 0.0
        x = np.linalg.lstsq(G[act], h[act], rcond=None)[0]
    f = f1.copy()
    f[j] = (g1[j] + Nj @ (z_u + x)) / sw[j]
    f = np.minimum(np.maximum(f, lo), hi)
    # where nearly parallel limits meet (thruster pairs), x carries ~1e-6 N of rounding: with the limits
    # it found held, the others are the least-norm thrusts that make f1's wrench exactly (weighted
    # pseudo-inverse of their columns), kept when they are within their limits
    tol = 1e-9 * np.maximum(np.abs(lo), np.abs(hi))
    held = (f - lo <= tol) | (hi - f <= tol)
    F = np.flatnonzero(~held)
    if F.size:
        BW = B_w[:, F]
        g = np.linalg.pinv(BW) @ (B_w @ g1 - B_w[:, held] @ (sw[held] * f[held]))
        fF = g / sw[F]
        if np.all(fF >= lo[F] - tol[F]) and np.all(fF <= hi[F] + tol[F]):
            f[F] = fF
    return np.minimum(np.maximum(f, lo), hi)


def nnls(E: np.ndarray, e: np.ndarray, max_iter: int | None = None) -> np.ndarray:
    """min ||E u - e|| subject to u >= 0 (Lawson and Hanson 1974, ch. 23, algorithm NNLS)."""
    m = E.shape[1]
    max_iter = max_iter or 10 * m + 10
    u = np.zeros(m)
    P = np.zeros(m, dtype=bool)
    tol = 10.0 * np.finfo(float).eps * float(np.abs(E).sum(axis=0).max()) * max(E.shape)
    skip = np.zeros(m, dtype=bool)   # columns whose entry would not be positive (rounding): not tried again
    for _ in range(max_iter):
        w = E.T @ (e - E @ u)
        cand = ~P & ~skip & (w > tol)
        if not cand.any():
            return u
        j = int(np.argmax(np.where(cand, w, -np.inf)))
        P[j] = True
        s = np.zeros(m)
        s[P] = np.linalg.lstsq(E[:, P], e, rcond=None)[0]
        if not s[j] > 0.0:
            P[j] = False
            skip[j] = True
            continue
        skip[:] = False
        for _ in range(m + 1):
            s = np.zeros(m)
            s[P] = np.linalg.lstsq(E[:, P], e, rcond=None)[0]
            if np.all(s[P] > 0.0):
                u = s
                break
            neg = P & (s <= 0.0)
            alpha = float(np.min(u[neg] / (u[neg] - s[neg])))
            u = u + alpha * (s - u)
            P &= u > tol
            u[~P] = 0.0
    raise ThrusterError(f"the lsq tie-break (NNLS) did not converge in {max_iter} iterations")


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
    return math.exp(-h / T) if T > 0.0 else 0.0


def wrench(B_rows, f) -> tuple:
    """tau = B f for B given as 6 row tuples (the delivered wrench of thrusts f).

    Each row is summed left to right from 0.0 (explicit loops: the same doubles in pure Python, on every
    Python version, and compiled with Cython, where the locals are C doubles)."""
    n: cython.Py_ssize_t = len(f)
    out = []
    for row in B_rows:
        acc: float = 0.0
        for j in range(n):
            b: float = row[j]
            x: float = f[j]
            acc = acc + b * x
        out.append(acc)
    return tuple(out)


def lag_step(f, f_cmd, factors):
    """f_{k+1} = f_cmd + (f_k - f_cmd) exp(-h/T) per thruster (``factors`` from :func:`lag_factor`)."""
    n: cython.Py_ssize_t = len(f)
    out = []
    for j in range(n):
        x: float = f[j]
        c: float = f_cmd[j]
        a: float = factors[j]
        out.append(c + (x - c) * a)
    return tuple(out)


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
