"""Multi-rate co-simulation semantics (docs/multirate.md) cross-checked against libcosim's per-FMU step sizes.

The paper loop with the controller and the reference at 1 ms and the plant at 50 us, Jacobi: our
semantics (a component with communication step m h is read, has its inputs set and does doStep(t_k, m h)
only at t_k with k a multiple of m; its outputs are held in between), written out here over fmpy, equals
libcosim run from an OSP system structure whose simulators carry those step sizes, to 1e-9."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest_fmu import THETA0, Slave, loop_connections, run_python  # noqa: F401

H = 5e-5
M = {"plant": 1, "ctrl": 20, "ref": 20}
MODEL = {"plant": "SubmarinePlant", "ctrl": "PDController", "ref": "ReferenceGenerator"}
START = {"plant": {"q0.theta": THETA0}, "ctrl": {}, "ref": {}}
T_END = 0.05
SIGNALS = [("plant", "q.z"), ("plant", "q.theta"), ("plant", "lambda"), ("plant", "v.w")]

LIBCOSIM = r"""
import json, sys
import numpy as np
from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
log_output_level(CosimLogLevel.WARNING)
d, n, signals = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3])
ex = CosimExecution.from_osp_config_file(d)
ts = CosimObserver.create_time_series(buffer_size=n + 16)
ex.add_observer(ts)
keys = []
for inst, var in signals:
    idx = ex.slave_index_from_instance_name(inst)
    vr = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}[var]
    ts.start_time_series(idx, vr, CosimVariableType.REAL)
    keys.append((idx, vr))
assert ex.step(n)
out = []
for idx, vr in keys:
    t_ns, steps, vals = ts.time_series_real_samples(idx, vr, from_step=1, sample_count=n)
    assert list(steps) == list(range(1, n + 1)), steps[:3]
    out.append(list(vals))
print(json.dumps({"values": out}))
"""


def _osp(fmus, d):
    import shutil
    lines = ['<?xml version="1.0" encoding="utf-8"?>',
             '<OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/OSPSystemStructure" version="0.1">',
             "<StartTime>0.0</StartTime>", f"<BaseStepSize>{H!r}</BaseStepSize>", "<Algorithm>fixedStep</Algorithm>",
             "<Simulators>"]
    for name, model in MODEL.items():
        shutil.copy(fmus.path[model], d / f"{model}.fmu")
        lines.append(f'<Simulator name="{name}" source="{model}.fmu" stepSize="{M[name] * H!r}">')
        if START[name]:
            lines.append("<InitialValues>" + "".join(f'<InitialValue variable="{k}"><Real value="{v!r}"/></InitialValue>'
                                                     for k, v in START[name].items()) + "</InitialValues>")
        lines.append("</Simulator>")
    lines.append("</Simulators><Connections>")
    for a, b in loop_connections():
        (sa, va), (sb, vb) = a.split(".", 1), b.split(".", 1)
        lines.append(f'<VariableConnection><Variable simulator="{sa}" name="{va}"/>'
                     f'<Variable simulator="{sb}" name="{vb}"/></VariableConnection>')
    lines.append("</Connections></OspSystemStructure>")
    (d / "OspSystemStructure.xml").write_text("\n".join(lines))


def _ours(fmus, n):
    slaves = {name: Slave(fmus, MODEL[name], name=f"mr_{name}").instantiate().setup(START[name]) for name in MODEL}
    con = [(a.split(".", 1), b.split(".", 1)) for a, b in loop_connections()]
    held = {name: {} for name in MODEL}
    rows = []
    try:
        for k in range(n + 1):
            for name, s in slaves.items():          # Jacobi: the components due at t_k are read ...
                if k % M[name] == 0:
                    want = sorted({v for (si, v), _ in con if si == name} | {v for i, v in SIGNALS if i == name})
                    held[name].update(zip(want, s.get(want)))
            rows.append([held[i][v] for i, v in SIGNALS])
            if k == n:
                break
            for name, s in slaves.items():          # ... get their inputs (others' latest outputs) ...
                if k % M[name] == 0:
                    s.set({dv: held[si][sv] for (si, sv), (di, dv) in con if di == name})
            for name, s in slaves.items():          # ... and step by their own step
                if k % M[name] == 0:
                    s.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=M[name] * H)
    finally:
        for s in slaves.values():
            s.free()
    return np.array(rows)


@pytest.mark.slow   # the loop in libcosim
def test_multirate_jacobi_equals_libcosim(fmus, tmp_path):
    n = int(round(T_END / H))
    _osp(fmus, tmp_path)
    proc, res = run_python(LIBCOSIM, tmp_path, n, json.dumps(SIGNALS), timeout=300)
    assert proc.returncode == 0 and res, proc.stderr[-3000:]
    lib = np.array(res["values"]).T           # libcosim's sample j: t_(j+1)
    ours = _ours(fmus, n)[1:]
    for j, (inst, var) in enumerate(SIGNALS):
        scale = max(1.0, float(np.abs(ours[:, j]).max()))
        err = float(np.abs(lib[:, j] - ours[:, j]).max()) / scale
        print(f"\n[multirate] {inst}.{var}: max |libcosim - ours| / scale = {err:.3g}")
        assert err <= 1e-9, (inst, var, err)
    # the rates matter: the controller's output is held for 20 plant steps (lambda's steps show it)
    assert np.ptp(ours[:, 2]) > 10.0


@pytest.mark.slow   # the loop in libcosim
def test_master_multirate_jacobi_equals_libcosim(fmus, tmp_path):
    """The same with our master (Instance.step_multiple): its Jacobi multi-rate run equals libcosim."""
    from subcontact.cosim.master import Connection, Instance, Master
    n = int(round(T_END / H))
    _osp(fmus, tmp_path)
    proc, res = run_python(LIBCOSIM, tmp_path, n, json.dumps(SIGNALS), timeout=300)
    assert proc.returncode == 0 and res, proc.stderr[-3000:]
    lib = np.array(res["values"]).T
    inst = [Instance(name, fmus.path[MODEL[name]], START[name], step_multiple=M[name]) for name in MODEL]
    con = [Connection(a, b) for a, b in loop_connections()]
    out = Master(inst, con, [(f"{i}.{v}", f"{i}.{v}") for i, v in SIGNALS], algorithm="jacobi").run(0.0, T_END, H)
    for inst_name, var in SIGNALS:
        ours = out[f"{inst_name}.{var}"][1:]
        lj = lib[:, SIGNALS.index((inst_name, var))]
        err = float(np.abs(lj - ours).max()) / max(1.0, float(np.abs(ours).max()))
        print(f"\n[multirate] master {inst_name}.{var}: max |libcosim - master| / scale = {err:.3g}")
        assert err <= 1e-9, (inst_name, var, err)


def test_master_refuses_a_stop_that_is_not_a_whole_number_of_component_steps(fmus):
    import pytest
    from subcontact.cosim.master import Instance, Master, MasterError
    inst = [Instance("ref", fmus.path["ReferenceGenerator"], step_multiple=20)]
    with pytest.raises(MasterError, match=r"instance 'ref' \(.*\): its communication step 20 x 5e-05 s does not divide"):
        Master(inst, [], [("q_d.x", "ref.q_d.x")]).run(0.0, 0.0011, H)
