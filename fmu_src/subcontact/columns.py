"""The recorded columns of the paper loop (the CSV header of a run of it) and the role owning each."""

from __future__ import annotations

__all__ = ["COLUMNS", "OWNER"]

_Q = ("x", "y", "z", "phi", "theta", "psi")
_V = ("u", "v", "w", "p", "q", "r")
_U = ("X", "Y", "Z", "K", "M", "N")

#: Column names of a result (the CSV header of a paper-loop run).
COLUMNS = (
    ["time"]
    + [f"q.{c}" for c in _Q]
    + [f"v.{c}" for c in _V]
    + [f"q_dot.{c}" for c in _Q]
    + ["lambda", "varphi"]
    + [f"u.{c}" for c in _U]
    + [f"S_qp.{c}" for c in _Q]
    + ["S_qF"]
    + [f"q_d.{c}" for c in _Q]
    + [f"q_dot_d.{c}" for c in _Q]
    + ["lambda_d"]
)

#: which role owns each recorded column of the paper loop (the CSV columns, in COLUMNS order)
OWNER = {"q": "plant", "v": "plant", "q_dot": "plant", "lambda": "plant", "varphi": "plant",
         "u": "controller", "S_qp": "controller", "S_qF": "controller",
         "q_d": "reference", "q_dot_d": "reference", "lambda_d": "reference"}
