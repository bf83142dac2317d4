"""Vehicle parameters: loading, frame conversion, validation, and the constant inertia matrix M_v.

All quantities are SI and expressed in the NED/SNAME body frame (x forward, y starboard, z down),
the frame of the paper (Olguin-Diaz & Parra-Vega, Sec. 2.1) and of Fossen (1994).

A vehicle file (TOML) stores numbers exactly as its source publishes them, together with the
source's frame; :func:`load_vehicle` converts and validates. Errors name the file, the key and
the problem (:class:`VehicleError`).

Inertia (paper eq. (1), Fossen 2011 eq. (3.44)):

    M_RB = [[ m I3,      -m S(r_g) ],
            [ m S(r_g),   I_o      ]]          I_o: inertia about the body origin
    M_v  = M_RB + M_A                           constant, symmetric positive definite

Restoring forces use W = m g and B = rho g V.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import SubcontactError
from .textfile import InputFileError, clip, load_toml

__all__ = [
    "VehicleError",
    "VehicleParams",
    "load_vehicle",
    "vehicle_from_mapping",
    "preset_names",
    "preset_path",
    "skew",
    "transform_H",
]

VEHICLE_DIR = Path(__file__).resolve().parent.parent / "vehicles"

#: ROS/FLU body frame (x fwd, y left, z up) -> NED/FRD body frame: T = diag(1,-1,-1,1,-1,-1).
_T_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])
_T3 = np.diag([1.0, -1.0, -1.0])
_FRAMES = ("ros_flu", "ned_frd")


class VehicleError(SubcontactError, ValueError):
    """A vehicle file or parameter set is invalid. The message names the source, key and problem."""


def skew(r) -> np.ndarray:
    """S(r): skew-symmetric matrix with S(r) x = r x x (Fossen 2011 eq. (2.9))."""
    x, y, z = (float(c) for c in r)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def transform_H(r) -> np.ndarray:
    """Fossen's system transformation matrix H(r) = [[I, S(r)^T], [0, I]] (Fossen 2011 eq. (7.20)).

    A 6x6 inertia M given at a point r (in body coordinates) becomes H(r)^T M H(r) at the origin.
    """
    H = np.eye(6)
    H[0:3, 3:6] = skew(r).T
    return H


@dataclass(frozen=True)
class VehicleParams:
    """One vehicle, NED/SNAME body frame, SI units. Immutable; use :func:`dataclasses.replace`.

    Attributes
    ----------
    mass: kg. volume: displaced volume, m^3. rho: water density, kg/m^3. g: m/s^2.
    r_g, r_b: centre of gravity / buoyancy in the body frame, m.
    inertia: 3x3 rotational inertia about the body origin, kg m^2 (tuple of rows).
    added_mass: 6x6 M_A at the body origin (tuple of rows).
    damping_linear: SNAME linear derivatives (X_u, Y_v, Z_w, K_p, M_q, N_r), negative, N s/m, N m s.
    damping_quadratic: SNAME quadratic derivatives (X_u|u| ... N_r|r|), negative.
    """

    name: str
    mass: float
    volume: float
    rho: float
    g: float
    r_g: tuple[float, float, float]
    r_b: tuple[float, float, float]
    inertia: tuple[tuple[float, ...], ...]
    added_mass: tuple[tuple[float, ...], ...]
    damping_linear: tuple[float, ...]
    damping_quadratic: tuple[float, ...]
    description: str = ""
    source: str = "<parameters>"
    sources: Mapping[str, str] = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self):
        validate_vehicle(self)

    # -- derived quantities (paper eq. (1); Fossen 2011 ch. 3, 6, 7) -----------------------------
    @property
    def weight(self) -> float:
        """W = m g, N (sc_weight, core/c/sc_dynamics.c)."""
        from . import _plant_c
        return _plant_c.weight(self.mass, self.g)

    @property
    def buoyancy(self) -> float:
        """B = rho g V, N (sc_buoyancy, core/c/sc_dynamics.c)."""
        from . import _plant_c
        return _plant_c.buoyancy(self.rho, self.g, self.volume)

    def M_RB(self) -> np.ndarray:
        """Rigid-body inertia matrix about the body origin, including the CG offset (Fossen 2011 eq. (3.44),
        core/c/sc_dynamics.c)."""
        from . import _plant_c
        return np.array(_plant_c.rigid_body_inertia(self.mass, self.r_g, [c for row in self.inertia for c in row]),
                        dtype=float).reshape(6, 6)

    def M_A(self) -> np.ndarray:
        """Hydrodynamic added-mass matrix at the body origin."""
        return np.array(self.added_mass)

    def M_v(self) -> np.ndarray:
        """M_v = M_RB + M_A: constant, symmetric positive definite (paper Sec. 2.1)."""
        return self.M_RB() + self.M_A()

    def M_hat(self) -> tuple[float, ...]:
        """Diagonal of M_v: the paper's \\hat M_v used to scale the gains (Sec. 4)."""
        return tuple(float(x) for x in np.diag(self.M_v()))

    # -- flat parameter dictionary (FMU parameters, scenario overrides) -------------------------
    def to_flat(self) -> dict[str, float]:
        """Every number as a flat ``{name: value}`` mapping, the FMU parameter names."""
        flat: dict[str, float] = {
            "mass": self.mass,
            "volume": self.volume,
            "rho": self.rho,
            "g": self.g,
        }
        for i, c in enumerate("xyz"):
            flat[f"r_g.{c}"] = self.r_g[i]
            flat[f"r_b.{c}"] = self.r_b[i]
        for i in range(3):
            for j in range(i, 3):
                flat[f"I_o_{i + 1}{j + 1}"] = self.inertia[i][j]
        for i in range(6):
            for j in range(i, 6):
                flat[f"M_A_{i + 1}{j + 1}"] = self.added_mass[i][j]
        for i, dof in enumerate(DOF_NAMES):
            flat[f"D_lin.{dof}"] = self.damping_linear[i]
            flat[f"D_quad.{dof}"] = self.damping_quadratic[i]
        return flat

    def with_flat(self, values: Mapping[str, float], source: str = "<parameters>") -> VehicleParams:
        """A copy with some flat parameters replaced (names as in :meth:`to_flat`)."""
        flat = self.to_flat()
        unknown = sorted(set(values) - set(flat))
        if unknown:
            raise VehicleError(f"{source}: unknown vehicle parameter(s) {', '.join(unknown)}; "
                               f"known: {', '.join(flat)}")
        bad = sorted(k for k, v in values.items()
                     if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite_number(v))
        if bad:
            raise VehicleError(f"{source}: '{bad[0]}' must be a finite number, got {clip(repr(values[bad[0]]))}")
        flat.update({k: float(v) for k, v in values.items()})
        return vehicle_from_flat(flat, name=self.name, source=source, description=self.description)


#: Degree-of-freedom names for 6-vectors in the body frame (u: X Y Z K M N) and q (x y z phi theta psi).
DOF_NAMES = ("surge", "sway", "heave", "roll", "pitch", "yaw")


def vehicle_from_flat(flat: Mapping[str, float], name: str = "custom", source: str = "<parameters>",
                      description: str = "") -> VehicleParams:
    """Inverse of :meth:`VehicleParams.to_flat` (symmetric matrices from their upper triangles)."""
    def get(key):
        if key not in flat:
            raise VehicleError(f"{source}: missing vehicle parameter '{key}'")
        return float(flat[key])

    inertia = [[0.0] * 3 for _ in range(3)]
    for i in range(3):
        for j in range(i, 3):
            inertia[i][j] = inertia[j][i] = get(f"I_o_{i + 1}{j + 1}")
    added = [[0.0] * 6 for _ in range(6)]
    for i in range(6):
        for j in range(i, 6):
            added[i][j] = added[j][i] = get(f"M_A_{i + 1}{j + 1}")
    return VehicleParams(
        name=name,
        mass=get("mass"),
        volume=get("volume"),
        rho=get("rho"),
        g=get("g"),
        r_g=tuple(get(f"r_g.{c}") for c in "xyz"),
        r_b=tuple(get(f"r_b.{c}") for c in "xyz"),
        inertia=tuple(tuple(r) for r in inertia),
        added_mass=tuple(tuple(r) for r in added),
        damping_linear=tuple(get(f"D_lin.{d}") for d in DOF_NAMES),
        damping_quadratic=tuple(get(f"D_quad.{d}") for d in DOF_NAMES),
        description=description,
        source=source,
    )


#: relative tolerance between M_ij and M_ji: the published tables round the two triangles differently
#: (RexROV: 10.774 / 10.775, a relative difference of 9.3e-5); a sign typo or a missing entry is far beyond it
SYMMETRY_RTOL = 1e-3


def _asymmetric_entries(M: np.ndarray, rtol: float = SYMMETRY_RTOL):
    """(i, j) with i < j where |M_ij - M_ji| > rtol * max(|M_ij|, |M_ji|) (entries below 1e-9 of the
    matrix's largest entry count as zero)."""
    floor = 1e-9 * max(float(np.abs(M).max()), 1e-300)
    n = M.shape[0]
    return [(i, j) for i in range(n) for j in range(i + 1, n)
            if abs(M[i, j] - M[j, i]) > max(rtol * max(abs(M[i, j]), abs(M[j, i])), floor)]


def validate_vehicle(p: VehicleParams) -> None:
    """Check physical admissibility; raise :class:`VehicleError` naming the parameter.

    Here the types and shapes; the values (positive, finite, symmetric, positive definite, dissipative) are
    checked by the C kernel's sc_plant_check_vehicle, the check the standalone plant FMU runs."""
    from . import _plant_c
    src = p.source
    for key in ("mass", "volume", "rho", "g"):
        val = getattr(p, key)
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not _finite_number(val):
            raise VehicleError(f"{src}: '{key}' must be a finite number > 0, got {val!r}")
    for key, shape in (("r_g", (3,)), ("r_b", (3,)), ("inertia", (3, 3)), ("added_mass", (6, 6)),
                       ("damping_linear", (6,)), ("damping_quadratic", (6,))):
        val = getattr(p, key)
        try:
            a = np.array(val, dtype=float)
        except (TypeError, ValueError):
            raise VehicleError(f"{src}: '{key}' must be {_SHAPE_WORDS[shape]}, got {clip(repr(val))}") from None
        if a.shape != shape:
            raise VehicleError(f"{src}: '{key}' must be {_SHAPE_WORDS[shape]}, got shape {a.shape}")
    msg = _plant_c.check_vehicle(
        mass=p.mass, volume=p.volume, rho=p.rho, g=p.g, r_g=p.r_g, r_b=p.r_b,
        inertia=[float(c) for row in p.inertia for c in row],
        added_mass=[float(c) for row in p.added_mass for c in row],
        damping_linear=p.damping_linear, damping_quadratic=p.damping_quadratic)
    if msg is not None:
        raise VehicleError(f"{src}: {msg}")


_SHAPE_WORDS = {(3,): "3 numbers", (6,): "6 numbers", (3, 3): "a 3x3 matrix", (6, 6): "a 6x6 matrix"}


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------

def preset_names() -> list[str]:
    """Names of the shipped vehicle presets (file stems under ``subcontact/vehicles``)."""
    return sorted(p.stem for p in VEHICLE_DIR.glob("*.toml"))


def preset_path(name: str) -> Path:
    if name not in preset_names():
        raise VehicleError(f"unknown vehicle preset {clip(repr(name))}; available: {', '.join(preset_names())} "
                           f"or a .toml file")
    return VEHICLE_DIR / f"{name}.toml"


def load_vehicle(name_or_path: str | Path = "rexrov") -> VehicleParams:
    """Load a preset by name (``"rexrov"``, ``"bluerov2_heavy"``) or a vehicle TOML file by path."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = preset_path(str(name_or_path))
    try:
        data = load_toml(path)
    except InputFileError as exc:
        shown = clip(path, 300)
        raise VehicleError(f"{shown}: vehicle file {exc}" if "not found" in str(exc) else f"{shown}: {exc}") from None
    return vehicle_from_mapping(data, source=str(path))


_TOP_KEYS = {"name", "description", "source_frame", "physical", "inertia", "added_mass", "damping"}
_SECTION_KEYS = {
    "physical": {"mass", "volume", "rho", "g", "r_g", "r_b"},
    "inertia": {"ixx", "iyy", "izz", "ixy", "ixz", "iyz"},
    "added_mass": {"matrix", "diagonal", "reference_point", "frame"},
    "damping": {"linear", "quadratic"},
}


def _num(data: Mapping, key: str, where: str, src: str) -> float:
    if key not in data:
        raise VehicleError(f"{src}: missing key '{where}.{key}'")
    val = data[key]
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not _finite_number(val):
        raise VehicleError(f"{src}: '{where}.{key}' must be a finite number, got {clip(repr(val))}")
    return float(val)


def _xyz(v) -> tuple[float, float, float]:
    """A checked 3-vector (from :func:`_vec` with n = 3) as a tuple of floats."""
    x, y, z = (float(c) for c in v)
    return (x, y, z)


def _vec(data: Mapping, key: str, n: int, where: str, src: str) -> list[float]:
    if key not in data:
        raise VehicleError(f"{src}: missing key '{where}.{key}'")
    val = data[key]
    if (not isinstance(val, list) or len(val) != n
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not _finite_number(x) for x in val)):
        raise VehicleError(f"{src}: '{where}.{key}' must be a list of {n} finite numbers, got {clip(repr(val))}")
    return [float(x) for x in val]


def _finite_number(x) -> bool:
    """A float, or an int that converts to a finite float (a 400-digit integer does not)."""
    try:
        return math.isfinite(float(x))
    except OverflowError:
        return False


def vehicle_from_mapping(data: Mapping, source: str = "<mapping>") -> VehicleParams:
    """Build :class:`VehicleParams` from the parsed TOML structure, converting frames."""
    src = source
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise VehicleError(f"{src}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(_TOP_KEYS))}")
    for sec, keys in _SECTION_KEYS.items():
        if sec not in data:
            raise VehicleError(f"{src}: missing section [{sec}]")
        if not isinstance(data[sec], dict):
            raise VehicleError(f"{src}: [{sec}] must be a table")
        bad = sorted(set(data[sec]) - keys)
        if bad:
            raise VehicleError(f"{src}: unknown key(s) {', '.join(sec + '.' + b for b in bad)}; "
                               f"allowed in [{sec}]: {', '.join(sorted(keys))}")
    frame = data.get("source_frame", "ned_frd")
    if frame not in _FRAMES:
        raise VehicleError(f"{src}: 'source_frame' must be one of {', '.join(_FRAMES)}, got {frame!r}")
    phys = data["physical"]
    r_g = np.array(_vec(phys, "r_g", 3, "physical", src))
    r_b = np.array(_vec(phys, "r_b", 3, "physical", src))
    ine = data["inertia"]
    ixx, iyy, izz = (_num(ine, k, "inertia", src) for k in ("ixx", "iyy", "izz"))
    ixy, ixz, iyz = (_num(ine, k, "inertia", src) for k in ("ixy", "ixz", "iyz"))
    I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    am = data["added_mass"]
    if ("matrix" in am) == ("diagonal" in am):
        raise VehicleError(f"{src}: [added_mass] needs exactly one of 'matrix' or 'diagonal'")
    if "matrix" in am:
        rows = am["matrix"]
        if not isinstance(rows, list) or len(rows) != 6:
            raise VehicleError(f"{src}: 'added_mass.matrix' must be 6 rows of 6 numbers")
        MA = np.array([_vec({"row": r}, "row", 6, "added_mass.matrix", src) for r in rows])
        bad = _asymmetric_entries(MA)
        if bad:
            shown = "; ".join(f"[{i}][{j}] = {MA[i, j]:.6g} but [{j}][{i}] = {MA[j, i]:.6g}" for i, j in bad[:4])
            raise VehicleError(f"{src}: 'added_mass.matrix' must be symmetric to a relative {SYMMETRY_RTOL:g} "
                               f"(rows and columns from 0); {len(bad)} pair(s) differ: {shown}"
                               f"{' ...' if len(bad) > 4 else ''}")
    else:
        MA = np.diag(_vec(am, "diagonal", 6, "added_mass", src))
    MA = 0.5 * (MA + MA.T)  # within SYMMETRY_RTOL: the sources round the two triangles differently
    if "reference_point" in am:
        H = transform_H(_vec(am, "reference_point", 3, "added_mass", src))
        MA = H.T @ MA @ H
    damp = data["damping"]
    lin = np.array(_vec(damp, "linear", 6, "damping", src))
    quad = np.array(_vec(damp, "quadratic", 6, "damping", src))
    ma_frame = am.get("frame", frame)
    if ma_frame not in _FRAMES:
        raise VehicleError(f"{src}: 'added_mass.frame' must be one of {', '.join(_FRAMES)}, got {ma_frame!r}")
    if frame == "ros_flu":
        r_g, r_b = _T3 @ r_g, _T3 @ r_b
        I = _T3 @ I @ _T3
    if ma_frame == "ros_flu":
        MA = _T_FLU_TO_FRD @ MA @ _T_FLU_TO_FRD
        # diagonal damping derivatives are unchanged by the sign flips (T D T = D for diagonal D)
    return VehicleParams(
        name=str(data.get("name", Path(source).stem)),
        description=str(data.get("description", "")),
        mass=_num(phys, "mass", "physical", src),
        volume=_num(phys, "volume", "physical", src),
        rho=_num(phys, "rho", "physical", src),
        g=_num(phys, "g", "physical", src),
        r_g=_xyz(r_g),
        r_b=_xyz(r_b),
        inertia=tuple(tuple(float(x) for x in row) for row in I),
        added_mass=tuple(tuple(float(x) for x in row) for row in MA),
        damping_linear=tuple(float(x) for x in lin),
        damping_quadratic=tuple(float(x) for x in quad),
        source=src,
    )


def with_overrides(p: VehicleParams, **changes) -> VehicleParams:
    """Convenience wrapper around :func:`dataclasses.replace` that re-validates."""
    return replace(p, **changes)
