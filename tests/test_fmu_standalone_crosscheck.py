"""libcosim and ecos on the standalone FMUs (C, no Python; what `subcontact run` builds by default): the cross-checks
of tests/test_crosscheck.py and tests/test_multirate_libcosim.py rerun on them. Each engine runs the SSP our
export writes from those FMUs; every compared signal within 1e-9 of our Jacobi master (ecos: q, v, u bit-identical,
lambda as docs/crosscheck.md says), the multi-rate loop in libcosim within 1e-9 of our master and of the rules
written out over fmpy. The numbers are in docs/crosscheck.md."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow   # libcosim and ecos runs of the standalone FMUs (the cross-tool checks are slow ones)
ROOT = Path(__file__).resolve().parent.parent
SIGNALS = ([f"plant.q.{n}" for n in ("x", "y", "z", "phi", "theta", "psi")]
           + [f"plant.v.{n}" for n in ("u", "v", "w", "p", "q", "r")] + ["plant.lambda"]
           + [f"controller.u.{n}" for n in ("X", "Y", "Z", "K", "M", "N")])


@pytest.fixture(scope="module")
def standalone(tmp_path_factory):
    """Our seven FMUs as `subcontact run` builds them (standalone, this machine's platform), as a BuiltFmus."""
    from conftest_fmu import BuiltFmus
    from subcontact.build import build_all, fmu_kind, host_platform
    out = tmp_path_factory.mktemp("standalone_cc")
    built = build_all(out, kind="standalone", platforms=[host_platform()])
    assert {fmu_kind(p) for p in built.values()} == {"standalone"}
    return BuiltFmus(out)


def _crosscheck(fmus, tmp: Path, scenario: str, stop: float, *extra: str) -> dict:
    out = tmp / "crosscheck.json"
    p = subprocess.run([sys.executable, "-m", "subcontact", "crosscheck", str(ROOT / "scenarios" / f"{scenario}.toml"),
                        "--stop", str(stop), "--out", str(out), "--fmus", str(fmus.dir), "--quiet", *extra],
                       cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(out.read_text())


def _worst(report: dict, tool: str) -> dict:
    sigs = report["tools"][tool]
    assert set(SIGNALS) <= set(sigs)
    return {n: sigs[n]["max_rel_error"] for n in SIGNALS}


def _ecos_exact_but_lambda(report: dict) -> float:
    """ecos's run equals ours bit for bit in every signal it reports as it is (q, v, u); lambda is compared
    re-evaluated with the Python core at our recorded (q, v, u) (crosscheck.align_ecos): its last bits are the
    core's (M_v^{-1} and G by LAPACK) where the standalone plant computes them in C. Returns lambda's relative
    difference, asserted within 1e-14."""
    ecos = report["tools"]["ecos"]
    assert all(v["max_abs_error"] == 0.0 for k, v in ecos.items() if k != "plant.lambda"), ecos
    rel = ecos["plant.lambda"]["max_rel_error"]
    assert rel <= 1e-14, rel
    return rel


@pytest.mark.parametrize("scenario", ["paper_setpoint", "friction_current"])
def test_libcosim_and_ecos_agree_with_our_master_on_the_standalone_fmus(standalone, tmp_path, scenario):
    rep = _crosscheck(standalone, tmp_path, scenario, 0.1)
    assert rep["steps"] == 2000
    for tool in ("libcosim", "ecos"):
        worst = _worst(rep, tool)
        print(f"\n[standalone] {scenario} {tool}: worst relative error {max(worst.values()):.3g} "
              f"({max(worst, key=worst.get)})")
        assert max(worst.values()) < 1e-9, (tool, worst)
        assert all(rep["tools"][tool][n]["band_pass"] for n in SIGNALS)
    _ecos_exact_but_lambda(rep)


def test_approach_push_through_the_impact_on_the_standalone_fmus(standalone, tmp_path):
    rep = _crosscheck(standalone, tmp_path, "approach_and_push", 0.3, "--set", "initial.position=[2.003, 0.0, 1.0]",
                      "--set", "initial.velocity=[-0.02, 0, 0, 0, 0, 0]")
    _ecos_exact_but_lambda(rep)
    lc = rep["tools"]["libcosim"]
    print(f"\n[standalone] approach_and_push libcosim: lambda {lc['plant.lambda']['max_rel_error']:.3g}, "
          f"u {max(lc[f'controller.u.{n}']['max_abs_error'] for n in 'XYZKMN'):.3g} N")
    assert all(v["band_pass"] for v in lc.values())
    assert lc["plant.lambda"]["max_rel_error"] < 1e-10
    assert max(lc[f"controller.u.{n}"]["max_abs_error"] for n in "XYZKMN") < 1e-4
    assert max(lc[f"plant.q.{n}"]["max_rel_error"] for n in ("x", "y", "z", "phi", "theta", "psi")) < 1e-9


def test_multirate_libcosim_on_the_standalone_fmus(standalone, tmp_path):
    """tests/test_multirate_libcosim.py's two checks (the rules over fmpy, our master) on the standalone FMUs."""
    import test_multirate_libcosim as mr
    for d in ("rules", "master"):
        (tmp_path / d).mkdir()
    mr.test_multirate_jacobi_equals_libcosim(standalone, tmp_path / "rules")
    mr.test_master_multirate_jacobi_equals_libcosim(standalone, tmp_path / "master")
