"""examples/paper_api.ipynb runs: executed with nbclient (the dev extra) and, independently of Jupyter, as a
script of its code cells in a fresh Python; each from a temporary directory, the executed notebook written
there, the checkout left as it was. What it prints is what the API gives for the same run."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow   # executes the example notebook and its script (a Jupyter kernel, whole runs)

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "examples" / "paper_api.ipynb"
STOP = "0.2"


def _git_status() -> str | None:
    if not (ROOT / ".git").exists():
        return None
    r = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=ROOT, capture_output=True,
                       text=True)
    return r.stdout if r.returncode == 0 else None


def _env(fmus) -> dict:
    return {**os.environ, "SUBCONTACT_NOTEBOOK_STOP": STOP, "SUBCONTACT_NOTEBOOK_FMUS": str(fmus),
            "MPLBACKEND": "Agg"}


def _check_printed(text: str, fmus):
    """The notebook's printed numbers against the API's own run of the same scenario."""
    import subcontact
    res = subcontact.run("paper_setpoint", overrides={"experiment.stop": float(STOP),
                                                      "outputs.transient": float(STOP) / 2}, fmu_dir=fmus)
    lam = res["sliding_pd"].data["lambda"]
    m = re.search(r"sliding PD: lambda\(([0-9.]+) s\) = ([-0-9.]+) N", text)
    assert m, text
    assert float(m.group(1)) == pytest.approx(float(STOP)) and m.group(2) == f"{lam.iloc[-1]:.6f}"
    m = re.search(r"from t = (\d+) ms on", text)
    assert m and int(m.group(1)) == 67, text            # docs/paper.md: the 1 % band from 67 ms
    pd_peak = res["pd"].data["lambda"].max()
    assert f"PD: peak contact force {pd_peak:.1f} N at t = 1 ms" in text


def test_the_notebook_runs_with_nbclient(tmp_path, fmus, monkeypatch):
    nbclient = pytest.importorskip("nbclient")
    import nbformat
    before = _git_status()
    nb = nbformat.read(NOTEBOOK, as_version=4)
    for k, v in _env(fmus).items():
        monkeypatch.setenv(k, v)
    monkeypatch.delenv("MPLBACKEND")          # the kernel's inline backend draws the figure into the notebook
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    out = tmp_path / "paper_api.executed.ipynb"
    nbformat.write(nb, out)
    cells = [c for c in nb.cells if c.cell_type == "code"]
    errors = [o for c in cells for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert errors == []
    text = "".join(o.get("text", "") for c in cells for o in c.get("outputs", []) if o.get("output_type") == "stream")
    _check_printed(text, fmus)
    images = [o for o in cells[-1].get("outputs", []) if "image/png" in o.get("data", {})]
    assert len(images) == 1                              # the figure, drawn from the DataFrames
    # the DataFrame cell shows the columns the markdown names
    html = "".join(str(o.get("data", {}).get("text/plain", "")) for o in cells[1].get("outputs", []))
    assert "lambda_d" in html and "q_d.z" in html
    assert _git_status() == before


def test_the_notebooks_code_cells_run_as_a_script(tmp_path, fmus):
    before = _git_status()
    cells = json.loads(NOTEBOOK.read_text())["cells"]
    code = "\n\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    script = tmp_path / "paper_api.py"
    script.write_text(code + "\n")
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=_env(fmus), capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    _check_printed(r.stdout, fmus)
    assert _git_status() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["paper_api.py"]     # it writes no file
