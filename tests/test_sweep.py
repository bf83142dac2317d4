"""Sweeps: schema errors, grid and Monte Carlo expansion against independent computation,
failed and diverged runs as rows, resume, the local and Dask executors giving the same rows, and the
`subcontact sweep` command. Runs are short (20-40 ms of simulated time) to keep the suite fast.
"""

from __future__ import annotations

import json
import itertools
import math
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from subcontact import cli, sweep as sw
from subcontact import metrics as sw_metrics
from subcontact.sweep import local as sw_local, rows as sw_rows, run as sw_run
from subcontact.sweep import shipping as sw_shipping, table as sw_table
from subcontact.core.vehicle import load_vehicle

REPO = Path(__file__).resolve().parents[1]
SETPOINT = (REPO / "scenarios" / "paper_setpoint.toml").as_posix()


def _write(tmp_path, body: str, name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(body))
    return p


def _head(extra_set=(), runs='["sliding_pd"]', stop=0.02):
    sets = ", ".join(f'"{s}"' for s in (f"experiment.stop={stop}", *extra_set))
    return f"""
    [sweep]
    name = "t"
    scenario = "{SETPOINT}"
    set = [{sets}]
    runs = {runs}
    """


# ------------------------------------------------------------------------------------------------
# schema errors: clear messages naming the key, exit 2

BAD = [
    ("[sweep]\nname = 't'\n[grid]\n'wall.P' = [1e6]\n", "sweep.scenario"),
    (_head() + "\n[grid]\n'wall.colour' = [1, 2]\n", "grid.wall.colour"),
    (_head() + "\n[grid]\n'wall.P' = []\n", "grid.wall.P"),
    (_head() + "\n[grid]\n'wall.P' = 5\n", "grid.wall.P"),
    (_head() + "\n[grid]\n'wall.P' = [1e6, 1e6]\n", "repeated"),
    (_head() + "\n[grid]\n'wall.P' = ['stiff']\n", "must be a number"),
    (_head() + "\nsamples = 10\n[montecarlo]\n'wall.P' = { dist = 'gamma', low = 1, high = 2 }\n", "montecarlo.wall.P.dist"),
    (_head() + "\nsamples = 10\n[montecarlo]\n'wall.P' = { dist = 'uniform', low = 2, high = 1 }\n", "montecarlo.wall.P.high"),
    (_head() + "\nsamples = 10\n[montecarlo]\n'wall.P' = { dist = 'loguniform', low = 0, high = 1 }\n", "montecarlo.wall.P.low"),
    (_head() + "\nsamples = 10\n[montecarlo]\n'wall.P' = { dist = 'relative', pct = 150 }\n", "montecarlo.wall.P.pct"),
    (_head() + "\nsamples = 10\n[montecarlo]\n'wall.P' = { dist = 'normal', mean = 1 }\n", "montecarlo.wall.P.std"),
    (_head() + "\nsamples = 10\n[montecarlo]\n'wall.P' = { dist = 'uniform', low = 1, high = 2, pct = 3 }\n", "montecarlo.wall.P.pct"),
    (_head() + "\n[montecarlo]\n'wall.P' = { dist = 'relative', pct = 10 }\n", "sweep.samples"),
    (_head() + "\nsamples = 2.5\n[montecarlo]\n'wall.P' = { dist = 'relative', pct = 10 }\n", "sweep.samples"),
    (_head(), "nothing varies"),
    (_head(runs='["nosuch"]') + "\n[grid]\n'wall.P' = [1e6]\n", "sweep.runs"),
    (_head(extra_set=("experiment.step=1",)) + "\n[grid]\n'wall.P' = [1e6]\n", "--set experiment.step=1"),
    (_head() + "\n[grid]\n'wall.P' = [1e6]\n[[plots]]\nkind = 'pie'\n", "plots[0].kind"),
    (_head() + "\n[grid]\n'wall.P' = [1e6]\n[[plots]]\nkind = 'line'\nx = 'wall.D'\ny = 'lambda_rms_error'\n", "plots[0].x"),
    (_head() + "\n[grid]\n'wall.P' = [1e6]\n[frobnicate]\n", "frobnicate"),
    (_head() + "\n[grid]\n'wall.P' = [1e6]\n[[plots]]\nkind = 'ecdf'\nmetric = 'bogus'\n", "plots[0].metric"),
    ("not toml ]]", "not valid TOML"),
    (_head() + "\n[grid]\n'wall.P' = [1e6]\n[outputs]\ntimeseries_interval = 1e-3\n", "outputs.timeseries_interval"),
    (_head() + "\n[grid]\n'wall.P' = [1e6]\n[outputs]\ntimeseries = true\ntimeseries_interval = -1e-3\n",
     "outputs.timeseries_interval: must be > 0"),
    (_head() + "\n[grid]\n'wall.P' = [1e6]\n[outputs]\ntimeseries = true\ntimeseries_interval = 1.0\n",
     "shorter than the run"),
]


@pytest.mark.parametrize("body, words", BAD, ids=[w for _, w in BAD])
def test_bad_sweep_file_is_exit_2_with_the_key(tmp_path, capsys, body, words):
    p = _write(tmp_path, body)
    rc = cli.main(["sweep", str(p), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and str(p) in err[0] and words in err[0], err
    assert not (tmp_path / "o").exists()          # nothing written for a bad file


def test_missing_sweep_file_is_exit_2(tmp_path, capsys):
    assert cli.main(["sweep", str(tmp_path / "none.toml")]) == 2
    assert "sweep file not found" in capsys.readouterr().err


def test_out_dir_of_something_else_is_refused(tmp_path, capsys):
    p = _write(tmp_path, _head() + "\n[grid]\n'wall.P' = [9e6]\n")
    other = tmp_path / "mine"
    other.mkdir()
    (other / "thesis.tex").write_text("x")
    assert cli.main(["sweep", str(p), "--out", str(other), "--quiet"]) == 2
    assert "not a sweep's output directory" in capsys.readouterr().err
    assert sorted(x.name for x in other.iterdir()) == ["thesis.tex"]


# ------------------------------------------------------------------------------------------------
# expansion

def test_grid_is_the_cartesian_product_in_file_order(tmp_path):
    p = _write(tmp_path, _head(runs='["sliding_pd", "pd"]') + """
    [grid]
    "wall.P" = [3e6, 9e6, 2.7e7]
    "runs.0.gains.eta" = [500.0, 1000.0]
    "experiment.algorithm" = ["gauss-seidel", "jacobi"]
    """)
    s = sw.load_sweep(p)
    pts = sw.expand(s)
    want = list(itertools.product([3e6, 9e6, 2.7e7], [500.0, 1000.0], ["gauss-seidel", "jacobi"]))
    assert len(pts) == 3 * 2 * 2 and s.size() == 12 * 2
    assert [tuple(pt.values.values()) for pt in pts] == want
    assert pts[1].overrides[-3:] == ("wall.P=3000000.0", "runs.0.gains.eta=500.0", 'experiment.algorithm="jacobi"')
    assert pts[0].overrides[0] == "experiment.stop=0.02"
    # each point's overrides resolve, through the --set path, to the values asked for
    from subcontact.scenario import load_scenario
    sc = load_scenario(s.scenario, overrides=pts[-1].overrides)
    assert (sc.wall.P, sc.runs[0].gains.eta, sc.algorithm) == (2.7e7, 1000.0, "jacobi")


def _mc(tmp_path, dists: str, n: int, seed: int = 7, grid: str = ""):
    p = _write(tmp_path, _head() + f"samples = {n}\nseed = {seed}\n[montecarlo]\n{dists}\n{grid}",
               name=f"mc{seed}_{n}.toml")
    return sw.load_sweep(p)


def test_monte_carlo_moments_and_seeded_reproducibility(tmp_path):
    n = 4000
    rex = load_vehicle("rexrov")
    m0 = rex.to_flat()["mass"]
    s = _mc(tmp_path, """
    "wall.P" = { dist = "uniform", low = 1e6, high = 3e6 }
    "wall.D" = { dist = "normal", mean = 36e3, std = 2e3 }
    "runs.0.gains.eta" = { dist = "loguniform", low = 100.0, high = 10000.0 }
    "vehicle.overrides.mass" = { dist = "relative", pct = 50 }
    """, n)
    pts = sw.expand(s)
    assert len(pts) == n
    x = {k: np.array([pt.values[k] for pt in pts]) for k in s.varied}
    se = lambda sd: 4 * sd / math.sqrt(n)                     # 4 standard errors of the mean
    # uniform(a, b): mean (a+b)/2, variance (b-a)^2/12
    assert abs(x["wall.P"].mean() - 2e6) < se(2e6 / math.sqrt(12))
    assert x["wall.P"].var() == pytest.approx((2e6) ** 2 / 12, rel=0.08)
    assert x["wall.P"].min() >= 1e6 and x["wall.P"].max() <= 3e6
    # normal
    assert abs(x["wall.D"].mean() - 36e3) < se(2e3)
    assert x["wall.D"].std() == pytest.approx(2e3, rel=0.05)
    # log-uniform: log x uniform on [ln 100, ln 1e4]; mean of x = (b - a) / ln(b/a)
    lx = np.log(x["runs.0.gains.eta"])
    assert abs(lx.mean() - math.log(1000.0)) < se(math.log(100) / math.sqrt(12))
    assert x["runs.0.gains.eta"].mean() == pytest.approx((1e4 - 100) / math.log(100), rel=0.06)
    # relative +-50 % around the preset's mass
    assert s.base_values["vehicle.overrides.mass"] == m0
    assert x["vehicle.overrides.mass"].min() >= 0.5 * m0 and x["vehicle.overrides.mass"].max() <= 1.5 * m0
    assert abs(x["vehicle.overrides.mass"].mean() - m0) < se(m0 / math.sqrt(12))
    # independent keys: no correlation between samples of two keys
    assert abs(np.corrcoef(x["wall.P"], x["wall.D"])[0, 1]) < 4 / math.sqrt(n)
    # seeded: same seed, same samples; another seed, other samples
    again = sw.expand(_mc(tmp_path, """
    "wall.P" = { dist = "uniform", low = 1e6, high = 3e6 }
    "wall.D" = { dist = "normal", mean = 36e3, std = 2e3 }
    "runs.0.gains.eta" = { dist = "loguniform", low = 100.0, high = 10000.0 }
    "vehicle.overrides.mass" = { dist = "relative", pct = 50 }
    """, n))
    assert [pt.values for pt in again] == [pt.values for pt in pts]
    other = sw.expand(_mc(tmp_path, '"wall.P" = { dist = "uniform", low = 1e6, high = 3e6 }', n, seed=8))
    assert not np.allclose([pt.values["wall.P"] for pt in other], x["wall.P"])


def test_grid_times_monte_carlo_shares_the_samples(tmp_path):
    s = _mc(tmp_path, '"wall.D" = { dist = "relative", pct = 10 }', 5,
            grid='[grid]\n"runs.0.gains.eta" = [500.0, 1000.0, 2000.0]\n')
    pts = sw.expand(s)
    assert len(pts) == 15
    d = np.array([pt.values["wall.D"] for pt in pts]).reshape(3, 5)
    assert np.all(d == d[0]) and len(set(d[0])) == 5
    assert [pt.values["runs.0.gains.eta"] for pt in pts[::5]] == [500.0, 1000.0, 2000.0]


def test_varying_the_vehicle_pins_the_controllers_model_at_the_nominal_vehicle(tmp_path):
    """The model-free claim: the controller's M_hat (its only model knowledge) is the nominal vehicle's
    while the plant's parameters vary (controller_model = "nominal", the default)."""
    from subcontact.scenario import load_scenario
    s = _mc(tmp_path, '"vehicle.overrides.mass" = { dist = "relative", pct = 50 }', 3)
    nominal = load_vehicle("rexrov").M_hat()
    for pt in sw.expand(s):
        sc = load_scenario(s.scenario, overrides=pt.overrides)
        assert sc.vehicle.mass == pytest.approx(pt.values["vehicle.overrides.mass"])
        assert sc.runs[0].gains.M_hat == pytest.approx(nominal)
        assert sc.vehicle.M_hat() != pytest.approx(nominal)


def test_hash_depends_on_the_resolved_scenario_only(tmp_path):
    from subcontact.scenario import load_scenario
    a = load_scenario(SETPOINT, overrides=["wall.P=9e6"])          # the file's own value, written again
    b = load_scenario(SETPOINT)
    c = load_scenario(SETPOINT, overrides=["wall.P=9.000001e6"])
    assert sw.scenario_hash(a, "pd") == sw.scenario_hash(b, "pd")
    assert sw.scenario_hash(a, "pd") != sw.scenario_hash(c, "pd")
    assert sw.scenario_hash(a, "pd") != sw.scenario_hash(a, "sliding_pd")


# ------------------------------------------------------------------------------------------------
# running: rows for failures, resume, executors

@pytest.fixture()
def counting(monkeypatch):
    """Count the simulations actually executed in this process (workers = 1)."""
    calls = []
    real = sw_rows._simulate

    def counted(scen, run, fmu_dir, **kw):
        calls.append((scen.step, scen.wall.P, run))
        return real(scen, run, fmu_dir, **kw)
    monkeypatch.setattr(sw_rows, "_simulate", counted)
    return calls


STEPS = """
[grid]
"experiment.step" = [5e-5, 4e-4]
"wall.P" = [9e6, -1.0]
"""


def test_failed_and_diverged_runs_are_rows(tmp_path, fmus, counting):
    p = _write(tmp_path, _head(extra_set=("experiment.allow_unstable_step=true", "experiment.decimation=1"),
                               stop=0.04) + STEPS)
    s = sw.load_sweep(p)
    rep = sw.run_sweep(s, tmp_path / "o", workers=1, fmu_dir=fmus, progress=False)
    df = pd.read_parquet(tmp_path / "o" / "table.parquet")
    assert len(df) == 4 and rep["executed"] == 2 and rep["invalid"] == 2 and len(counting) == 2
    by = {(r["experiment.step"], r["wall.P"]): r for r in df.to_dict("records")}
    ok = by[(5e-5, 9e6)]
    assert ok["status"] == "completed" and math.isnan(ok["diverged_at"])
    assert ok["h_bound"] == pytest.approx(1.51351e-4, rel=1e-4)        # docs/force_loop_bound.md
    # 4e-4 s is beyond the bound: |1 - hG| = 4.3 per step, so it blows up within the 100 steps
    dv = by[(4e-4, 9e6)]
    assert dv["status"] == "diverged" and 0 < dv["diverged_at"] <= 0.04 and dv["message"]
    for P in (-1.0,):
        for h in (5e-5, 4e-4):
            bad = by[(h, P)]
            assert bad["status"] == "failed" and "wall" in bad["message"] and "invalid scenario" in bad["message"]
    # the CSV holds the same table
    csv = pd.read_csv(tmp_path / "o" / "table.csv")
    assert list(csv.columns) == list(df.columns) and len(csv) == 4
    assert list(df.columns[:6]) == ["point", "run", "experiment.step", "wall.P", "status", "diverged_at"]


def test_resume_skips_the_runs_already_in_the_table(tmp_path, fmus, counting):
    body = _head() + '\n[grid]\n"runs.0.gains.eta" = [500.0, 1000.0]\n'
    p = _write(tmp_path, body)
    out = tmp_path / "o"
    r1 = sw.run_sweep(sw.load_sweep(p), out, workers=1, fmu_dir=fmus, progress=False)
    assert r1["executed"] == 2 and len(counting) == 2
    r2 = sw.run_sweep(sw.load_sweep(p), out, workers=1, fmu_dir=fmus, progress=False)
    assert r2["executed"] == 0 and r2["skipped"] == 2 and len(counting) == 2
    p.write_text(p.read_text().replace("[500.0, 1000.0]", "[500.0, 1000.0, 2000.0]"))
    r3 = sw.run_sweep(sw.load_sweep(p), out, workers=1, fmu_dir=fmus, progress=False)
    assert r3["executed"] == 1 and len(counting) == 3 and counting[-1][2] == "sliding_pd"
    df = pd.read_parquet(out / "table.parquet")
    assert sorted(df["runs.0.gains.eta"]) == [500.0, 1000.0, 2000.0] and df["hash"].is_unique


def test_timeseries_are_optional(tmp_path, fmus):
    body = _head() + '\n[grid]\n"runs.0.gains.eta" = [1000.0]\n'
    s = sw.load_sweep(_write(tmp_path, body))
    sw.run_sweep(s, tmp_path / "a", workers=1, fmu_dir=fmus, progress=False)
    assert not (tmp_path / "a" / "timeseries").exists()
    s2 = sw.load_sweep(_write(tmp_path, body + "\n[outputs]\ntimeseries = true\n", name="ts.toml"))
    sw.run_sweep(s2, tmp_path / "b", workers=1, fmu_dir=fmus, progress=False)
    [f] = list((tmp_path / "b" / "timeseries").glob("*.parquet"))
    ts = pd.read_parquet(f)
    df = pd.read_parquet(tmp_path / "b" / "table.parquet")
    assert f.stem == df["hash"][0]
    assert len(ts) == 0.02 / 1e-3 + 1 and ts["time"].iloc[-1] == pytest.approx(0.02)   # decimation 20 of 5e-5


SAME = _head(runs='["sliding_pd", "pd"]') + """
[grid]
"runs.0.gains.eta" = [500.0, 2000.0]
"wall.P" = [3e6, 9e6]
"""

_VOLATILE = ["sim_time_s", "task_time_s"]


def _rows(out):
    return pd.read_parquet(out / "table.parquet").drop(columns=_VOLATILE).sort_values(["point", "run"]).reset_index(drop=True)


@pytest.fixture(scope="module")
def local_two_workers(tmp_path_factory, fmus):
    d = tmp_path_factory.mktemp("same")
    p = d / "same.toml"
    p.write_text(textwrap.dedent(SAME))
    out = d / "local"
    rep = sw.run_sweep(sw.load_sweep(p), out, workers=2, fmu_dir=fmus, progress=False)
    return p, out, rep


def test_two_local_workers_give_the_rows_of_one(local_two_workers, tmp_path, fmus):
    p, out, rep = local_two_workers
    assert rep["executed"] == 8 and rep["status"] == {"completed": 8}
    one = tmp_path / "one"
    sw.run_sweep(sw.load_sweep(p), one, workers=1, fmu_dir=fmus, progress=False)
    pd.testing.assert_frame_equal(_rows(out), _rows(one))
    df = _rows(out)
    # the sliding PD regulates the force, the PD does not (paper §4): a check that the rows hold real runs
    assert (df[df.run == "pd"]["lambda_final_error"].abs() > 100).all()
    assert (df[df.run == "sliding_pd"]["lambda_final_error"].abs() < 17).all()


def test_a_warmed_worker_gives_the_rows_of_a_cold_one(tmp_path, fmus, monkeypatch):
    """sweep.warm_up (what each local worker does before its first task) puts the base scenario's FMUs,
    instantiated, into the worker's pool: the first task then only resets them, and its row (and the
    next one's) equals that of fresh instances exactly."""
    from subcontact.cosim.master import InstancePool
    p = tmp_path / "same.toml"
    p.write_text(textwrap.dedent(SAME))
    s = sw.load_sweep(p)
    from subcontact.scenario import load_scenario
    tasks = []
    for pt in sw.expand(s)[::2][:2]:                 # eta = 500 and 2000
        scen = load_scenario(s.scenario, overrides=pt.overrides)
        tasks.append({"point": pt.index, "run": "sliding_pd", "hash": sw.scenario_hash(scen, "sliding_pd"),
                      "values": pt.values, "scenario": scen})
    cold = [sw.run_task(dict(t, reuse=False), fmus) for t in tasks]
    pool = InstancePool()
    monkeypatch.setattr(sw_rows, "_POOL", pool)
    try:
        assert sw.warm_up(s.base, "sliding_pd", fmus)
        assert (pool.instantiations, pool.resets) == (3, 0)
        warm = [sw.run_task(t, fmus) for t in tasks]
        assert (pool.instantiations, pool.resets) == (3, 6)
    finally:
        pool.close()
    strip = lambda r: {k: v for k, v in r.items() if k not in _VOLATILE}   # noqa: E731
    assert [strip(r) for r in warm] == [strip(r) for r in cold]
    assert warm[0]["status"] == "completed" and warm[0]["lambda_rms_error"] != warm[1]["lambda_rms_error"]
    assert not sw.warm_up(s.base, "no_such_run", fmus)                         # best effort: False, no raise


def test_dask_local_cluster_gives_the_rows_of_local_processes(local_two_workers, tmp_path, fmus):
    pytest.importorskip("distributed")
    p, out, _ = local_two_workers
    dk = tmp_path / "dask"
    rep = sw.run_sweep(sw.load_sweep(p), dk, dask="local:2", fmu_dir=fmus, progress=False)
    assert rep["executed"] == 8 and rep["executor"] == "dask local:2"
    pd.testing.assert_frame_equal(_rows(out), _rows(dk))


def test_an_existing_cluster_keeps_the_fmus_between_sweeps(local_two_workers, tmp_path, fmus):
    """On a long-lived cluster (a scheduler address) the first sweep ships the FMUs its systems use; the
    next one finds them on every worker (nothing re-sent) and gives the same rows as local processes."""
    distributed = pytest.importorskip("distributed")
    p, out, _ = local_two_workers
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        sw.run_sweep(sw.load_sweep(p), tmp_path / "d1", dask=cluster.scheduler_address, fmu_dir=fmus,
                     progress=False)
        caches = client.run(lambda: {k: sorted(f.name for f in v[0].glob("*.fmu"))
                                     for k, v in sw_shipping._FMU_CACHE.items()})
        assert len(caches) == 2
        for per_worker in caches.values():         # only the paper loop's three FMUs went to the workers
            assert list(per_worker.values()) == [["PDController.fmu", "ReferenceGenerator.fmu",
                                                  "SlidingPDController.fmu", "SubmarinePlant.fmu"]]
        [key] = {k for c in caches.values() for k in c}
        assert all(client.run(sw_shipping.holds_fmus, key).values())
        sw.run_sweep(sw.load_sweep(p), tmp_path / "d2", dask=cluster.scheduler_address, fmu_dir=fmus,
                     progress=False)
        assert client.run(lambda: len(sw_shipping._FMU_CACHE)) == {w: 1 for w in caches}
    pd.testing.assert_frame_equal(_rows(out), _rows(tmp_path / "d2"))


def test_bad_dask_address_is_exit_2(tmp_path, capsys, fmus):
    p = _write(tmp_path, _head() + '\n[grid]\n"wall.P" = [9e6]\n')
    assert cli.main(["sweep", str(p), "--dask", "local:zero", "--out", str(tmp_path / "o"), "--quiet",
                     "--fmus", str(fmus)]) == 2
    assert "local:N" in capsys.readouterr().err


def test_sweep_command_end_to_end_with_plots(tmp_path, capsys, fmus):
    p = _write(tmp_path, _head() + """
    [grid]
    "runs.0.gains.eta" = [500.0, 2000.0]
    "wall.P" = [3e6, 9e6]
    [[plots]]
    kind = "heatmap"
    x = "runs.0.gains.eta"
    y = "wall.P"
    z = "lambda_rms_error"
    [[plots]]
    kind = "line"
    x = "runs.0.gains.eta"
    y = "lambda_rms_error"
    by = "wall.P"
    logx = true
    """)
    out = tmp_path / "o"
    assert cli.main(["sweep", str(p), "--out", str(out), "--workers", "1", "--quiet", "--fmus", str(fmus)]) == 0
    text = capsys.readouterr().out
    assert "4 rows (4 completed)" in text and "ran 4 now" in text
    pngs = sorted(x.name for x in out.glob("*.png"))
    assert pngs == ["plot1_heatmap_lambda_rms_error.png", "plot2_line_lambda_rms_error.png"]
    assert cli.main(["sweep", str(p), "--out", str(out), "--quiet", "--fmus", str(fmus)]) == 0
    assert "ran 0 now, 4 already in the table" in capsys.readouterr().out


def test_sweep_plots_draw_what_the_table_holds(tmp_path):
    """ECDF and sensitivity from a synthetic table with a known dependence."""
    import matplotlib
    matplotlib.use("Agg")
    from subcontact.sweep import plots as sweep_plots
    s = _mc(tmp_path, '"wall.P" = { dist = "uniform", low = 1e6, high = 3e6 }\n'
                      '"wall.D" = { dist = "uniform", low = 1e4, high = 5e4 }', 200)
    pts = sw.expand(s)
    df = pd.DataFrame([{"point": pt.index, "run": "sliding_pd", "status": "completed", **pt.values,
                        "lambda_max_error": pt.values["wall.P"] * 1e-6} for pt in pts])
    fig = sweep_plots.figure(s, df, sw.Plot(kind="ecdf", metric="lambda_max_error", threshold=2.0))
    [line] = fig.axes[0].get_lines()[:1]
    x, y = line.get_xdata(), line.get_ydata()
    assert y[-1] == 1.0 and len(x) == 200 and np.all(np.diff(x) >= 0)
    assert "below 2" in fig.axes[0].get_legend().get_texts()[0].get_text()
    fig = sweep_plots.figure(s, df, sw.Plot(kind="sensitivity", metric="lambda_max_error"))
    bars = [b.get_width() for b in fig.axes[0].patches]
    assert bars[0] == pytest.approx(1.0) and abs(bars[1]) < 0.3          # P matters (monotone), D does not


@pytest.mark.parametrize("name, rows", [("example", 3 * 3), ("model_uncertainty", 200), ("step_size", 11),
                                        ("realistic_gains", 9)])
def test_shipped_sweeps_load_with_their_sizes(name, rows):
    s = sw.load_sweep(REPO / "sweeps" / f"{name}.toml")
    assert s.size() == rows and len(sw.expand(s)) * len(s.selected_runs()) == rows


def test_vehicle_parameters_with_dots_are_one_key():
    """`vehicle.overrides.D_lin.surge` names the parameter D_lin.surge (quoted or not)."""
    from subcontact.scenario import load_scenario
    sc = load_scenario(SETPOINT, overrides=["vehicle.overrides.D_lin.surge=-10",
                                            'vehicle.overrides."D_quad.heave"=-11'])
    flat = sc.vehicle.to_flat()
    assert (flat["D_lin.surge"], flat["D_quad.heave"]) == (-10.0, -11.0)
    s = sw.load_sweep(REPO / "sweeps" / "model_uncertainty.toml")
    assert s.base_values["vehicle.overrides.D_quad.pitch"] == load_vehicle("rexrov").to_flat()["D_quad.pitch"]


def test_reused_instances_give_the_results_of_fresh_ones(fmus):
    """fmi2Reset between runs (the sweep workers' instance pool): runs A, B, A through one pool are
    bit-identical to the same runs on freshly instantiated FMUs, and the pool instantiated each FMU once."""
    from subcontact.cosim.master import Master
    from subcontact.runner import closed_loop
    from subcontact.scenario import load_scenario
    a = load_scenario(SETPOINT, overrides=["experiment.stop=0.01"])
    b = load_scenario(SETPOINT, overrides=["experiment.stop=0.01", "runs.0.gains.eta=300", "wall.P=3e6"])

    def run(scen, pool):
        inst, con, rec = closed_loop(scen, scen.runs[0], fmus)
        return Master(inst, con, rec, algorithm=scen.algorithm, pool=pool).run(scen.start, scen.stop, scen.step).data

    _assert_pooled_runs_equal_fresh(run, a, b, n_fmus=3)


def _assert_pooled_runs_equal_fresh(run, a, b, n_fmus):
    """run(scenario, pool) -> the recorded data: A, B, A through one InstancePool (each FMU instantiated
    once, then reset before every run) are bit-identical to fresh instances of A and B, which differ."""
    from subcontact.cosim.master import InstancePool
    fresh = [run(a, None), run(b, None)]
    pool = InstancePool()
    try:
        pooled = [run(a, pool), run(b, pool), run(a, pool)]
        assert pool.instantiations == n_fmus and pool.resets == 2 * n_fmus
    finally:
        pool.close()
    assert not np.array_equal(fresh[0], fresh[1])
    assert np.array_equal(pooled[0], fresh[0]) and np.array_equal(pooled[1], fresh[1])
    assert np.array_equal(pooled[2], fresh[0])


def test_deduplicated_extraction_gives_every_member_of_every_fmu(fmus, monkeypatch):
    """The sweep's shared extraction: every member of each FMU is in its directory with the archive's
    bytes; the members two FMUs have in common (their private package) are one file (hard links)."""
    import os
    import zipfile
    monkeypatch.setattr(sw_local, "_SHARED_MEMBERS", {})
    names = ("SubmarinePlant", "SlidingPDController")
    dirs = [Path(sw_local.extract_deduplicated(fmus / f"{n}.fmu")) for n in names]
    for n, d in zip(names, dirs):
        with zipfile.ZipFile(fmus / f"{n}.fmu") as z:
            members = [i for i in z.infolist() if not i.is_dir()]
            for i in members:
                assert (d / i.filename).read_bytes() == z.read(i), (n, i.filename)
        assert sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file()) == sorted(i.filename for i in members)
    shared = [p.relative_to(dirs[0]) for p in dirs[0].rglob("*.so") if "resources" in p.parts]
    assert len(shared) >= 10
    assert all(os.path.samefile(dirs[0] / r, dirs[1] / r) for r in shared)
    assert not os.path.samefile(dirs[0] / "modelDescription.xml", dirs[1] / "modelDescription.xml")


def test_deduplicated_extraction_links_only_our_private_package(fmus, tmp_path, monkeypatch):
    """Two byte-identical FMU files (a copy under another name): only the private package's and the bundled
    pythonfmu's members are hard-linked; the binary is not (the dynamic loader would return the first
    copy's handle for the second path: one inode), nor the model description or other resources."""
    import os
    import shutil
    monkeypatch.setattr(sw_local, "_SHARED_MEMBERS", {})
    copy = tmp_path / "copy.fmu"
    shutil.copyfile(fmus / "SubmarinePlant.fmu", copy)
    a, b = Path(sw_local.extract_deduplicated(fmus / "SubmarinePlant.fmu")), Path(sw_local.extract_deduplicated(copy))
    files = [p.relative_to(a) for p in a.rglob("*") if p.is_file()]
    linked = {str(r) for r in files if os.path.samefile(a / r, b / r)}
    assert linked and all(r.startswith(("resources/_subcontact_", "resources/pythonfmu/")) for r in linked)
    assert {str(r) for r in files if str(r).startswith(("resources/_subcontact_", "resources/pythonfmu/"))} == linked
    assert not os.path.samefile(a / "binaries" / "linux64" / "SubmarinePlant.so", b / "binaries" / "linux64" / "SubmarinePlant.so")


def test_in_place_reset_five_fmus_and_after_a_failed_run(fmus):
    """fmi2Reset in place (the glue's fmi2c_reset: the slave object is kept, its attributes go back to what
    construction left) on the five-FMU loop (thrusters with their lag state, sensors with their seeded
    noise, the controller at its own rate): runs A, B, A through one pool are bit-identical to fresh
    instances, each FMU instantiated once; an instance reset after an invalid parameter (its run failed
    at initialization) runs A again exactly."""
    from subcontact.runner import simulate_run
    from subcontact.scenario import load_scenario
    real = (REPO / "scenarios" / "realistic_setpoint.toml").as_posix()
    a = load_scenario(real, overrides=["experiment.stop=0.02"])
    b = load_scenario(real, overrides=["experiment.stop=0.02", "runs.0.gains.eta=300", "wall.P=3e6"])

    def run(scen, pool):
        return simulate_run(scen, scen.runs[0], fmus, pool=pool, warn=lambda m: None).result.data

    _assert_pooled_runs_equal_fresh(run, a, b, n_fmus=5)

    # fmpy directly: a plant instance whose initialization failed (negative mass), reset, then run A's
    # paper loop: the same outputs as a fresh plant
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    path = str(fmus / "SubmarinePlant.fmu")
    md = read_model_description(path)
    ud = extract(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}

    def steps(s, n=50):
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        out = []
        for k in range(n):
            s.setReal([vr["u.X"]], [100.0 + k])
            s.doStep(currentCommunicationPoint=k * 1e-4, communicationStepSize=1e-4)
            out.append(s.getReal([vr["q.x"], vr["q.z"], vr["lambda"]]))
        return out

    def new():
        s = FMU2Slave(guid=md.guid, unzipDirectory=ud, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="plant")
        s.instantiate()
        return s

    s0 = new()
    ref = steps(s0)
    s0.terminate()
    s0.freeInstance()
    s = new()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([vr["vehicle.mass"]], [-1.0])
    from fmpy.fmi1 import FMICallException
    with pytest.raises(FMICallException):    # the invalid parameter: fmi2Error, the instance will not step
        s.exitInitializationMode()
    s.reset()
    again = steps(s)
    s.terminate()
    s.freeInstance()
    assert again == ref and ref[-1][1:] != ref[0][1:]     # it moved (z, lambda)


@pytest.mark.parametrize("workers", ["1", "2"])
def test_sigterm_keeps_the_finished_rows_and_resume_completes(tmp_path, fmus, workers):
    import signal
    import subprocess
    import sys
    import time
    # 12 runs of 4 s (80 000 steps, ~0.2-0.4 s each with the C kernels; 1 s runs all finished before the signal
    # on a quiet machine): the signal comes after the first row and well before the end (the table's first
    # checkpoint is 5 s away: the table the signal leaves is the one written at termination)
    etas = ", ".join(str(100.0 * k) for k in range(1, 13))
    p = _write(tmp_path, _head(stop=4.0) + f'\n[grid]\n"runs.0.gains.eta" = [{etas}]\n')
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "subcontact", "sweep", str(p), "--out", str(out), "--fmus", str(fmus),
           "--workers", workers, "--quiet"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t_end = time.time() + 120
    journal = out / "rows.jsonl"
    while time.time() < t_end and proc.poll() is None:   # wait for the first finished row
        if journal.is_file() and journal.read_text().count("\n") >= 1:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    if proc.returncode in (0, -signal.SIGTERM) and len(pd.read_parquet(out / "table.parquet")) == 12:
        pytest.skip("the sweep finished before the signal (machine too fast for this test)")
    assert proc.returncode == 143 and "terminated (SIGTERM)" in err and "resume" in err, err
    n = len(pd.read_parquet(out / "table.parquet"))
    assert n < 12 and set(pd.read_parquet(out / "table.parquet")["status"]) <= {"completed"}
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"ran {12 - n} now, {n} already in the table" in r.stdout, r.stdout


# ------------------------------------------------------------------------------------------------
# a sweep run is a `subcontact run` of the same resolved scenario (any [system]), on a shared time grid

REALISTIC = (REPO / "scenarios" / "realistic_setpoint.toml").as_posix()
REAL_SWEEP = f"""
[sweep]
name = "real"
scenario = "{REALISTIC}"
set = ["experiment.stop=0.1", "outputs.transient=0.05"]
runs = ["sliding_pd_retuned", "pd_retuned"]
[grid]
"runs.1.gains.k_d" = [5.0, 7.5]
[outputs]
timeseries = true
"""


@pytest.fixture(scope="module")
def realistic_sweep(tmp_path_factory, fmus):
    """The sweep as a user runs it (`subcontact sweep`, one worker: its instances reused), in a process
    of its own."""
    import json
    import subprocess
    import sys
    d = tmp_path_factory.mktemp("real")
    p = d / "real.toml"
    p.write_text(REAL_SWEEP)
    r = subprocess.run([sys.executable, "-m", "subcontact", "sweep", str(p), "--out", str(d / "o"), "--workers", "1",
                        "--quiet", "--no-plots", "--fmus", str(fmus)], cwd=REPO, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    return d / "o", json.loads((d / "o" / "sweep.json").read_text())["last_invocation"]


def test_system_sweep_rows_equal_the_summaries_of_subcontact_run(realistic_sweep, fmus):
    """Five FMUs, multi-rate (controller and reference at 1 kHz, plant at 50 us), thrusters and sensors:
    each row (the worker's instances reused with fmi2Reset from the second run on) holds exactly the
    numbers of a single subcontact.run of the same scenario, which instantiates its FMUs afresh."""
    import subcontact
    out, rep = realistic_sweep
    assert rep["status"] == {"completed": 4}
    df = pd.read_parquet(out / "table.parquet")
    for k_d in (5.0, 7.5):
        res = subcontact.run(REALISTIC, overrides={"experiment.stop": 0.1, "outputs.transient": 0.05,
                                                   "runs.1.gains.k_d": k_d}, fmu_dir=fmus)
        for run in ("sliding_pd_retuned", "pd_retuned"):
            [row] = df[(df["runs.1.gains.k_d"] == k_d) & (df.run == run)].to_dict("records")
            s = res[run].summary
            assert s["status"] == "completed"
            assert row["lambda_max_error"] == s["max_abs_lambda_error_after_transient"]
            assert row["lambda_final_error"] == s["final_error"]["lambda"]
            for n in ("x", "z", "theta"):
                assert row[f"{n}_final_error"] == s["final_error"][f"q.{n}"]
            assert row["settling_z"] == (s["settling_time_2pct"]["q.z"] if s["settling_time_2pct"]["q.z"] is not None
                                         else math.inf)
            assert row["steps"] == s["performance"]["steps"] == 2000
            # after-transient RMS of the force error and the saturation share, from the run's CSV
            data = res[run].data
            t = data.index.to_numpy()
            el = (data["lambda"] - data["lambda_d"]).to_numpy()[t >= 0.05]
            assert row["lambda_rms_error"] == pytest.approx(np.sqrt(np.mean(el ** 2)), rel=1e-12)
            sat = data["thrusters.saturated_fraction"].to_numpy()
            assert row["saturation_fraction"] == pytest.approx(np.mean(sat[:-1] > 0), abs=1e-12)  # uniform samples
            assert row["saturated_thrusters_max"] == sat.max()
            for i in range(8):
                assert row[f"thrust_max.{i}"] == np.abs(data[f"thrusters.f_cmd.{i}"]).max()
    # the two k_d values change the retuned sliding PD and not the PD (whose rows hash differently only)
    sp = df[df.run == "sliding_pd_retuned"]["lambda_rms_error"].to_numpy()
    pdr = df[df.run == "pd_retuned"]["lambda_rms_error"].to_numpy()
    assert sp[0] != sp[1] and pdr[0] == pdr[1]
    # no h_max of the paper loop for this system: the generalised loop's spectral radius instead (< 1)
    assert df[df.run == "sliding_pd_retuned"]["h_bound"].isna().all()
    assert (df[df.run == "sliding_pd_retuned"]["force_loop_rho"] < 1).all()


def test_saturation_columns_are_nan_without_thrusters(local_two_workers):
    _, out, _ = local_two_workers
    df = pd.read_parquet(out / "table.parquet")
    assert df["saturation_fraction"].isna().all() and not any(c.startswith("thrust_max.") for c in df.columns)


def test_time_share_holds_each_sample_until_the_next():
    t = np.array([0.0, 0.1, 0.3, 0.6, 1.0])
    flag = np.array([True, False, True, False, True])     # the last sample's value covers no time
    assert sw_metrics.time_share(t, flag) == pytest.approx((0.1 + 0.3) / 1.0)


def test_time_series_of_different_steps_share_one_grid(tmp_path, fmus):
    """Steps 5e-5, 1e-4 and 4e-5, every step recorded: every series is on t_j = j x 1e-4 (the coarsest
    recording interval); samples that fall on the grid are taken as they are (every other one of the
    5e-5 run), the 4e-5 run's grid points between its samples are linear interpolation."""
    p = _write(tmp_path, _head(extra_set=("experiment.decimation=1",)) + """
    [grid]
    "experiment.step" = [5e-5, 1e-4, 4e-5]
    [outputs]
    timeseries = true
    """)
    out = tmp_path / "o"
    sw.run_sweep(sw.load_sweep(p), out, workers=1, fmu_dir=fmus, progress=False)
    df = pd.read_parquet(out / "table.parquet")
    import json
    assert json.loads((out / "sweep.json").read_text())["timeseries_interval"] == 1e-4
    series = {r["experiment.step"]: pd.read_parquet(out / "timeseries" / f"{r['hash']}.parquet")
              for r in df.to_dict("records")}
    grid = np.arange(201) * 1e-4
    for h, ts in series.items():
        assert np.array_equal(ts["time"].to_numpy(), grid), h
    # the 5e-5 run's every other sample is on the grid: taken exactly from a full-rate run of the scenario
    from subcontact.cosim.master import Master
    from subcontact.runner import closed_loop
    from subcontact.scenario import load_scenario
    sc = load_scenario(SETPOINT, overrides=["experiment.stop=0.02", "experiment.decimation=1", "experiment.step=5e-5"])
    inst, con, rec = closed_loop(sc, sc.runs[0], fmus)
    full = Master(inst, con, rec).run(sc.start, sc.stop, sc.step)
    assert np.array_equal(series[5e-5]["lambda"].to_numpy(), full["lambda"][::2])
    # 4e-5: every other grid point (2e-4 j) is its sample 5 j, the others are halfway between two samples
    sc4 = load_scenario(SETPOINT, overrides=["experiment.stop=0.02", "experiment.decimation=1", "experiment.step=4e-5"])
    inst, con, rec = closed_loop(sc4, sc4.runs[0], fmus)
    full4 = Master(inst, con, rec).run(sc4.start, sc4.stop, sc4.step)
    lam4 = np.interp(grid, full4["time"], full4["lambda"])
    np.testing.assert_allclose(series[4e-5]["lambda"].to_numpy(), lam4, rtol=1e-12, atol=1e-9)
    # subcontact compare overlays the three on that grid, one line per row, labelled by the step
    from subcontact.plots import compare_figure
    fig, drawn = compare_figure([out], ["lambda"])
    lines = fig.axes[0].get_lines()
    assert len(drawn["lambda"]) == 3 and sorted(drawn["lambda"]) == sorted(
        f"t: step={h:.4g} / sliding_pd" for h in (5e-5, 1e-4, 4e-5))
    assert all(np.array_equal(ln.get_xdata(), grid) for ln in lines[:3])
    assert cli.main(["compare", str(out), "--signals", "lambda,q.z", "--out", str(tmp_path / "c.png")]) == 0
    assert (tmp_path / "c.png").stat().st_size > 0


def test_compare_of_a_sweep_without_time_series_says_so(local_two_workers, tmp_path, capsys):
    _, out, _ = local_two_workers
    assert cli.main(["compare", str(out), "--out", str(tmp_path / "c.png")]) == 2
    assert "timeseries = true" in capsys.readouterr().err


def test_resample_interpolates_between_samples():
    t = np.array([0.0, 0.3, 0.6, 0.9])
    data = np.column_stack([t, 2.0 * t + 1.0])
    out = sw.resample(["time", "y"], data, 0.0, 0.2, 0.9)
    np.testing.assert_allclose(out[:, 0], [0.0, 0.2, 0.4, 0.6, 0.8])
    np.testing.assert_allclose(out[:, 1], 2.0 * out[:, 0] + 1.0, rtol=1e-15)


def test_sigkill_loses_no_finished_row(tmp_path, fmus):
    """A sweep killed without warning (SIGKILL: no handler, no final table) keeps every finished row in
    its journal (rows.jsonl, one line per row); the next invocation runs only the others."""
    import signal
    import subprocess
    import sys
    import time
    p = _write(tmp_path, _head(stop=0.3) + '\n[grid]\n"runs.0.gains.eta" = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0]\n')
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "subcontact", "sweep", str(p), "--out", str(out), "--fmus", str(fmus),
           "--workers", "1", "--quiet", "--no-plots", "--checkpoint", "0.01"]   # a table after the first row
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    journal = out / "rows.jsonl"
    t_end = time.time() + 120
    while time.time() < t_end and proc.poll() is None:      # the table after row 1, then row 2 in the journal
        # the table first: it is written (and the journal emptied) right after row 1
        if (out / "table.parquet").is_file() and journal.is_file() and len(journal.read_text().splitlines()) >= 1:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the sweep finished before the signal (machine too fast for this test)")
    table = pd.read_parquet(out / "table.parquet")
    lines = journal.read_text().splitlines() if journal.is_file() else []
    # a kill between the table's rewrite and the journal's truncation leaves rows in both: counted once
    hashes = set()
    for line in lines:
        try:
            hashes.add(json.loads(line)["hash"])
        except ValueError:
            pass                                  # a line cut short by the kill: that run runs again
    n_journal = len(hashes - set(table["hash"]))
    n = len(sw_table.read_table(out))
    assert len(lines) >= 1 and n == len(table) + n_journal and n < 6
    assert sw_table.read_table(out)["hash"].is_unique
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"ran {6 - n} now, {n} already in the table" in r.stdout, r.stdout
    df = pd.read_parquet(out / "table.parquet")
    assert len(df) == 6 and df["hash"].is_unique and set(df["status"]) == {"completed"}
    assert not journal.exists()


def test_users_fmus_travel_to_dask_workers_as_bytes(tmp_path, fmus):
    """A system with a user's FMU: what a Dask worker gets is the bytes of our FMUs and of the user's
    file, so a worker without the client's files (here: the user's file removed after the sweep read
    it) runs it from its own copy, with the results of the original."""
    import shutil
    user = tmp_path / "user" / "MyController.fmu"
    user.parent.mkdir()
    shutil.copyfile(fmus / "SlidingPDController.fmu", user)
    scen_file = tmp_path / "u.toml"
    scen_file.write_text(Path(SETPOINT).read_text().split("[[runs]]")[0] + """
[[runs]]
name = "mine"
controller = { fmu = "user/MyController.fmu" }
""")
    p = _write(tmp_path, f"""
    [sweep]
    name = "u"
    scenario = "{scen_file.as_posix()}"
    set = ["experiment.stop=0.02"]
    [grid]
    "wall.P" = [9e6]
    """)
    s = sw.load_sweep(p)
    [pt] = sw.expand(s)
    from subcontact.scenario import load_scenario
    scen = load_scenario(s.scenario, overrides=pt.overrides)
    task = {"point": 0, "run": "mine", "hash": "h", "values": pt.values, "scenario": scen, "reuse": False}
    assert sw_shipping.user_fmus([task]) == [str(user.resolve())]
    blobs = {"builtin": {f.name: f.read_bytes() for f in fmus.glob("*.fmu")},
             "user": {str(user.resolve()): user.read_bytes()}}
    here = sw.run_task(task, fmu_dir=fmus)
    user.unlink()
    there = sw.run_task(task, fmu_blobs=blobs)
    assert here["status"] == there["status"] == "completed", there["message"]
    assert here["lambda_final_error"] == there["lambda_final_error"] and here["steps"] == there["steps"] == 400
    d, remap = sw_shipping.materialize(blobs)
    assert Path(remap[str(user.resolve())]).is_file() and Path(remap[str(user.resolve())]).parent.parent == d


def test_a_finite_run_beyond_the_bound_is_an_unstable_row_as_run_says(tmp_path, fmus):
    """h = 2e-4 s > h_max = 1.51e-4 s, stopped at 2 ms: finite yet (the divergence comes at 11 ms), so
    subcontact run's assessment calls it unstable; the sweep's row says the same, with its metrics."""
    import subcontact
    p = _write(tmp_path, _head(extra_set=("experiment.allow_unstable_step=true", "experiment.decimation=1"),
                               stop=0.002) + '\n[grid]\n"experiment.step" = [2e-4]\n')
    sw.run_sweep(sw.load_sweep(p), tmp_path / "o", workers=1, fmu_dir=fmus, progress=False)
    [row] = pd.read_parquet(tmp_path / "o" / "table.parquet").to_dict("records")
    res = subcontact.run(SETPOINT, overrides={"experiment.stop": 0.002, "experiment.step": 2e-4,
                                              "experiment.decimation": 1, "experiment.allow_unstable_step": True},
                         fmu_dir=fmus)
    st = res["sliding_pd"].summary["status"]
    assert st.startswith("unstable: step") and row["status"] == "unstable" and row["message"] == st.split(": ", 1)[1]
    assert row["lambda_final_error"] == res["sliding_pd"].summary["final_error"]["lambda"]


def test_progress_bar_counts_runs_and_starts_at_the_rows_already_done(tmp_path, fmus, capsys):
    p = _write(tmp_path, _head() + '\n[grid]\n"runs.0.gains.eta" = [500.0, 1000.0]\n')
    out = tmp_path / "o"
    sw.run_sweep(sw.load_sweep(p), out, workers=1, fmu_dir=fmus, progress=True, plots=False)
    err = capsys.readouterr().err
    assert "sweep t" in err and "2/2" in err and "run" in err
    p.write_text(p.read_text().replace("[500.0, 1000.0]", "[500.0, 1000.0, 2000.0]"))
    sw.run_sweep(sw.load_sweep(p), out, workers=1, fmu_dir=fmus, progress=True, plots=False)
    err = capsys.readouterr().err
    assert "2/3" in err and "3/3" in err            # resumed: starts at the two rows in the table


def test_python_api_runs_a_sweep_and_returns_its_table(tmp_path, fmus):
    import subcontact
    p = _write(tmp_path, _head() + '\n[grid]\n"runs.0.gains.eta" = [500.0, 1000.0]\n')
    df = subcontact.run_sweep(p, tmp_path / "o", overrides={"experiment.stop": 0.01}, workers=1, fmu_dir=fmus)
    assert len(df) == 2 and set(df["status"]) == {"completed"} and (df["steps"] == 200).all()
    assert df.attrs["report"]["executed"] == 2
    pd.testing.assert_frame_equal(df, pd.read_parquet(tmp_path / "o" / "table.parquet"), check_like=False)
    with pytest.raises(sw.SweepError, match="experiment.colour"):
        subcontact.run_sweep(p, tmp_path / "o2", overrides={"experiment.colour": 1}, workers=1, fmu_dir=fmus)


def test_the_table_is_checkpointed_every_interval_not_at_the_first_row(tmp_path, fmus, monkeypatch):
    """The table is rewritten when checkpoint_s has passed since the sweep began (and at the end), not at
    once after the first row: the journal holds the rows meanwhile (a first rewrite takes a core from a
    worker as the runs begin). A checkpoint interval shorter than a run gives a rewrite after the first row."""
    import subcontact.sweep as sw_mod
    calls = []
    real = sw_run.write_table
    monkeypatch.setattr(sw_run, "write_table", lambda out, rows, varied: calls.append(len(rows)) or real(out, rows, varied))
    p = _write(tmp_path, _head(stop=0.05) + '\n[grid]\n"runs.0.gains.eta" = [100.0, 200.0, 300.0]\n')
    sw_mod.run_sweep(sw_mod.load_sweep(p), tmp_path / "a", workers=1, fmu_dir=fmus, progress=False, plots=False,
                     checkpoint_s=3600.0)
    assert calls == [3]                                  # only the final table
    calls.clear()
    sw_mod.run_sweep(sw_mod.load_sweep(p), tmp_path / "b", workers=1, fmu_dir=fmus, progress=False, plots=False,
                     checkpoint_s=1e-9)
    # after the first row, then (at most 5 % of the time in rewrites) maybe more, and the final table
    assert calls[0] == 1 and calls[-1] == 3 and calls == sorted(calls)
