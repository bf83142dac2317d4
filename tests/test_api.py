"""The Python API (subcontact.run / load_results / scenario_from_dict / overrides) returns real data."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import subcontact
from subcontact.scenario import ScenarioError, with_overrides

STOP = 0.2


def test_run_returns_dataframes_with_units_and_summary(fmus, tmp_path):  # noqa: F811
    """Both runs of the paper set-point; numbers checked against physics, not against themselves:
    the bilateral wall holds x = 2 m, the reference starts at its commanded values, and the summary's
    final lambda error is the DataFrame's last lambda minus lambda_d."""
    res = subcontact.run("paper_setpoint", overrides={"experiment.stop": STOP, "outputs.transient": 0.1},
                         fmu_dir=fmus.dir, out=tmp_path / "out")
    assert set(res.runs) == {"sliding_pd", "pd"}
    df = res["sliding_pd"].data
    n = round(STOP / 5e-5) // 20 + 1                      # decimation 20
    assert len(df) == n and df.index.name == "time"
    assert df.index[0] == 0.0 and math.isclose(df.index[-1], STOP, rel_tol=1e-12)
    assert df.attrs["units"]["lambda"] == "N" and df.attrs["units"]["q.theta"] == "rad"
    assert res["pd"].unit("u.M") == "N.m"
    assert np.max(np.abs(df["q.x"] - 2.0)) < 1e-9
    assert (df["q_d.z"] == 1.5).all() and (df["lambda_d"] == 170.0).all()
    assert df["q.theta"].iloc[0] == pytest.approx(math.radians(5.0), abs=1e-15)
    s = res["sliding_pd"].summary
    assert s["final_error"]["lambda"] == df["lambda"].iloc[-1] - 170.0
    assert res.metadata["scenario"]["overrides"] == ["experiment.stop=0.2", "outputs.transient=0.1"]
    # the sliding PD moved lambda toward 170 N within 0.2 s (fig. 3 of the paper: ~0.1 s)
    assert abs(df["lambda"].iloc[-1] - 170.0) < 20.0 < abs(df["lambda"].iloc[0] - 170.0)
    back = subcontact.load_results(tmp_path / "out")
    assert back["pd"].data.equals(res["pd"].data)       # exact round trip (17 digits, round_trip parser)
    raw = np.loadtxt(tmp_path / "out" / "pd.csv", delimiter=",", skiprows=1)
    assert np.array_equal(back["pd"].data.to_numpy(), raw[:, 1:]) and np.array_equal(back["pd"].data.index, raw[:, 0])


def test_scenario_from_dict_and_every_change_validated(fmus):  # noqa: F811
    scen = subcontact.load("paper_setpoint")
    data = dict(scen.raw)
    data["experiment"] = dict(data["experiment"], stop=0.05)
    data["runs"] = [{"name": "only", "controller": "pd"}]
    s = subcontact.scenario_from_dict(data, base_dir=scen.path.parent)
    assert [r.name for r in s.runs] == ["only"] and s.stop == 0.05
    res = subcontact.run(s, fmu_dir=fmus.dir)
    assert list(res.runs) == ["only"] and res.directory is None
    assert len(res["only"].data) == round(0.05 / 5e-5) // 20 + 1
    with pytest.raises(ScenarioError, match=r"experiment\.step: must be > 0"):
        with_overrides(s, {"experiment.step": -1e-4})
    with pytest.raises(ScenarioError, match=r"runs\[0\]\.gains\.k_q: unknown key"):
        subcontact.run(s, overrides={"runs.0.gains.k_q": 1.0})
    with pytest.raises(TypeError, match="bypass"):
        dataclasses.replace(s, step=1.0)
    bad = dict(data, experiment={"stop": 1.0})
    with pytest.raises(ScenarioError, match=r"<dict>: experiment\.step: missing key"):
        subcontact.scenario_from_dict(bad)


def test_load_results_of_a_missing_directory(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a results directory"):
        subcontact.load_results(tmp_path)
