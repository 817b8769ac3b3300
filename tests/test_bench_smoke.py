"""The benchmark script runs end to end in --quick mode and writes its JSON and figure.

Never asserts on timings: only that every number is there and positive.
"""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks" / "bench.py"
#: The shared peers' benchmark beside the repository root, as bench.py finds it; $GENFUZZY_PEERS overrides.
PEERS = Path(os.environ.get("GENFUZZY_PEERS", ROOT.parent / "shared" / "peers" / "bench_peers.py"))


def _positive(value) -> bool:
    return (
        isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0
    )


@pytest.mark.slow
def test_bench_quick(tmp_path):
    pytest.importorskip("threadpoolctl")  # bench_peers.py imports it
    if not PEERS.is_file():
        pytest.skip(f"bench_peers.py not found at {PEERS} (set GENFUZZY_PEERS)")
    out = tmp_path / "bench"
    proc = subprocess.run(
        [
            sys.executable,
            str(BENCH),
            "--quick",
            "--out",
            str(out),
            "--skip-peers",
            "--skip-paper",
            "--peers",
            str(PEERS),
        ],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads((out / "bench.json").read_text())
    assert (out / "scaling.png").stat().st_size > 0

    gen = res["generation"]
    assert gen["check_vs_peers_mse_population"]["pass"] is True
    assert _positive(gen["ms_per_generation"]["genfuzzy"])
    assert set(gen["skipped"]) == {"numpy", "deap", "pygad"}
    assert _positive(gen["floor"]["floor_ms"])
    assert _positive(gen["ratios"]["genfuzzy_over_floor"])
    assert all(_positive(v) for v in gen["detail"]["genfuzzy"]["breakdown_median_ms"].values())

    online = res["online"]
    assert set(online["runs"]) == {"0", "1", "2", "4", "8"}
    for run in online["runs"].values():
        assert _positive(run["ms_per_sample"]) and _positive(run["real_time_ratio"])
        assert run["status"] == "complete"
    assert _positive(online["smallest_online_dt_s"])

    assert res["paper"]["quick"] == {"skipped": "--skip-paper"}

    jit = res["jit"]
    for label in ("cold", "warm"):
        assert _positive(jit[label]["first_call_s"]) and _positive(jit[label]["steady_ms"])
    assert jit["cache_files_written"] > 0

    series = res["scaling"]["series"]
    assert set(series) == {"W", "R", "P", "generations_per_sample"}
    for axis, s in series.items():
        assert len(s["points"]) >= 4, axis
        assert all(_positive(p["ms"]) for p in s["points"]), axis
        assert math.isfinite(s["exponent"]), axis

    ctrl = res["controller"]
    assert set(ctrl["runs"]) == {
        "default",
        "previous_default",
        "without_sliding_sums",
        "every_child_fitted",
        "one_generation",
        "paper_identifier",
    }
    for run in ctrl["runs"].values():
        assert run["status"] == "complete" and run["samples"] > 0
        assert all(_positive(run[k]) for k in ("median_ms", "p99_ms", "max_ms"))
        assert run["median_ms"] <= run["p99_ms"] <= run["max_ms"]
    parts = ctrl["split"]["parts_ms"]
    assert set(parts) == {
        "least_squares",
        "survivors_from_sums",
        "sums_slide",
        "screen",
        "ga_ask",
        "ga_tell",
        "rest_of_learning",
        "rest_of_sample",
    }
    assert _positive(parts["least_squares"]) and _positive(parts["ga_ask"])
    assert _positive(parts["survivors_from_sums"]) and _positive(parts["sums_slide"])
    floor = ctrl["floor"]
    per, units = floor["chromosomes_per_sample"], floor["units_us"]
    assert all(_positive(v) for v in per.values()) and all(_positive(v) for v in units.values())
    expected_us = (
        per["least_squares"] * (units["pair_product"] + units["cholesky"])
        + per["survivors_from_sums"] * units["cholesky"]
        + per["screen"] * units["screen_firing"]
    )
    assert floor["floor_ms"] == pytest.approx(1e-3 * expected_us, rel=1e-12)
    assert floor["floor_ms"] < ctrl["split"]["ms_per_sample"]  # its kernels alone: a lower bound
    single = floor["floor_ms_float32_product"]
    assert single == pytest.approx(
        floor["floor_ms"]
        - 1e-3 * per["least_squares"] * (units["pair_product"] - floor["pair_product_float32_us"]),
        rel=1e-9,
    )
    assert set(ctrl["targets"]) == {
        "median_at_most_2ms",
        "p99_at_most_5ms",
        "median_at_most_paper_identifier",
    }
    growth = res["growth"]["series"]
    assert set(growth) == {"window", "rules", "inputs"}
    for axis, s in growth.items():
        assert len(s["points"]) >= 2 and all(_positive(p["median_ms"]) for p in s["points"]), axis
        assert math.isfinite(s["exponent"]), axis
    assert "load" not in res  # only with --load-procs
    assert "--quick" in res["command"]

    assert res["machine"]["cpu"]
    assert "1. one GA generation" in proc.stdout
