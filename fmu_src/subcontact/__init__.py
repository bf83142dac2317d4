"""subcontact: force/posture control of an underwater vehicle in contact with a wall, as FMUs.

Implements Olguin-Diaz & Parra-Vega, "On the force/posture control of a constrained submarine robot":
the constrained vehicle (Sec. 2), the sliding PD (Sec. 3) and the PD comparison (Sec. 4).
The pure physics and control live in :mod:`subcontact.core`.
"""

__version__ = "0.1.0"
