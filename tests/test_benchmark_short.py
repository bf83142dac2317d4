"""The benchmark runs (short mode) and reports positive per-step costs; no timing is asserted."""

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_benchmark_short_mode_runs(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_run", ROOT / "benchmarks" / "run.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "results.json"
    assert mod.main(["--short", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    for key in ("b_cosim_master", "c_plant_step", "c_sliding_pd_law", "e_reference_loop"):
        assert res[key]["median_us"] > 0.0
        assert res[key]["min_us"] <= res[key]["median_us"] <= res[key]["max_us"]
    # the co-simulation does strictly more work per step than the plant stepper alone
    assert res["b_cosim_master"]["min_us"] > res["c_plant_step"]["min_us"]
