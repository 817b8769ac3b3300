"""The report's metrics table, on constructed summaries with known cells."""

from genfuzzy.metrics import seed_statistics
from genfuzzy.report import COLUMNS, metrics_table


def _row(table: str, name: str) -> list[str]:
    line = next(ln for ln in table.splitlines() if ln.startswith(f"| {name} |"))
    return [c.strip() for c in line.strip("|").split("|")][1:]


def test_metrics_table_cells():
    summaries = {
        "changed": {
            "rmse_nominal": 0.02,
            "rmse_after_change": 0.3141592,
            "rmse_final": 0.005,
            "recovery_time_s": None,
            "max_abs_voltage": 33.0,
            "unfired_samples": 0,
            "catch_samples": 7,
            "change_detections": [60.25, 120.5],
            "ms_per_sample": 1.95,
            "status": "complete",
        },
        "nominal": {
            "rmse_nominal": 0.01,
            "rmse_after_change": None,
            "rmse_final": 0.01,
            "recovery_time_s": None,
            "change_detections": [],
            "status": "complete",
        },
    }
    table = metrics_table(summaries)
    labels = [label for _, label in COLUMNS]
    changed = dict(zip(labels, _row(table, "changed"), strict=True))
    assert changed["RMSE after change (rad)"] == "0.3142"
    assert changed["recovery (s)"] == "never"  # a change that never recovered
    assert changed["caught"] == "7"
    assert changed["detected at (s)"] == "60.25, 120.5"
    nominal = dict(zip(labels, _row(table, "nominal"), strict=True))
    assert nominal["recovery (s)"] == "-"  # no change: no recovery to speak of
    assert nominal["detected at (s)"] == "-"
    assert nominal["max abs V"] == "-"


def test_seed_statistics_counts_a_missing_value_as_worst():
    summaries = {"a@seed0": {"r": 60.0}, "a@seed1": {"r": 80.0}, "a@seed2": {"r": None}}
    st = seed_statistics(summaries, "r")["a"]
    assert st == {"median": 70.0, "worst": None, "n": 3, "missing": 1}
