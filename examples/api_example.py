"""The Python API, notebook style: run the paper's set-point scenario, change it, read the numbers.

Run it from anywhere after `pip install subcontact` (or in the repository): `python api_example.py`.
It co-simulates 1 s of the paper set-point (about 20 s on a laptop), prints the force error of both
controllers, repeats the sliding PD with a different gain, and reads the results directory back.
Typed: `mypy --strict api_example.py` passes (tests/test_packaging.py checks it).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import subcontact

STOP = float(sys.argv[1]) if len(sys.argv) > 1 else 1.0

# 1. a shipped scenario by name, shortened with an override (validated like the file)
res = subcontact.run("paper_setpoint", overrides={"experiment.stop": STOP, "outputs.transient": STOP / 2})
for run in res:
    df = run.data                                   # pandas DataFrame indexed by time [s]
    lam = df["lambda"]
    print(f"{run.name:>10}: lambda({df.index[-1]:.3f} s) = {lam.iloc[-1]:8.3f} {run.unit('lambda')}, "
          f"final depth error {run.summary['final_error']['q.z']:+.4f} {run.unit('q.z')}")

# 2. a scenario as a dict, one run of the sliding PD with a softer force gain
scen = subcontact.load("paper_setpoint", overrides={"experiment.stop": STOP, "outputs.transient": STOP / 2})
data = dict(scen.raw)
data["runs"] = [{"name": "soft", "controller": "sliding_pd", "gains": {"eta": 500.0}}]
soft = subcontact.run(subcontact.scenario_from_dict(data, base_dir=scen.path.parent))
print(f"      soft: max |lambda error| after the transient "
      f"{soft['soft'].summary['max_abs_lambda_error_after_transient']:.3f} N")

# 3. write a results directory and read it back
with tempfile.TemporaryDirectory() as tmp:
    out = Path(tmp) / "setpoint"
    subcontact.run("paper_setpoint", overrides={"experiment.stop": STOP, "outputs.transient": STOP / 2}, out=out)
    again = subcontact.load_results(out)
    same = again["sliding_pd"].data["lambda"].equals(res["sliding_pd"].data["lambda"])
    print(f"read back from {out.name}: {len(again)} runs, identical lambda: {same}")
