"""Many FMUs in one Python process, in the orders the full test suite loads them (the process where the
intermittent SIGSEGV / SIGILL in fmi2Instantiate was seen; docs/performance.md, "Two crash and race hunts").

One fresh interpreter: an instance pool kept across runs, runs with instances of their own, fmpy's own
simulate_fmu (which registers a logger of its own with fmpy's process-wide proxy and frees it), compiled
and --pure builds of the same sources mixed, every extraction deleted after its instances are freed (fmpy
unloads the library at each free), instances made from Python threads that then exit, garbage collection,
then new FMUs instantiated with the pool's old callbacks and the pool freed after another simulate_fmu.
Checked: the process survives, every instance's own messages reach its own callbacks and nothing else,
no FMU logs an error, each build runs its own glue (compiled: the C interface; pure: Python methods).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path


ROOT = Path(__file__).resolve().parent.parent
PURE = ("ReferenceGenerator", "SubmarinePlant", "SlidingPDController", "Sensors")

SCRIPT = r'''
import faulthandler, gc, json, random, shutil, sys, tempfile, threading
from pathlib import Path
faulthandler.enable()
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from subcontact.cosim import fmilog
from subcontact.cosim.master import InstancePool
from subcontact.runner import simulate_run
from subcontact.scenario import load_scenario

compiled, pure, root = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
paper = load_scenario(root / "scenarios" / "paper_setpoint.toml")
real = load_scenario(root / "scenarios" / "realistic_setpoint.toml")
stop = 0.001
pool = InstancePool()
simulate_run(paper, paper.runs[0], compiled, stop=stop, pool=pool, warn=lambda m: None)
simulate_run(paper, paper.runs[1], compiled, stop=stop, warn=lambda m: None)
simulate_fmu(str(compiled / "ReferenceGenerator.fmu"), stop_time=stop, step_size=5e-5, fmi_type="CoSimulation")

rng = random.Random(12)
msgs = {}          # instance name -> [(status, message)] as its own callbacks received them
stray = []         # messages that reached a callback not of their instance
glue = {}          # instance name -> (build, which glue its layer reported)
live = []
lock = threading.Lock()


def one(fmu, build):
    md = read_model_description(str(fmu))
    d = extract(str(fmu), unzipdir=tempfile.mkdtemp(prefix="many-"))
    with lock:
        name = f"i{len(glue)}"
        glue[name] = (build, None)

    def target(inst, status, category, message, name=name):
        (msgs.setdefault(name, []) if inst == name else stray).append((status, message))

    cb = fmilog.LogCallbacks(target)
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate(callbacks=cb.struct, loggingOn=True)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    for k in range(10):
        s.doStep(currentCommunicationPoint=k * 5e-5, communicationStepSize=5e-5)
    item = (s, d, cb)
    if rng.random() < 0.3:
        with lock:
            live.append(item)
    else:
        close(item)


def close(item):
    s, d, cb = item
    s.terminate()
    s.freeInstance()
    cb.close()
    shutil.rmtree(d)


models = sorted(p.stem for p in pure.glob("*.fmu"))
for r in range(6):
    order = [((compiled, "compiled") if rng.random() < 0.5 else (pure, "pure")) for _ in models]
    work = [(b[0] / f"{m}.fmu", b[1]) for m, b in zip(models, order)]
    rng.shuffle(work)
    threads = [threading.Thread(target=one, args=w) for w in work[:2]]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for w in work[2:]:
        one(*w)
    while len(live) > 4:
        close(live.pop(rng.randrange(len(live))))
    gc.collect()
for item in live:
    close(item)

simulate_fmu(str(compiled / "ReferenceGenerator.fmu"), stop_time=stop, step_size=5e-5, fmi_type="CoSimulation")
simulate_run(paper, paper.runs[1], compiled, stop=stop, warn=lambda m: None)
gc.collect()
junk = [bytearray(64) for _ in range(10000)]      # the process goes on allocating (reuses freed memory)
out = simulate_run(real, real.runs[0], compiled, stop=stop, pool=pool, warn=lambda m: None)
simulate_fmu(str(compiled / "ReferenceGenerator.fmu"), stop_time=stop, step_size=5e-5, fmi_type="CoSimulation")
pool.close()
for name, (build, _) in glue.items():
    text = " ".join(m for _, m in msgs.get(name, []))
    glue[name] = (build, "C" if "compiled glue's C interface" in text else "Python" if "Python methods" in text else "")
errors = [m for v in msgs.values() for st, m in v if st >= 3]
print(json.dumps({"instances": len(glue), "glue": glue, "stray": stray[:3], "errors": errors[:3],
                  "status": out.status}))
'''


def test_many_fmus_in_one_process_in_the_suites_orders(fmus, tmp_path):  # noqa: F811
    from subcontact.build import build_all
    pure = build_all(tmp_path / "pure", models=list(PURE), pure=True)
    pure_dir = Path(next(iter(pure.values()))).parent
    script = tmp_path / "many.py"
    script.write_text(SCRIPT)
    r = subprocess.run([sys.executable, str(script), str(fmus.dir), str(pure_dir), str(ROOT)], capture_output=True,
                       text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, (r.returncode, r.stderr[-3000:])
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["instances"] == 6 * len(PURE)
    assert got["stray"] == [] and got["errors"] == [], got
    assert all(g == ("C" if build == "compiled" else "Python") for build, g in got["glue"].values()), got["glue"]
    assert {b for b, _ in got["glue"].values()} == {"compiled", "pure"}
    assert got["status"] == "completed"
