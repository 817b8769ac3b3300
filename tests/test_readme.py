"""The README's Python example runs as written and does what the README says it does."""

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.M | re.S)


def test_readme_has_one_short_python_example():
    blocks = python_blocks(README.read_text())
    assert len(blocks) == 1
    assert len(blocks[0].strip().splitlines()) <= 15
    ast.parse(blocks[0])


def test_readme_is_short():
    assert len(README.read_text()) <= 15_000


@pytest.mark.slow
def test_readme_example_runs_as_written(tmp_path):
    (code,) = python_blocks(README.read_text())
    env = dict(os.environ, MPLBACKEND="Agg")
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    metrics = ast.literal_eval(done.stdout.strip().splitlines()[-1])
    assert set(metrics) == {"rmse_nominal", "rmse_after_change", "rmse_final", "recovery_time_s"}
    # oracle: the arm tracks before the change, the change hurts, the loop re-learns (the README's
    # claims about this run), and the figures and time series named in the README are there
    assert metrics["rmse_nominal"] < 0.1
    assert metrics["rmse_after_change"] > 2 * metrics["rmse_nominal"]
    assert metrics["rmse_final"] < metrics["rmse_after_change"] / 2
    for name in ("load-change.png", "load-change-after-change.png", "load-change-converged.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert len((tmp_path / "load-change.csv").read_text().splitlines()) == 1 + 1200  # header, 60 s / 0.05 s
