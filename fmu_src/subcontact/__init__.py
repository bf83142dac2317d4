"""subcontact: force/posture control of an underwater vehicle in contact with a wall, as FMUs.

Implements Olguin-Diaz & Parra-Vega, "On the force/posture control of a constrained submarine robot":
the constrained vehicle (Sec. 2), the sliding PD (Sec. 3) and the PD comparison (Sec. 4).
The pure physics and control live in :mod:`subcontact.core`.

Python API (:mod:`subcontact.api`): ``subcontact.run(scenario, overrides={...})`` returns the results
(per run a pandas DataFrame with units, the summary, the metadata); ``subcontact.load_results(DIR)``
reads a results directory; ``subcontact.scenario_from_dict({...})`` builds a validated scenario;
``subcontact.run_sweep(SWEEP_FILE, OUT)`` runs a sweep (docs/sweeps.md) and returns its table.
Every error subcontact raises derives from :class:`SubcontactError` (and keeps its own base, e.g.
ScenarioError is also a ValueError): ``except subcontact.SubcontactError`` catches them all.
"""

__version__ = "0.1.0"

from .api import Results, RunResult, load, load_results, run, run_sweep, scenario_from_dict  # noqa: E402
from .core.errors import SubcontactError  # noqa: E402
from .cosim.master import MasterError  # noqa: E402
from .cosim.system import InvalidSystem  # noqa: E402
from .results import ResultsDirError, ResultsReadError  # noqa: E402
from .scenario import Scenario, ScenarioError  # noqa: E402

__all__ = ["__version__", "run", "run_sweep", "load_results", "load", "scenario_from_dict", "Results", "RunResult",
           "Scenario", "SubcontactError", "ScenarioError", "InvalidSystem", "MasterError", "ResultsDirError",
           "ResultsReadError"]
