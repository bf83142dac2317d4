"""The master on FMI 3.0 Co-Simulation FMUs: our own C test FMUs (tests/fmi3_models/: a bouncing ball whose
impacts are state events handled inside fmi3DoStep, a counter on a time-based periodic input clock, a state
space on fmi3Float64 arrays) against their closed-form answers, array connections by base name, clocks on the
base grid, mixed FMI 2.0 + FMI 3.0 systems, and the errors of misuse. Compiled and Python step loops alike.

    ball                      counter  (clock 'tick', period T: count += increment at each tick)
    ss1.x[2] --> ss2.u[2]     plant (FMI 2.0).q.x..q.psi --> ss.u[6] (FMI 3.0),  plant.q.z --> counter.increment
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fmi3_models.build import build  # noqa: E402
from subcontact.cosim.master import Connection, Instance, Master, MasterError  # noqa: E402
from subcontact.cosim.system import InvalidSystem  # noqa: E402

LOOPS = ["compiled", "python"]


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmi3_models")
    return {"ball": build("BouncingBall", out), "counter": build("ClockedCounter", out),
            "counter_const": build("ClockedCounter", out, constant_interval=0.003, name="ClockedCounter3ms"),
            "counter_stop": build("ClockedCounter", out, stop_after=3, name="ClockedCounterStop"),
            "ss": build("StateSpace", out), "ss22": build("StateSpace", out, nx=2, nu=2, name="StateSpace22"),
            "ss_m": build("StateSpace", out, u_unit="m", name="StateSpaceMetres")}


@pytest.fixture(params=LOOPS)
def loop(request, monkeypatch):
    if request.param == "python":
        monkeypatch.setenv("SUBCONTACT_COMPILED_LOOP", "0")
    else:
        monkeypatch.delenv("SUBCONTACT_COMPILED_LOOP", raising=False)
        monkeypatch.delenv("SUBCONTACT_PYTHON_LOOP", raising=False)
    return request.param


def _run(instances, connections, record, t_stop, h, allow=(), algorithm="gauss-seidel"):
    m = Master(instances, connections, record, algorithm=algorithm, allow_unconnected=allow, warn=lambda msg: None)
    r = m.run(0.0, t_stop, h)
    return m, r


def _ball_exact(t, g, e, h0):
    """Height, velocity and impacts so far of the ball dropped from rest at h0 (closed form)."""
    t1 = math.sqrt(2 * h0 / g)
    if t < t1:
        return h0 - 0.5 * g * t * t, -g * t, 0
    tk, w, n = t1, e * g * t1, 1          # impact time, rebound speed, impacts
    while t >= tk + 2 * w / g:
        tk, w, n = tk + 2 * w / g, e * w, n + 1
    s = t - tk
    return w * s - 0.5 * g * s * s, w - g * s, n


def test_bouncing_ball_matches_its_closed_form(models, loop):
    g, e, h0 = 9.81, 0.7, 1.0
    m, r = _run([Instance("ball", models["ball"], {"g": g, "e": e, "h0": h0})], [],
                [("h", "ball.h"), ("v", "ball.v"), ("n", "ball.bounces")], 2.55, 0.01)
    assert m.executor == loop
    exact = np.array([_ball_exact(t, g, e, h0) for t in r.data[:, 0]])
    assert r.data.shape == (256, 4)
    np.testing.assert_allclose(r.data[:, 1], exact[:, 0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.data[:, 2], exact[:, 1], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(r.data[:, 3], exact[:, 2])
    assert exact[-1, 2] >= 15 and np.diff(r.data[:, 3]).max() >= 2    # several impacts inside one step


def test_clocked_counter_counts_each_tick(models, loop):
    """'fixed' interval from the parameter (fmi3GetIntervalDecimal): 4 ms on a 1 ms grid, a tick at t0."""
    m, r = _run([Instance("c", models["counter"], {"period": 0.004, "increment": 2.5})], [],
                [("count", "c.count"), ("ticks", "c.ticks"), ("t_tick", "c.t_tick")], 0.05, 1e-3)
    assert m.executor == loop
    k = np.arange(51)
    ticks = k // 4 + 1
    np.testing.assert_array_equal(r.data[:, 2], ticks)
    np.testing.assert_array_equal(r.data[:, 1], 2.5 * ticks)
    np.testing.assert_allclose(r.data[:, 3], (k // 4) * 4 * 1e-3, rtol=0, atol=1e-15)


def test_ticks_at_one_instant_follow_the_connections(models, loop):
    """a.count -> b.increment, both clocks ticking together (b listed first): the Gauss-Seidel order puts a's
    tick first (a clocked output changes at its tick), so b adds a's count of the same instant:
    a.count_j = j + 1, b.count_j = sum of (i + 1) for i <= j; the listed order would lag b by one tick."""
    insts = [Instance("b", models["counter"], {"period": 0.002}), Instance("a", models["counter"], {"period": 0.002})]
    m, r = _run(insts, [Connection("a.count", "b.increment")], [("a", "a.count"), ("b", "b.count")], 0.02, 1e-3,
                allow=["a.increment"])
    assert m.check() == ["a", "b"]
    j = np.arange(21) // 2
    np.testing.assert_array_equal(r.data[:, 1], j + 1)
    np.testing.assert_array_equal(r.data[:, 2], (j + 1) * (j + 2) / 2)


def test_constant_clock_interval_comes_from_the_model_description(models, loop):
    m, r = _run([Instance("c", models["counter_const"], {"period": 0.5})], [],
                [("ticks", "c.ticks")], 0.03, 1e-3, allow=["c.increment"])
    np.testing.assert_array_equal(r.data[:, 1], np.arange(31) // 3 + 1)


def test_clock_off_the_grid_is_an_error_naming_clock_and_interval(models):
    with pytest.raises(MasterError, match=r"instance 'c'.*clock 'tick' has the interval 0\.0025 s, which is not "
                                          r"a whole number of base steps of 0\.001 s"):
        _run([Instance("c", models["counter"], {"period": 0.0025})], [], [("n", "c.ticks")], 0.01, 1e-3,
             allow=["c.increment"])


def test_terminate_simulation_ends_the_run_with_its_samples(models, loop):
    """The counter asks to end the simulation at its 3rd tick (t = 8 ms): MasterError naming the call and the
    time, the samples before it kept."""
    m = Master([Instance("c", models["counter_stop"], {"period": 0.004})], [], [("n", "c.ticks")],
               allow_unconnected=["c.increment"], warn=lambda msg: None)
    with pytest.raises(MasterError, match=r"instance 'c'.*fmi3UpdateDiscreteStates at t = 0\.008 s returned "
                                          r"terminateSimulation") as exc:
        m.run(0.0, 0.05, 1e-3)
    assert exc.value.time == pytest.approx(0.008)
    np.testing.assert_array_equal(exc.value.partial.data[:, 1], np.arange(8) // 4 + 1)


def test_clocked_component_refuses_a_step_multiple(models):
    with pytest.raises(MasterError, match=r"instance 'c'.*has input clocks \(tick\).*step_multiple must be 1"):
        _run([Instance("c", models["counter"], {"period": 0.004}, step_multiple=2)], [], [("n", "c.ticks")],
             0.01, 1e-3, allow=["c.increment"])


A = [[0.0, 1.0], [-4.0, -0.4]]
X0 = [1.0, -0.5]


def _expm_solution(A_, B_, x0, u, t):
    """x(t) of x' = A x + B u (u constant): expm of the augmented matrix [[A, B u], [0, 0]]."""
    from scipy.linalg import expm
    n = len(x0)
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A_, np.asarray(B_) @ np.asarray(u)
    return np.array([(expm(M * tk) @ np.r_[x0, 1.0])[:n] for tk in t])


def test_state_space_arrays_match_the_matrix_exponential(models, loop):
    rng = np.random.default_rng(7)
    B = rng.normal(size=(2, 6))
    u = rng.normal(size=6)
    params = {"A": sum(A, []), "B": list(B.ravel()), "x0": X0, "u": list(u)}
    m, r = _run([Instance("ss", models["ss"], params)], [], [("x1", "ss.x[1]"), ("x2", "ss.x[2]")], 2.0, 1e-2)
    assert m.executor == loop
    exact = _expm_solution(A, B, X0, u, r.data[:, 0])
    np.testing.assert_allclose(r.data[:, 1:], exact, rtol=1e-10, atol=1e-11)


def test_array_connected_whole_by_base_name_and_element_by_element(models, loop):
    """ss1.x (2) -> ss2.u (2) whole; the same by elements gives the same bits; x2 follows the exact
    zero-order-hold discretisation of ss2 driven by the samples of ss1's exact solution."""
    from scipy.linalg import expm
    h, n = 1e-2, 100
    B2 = [[1.0, 0.5], [-0.3, 2.0]]
    A2 = [[-1.0, 0.2], [0.0, -2.0]]
    one = {"A": sum(A, []), "B": [0.0] * 12, "x0": X0}
    two = {"A": sum(A2, []), "B": sum(B2, []), "x0": [0.0, 0.0]}
    insts = [Instance("ss1", models["ss"], one), Instance("ss2", models["ss22"], two)]
    rec = [("a1", "ss1.x[1]"), ("a2", "ss1.x[2]"), ("b1", "ss2.x[1]"), ("b2", "ss2.x[2]")]
    _, whole = _run(insts, [Connection("ss1.x", "ss2.u")], rec, n * h, h, allow=["ss1.u"])
    _, elems = _run(insts, [Connection("ss1.x[2]", "ss2.u[2]"), Connection("ss1.x[1]", "ss2.u[1]")], rec, n * h, h,
                    allow=["ss1.u"])
    assert np.array_equal(whole.data, elems.data)
    x1 = _expm_solution(A, np.zeros((2, 6)), X0, np.zeros(6), whole.data[:, 0])
    M = np.zeros((4, 4))
    M[:2, :2], M[:2, 2:] = A2, B2
    E = expm(M * h)
    Phi, Gam = E[:2, :2], E[:2, 2:]
    x2 = np.zeros((n + 1, 2))
    for k in range(n):
        x2[k + 1] = Phi @ x2[k] + Gam @ x1[k]
    np.testing.assert_allclose(whole.data[:, 1:3], x1, rtol=1e-10, atol=1e-11)
    np.testing.assert_allclose(whole.data[:, 3:5], x2, rtol=1e-8, atol=1e-10)


def test_array_size_mismatch_names_both_ends(models):
    insts = [Instance("a", models["ss"]), Instance("b", models["ss"])]
    with pytest.raises(InvalidSystem, match=r"connection a\.x -> b\.u: size mismatch, a\.x holds 2 values and "
                                            r"b\.u 6"):
        Master(insts, [Connection("a.x", "b.u")], [], allow_unconnected=["a.*"]).check()


def test_array_misuse_is_reported(models):
    insts = [Instance("a", models["ss"]), Instance("b", models["ss22"])]
    cases = [([Connection("a.x[3]", "b.u[1]")], r"a\.x\[3\]: element 3 of a\.x, which has 2 elements"),
             ([Connection("a.x[1]", "b.u[1]")], r"unconnected input\(s\).*b\.u\[2\] \(elements of an array"),
             ([Connection("a.x", "b.u"), Connection("a.x[1]", "b.u[2]")], r"b\.u\[2\] already has the source a\.x"),
             ([Connection("a.x", "b.A")], r"b\.A is parameter, expected an input")]
    for cons, pattern in cases:
        with pytest.raises(InvalidSystem, match=pattern):
            Master(insts, cons, [], allow_unconnected=["a.*"]).check()
    with pytest.raises(InvalidSystem, match=r"record 'x': a\.x is an array of 2 values; record its elements"):
        Master(insts[:1], [], [("x", "a.x")], allow_unconnected=["a.*"]).check()
    with pytest.raises(InvalidSystem, match=r"parameter 'A': is an array of 4 values, got 3"):
        Master([Instance("a", models["ss"], {"A": [1.0, 2.0, 3.0]})], [], [], allow_unconnected=["a.*"]).check()
    with pytest.raises(InvalidSystem, match=r"c\.tick is a clock; the master drives input clocks"):
        Master([Instance("c", models["counter"]), insts[0]], [Connection("a.x[1]", "c.tick")], [],
               allow_unconnected=["a.*", "c.*"]).check()


def test_units_are_checked_across_fmi_versions(models):
    """ball.v [m/s] -> ss.u[1] [m]: the unit check reads both FMI 3.0 modelDescriptions."""
    insts = [Instance("ball", models["ball"]), Instance("ss", models["ss_m"])]
    with pytest.raises(InvalidSystem, match=r"ball\.v -> ss\.u\[1\]: unit mismatch: ball\.v is in 'm/s', ss\.u\[1\] "
                                            r"in 'm'"):
        Master(insts, [Connection("ball.v", "ss.u[1]")], [], allow_unconnected=["ss.*"]).check()


@pytest.fixture(scope="module")
def plant2(tmp_path_factory):
    """Our FMI 2.0 standalone plant (C, no Python)."""
    from subcontact.build import FMUS, build_standalone, standalone_status
    why = standalone_status().get("SubmarinePlant")
    if why:
        pytest.skip(f"no standalone plant build here: {why}")
    out = tmp_path_factory.mktemp("plant2")
    build_standalone(next(d for d in FMUS if d.model == "SubmarinePlant"), out, platforms=["linux64"])
    return out / "SubmarinePlant.fmu"


def test_mixed_fmi2_plant_drives_fmi3_array_and_clocked_inputs(models, plant2, loop):
    """FMI 2.0 plant.q.x..q.psi -> FMI 3.0 ss.u[1..6] (base name, value-reference order) and plant.q.z ->
    the counter's clocked input: x follows the exact discretisation of the state space on the plant's
    recorded samples, the count is the sum of q.z at the ticks."""
    from scipy.linalg import expm

    from subcontact.assembly import expand_connection
    from subcontact.cosim.system import model_info
    from subcontact.scenario.model import ConnectionSpec
    rng = np.random.default_rng(3)
    B = rng.normal(size=(2, 6))
    h, n = 1e-3, 200
    cons = expand_connection(ConnectionSpec("plant.q", "ss.u"), model_info(plant2), model_info(models["ss"]))
    assert [(c.src, c.dst) for c in cons] == [(f"plant.q.{e}", f"ss.u[{i}]") for i, e in
                                              enumerate(("x", "y", "z", "phi", "theta", "psi"), 1)]
    cons.append(Connection("plant.q.z", "c.increment"))
    insts = [Instance("plant", plant2, {"q0.z": 2.0, "v0.u": 0.3, "v0.r": 0.2}),
             Instance("ss", models["ss"], {"A": sum(A, []), "B": list(B.ravel()), "x0": X0}),
             Instance("c", models["counter"], {"period": 0.005})]
    q_names = [f"q.{e}" for e in ("x", "y", "z", "phi", "theta", "psi")]
    rec = [(q, f"plant.{q}") for q in q_names] + [("x1", "ss.x[1]"), ("x2", "ss.x[2]"), ("count", "c.count")]
    m, r = _run(insts, cons, rec, n * h, h, allow=["plant.*"])
    assert m.executor == loop
    q = r.data[:, 1:7]
    assert (np.ptp(q, axis=0) > 1e-5).sum() >= 2          # the plant moves
    M = np.zeros((8, 8))
    M[:2, :2], M[:2, 2:] = A, B
    E = expm(M * h)
    x = np.zeros((n + 1, 2))
    x[0] = X0
    for k in range(n):
        x[k + 1] = E[:2, :2] @ x[k] + E[:2, 2:] @ q[k]
    np.testing.assert_allclose(r.data[:, 7:9], x, rtol=1e-8, atol=1e-10)
    ticks = np.arange(n + 1) // 5 * 5
    expect = np.array([q[:j + 1:5, 2].sum() for j in ticks])
    np.testing.assert_allclose(r.data[:, 9], expect, rtol=1e-14, atol=0)


def test_mixed_base_name_size_mismatch_names_both_ends(models, plant2):
    from subcontact.assembly import expand_connection
    from subcontact.cosim.system import model_info
    from subcontact.scenario.model import ConnectionSpec
    with pytest.raises(InvalidSystem, match=r"connection plant\.q -> ss\.u: size mismatch, ss\.u is an FMI 3\.0 "
                                            r"array of 2 values and plant\.q 6 FMI 2\.0 scalars \(q\.x, q\.y"):
        expand_connection(ConnectionSpec("plant.q", "ss.u"), model_info(plant2), model_info(models["ss22"]))


def test_fmi3_failure_names_the_call(models, loop):
    """A parameter the FMU refuses at fmi3ExitInitializationMode: MasterError with the FMI 3.0 call and
    the FMU's own log line (routed through the instance environment)."""
    m = Master([Instance("ball", models["ball"], {"e": 1.5})], [], [("h", "ball.h")], warn=lambda msg: None)
    with pytest.raises(MasterError, match=r"instance 'ball'.*fmi3ExitInitializationMode returned Error; FMU log: "
                                          r"ball: invalid parameter: e must be in \[0, 1\)"):
        m.run(0.0, 0.1, 0.01)


def test_the_test_counter_refuses_clock_misuse(models, tmp_path):
    """Our test FMU answers misuse with fmi3Error and a log line (so the master's tests run on a strict FMU):
    fmi3SetClock in step mode, a clocked input set while its clock is inactive, a bad value reference."""
    from ctypes import c_bool, c_double, c_uint

    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave
    d = extract(str(models["counter"]), str(tmp_path / "c"))
    md = read_model_description(d)
    log = []
    s = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="ClockedCounter", instanceName="c")
    s.instantiate(eventModeUsed=True, loggingOn=True, logMessage=lambda env, st, cat, msg: log.append((st, msg)))
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.enterStepMode()
    for call, text in [(lambda: s.fmi3SetClock(s.component, (c_uint * 1)(1), 1, (c_bool * 1)(True)),
                        b"fmi3SetClock is not allowed in step mode"),
                       (lambda: s.setFloat64([3], [1.0]), b"a clocked input: set it in event mode"),
                       (lambda: s.fmi3GetFloat64(s.component, (c_uint * 1)(77), 1, (c_double * 1)(), 1),
                        b"no Float64 variable has value reference 77")]:
        with pytest.raises(FMICallException) as exc:
            call()
        assert exc.value.status == 3 and text in log[-1][1] and log[-1][0] == 3
    s.enterEventMode()
    with pytest.raises(FMICallException):
        s.setFloat64([3], [1.0])
    assert b"its clock is not active" in log[-1][1]
    s.terminate()
    s.freeInstance()


def test_pooled_fmi3_instances_are_reset_and_give_the_same_run(models):
    """A sweep worker's InstancePool: the second run resets the FMI 3.0 instances (fmi3Reset) and re-reads the
    clock's interval, which the run changes: 4 ms, then 2 ms."""
    from subcontact.cosim.master import InstancePool
    pool = InstancePool()
    try:
        out = []
        for period in (0.004, 0.002, 0.004):
            m = Master([Instance("c", models["counter"], {"period": period}), Instance("ss", models["ss"])], [],
                       [("n", "c.ticks"), ("x", "ss.x[1]")], allow_unconnected=["c.*", "ss.*"], pool=pool,
                       warn=lambda msg: None)
            out.append(m.run(0.0, 0.02, 1e-3).data)
        assert pool.instantiations == 2 and pool.resets == 4
        np.testing.assert_array_equal(out[0][:, 1], np.arange(21) // 4 + 1)
        np.testing.assert_array_equal(out[1][:, 1], np.arange(21) // 2 + 1)
        assert np.array_equal(out[0], out[2])
    finally:
        pool.close()
