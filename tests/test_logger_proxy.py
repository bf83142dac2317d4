"""FMU log messages in a process that holds pooled instances while other runs come and go.

fmpy formats variadic FMU messages through one process-wide C pointer (fmpy.logging.addLoggerProxy):
every instance logs to the Python callback registered LAST. The master registered one per run, freed
after it, so a pooled instance (subcontact sweep's InstancePool) or an instance made later with the
pool's callbacks logged into a freed libffi closure: the full suite's SIGSEGV / SIGILL in
fmi2Instantiate (gdb: deliver -> fmpy logMessage -> freed closure; valgrind: "unhandled instruction
bytes", i.e. data executed as code). subcontact.cosim.fmilog routes every message through one callback
that lives as long as the process. The scenario below crashed 6 of 6 processes before that fix (or, when
a new ctypes callback had reused the freed closure first, delivered the FMUs' messages to it).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path


ROOT = Path(__file__).resolve().parent.parent

SCRIPT = r'''
import faulthandler, gc, json, sys
from ctypes import byref
from pathlib import Path
faulthandler.enable()
from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.logging import addLoggerProxy
from subcontact.cosim.master import InstancePool
from subcontact.runner import simulate_run
from subcontact.scenario import load_scenario

fmus, root = Path(sys.argv[1]), Path(sys.argv[2])
paper = load_scenario(root / "scenarios" / "paper_setpoint.toml")
real = load_scenario(root / "scenarios" / "realistic_setpoint.toml")
stop = 0.001
pool = InstancePool()
simulate_run(paper, paper.runs[0], fmus, stop=stop, pool=pool, warn=lambda m: None)   # pooled instances
simulate_run(paper, paper.runs[1], fmus, stop=stop, warn=lambda m: None)              # a run of its own


def foreign():
    # what fmpy.simulate_fmu (subcontact reference-files) and many scripts do: a proxy target freed after
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda *a: None)
    addLoggerProxy(byref(cb))


foreign()
gc.collect()
stray = []
keep = [fmi2CallbackLoggerTYPE(lambda env, name, st, cat, msg: stray.append(msg)) for _ in range(64)]
pooled = []     # new FMUs (thrusters, sensors) instantiated with the pool's callbacks, then stepped
out = simulate_run(real, real.runs[0], fmus, stop=stop, pool=pool, warn=pooled.append)
alone = []      # the same run with instances of its own: the messages it must give
simulate_run(real, real.runs[0], fmus, stop=stop, warn=alone.append)
pool.close()
print(json.dumps({"stray": [m.decode(errors="replace") for m in stray], "pooled": pooled, "alone": alone,
                  "status": out.status}))
'''


def test_pooled_instances_log_to_their_run_after_other_runs_freed_their_callbacks(fmus, tmp_path):  # noqa: F811
    script = tmp_path / "proxy.py"
    script.write_text(SCRIPT)
    r = subprocess.run([sys.executable, str(script), str(fmus.dir), str(ROOT)], capture_output=True, text=True,
                       timeout=300, cwd=tmp_path)
    assert r.returncode == 0, (r.returncode, r.stderr[-3000:])     # a freed callback: -11 (SIGSEGV) or -4 (SIGILL)
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["stray"] == [], got["stray"][:3]                     # no message reached an unrelated callback
    assert got["pooled"] == got["alone"], (got["pooled"], got["alone"])
    assert got["status"] == "completed"


def test_unknown_component_environment_is_reported_not_crashed(capfd):
    """A message for callbacks already closed (an instance outliving its owner) is printed when it is a
    warning or an error, dropped otherwise; it never raises into the FMU's C frame."""
    from subcontact.cosim import fmilog
    got = []
    cb = fmilog.LogCallbacks(lambda *m: got.append(m))
    fmilog._dispatch(cb.key, b"inst", 1, b"logStatusWarning", b"first")
    cb.close()
    fmilog._dispatch(cb.key, b"inst", 3, b"logStatusError", b"late error")
    fmilog._dispatch(cb.key, b"inst", 0, b"logStatusOK", b"late info")
    fmilog._dispatch(None, None, 3, None, None)
    assert got == [("inst", 1, "logStatusWarning", "first")]
    err = capfd.readouterr().err
    assert "[Error] inst: late error" in err and "late info" not in err
