"""FMU state: getFMUstate/setFMUstate and serializeFMUstate/deSerializeFMUstate restore the complete
state, so that repeating the same steps from a saved state gives bit-identical outputs."""

from __future__ import annotations

import pytest
from fmpy.fmi1 import FMICallException
from conftest_fmu import H, LOOP_MODELS, PLANT_U, Slave, controller_inputs  # noqa: F401

# start values making the ReferenceGenerator's outputs change with time
REF_START = {"ref.z.kind": 3, "ref.z.value": 1.5, "ref.z.amplitude": 0.2, "ref.z.period": 0.002,
             "ref.lambda.kind": 4, "ref.lambda.amplitude": 170.0, "ref.lambda.duration": 0.01}


def _inputs(model, k):
    if model == "SubmarinePlant":
        return PLANT_U
    if model == "ReferenceGenerator":
        return {}
    return controller_inputs(k * H)


def _start(model):
    if model == "SubmarinePlant":
        return {"q0.theta": 0.0872664626}
    if model == "ReferenceGenerator":
        return REF_START
    if model == "ApproachPushController":   # the switch to push falls inside the repeated window
        return {"n_on": 10}
    return {}


def _run(slave, model, k0, n):
    """n communication steps from t = k0 h: set the inputs of t_k, read every output, doStep."""
    rows = []
    for k in range(k0, k0 + n):
        if slave.inputs:
            slave.set(_inputs(model, k))
        rows.append(slave.get(slave.outputs))
        slave.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    rows.append(slave.get(slave.outputs))
    return rows


N_BEFORE, N = 7, 40


@pytest.fixture
def stepped(fmus, request):
    """An initialized instance of ``request.param`` after N_BEFORE steps; freed afterwards."""
    model = request.param
    s = Slave(fmus, model, name=f"state_{model}").instantiate().setup(_start(model))
    _run(s, model, 0, N_BEFORE)
    yield model, s
    s.free()


@pytest.mark.parametrize("stepped", LOOP_MODELS, indirect=True)
def test_get_set_fmu_state_repeats_bit_identically(stepped):
    model, s = stepped
    state = s.fmu.getFMUstate()
    first = _run(s, model, N_BEFORE, N)
    assert first[0] != first[-1], "outputs must change over the steps for the test to mean anything"
    if model == "ApproachPushController":          # the supervisor switches to push inside the window
        i = list(s.outputs).index("mode")
        assert first[0][i] == 0.0 and first[-1][i] == 1.0
    # without restoring, the instance is at t = (N_BEFORE + N) h: stepping from N_BEFORE h is refused
    with pytest.raises(FMICallException) as ei:
        s.fmu.doStep(currentCommunicationPoint=N_BEFORE * H, communicationStepSize=H)
    assert ei.value.status == 3  # fmi2Error, with a log line
    assert _run(s, model, N_BEFORE + N, N) != first, "continuing must not repeat the same outputs"
    s.fmu.setFMUstate(state)
    second = _run(s, model, N_BEFORE, N)
    assert second == first
    # the state can be restored more than once
    s.fmu.setFMUstate(state)
    assert _run(s, model, N_BEFORE, N) == first
    s.fmu.freeFMUstate(state)


@pytest.mark.parametrize("stepped", LOOP_MODELS, indirect=True)
def test_serialized_fmu_state_repeats_bit_identically(stepped, fmus):
    model, s = stepped
    state = s.fmu.getFMUstate()
    blob = bytes(s.fmu.serializeFMUstate(state))
    s.fmu.freeFMUstate(state)
    assert blob
    first = _run(s, model, N_BEFORE, N)
    restored = s.fmu.deSerializeFMUstate(blob)
    s.fmu.setFMUstate(restored)
    s.fmu.freeFMUstate(restored)
    assert _run(s, model, N_BEFORE, N) == first
    # ... and into another, freshly initialized instance of the same FMU
    other = Slave(fmus, model, name=f"state2_{model}").instantiate().setup()
    try:
        st = other.fmu.deSerializeFMUstate(blob)
        other.fmu.setFMUstate(st)
        other.fmu.freeFMUstate(st)
        assert _run(other, model, N_BEFORE, N) == first
    finally:
        other.free()


@pytest.mark.parametrize("model", LOOP_MODELS)
def test_a_state_from_before_initialization_restores_an_uninitialized_instance(fmus, model):  # noqa: F811
    """A state taken right after fmi2Instantiate, restored after a run, is that uninitialized instance again:
    doStep is refused as by a fresh instance (not a step on from the run's physical state at t = 0), the
    outputs are the fresh instance's, and initialized again it runs like a fresh one, bit for bit."""
    fresh = Slave(fmus, model, name=f"pre_fresh_{model}").instantiate()
    s = Slave(fmus, model, name=f"pre_{model}").instantiate()
    try:
        with pytest.raises(FMICallException) as refused:
            fresh.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
        before = fresh.get(fresh.outputs)
        pre = s.fmu.getFMUstate()
        s.setup(_start(model))
        ran = _run(s, model, 0, N)
        s.fmu.setFMUstate(pre)
        with pytest.raises(FMICallException) as ei:
            s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
        assert ei.value.status == refused.value.status
        assert s.get(s.outputs) == before
        s.fmu.setFMUstate(pre)
        s.setup(_start(model))
        assert _run(s, model, 0, N) == ran
        fresh.setup(_start(model))
        assert _run(fresh, model, 0, N) == ran and ran[0] != ran[-1]
        s.fmu.freeFMUstate(pre)
    finally:
        s.free()
        fresh.free()


@pytest.mark.parametrize("stepped", ("SubmarinePlant", "SlidingPDController"), indirect=True)
def test_fmu_states_stay_valid_across_fmi2reset(stepped):
    """FMI 2.0 leaves an FMU state to the environment until fmi2FreeFMUstate, fmi2Reset included: a state taken
    before the reset can be set after it (the same steps then repeat bit for bit) and freed without an error
    (a reset that freed every state would make both calls fmi2Error)."""
    model, s = stepped
    state = s.fmu.getFMUstate()
    first = _run(s, model, N_BEFORE, N)
    s.fmu.reset()
    s.fmu.setFMUstate(state)
    assert _run(s, model, N_BEFORE, N) == first and first[0] != first[-1]
    s.fmu.reset()
    s.fmu.freeFMUstate(state)
    s.setup(_start(model))          # and the instance still runs like a fresh one
    assert _run(s, model, 0, N_BEFORE + N)[N_BEFORE:] == first


def test_plant_outputs_after_a_step_follow_a_later_input(fmus):  # noqa: F811
    """The plant writes its outputs at t + h during doStep (for the input it was stepped with); an input
    set afterwards must still change the direct-feedthrough outputs (lambda, F_c), and setting the same
    input back must give the step's outputs again."""
    from subcontact.core.contact import Wall
    from subcontact.core.plant import Plant
    from subcontact.core.vehicle import load_vehicle
    s = Slave(fmus, "SubmarinePlant", name="feedthrough").instantiate().setup({"q0.theta": 0.0872664626})
    try:
        s.set(PLANT_U)
        s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
        names = ["lambda", "F_c.fx"] + [f"q.{n}" for n in ("x", "y", "z", "phi", "theta", "psi")] + \
                [f"v.{n}" for n in ("u", "v", "w", "p", "q", "r")]
        after_step = s.get(names)
        x = tuple(after_step[2:])
        core = Plant(load_vehicle("rexrov"), Wall())
        u = tuple(PLANT_U[f"u.{n}"] for n in ("X", "Y", "Z", "K", "M", "N"))
        assert after_step[0] == core.outputs(x, u)[1]                 # lambda(x_1, u) exactly
        pushed = dict(PLANT_U, **{"u.X": PLANT_U["u.X"] - 500.0})
        s.set(pushed)
        lam_pushed = s.get(["lambda"])[0]
        u2 = tuple(pushed[f"u.{n}"] for n in ("X", "Y", "Z", "K", "M", "N"))
        assert lam_pushed == core.outputs(x, u2)[1]
        assert abs(lam_pushed - after_step[0]) > 100.0                # 500 N more thrust into the wall
        s.set(PLANT_U)
        assert s.get(names) == after_step
    finally:
        s.free()
