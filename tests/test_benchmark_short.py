"""The benchmark runs (short mode) and reports every measurement; its floor FMUs have the real FMUs'
interface. No timing is asserted (timings belong to benchmarks/results.json, not to the test suite)."""

import importlib.util
import json
import math
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow   # runs the benchmark scripts (their short modes) in subprocesses
ROOT = Path(__file__).resolve().parent.parent
KEYS = ("a0_trivial_pair", "a_floor", "a_floor_fmpy_lists", "b_cosim", "b_cosim_compiled", "b_cosim_python",
        "c_plant_step", "c_sliding_pd_law",
        "d_libcosim", "d_floor_libcosim", "e_reference_loop", "d_ecos") + tuple(
            f"b_realistic.{r}" for r in ("sliding_pd", "sliding_pd_retuned", "pd", "pd_retuned"))


def _bench():
    spec = importlib.util.spec_from_file_location("bench_run", ROOT / "benchmarks" / "run.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_benchmark_short_mode_runs(tmp_path):
    out = tmp_path / "results.json"
    assert _bench().main(["--short", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    m = res["measurements"]
    assert set(m) == set(KEYS)
    for key in KEYS:
        assert m[key]["median_us"] > 0.0, key
        assert m[key]["min_us"] <= m[key]["median_us"] <= m[key]["max_us"], key
        assert m[key]["steps"] > 0 and m[key]["repeats"] >= 2, key
    assert set(res["ratios"]) == {"b/a", "a/a0", "a_fmpy_lists/a", "b/e", "d/b", "d_floor/a",
                                  "b_python/b_compiled", "d_ecos/b"}
    assert all(math.isfinite(r) and r > 0.0 for r in res["ratios"].values())
    assert res["real_time_factor_b"] > 0.0 and res["short"] is True
    # per-call costs: the native host timed every FMU's calls, ctypes the master's calls
    nat, ct = res["calls"]["native_ns"], res["calls"]["ctypes_us"]
    for name in ("reference", "controller", "plant"):
        assert nat[f"{name} getReal(1)"] > 0.0 and nat[f"{name} doStep"] > 0.0, nat
    assert nat["plant setReal(1)"] > 0.0 and nat["noop"] >= 0.0
    assert all(v > 0.0 for v in ct.values()) and "SubmarinePlant getReal(nvr=0), no Python" in ct


def test_benchmark_only_and_repeat(tmp_path):
    """``--only`` runs just the named measurements, ``--repeat`` runs them several times (medians of the run
    medians); b_cosim says which step loop it ran (the compiled one by default)."""
    import pytest
    out = tmp_path / "results.json"
    bench = _bench()
    assert bench.main(["--short", "--only", "b_cosim,b_cosim_python", "--repeat", "2", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert set(res["measurements"]) == {"b_cosim", "b_cosim_python"} and res["calls"] == {}
    for v in res["measurements"].values():
        assert v["runs"] == 2 and len(v["run_medians_us"]) == 2 and v["median_us"] > 0.0
    assert res["step_loops"]["b_cosim"] == "compiled"
    assert res["step_loops"]["b_cosim_python"].startswith("python (SUBCONTACT_COMPILED_LOOP=0")
    with pytest.raises(SystemExit) as exc:
        bench.main(["--short", "--only", "b_cosmi"])
    assert exc.value.code == 2


def _interface(path):
    from fmpy import read_model_description
    return [(v.name, v.causality, v.type, v.valueReference) for v in read_model_description(str(path)).modelVariables]


def test_floor_fmus_have_the_real_interfaces(fmus, tmp_path):  # noqa: F811
    """The floor (a) differs from the paper loop (b) only in the work its steps do: same variables,
    value references and causalities, so the master plans the same calls for both."""
    bench = _bench()
    floor = bench.build_floor_fmus(tmp_path)
    for real, twin in (("ReferenceGenerator", "FloorReference"), ("SlidingPDController", "FloorController"),
                       ("SubmarinePlant", "FloorPlant")):
        assert _interface(floor[twin]) == _interface(fmus.path[real]), twin
    assert [(n, c) for n, c, _, _ in _interface(floor["Trivial"])] == [("u", "input"), ("y", "output")]


def test_benchmark_only_runs_the_realistic_entry_alone(tmp_path):
    out = tmp_path / "only.json"
    assert _bench().main(["--short", "--only", "b_realistic", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    runs = ("sliding_pd", "sliding_pd_retuned", "pd", "pd_retuned")
    assert set(res["measurements"]) == {f"b_realistic.{r}" for r in runs}
    for key, m in res["measurements"].items():
        # whole controller periods (1 ms = 20 base steps) of at least the short size of 200 steps
        assert m["steps"] >= 200 and m["steps"] % 20 == 0, key
        assert m["min_us"] <= m["median_us"] <= m["max_us"], key
        assert math.isclose(res["real_time_factor"][key], 50.0 / m["median_us"], rel_tol=1e-12), key
