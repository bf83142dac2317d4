"""The docs against the product: the FMU READMEs' variable tables list exactly the FMUs' variables, the README
quotes what the runs measure, lists every FMU, and its commands write only where they say; the benchmarks and
docs/interfaces.md say how to run what they describe."""

import re
from pathlib import Path

import numpy as np
import pytest

from subcontact.build import variables_of

ROOT = Path(__file__).resolve().parent.parent


def _tables(path: Path):
    text = path.read_text()
    tables = {}
    for block in re.split(r"^### ", text, flags=re.M)[1:]:
        model = block.split("\n", 1)[0].strip()
        rows = re.findall(r"^\| `([^`]+)` \| (\w+) \| (\w+) \| ([^|]+) \|", block, flags=re.M)
        if rows:
            tables[model] = [(n, c, var, u.strip()) for n, c, var, u in rows]
    return tables


@pytest.mark.parametrize("readme, model", [("plant_fmu/README.md", "SubmarinePlant"),
                                           ("controller_fmu/README.md", "SlidingPDController"),
                                           ("controller_fmu/README.md", "PDController"),
                                           ("controller_fmu/README.md", "ApproachPushController"),
                                           ("controller_fmu/README.md", "ReferenceGenerator"),
                                           ("thrusters_fmu/README.md", "Thrusters"),
                                           ("sensors_fmu/README.md", "Sensors")])
def test_readme_variable_table_matches_the_fmu(readme, model):
    rows = _tables(ROOT / readme)[model]
    expected = [(v.name, v.causality, v.unit) for v in variables_of(model)]
    assert [(n, c, u) for n, c, _, u in rows] == expected
    for n, c, var, _ in rows:
        assert var == ("fixed" if c == "parameter" else var)


# ---------------------------------------------------------------------------------------------------
# the README and the other docs against what the product does

README = (ROOT / "README.md").read_text()


def _numbers_near(text: str, anchor: str, span: int = 400) -> str:
    i = text.index(anchor)
    return text[i:i + span]


def test_readme_quotes_the_force_band_as_measured(fmus):
    import paper_runs as pr
    df = pr.run("paper_setpoint", str(fmus))["sliding_pd"]
    t = pr.band_from(df, 1.7)                  # 1 % of lambda_d = 170 N
    before = abs(df["lambda"].loc[round(t - 1e-3, 6)] - 170.0)
    assert before >= 1.7
    text = " ".join(README.split())
    assert f"|λ − 170| < 1.7 N (1 %) from {t * 1e3:.0f} ms on" in text
    assert f"{before:.3f} N at {(t - 1e-3) * 1e3:.0f} ms" in text
    pd = pr.run("paper_setpoint", str(fmus))["pd"]
    assert f"the PD's {pd['lambda'].max() / 1e3:.1f} kN impact peak" in text


def test_readme_quotes_the_friction_and_current_bounds_as_measured(fmus):
    import paper_runs as pr
    worst = {}
    for variant in ("friction", "current"):
        df = pr.run("paper_setpoint", str(fmus), variant)["sliding_pd"]
        err = (df["lambda"] - df["lambda_d"]).abs()
        worst[variant] = float(err[err.index >= 0.5].max())
    text = " ".join(README.split())
    m = re.search(r"leave the sliding PD's force within ([0-9.]+) N of 170 N after the paper's 0\.5 s transient "
                  r"\(([0-9.]+) N at μ = 0\.6, ([0-9.]+) N in a 1 m/s current onto the wall\)", text)
    assert m, "the README's friction/current sentence changed"
    bound, fr, cu = (float(x) for x in m.groups())
    assert max(worst.values()) < bound
    assert (f"{worst['friction']:.3f}", f"{worst['current']:.3f}") == (m.group(2), m.group(3))


def test_readme_and_scenarios_readme_list_every_fmu():
    from subcontact.build import FMUS
    listed = re.search(r"build/fmus/\{([^}]*)\}\.fmu", " ".join(README.split())).group(1)
    assert [x.strip() for x in listed.split(",")] == [d.model for d in FMUS]
    row = next(ln for ln in (ROOT / "scenarios" / "README.md").read_text().splitlines()
               if ln.startswith("| `[[system.components]] fmu`"))
    assert all(f"`{d.model}`" in row for d in FMUS)


def test_doc_commands_run_python_scripts_with_the_venvs_python():
    bad = []
    for doc in [ROOT / "README.md", ROOT / "benchmarks" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for m in re.finditer(r"(?<![/\w.])python3? (benchmarks|docs|examples)/\S+\.py", doc.read_text()):
            bad.append(f"{doc.relative_to(ROOT)}: {m.group(0)}")
    assert bad == []


@pytest.mark.parametrize("script", ["run.py", "sweep_scaling.py", "allocation.py"])
def test_a_benchmark_run_without_the_package_says_how_to_run_it(script):
    import subprocess
    import sys
    # -S: no site-packages, so no subcontact (as with a system python3 outside the venv)
    r = subprocess.run([sys.executable, "-S", str(ROOT / "benchmarks" / script), "--help"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert f".venv/bin/python benchmarks/{script}" in r.stderr


def test_interfaces_md_says_what_the_c_fmi_layer_needs():
    """docs/interfaces.md's "Running FMUs outside Python" against the C layer's sources: every environment variable the
    layer reads is named, every resource-location form it accepts is listed, and nothing to preload or put on
    PYTHONPATH is asked for our layer (only for pythonfmu's stock binary, --export pythonfmu)."""
    c = "\n".join(p.read_text() for p in sorted((ROOT / "fmu_src" / "subcontact" / "fmi2c").glob("*.[ch]")))
    text = (ROOT / "docs" / "interfaces.md").read_text()
    sec = " ".join(text[text.index("## Running FMUs outside Python"):].split())
    env = sorted(set(re.findall(r'getenv\("(\w+)"\)', c)))
    assert env and all(f"${v}" in sec for v in env), env
    forms = re.search(r"/\* (file:///p, file:/p, file://localhost/p) \(percent-encoded\)", c).group(1)
    for f in forms.split(", "):
        assert f"`{f.replace('/p', '/abs/path')}`" in sec, f
    assert "plain absolute path" in sec and 'uri[0] == \'/\'' in c
    for need in ("LD_PRELOAD", "PYTHONPATH=<"):
        i = sec.index(need)
        assert "--export pythonfmu" in sec[max(0, i - 200):i], need
    assert "nothing to preload" in sec


def _readme_sh_blocks() -> list[str]:
    return [b for b in re.findall(r"```sh\n(.*?)```", README, flags=re.S)]


def test_readme_commands_write_only_into_a_scratch_directory():
    """Every file a README command writes (--out, export-ssp's archive, cp's target) is in $scratch or in
    the git-ignored results/ and build/ (the README's own default outputs)."""
    cmds = [ln.strip() for ln in README.splitlines()]
    cmds += [ln.strip() for b in _readme_sh_blocks() for ln in b.splitlines()]
    found = []
    for ln in cmds:
        for m in re.finditer(r"--out\s+(\S+)", ln):
            found.append(m.group(1))
        for m in re.finditer(r"export-ssp \S+ (\S+)", ln):
            found.append(m.group(1))
        m = re.match(r"`?cp \S+ (\S+)", ln)
        if m:
            found.append(m.group(1))
    assert found, "no writing commands found: the parser is wrong"
    bad = [f for f in found if not (f.strip('`"').startswith(("$scratch", "results/", "build/")))]
    assert bad == [], bad


@pytest.mark.slow   # builds the user's controller FMU and runs the README's block
def test_readmes_plug_in_example_leaves_the_checkout_as_it_was(tmp_path, fmus):
    """The README's own-controller block, run as written (with this test's Python for .venv/bin/subcontact and
    its FMUs for the run), from the checkout: git sees no new file."""
    import os
    import shutil
    import subprocess
    import sys
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    block = next(b for b in _readme_sh_blocks() if "pdpi_controller.py" in b)
    script = block.replace(".venv/bin/subcontact", f"{sys.executable} -m subcontact")
    script = script.replace("--stop 2", f"--stop 0.05 --fmus {fmus} --no-figures")
    script = script.replace("scratch=$(mktemp -d)", f"scratch={tmp_path}")
    status = lambda: subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=ROOT,
                                    capture_output=True, text=True).stdout
    before = status()
    r = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=ROOT, capture_output=True, text=True,
                       timeout=600, env={**os.environ, "MPLBACKEND": "Agg"})
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "build" / "PDPIController.fmu").is_file()
    # the user's controller regulates the paper's set-point: 0.05 s at h = 1 ms, the wall held at x = 2 m
    data = np.genfromtxt(tmp_path / "results" / "pdpi.csv", delimiter=",", names=True)
    assert len(data) == 51 and np.max(np.abs(data["qx"] - 2.0)) < 1e-6
    assert status() == before
