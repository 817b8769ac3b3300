"""SIGINT and SIGTERM stop a run cleanly: what was produced so far is written and readable.

Each test starts the real ``genfuzzy`` command, waits until it is working, sends the signal and
checks the files it leaves: ``summary.json`` parses and says ``"complete": false``, the scenario's
status is ``"interrupted"`` at a sample number, and the time series holds one row per sample done.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

# Long enough to be mid-loop when the signal comes (4800 samples, a few ms each), with a warm
# start of a fraction of a second.
LONG_TOML = """\
duration = 240.0
[reference]
period = 10.0
[identifier]
window = 30
warm_generations = 5
[excitation]
duration = 5.0
"""


def _start(args: list, folder: Path, *, new_session: bool = False) -> subprocess.Popen:
    stdout = open(folder / "stdout.txt", "w")  # files, not pipes: nothing blocks on a full pipe
    stderr = open(folder / "stderr.txt", "w")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "genfuzzy.cli", *args],
        cwd=folder,
        stdout=stdout,
        stderr=stderr,
        env=env,
        start_new_session=new_session,
    )
    stdout.close()
    stderr.close()
    return proc


def _wait_until_working(
    proc: subprocess.Popen,
    out: Path,
    *,
    settle: float,
    at_least: float = 3.0,
    text: tuple[Path, str] | None = None,
) -> None:
    """Poll until ``out`` exists (the CLI creates it just before installing its signal handlers),
    and ``text`` has appeared in its file if given, then ``settle`` s more, and at least
    ``at_least`` s since the start."""
    started = time.monotonic()
    deadline = started + 120
    while not out.is_dir() or (text is not None and text[1] not in text[0].read_text()):
        assert proc.poll() is None, f"exited early with code {proc.returncode}"
        assert time.monotonic() < deadline, "the run never got going"
        time.sleep(0.05)
    time.sleep(max(settle, at_least - (time.monotonic() - started)))
    assert proc.poll() is None, "the run ended before the signal was sent"


def _finish(proc: subprocess.Popen, folder: Path) -> str:
    try:
        proc.wait(timeout=180)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        pytest.fail("still running 180 s after the signal")
    stderr = (folder / "stderr.txt").read_text()
    assert "Traceback" not in stderr, stderr
    return stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_run_interrupted_leaves_readable_partial_results(tmp_path, sig):
    (tmp_path / "long.toml").write_text(LONG_TOML)
    out = tmp_path / "out"
    proc = _start(["run", "long.toml", "--out", str(out)], tmp_path)
    _wait_until_working(proc, out, settle=1.5)
    proc.send_signal(sig)
    _finish(proc, tmp_path)

    assert proc.returncode != 0
    if sig == signal.SIGINT:
        assert proc.returncode == 130
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False
    scenario = summary["scenarios"]["long"]
    assert scenario["status"] == "interrupted"
    assert sig.name in scenario["reason"]
    samples = scenario["samples"]
    assert isinstance(scenario["status_sample"], int)
    assert 0 <= scenario["status_sample"] < samples < 4800
    with open(out / "long.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == samples
    assert float(rows[-1]["time"]) == pytest.approx((samples - 1) * 0.05)
    assert all(row["angle"] and row["voltage"] for row in rows)


def test_paper_interrupted_leaves_readable_summary(tmp_path):
    """Ctrl-C a few seconds in (during the identification): SIGINT to the whole process group."""
    out = tmp_path / "out"
    proc = _start(["paper", "--quick", "--out", str(out)], tmp_path, new_session=True)
    _wait_until_working(proc, out, settle=1.0)
    os.killpg(proc.pid, signal.SIGINT)
    _finish(proc, tmp_path)

    assert proc.returncode == 130
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False
    assert "SIGINT" in summary["reason"]
    for name, scenario in summary["scenarios"].items():
        assert scenario["status"] in ("complete", "interrupted"), name


def test_paper_terminated_during_control_runs_records_what_it_wrote(tmp_path):
    out = tmp_path / "out"
    short = ["duration=22", "identifier.warm_generations=2", "identifier.window=30", "excitation.duration=5"]
    args = ["paper", "--quick", "--generations", "5", "--workers", "2", "--out", str(out)]
    args += [a for setting in short for a in ("--set", setting)]
    proc = _start(args, tmp_path)
    _wait_until_working(proc, out, settle=1.0, text=(tmp_path / "stdout.txt", "control runs on"))
    proc.send_signal(signal.SIGTERM)
    _finish(proc, tmp_path)

    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False
    written = {p.stem for p in out.glob("*.csv")}
    missing = written - set(summary["scenarios"])
    assert not missing, f"time series written but not in summary.json: {sorted(missing)}"
