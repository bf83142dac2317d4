"""scenarios/pipe_hold.toml, hull_slide.toml and hull_slide_ellipsoid.toml through the FMUs (SubmarinePlant on a
pipe, a sphere and an ellipsoid,
SlidingPDController reading the plant's contact normal n.*, ReferenceGenerator).

Independent expectations: the paper's force target held on the curved surface (|lambda - 170| < 2 N after the
0.5 s transient, the paper's claim for its controller), the contact point on the surface (the definition of
the pipe and the hull, written with numpy), the posture reached along the surface; the PD holds no force
(the paper's comparison); and the FMUs against the monolithic core loop (the shells add nothing, the
connection n.* carries the plant's normal)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow   # two 3 s closed-loop runs on the curved surfaces
ROOT = Path(__file__).resolve().parent.parent


def _cols(r):
    df = r.data
    c = {"time": df.index.to_numpy()}
    c.update({k: df[k].to_numpy() for k in df.columns})
    return c


@pytest.fixture(scope="module", params=["pipe_hold", "hull_slide", "hull_slide_ellipsoid"])
def scenario(request, fmus):
    import subcontact
    path = ROOT / "scenarios" / f"{request.param}.toml"
    res = subcontact.run(path, fmu_dir=fmus.dir)
    return request.param, subcontact.load(path), {r.name: _cols(r) for r in res}


def _distance(scen, q):
    """The contact point's signed distance from the surface (r_c = 0 here), from the definition; on an
    ellipsoid to first order, g / |grad g| with g = sum w_i^2 / a_i^2 - 1 (exact on the surface)."""
    w = q[:, :3] - np.asarray(scen.wall.center)
    if scen.wall.ellipsoid:
        A = np.asarray(scen.wall.semi_axes) ** 2
        return (np.sum(w**2 / A, axis=1) - 1.0) / np.linalg.norm(2.0 * w / A, axis=1)
    if scen.wall.surface == "pipe":
        e = np.asarray(scen.wall.axis)
        w = w - np.outer(w @ e, e)
    return np.linalg.norm(w, axis=1) - scen.wall.radius


def test_sliding_pd_holds_170_N_on_the_surface(scenario):
    name, scen, runs = scenario
    c = runs["sliding_pd"]
    after = c["time"] >= 0.5
    err = np.abs(c["lambda"][after] - 170.0)
    assert err.max() < 2.0, (name, err.max())
    assert abs(c["lambda"][-1] - 170.0) < 0.1
    q = np.column_stack([c[f"q.{k}"] for k in ("x", "y", "z", "phi", "theta", "psi")])
    assert np.abs(_distance(scen, q)).max() < 1e-9
    # the task along the surface: the posture reference reached (it lies on the surface)
    qd = np.column_stack([c[f"q_d.{k}"] for k in ("x", "y", "z", "phi", "theta", "psi")])
    assert np.abs(q[-1] - qd[-1]).max() < 1e-4
    assert np.abs(_distance(scen, qd)).max() < 1e-12
    moved = np.linalg.norm(q[-1, :3] - q[0, :3])
    assert moved == pytest.approx(0.5, abs=0.01)


def test_pd_holds_no_force(scenario):
    """The paper's comparison on the curved surface: the PD's contact force is not regulated to 170 N."""
    _, _, runs = scenario
    c = runs["pd"]
    assert np.abs(c["lambda"][c["time"] >= 0.5] - 170.0).max() > 50.0


def test_fmus_equal_the_core_loop(scenario):
    """The sliding PD's run through the FMUs, every recorded sample, against subcontact.oracle.run_loop with
    the core Plant and SlidingPD given the plant's contact normal."""
    from subcontact.core.control import SlidingPD
    from subcontact.core.plant import Plant
    from subcontact.oracle import run_loop
    name, scen, runs = scenario
    c = runs["sliding_pd"]
    run = next(r for r in scen.runs if r.name == "sliding_pd")
    stop = 1.0
    core = run_loop(Plant(scen.vehicle, scen.wall), SlidingPD(run.gains, scen.wall), scen.reference,
                    tuple(scen.q0) + tuple(scen.v0), scen.start, stop, scen.step)
    k = np.searchsorted(c["time"], stop + 1e-12)
    idx = np.rint(c["time"][:k] / scen.step).astype(int)
    for col in ("q.x", "q.y", "q.z", "q.theta", "lambda", "u.X", "u.Z", "u.M", "S_qF"):
        np.testing.assert_allclose(c[col][:k], core[col][idx], rtol=1e-9, atol=1e-9, err_msg=f"{name} {col}")
