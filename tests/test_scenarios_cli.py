import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from genfuzzy.scenarios import apply_overrides, load_scenario, scenario_from_mapping
from genfuzzy.suites import paper_scenarios

ISSUE_EXAMPLE = """
seed = 0
duration = 200.0        # s
dt = 0.05               # s
noise_std = 0.0         # rad, measurement noise
[plant]                 # any ArmParams field by name
mass = 2.0
[reference]
shape = "square"        # also "sine", "steps"
amplitude = 1.0         # rad
period = 20.0           # s
[[disturbance]]         # zero or more, each a time and the ArmParams fields it changes
time = 60.0
mass = 3.0
"""

TINY = """
duration = 6.0
[reference]
period = 3.0
[identifier]
window = 40
warm_generations = 2
[excitation]
duration = 8.0
[[disturbance]]
time = 3.0
mass = 3.0
friction = 0.25
"""


def test_the_issue_example_loads(tmp_path):
    f = tmp_path / "experiment.toml"
    f.write_text(ISSUE_EXAMPLE)
    sc = load_scenario(f)
    assert sc.name == "experiment"
    assert sc.loop.plant.mass == 2.0 and sc.loop.duration == 200.0
    assert sc.loop.disturbances[0].time == 60.0 and sc.loop.disturbances[0].changes == {"mass": 3.0}


def test_empty_file_is_the_default_scenario(tmp_path):
    f = tmp_path / "empty.toml"
    f.write_text("")
    sc = load_scenario(f)
    assert sc.loop == scenario_from_mapping({}).loop


def test_overrides():
    data = apply_overrides({"plant": {"mass": 2.0}}, ["plant.mass=3", "reference.shape=sine", "seed=4"])
    assert data == {"plant": {"mass": 3}, "reference": {"shape": "sine"}, "seed": 4}
    sc = scenario_from_mapping(
        apply_overrides({"disturbance": [{"time": 5.0, "mass": 3.0}]}, ["disturbance.0.mass=4.5"])
    )
    assert sc.loop.disturbances[0].changes["mass"] == 4.5


def test_paper_preset_is_the_papers_configuration():
    sc = scenario_from_mapping({"identifier": {"preset": "paper"}})
    ident = sc.loop.identifier
    assert ident.regressor.u_lags == (2, 3) and ident.regressor.coordinates == "lags"
    assert ident.n_rules == 60 and ident.n_genes == 780 and ident.mode == "ga"
    assert ident.ga.alpha_low == -1.1 and ident.ga.alpha_high == 1.1
    # one generation per sample in the paper preset (the default runs two), unless set
    assert sc.loop.generations_per_sample == 1
    sc3 = scenario_from_mapping({"identifier": {"preset": "paper", "generations_per_sample": 3}})
    assert sc3.loop.generations_per_sample == 3


def test_scenario_defaults_are_the_library_defaults():
    """The file's defaults (IDENTIFIER_KEYS) and the library's (LoopConfig, DEFAULT_REGRESSOR) agree."""
    from genfuzzy.identification import DEFAULT_REGRESSOR
    from genfuzzy.loop import LoopConfig

    loop = scenario_from_mapping({}).loop
    lib = LoopConfig()
    assert loop.identifier.regressor == DEFAULT_REGRESSOR == lib.identifier.regressor
    assert DEFAULT_REGRESSOR.y_lags == (0, 1, 2, 3, 4, 5) and DEFAULT_REGRESSOR.lead == 3
    assert loop.generations_per_sample == lib.generations_per_sample == 2
    assert loop.window == lib.window and loop.warm_generations == lib.warm_generations


def test_slope_ridge_default_is_one_source():
    """The slopes' ridge is 0.3 by default offline (IdentifierConfig), online (LoopConfig) and in
    scenario files; a file's value wins."""
    from genfuzzy.identification import IdentifierConfig
    from genfuzzy.loop import LoopConfig
    from genfuzzy.scenarios import IDENTIFIER_KEYS

    assert IdentifierConfig().slope_ridge == 0.3
    assert LoopConfig().identifier.slope_ridge == IDENTIFIER_KEYS["slope_ridge"] == 0.3
    assert scenario_from_mapping({}).loop.identifier.slope_ridge == 0.3
    assert scenario_from_mapping({"identifier": {"slope_ridge": 1.0}}).loop.identifier.slope_ridge == 1.0


def test_paper_scenarios_names():
    names = set(paper_scenarios(quick=True))
    assert names == {
        "nominal",
        "mass-3kg",
        "mass-4kg",
        "mass-1kg",
        "mass-3kg-frozen",
        "mass-4kg-frozen",
        "mass-1kg-frozen",
    }


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "genfuzzy.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=600
    )


@pytest.mark.slow
def test_run_end_to_end(tmp_path):
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    out = tmp_path / "out"
    p = _cli("run", str(f), "--out", str(out), "--set", "plant.mass=2.5")
    assert p.returncode == 0, p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True
    s = summary["scenarios"]["tiny"]
    for key in (
        "rmse_nominal",
        "rmse_after_change",
        "rmse_final",
        "recovery_time_s",
        "max_abs_voltage",
        "saturated_samples",
        "unfired_samples",
        "ms_per_sample",
        "seed",
        "settings",
    ):
        assert key in s
    assert s["settings"]["plant"]["mass"] == 2.5
    assert s["settings"]["disturbances"] == [{"time": 3.0, "mass": 3.0, "friction": 0.25}]
    lines = (out / "tiny.csv").read_text().splitlines()
    assert lines[0].startswith("time,") and len(lines) == 1 + 120
    for name in ("tiny.png", "tiny-after-change.png", "tiny-converged.png", "report.md"):
        assert (out / name).stat().st_size > 0


@pytest.mark.slow
def test_identify_end_to_end(tmp_path):
    out = tmp_path / "ident"
    p = _cli("identify", "--out", str(out), "--generations", "25", "--seed", "1", "--preset", "paper")
    assert p.returncode == 0, p.stderr
    s = json.loads((out / "summary.json").read_text())
    for key in (
        "train_rmse",
        "train_nrmse",
        "validation_rmse",
        "validation_nrmse",
        "generations",
        "seconds",
        "seed",
    ):
        assert key in s
    assert s["generations"] == 25 and s["seed"] == 1
    for name in (
        "identification-gen5.png",
        "identification-gen20.png",
        "identification-gen25.png",
        "identification-cost.png",
        "identification-model.json",
    ):
        assert (out / name).exists()
    from genfuzzy.fuzzy import FuzzySystem

    assert FuzzySystem.load(out / "identification-model.json").n_rules == 60


@pytest.mark.slow
def test_plant_subcommand(tmp_path):
    f = tmp_path / "v.csv"
    f.write_text("time,voltage\n0,0\n1,16.5\n3,-5\n")
    out = tmp_path / "o.csv"
    p = _cli("plant", str(f), str(out), "--dt", "0.1", "--set", "plant.mass=3")
    assert p.returncode == 0, p.stderr
    rows = out.read_text().splitlines()
    assert rows[0] == "time,voltage,theta,omega,current" and len(rows) == 1 + 31
    import numpy as np

    from genfuzzy.plant import ArmParams, simulate

    data = np.loadtxt(out, delimiter=",", skiprows=1)
    states = simulate(ArmParams(mass=3.0), 0.1, data[:-1, 1])
    np.testing.assert_allclose(data[:, 2:], states, atol=1e-10)


def test_cli_bad_setting_is_one_line_exit_2(tmp_path, capsys):
    """Through :func:`genfuzzy.cli.main`, the code a real process runs after its imports
    (test_bad_input's run-unknown-key-in-file runs this setting in a real process)."""
    from genfuzzy.cli import main

    f = tmp_path / "bad.toml"
    f.write_text("[plant]\nmas = 3.0\n")
    capsys.readouterr()
    code = main(["run", str(f), "--out", str(tmp_path / "never")])
    err = capsys.readouterr().err
    assert code == 2
    assert "plant.mas" in err and len(err.strip().splitlines()) == 1
    assert not Path(tmp_path / "never").exists()


def test_suite_verdicts_have_reasons():
    from genfuzzy.suites import suite_scenarios, suite_verdict

    sc = suite_scenarios(quick=True, cases=["noise-0.005"])["noise-0.005"]
    ok = {"status": "complete", "rmse_final": 0.04, "recovery_time_s": 5.0}
    assert suite_verdict("noise-0.005", ok, sc) == (True, "ok")  # 0.05 rad allowed with noise
    bad = {"status": "complete", "rmse_final": 0.2, "recovery_time_s": None}
    passed, why = suite_verdict("noise-0.005", bad, sc)
    assert not passed and "never recovered" in why and "0.2" in why
    diverged = {"status": "diverged", "reason": "plant diverged at sample 9", "rmse_final": None}
    assert suite_verdict("noise-0.005", diverged, sc) == (False, "run diverged: plant diverged at sample 9")
    high = {**ok, "rmse_nominal": 0.04}
    assert suite_verdict("noise-0.005", high, sc) == (False, "nominal RMSE 0.04 rad > 0.03 rad")
    for case in ("encoder-1024", "delay-1"):  # a real sensor: the same targets as noise
        sensor = suite_scenarios(quick=True, cases=[case])[case]
        assert suite_verdict(case, ok, sensor) == (True, "ok")
    ideal = suite_scenarios(quick=True, cases=["mass-5kg"])["mass-5kg"]
    assert suite_verdict("mass-5kg", high, ideal) == (False, "final RMSE 0.04 rad > 0.03 rad")


def test_suite_runs_every_case_at_the_controller_defaults():
    """Only the plant, the sensor, the reference, dt, the duration and the changes vary."""
    from genfuzzy.suites import SUITE_CASES

    allowed = {
        "disturbance",
        "duration",
        "dt",
        "reference",
        "noise_std",
        "encoder_counts",
        "measurement_delay",
    }
    assert all(set(case) <= allowed for case in SUITE_CASES.values())
    sensors = {
        name
        for name, case in SUITE_CASES.items()
        if set(case) & {"noise_std", "encoder_counts", "measurement_delay"}
    }
    assert sensors == {"noise-0.001", "noise-0.002", "noise-0.005", "encoder-1024", "encoder-4096", "delay-1"}


#: [start (s), RMSE (rad)] per 20 s period of a run with a change at 60 s and nominal 0.01: above
#: twice the nominal at 80-100 s (within 3 periods) and at 120-140 s (late).
LATE_ROWS = (
    (0.0, 0.03),
    (20.0, 0.02),
    (40.0, 0.01),
    (60.0, 0.3),
    (80.0, 0.05),
    (100.0, 0.015),
    (120.0, 0.025),
    (140.0, 0.02),
    (160.0, 0.01),
    (180.0, 0.01),
)


def test_a_late_recovery_names_the_periods_above_the_threshold():
    from genfuzzy.suites import suite_scenarios, suite_verdict

    sc = suite_scenarios(cases=["mass-5kg"])["mass-5kg"]  # change at 60 s, 20 s periods
    # Nominal 0.01: threshold 0.02. 80-100 s is above it but within the 3 allowed periods (it
    # ends at 100 s, before 60 + 60 s); 120-140 s is above it and late; 140-160 s is at it.
    rows = [list(r) for r in LATE_ROWS]
    summary = {
        "status": "complete",
        "rmse_nominal": 0.01,
        "rmse_final": 0.01,
        "recovery_time_s": 100.0,
        "period_rmse": rows,
    }
    passed, why = suite_verdict("mass-5kg", summary, sc)
    assert not passed
    assert why == "recovery 100 s > 3 periods (60 s): 120-140 s at 0.025 rad > 2 x nominal 0.02"
    # The third period itself (100-120 s) above the threshold is named too.
    rows[5] = [100.0, 0.021]
    assert "100-120 s at 0.021, 120-140 s at 0.025 rad" in suite_verdict("mass-5kg", summary, sc)[1]
    # With the bound's summary each late period also gives the bound's RMSE over it (a bound
    # without that period, here 120-140 s, leaves it bare); the verdict itself is unchanged.
    bound = {"period_rmse": [[60.0, 0.3], [80.0, 0.08], [100.0, 0.026], [140.0, 0.001]]}
    passed_b, why_b = suite_verdict("mass-5kg", summary, sc, bound=bound)
    assert not passed_b
    assert why_b == (
        "recovery 100 s > 3 periods (60 s): 100-120 s at 0.021 (exact inverse 0.026), "
        "120-140 s at 0.025 rad > 2 x nominal 0.02"
    )
    # Without the period RMSEs the reason is the bare recovery time.
    del summary["period_rmse"]
    assert suite_verdict("mass-5kg", summary, sc)[1] == "recovery 100 s > 3 periods (60 s)"


#: The quick suite's cases shortened further: 100 s / 6 (the change at 10 s, then two periods
#: of 3.3 s), and a 30 s excitation for the warm start.
SHORTER = {"duration": 100.0, "excitation": {"duration": 30.0}}


@pytest.mark.slow
def test_suite_end_to_end(tmp_path):
    out = tmp_path / "suite"
    p = _cli(
        "suite",
        "--quick",
        "--seeds",
        "0:1",
        "--cases",
        "mass-5kg,noise-0.005",
        "--workers",
        "1",
        "--set",
        "duration=100",
        "--set",
        "excitation.duration=30",
        "--out",
        str(out),
    )
    assert p.returncode == 0, p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["cases"]) == {"mass-5kg", "noise-0.005"} and summary["complete"] is True
    report = (out / "report.md").read_text()
    assert "| mass-5kg |" in report and "| noise-0.005 |" in report
    for case in ("mass-5kg", "noise-0.005"):  # a figure per case, in the report
        assert (out / f"{case}.png").stat().st_size > 0 and f"![{case}]({case}.png)" in report
    # The bound of each case: the exact-model inverse through the same scenario, equal to the bit
    # to that scenario run on its own (the oracle), and in the case's table row.
    from genfuzzy.experiments import run_scenario
    from genfuzzy.suites import suite_scenarios

    assert set(summary["exact_inverse"]) == {"mass-5kg@exact-inverse", "noise-0.005@exact-inverse"}
    alone = suite_scenarios(quick=True, base={**SHORTER, "controller": "exact"}, cases=["mass-5kg"])
    alone = alone["mass-5kg"]
    assert alone.loop.n_samples == 333 and alone.loop.disturbances[0].time == 10.0
    _, direct = run_scenario(alone, None, figures=False, stream=False)
    bound = summary["cases"]["mass-5kg"]["exact_inverse"]
    assert bound["rmse_final"] == direct["rmse_final"] and bound["status"] == "complete"
    assert bound["recovery_time_s"] == direct["recovery_time_s"]
    assert summary["exact_inverse"]["mass-5kg@exact-inverse"]["settings"]["controller"] == "exact"
    row = next(line for line in report.splitlines() if line.startswith("| mass-5kg |"))
    assert f"| {direct['rmse_final']:.3g}, " in row
    assert summary["scenarios"]["mass-5kg@seed0"]["settings"]["controller"] == "fuzzy"


@pytest.mark.slow
def test_suite_of_a_baseline_runs_no_bounds(tmp_path):
    out = tmp_path / "suite"
    args = ("suite", "--quick", "--seeds", "0:1", "--cases", "friction-half", "--workers", "1")
    args += ("--set", "duration=100")
    p = _cli(*args, "--set", "controller=exact", "--out", str(out))
    assert p.returncode == 0, p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exact_inverse"] == {} and summary["complete"] is True
    assert "friction-half@seed0" in summary["scenarios"]


def test_settings_record_what_changes_the_run():
    """A run's recorded settings hold the feedback term, the PID gains and injected faults: two
    runs that differ in any of them record different settings."""
    from genfuzzy.experiments import settings_dict

    base = settings_dict(scenario_from_mapping({}))
    assert base["feedback"] == {"kp": 0.0, "kd": 0.0} and "pid" not in base and "faults" not in base
    damped = settings_dict(scenario_from_mapping(apply_overrides({}, ["feedback.kd=1"])))
    assert damped["feedback"] == {"kp": 0.0, "kd": 1.0} and damped != base
    pid = settings_dict(scenario_from_mapping({"controller": "pid", "pid": {"kp": 7.0}}))
    assert pid["pid"] == {"kp": 7.0, "ki": 20.0, "kd": 5.0}
    faulty = settings_dict(scenario_from_mapping({"faults": {"dropout_rate": 0.1}}))
    assert faulty["faults"]["dropout_rate"] == 0.1


def _late_case_summary(nominal, rows, recovery):
    return {
        "status": "complete",
        "rmse_nominal": nominal,
        "rmse_final": rows[-1][1],
        "recovery_time_s": recovery,
        "period_rmse": [list(r) for r in rows],
    }


def test_case_figure_draws_each_runs_periods_threshold_and_bound(tmp_path, monkeypatch):
    """The per-case figure holds what the verdict reads: every run's period RMSEs (oracle: the
    summaries they came from), each run's threshold at twice its nominal, the bound's periods
    and the deadline 3 periods after the change."""
    import genfuzzy.plots as plots
    from genfuzzy.suites import suite_scenarios

    sc = suite_scenarios(cases=["mass-5kg"])["mass-5kg"]
    rows_a = [[0.0, 0.03], [20.0, 0.01], [40.0, 0.01], [60.0, 0.3], [80.0, 0.05], [100.0, 0.025]]
    rows_b = [[0.0, 0.02], [20.0, 0.008], [40.0, 0.007], [60.0, 0.2], [80.0, 0.01], [100.0, 0.009]]
    runs = {
        "seed 0": _late_case_summary(0.01, rows_a, None),
        "seed 1": _late_case_summary(0.007, rows_b, 40.0),
    }
    bound = {"period_rmse": [[60.0, 0.31], [80.0, 0.08], [100.0, 0.026]]}
    captured = {}

    def keep(fig, path, **_):
        captured["fig"] = fig
        return path

    monkeypatch.setattr(plots, "_save", keep)
    plots.plot_case_periods(
        runs, tmp_path / "x.png", title="t", period=20.0, disturbances=sc.loop.disturbances, bound=bound
    )
    ax = captured["fig"].axes[0]
    steps = [p for p in ax.patches if hasattr(p, "get_data")]
    assert len(steps) == 3  # two runs and the bound
    for patch, rows in zip(steps, (rows_a, rows_b, bound["period_rmse"]), strict=True):
        data = patch.get_data()
        values, edges = data.values, data.edges
        np.testing.assert_array_equal(values, [r[1] for r in rows])
        np.testing.assert_array_equal(edges, [r[0] for r in rows] + [rows[-1][0] + 20.0])
    flat = sorted(
        {float(line.get_ydata()[0]) for line in ax.lines if line.get_ydata()[0] == line.get_ydata()[1]}
    )
    assert flat == [0.014, 0.02]  # 2 x 0.007 and 2 x 0.01
    upright = sorted(
        {float(line.get_xdata()[0]) for line in ax.lines if line.get_xdata()[0] == line.get_xdata()[1]}
    )
    assert upright == [60.0, 120.0]  # the change and 3 periods after it
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["seed 0 (recovery never)", "seed 1 (recovery 40 s)", "exact-model inverse (bound)"]
    assert ax.get_yscale() == "log"
    # A diverged run's periods (NaN, inf) and a run without periods draw without error, and the
    # axis limits come from the finite ones.
    runs["seed 2"] = _late_case_summary(0.01, [[0.0, 0.02], [20.0, float("nan")], [40.0, float("inf")]], None)
    runs["seed 3"] = {"status": "diverged", "period_rmse": None}
    plots.plot_case_periods(runs, tmp_path / "y.png", title="t", period=20.0, bound=None)
    low, high = captured["fig"].axes[0].get_ylim()
    assert np.isfinite(low) and np.isfinite(high) and low < 0.007 and high > 0.3


def test_suite_report_rebuilds_from_its_summary(tmp_path):
    """write_suite_report: the verdicts, one figure per case and the report from a summary alone;
    rebuilt from the summary.json it wrote, the report is the same, byte for byte."""
    from genfuzzy.report import write_suite_report
    from genfuzzy.suites import suite_scenarios

    scenarios = suite_scenarios(cases=["mass-5kg", "sine"])
    late = [list(r) for r in LATE_ROWS]
    ok = [[start, 0.01 if start < 60 or start > 60 else 0.2] for start, _ in late]
    data = {
        "complete": True,
        "seeds": [0, 1],
        "scenarios": {
            "mass-5kg@seed0": _late_case_summary(0.01, late, 100.0),
            "mass-5kg@seed1": _late_case_summary(0.01, ok, 40.0),
            "sine@seed0": _late_case_summary(0.01, ok, 40.0),
        },
        "cases": {},
        "exact_inverse": {"mass-5kg@exact-inverse": _late_case_summary(0.001, ok, 40.0)},
        "seconds": 1.0,
    }
    out = tmp_path / "a"
    out.mkdir()
    lines = write_suite_report(out, data, scenarios)
    assert data["cases"]["mass-5kg"]["passing"] == 1 and data["cases"]["mass-5kg"]["runs"] == 2
    assert data["cases"]["sine"]["passing"] == 1 and data["cases"]["sine"]["runs"] == 1
    row = next(line for line in lines if line.startswith("| mass-5kg |"))
    assert (
        "| 1 of 2 |" in row and "seed 0: recovery 100 s > 3 periods (60 s): 120-140 s at 0.025 (exact" in row
    )
    assert (out / "mass-5kg.png").stat().st_size > 0 and (out / "sine.png").stat().st_size > 0
    report = (out / "report.md").read_text()
    assert "![mass-5kg](mass-5kg.png)" in report and "![sine](sine.png)" in report
    again = tmp_path / "b"
    again.mkdir()
    write_suite_report(again, json.loads((out / "summary.json").read_text()), scenarios)
    assert (again / "report.md").read_text() == report
    assert json.loads((again / "summary.json").read_text()) == json.loads((out / "summary.json").read_text())
