"""Every script in ``examples/`` runs headless with its small ``--quick`` size and exits 0.

Each example runs in a subprocess (its own interpreter, ``MPLBACKEND=Agg``, one BLAS thread)
from a temporary working directory, writing into a temporary ``--out``; an example that
crashes, returns a non-zero exit code or writes nothing fails the test.  A new example is
picked up automatically: it must accept ``--quick`` and ``--out PATH``.

The three Algorithm 1 examples are marked slow: building their goal/explore NLPs takes
30-90 s on 2 cores before the first step, whatever the number of steps.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))

#: examples whose ``--out`` is a directory (the others take the path of their figure)
OUT_IS_DIR = {"multirotor_montecarlo"}
#: examples that cannot be made small (NLP build time), run with ``-m slow``
SLOW = {"boat_river", "icy_vehicle", "wind_multirotor"}
TIMEOUT = 600


def _params():
    for path in EXAMPLES:
        marks = [pytest.mark.timeout(TIMEOUT)] + ([pytest.mark.slow] if path.stem in SLOW else [])
        yield pytest.param(path, id=path.stem, marks=marks)


def test_every_example_is_collected():
    assert len(EXAMPLES) >= 7 and "your_own_system" in {p.stem for p in EXAMPLES}
    assert SLOW | OUT_IS_DIR <= {p.stem for p in EXAMPLES}  # no stale names


@pytest.mark.parametrize("script", list(_params()))
def test_example_runs_headless(script: Path, tmp_path: Path):
    out = tmp_path / (f"{script.stem}/" if script.stem in OUT_IS_DIR else f"{script.stem}.png")
    env = {
        **os.environ,
        "MPLBACKEND": "Agg",
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep),
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
    }
    proc = subprocess.run(
        [sys.executable, str(script), "--quick", "--out", str(out)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        check=False,
    )
    assert proc.returncode == 0, f"{script.name} exited {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    produced = list(out.iterdir()) if out.is_dir() else [out] if out.exists() else []
    assert produced, f"{script.name} wrote nothing to {out}"
    assert any(p.is_file() and p.stat().st_size > 0 for p in produced), f"{script.name} wrote only empty files"
