"""Every shipped scenario gives the same numbers, bit for bit, with the Python FMUs (``subcontact build
--python``) and the standalone FMUs (``subcontact build``): both run the one C implementation of each
equation (core/c/), the plant's constants included (sc_plant_derive's M_v^{-1} and G).

Each scenario runs over its first STEPS communication steps (its whole length if shorter), every run of it,
every column of every run compared with exact equality.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = sorted(p.stem for p in (ROOT / "scenarios").glob("*.toml"))
#: communication steps per scenario (the sweep of contact, impacts and the supervisor's switches of each)
STEPS = 4000


@pytest.fixture(scope="module")
def standalone(tmp_path_factory) -> Path:
    from subcontact.build import build_all
    out = tmp_path_factory.mktemp("standalone_fmus")
    build_all(out, kind="standalone", platforms=["linux64"])
    return out


def _run(name: str, fmu_dir: Path):
    import subcontact
    from subcontact.api import load
    scen = load(ROOT / "scenarios" / f"{name}.toml")
    n = round((scen.stop - scen.start) / scen.step)
    stop = scen.stop if n <= STEPS else scen.start + STEPS * scen.step
    return subcontact.run(ROOT / "scenarios" / f"{name}.toml", fmu_dir=fmu_dir, stop=stop)


@pytest.mark.parametrize("name", SCENARIOS)
def test_python_and_standalone_fmus_give_the_same_bits(name, fmus, standalone):
    from subcontact.build import fmu_kind
    assert {fmu_kind(p) for p in Path(standalone).glob("*.fmu")} == {"standalone"}
    assert {fmu_kind(p) for p in Path(fmus).glob("*.fmu")} == {"python"}
    py = _run(name, Path(fmus))
    sa = _run(name, standalone)
    assert list(py.runs) == list(sa.runs)
    for run in py.runs:
        a, b = py[run].data, sa[run].data
        assert py[run].summary.get("status") == sa[run].summary.get("status"), run
        assert list(a.columns) == list(b.columns), run
        assert len(a) > 1 and np.isfinite(a.to_numpy()).any(), run
        np.testing.assert_array_equal(a.index.to_numpy(), b.index.to_numpy())
        for col in a.columns:
            x, y = a[col].to_numpy(), b[col].to_numpy()
            diff = np.max(np.abs(x - y)) if len(x) else 0.0
            assert np.array_equal(x, y, equal_nan=True), (run, col, diff)
