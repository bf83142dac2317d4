"""The shipped reference results beside each FMU's sources (plant_fmu/, controller_fmu/) are reproduced by
FMUs built from the current sources: a stale file would fail here."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
from subcontact.registry import FMUS

MODELS = {e.model: e.folder for e in FMUS}




@pytest.mark.parametrize("model", sorted(MODELS))
def test_shipped_reference_is_reproduced(fmus, model):
    from fmpy import simulate_fmu
    from fmpy.util import read_csv

    d = ROOT / MODELS[model]
    opts = dict(line.split(", ") for line in (d / f"{model}_ref.opt").read_text().splitlines())
    ref = read_csv(str(d / f"{model}_ref.csv"))
    kw = {}
    if (d / f"{model}_in.csv").is_file():
        kw["input"] = read_csv(str(d / f"{model}_in.csv"))
    res = simulate_fmu(str(fmus / f"{model}.fmu"), start_time=float(opts["StartTime"]),
                       stop_time=float(opts["StopTime"]), step_size=float(opts["StepSize"]),
                       output_interval=float(opts["StepSize"]), output=list(ref.dtype.names[1:]), **kw)
    assert len(res) == len(ref)
    np.testing.assert_array_equal(res["time"], ref["time"])
    for name in ref.dtype.names[1:]:
        scale = max(1.0, float(np.max(np.abs(ref[name]))))
        assert np.max(np.abs(res[name] - ref[name])) <= 1e-9 * scale, (model, name)
