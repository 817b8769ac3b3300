import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import textwrap

import pytest

from _shared import TINY, TINY_TOML, computed_once, session_folder
from genfuzzy import sweep
from genfuzzy.cli import main
from genfuzzy.experiments import TIMING_KEYS, run_scenario
from genfuzzy.metrics import over_seeds, seed_statistics
from genfuzzy.scenarios import apply_overrides, parse_override, scenario_from_mapping

# A scenario of a few seconds (0.5 s a run): 4 s, a mass change at 2 s, two reference periods.
BASE = {**TINY, "disturbance": [{"time": 2.0, "mass": 3.0}]}
BASE_TOML = TINY_TOML + "[[disturbance]]\ntime = 2.0\nmass = 3.0\n"
GRID = ["disturbance.0.mass=1.0,3.0"]
SEEDS = [0, 1, 2]
TIMING = TIMING_KEYS


def tasks():
    return sweep.expand_tasks(BASE, SEEDS, sweep.parse_grid(GRID))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted sweep: 2 masses x 3 seeds, in one test process (workers=1), once per
    session: its folder and aggregate are shared by the test workers (the tests read the folder
    or copy it, never write to it)."""
    folder = session_folder(tmp_path_factory)
    out = folder / "sweep-reference"

    def compute():
        if out.exists():  # left by a worker that failed midway: start again
            shutil.rmtree(out)
        return sweep.run_sweep(tasks(), out, workers=1)

    agg = computed_once(folder, b"test_sweep reference" + repr((BASE, SEEDS, GRID)).encode(), compute)
    return out, agg


def copy_of(reference, tmp_path):
    out = tmp_path / "sweep"
    shutil.copytree(reference[0], out)
    return out


def records(out):
    return {p.stem: json.loads(p.read_text()) for p in sorted((out / "tasks").glob("*.json"))}


# ------------------------------------------------------------------------------- grid and tasks
def test_grid_values_are_parsed_like_set():
    texts = ["plant.mass=2.0,3", 'reference.shape="sine",square', "identifier.y_lags=[0, 1],[0, 1, 2]"]
    grid = sweep.parse_grid(texts)
    assert grid == {
        "plant.mass": [2.0, 3],
        "reference.shape": ["sine", "square"],
        "identifier.y_lags": [[0, 1], [0, 1, 2]],
    }
    assert grid["plant.mass"] == [parse_override("plant.mass=2.0")[1], parse_override("plant.mass=3")[1]]


@pytest.mark.parametrize(
    ("texts", "match"),
    [
        (["plant.mass=2.0", "plant.mass=3.0"], "plant.mass is given twice"),
        (["seed=1,2"], "--seeds"),
        (["plant.mass=2.0,,3.0"], "empty value"),
        (["plant.mass=2.0,2.0"], "value 2.0 is given twice"),
        (["plant.mass"], "key=v1,v2"),
    ],
)
def test_grid_errors(texts, match):
    with pytest.raises(ValueError, match=match):
        sweep.parse_grid(texts)


@pytest.mark.parametrize(
    "value",
    [3.0, 1e-05, -2, 0, True, "sine", 'a,b "q"', [0, 1], [[0.5], []], {"a": 1.5, "b c": "x"}, float("inf")],
)
def test_toml_literal_round_trips_through_set(value):
    assert parse_override(f"k={sweep._toml_value(value)}")[1] == value


def test_seeds():
    assert sweep.parse_seeds("0:4") == [0, 1, 2, 3]
    assert sweep.parse_seeds("5,1,9") == [5, 1, 9]
    for bad, match in (("a:b", "START:STOP"), ("3:3", "at least one"), ("-1,2", ">= 0"), ("1,1", "repeat")):
        with pytest.raises(ValueError, match=match):
            sweep.parse_seeds(bad)


def test_tasks_are_every_combination_times_every_seed():
    ts = sweep.expand_tasks(BASE, [4, 7], sweep.parse_grid(["plant.mass=1.5,2.5", "noise_std=0.0,0.01,0.02"]))
    assert len(ts) == 2 * 3 * 2
    assert [(t.settings["plant.mass"], t.settings["noise_std"], t.seed) for t in ts][:4] == [
        (1.5, 0.0, 4),
        (1.5, 0.0, 7),
        (1.5, 0.01, 4),
        (1.5, 0.01, 7),
    ]
    assert len({t.id for t in ts}) == len(ts)
    assert len({t.combination for t in ts}) == 6
    # The seed is the scenario seed, and the settings are applied as `--set` applies them.
    t = ts[3]
    assert t.combination == "plant.mass=1.5,noise_std=0.01" and t.seed == 7
    assert t.scenario == scenario_from_mapping(
        apply_overrides(BASE, ["plant.mass=1.5", "noise_std=0.01", "seed=7"]), name="sweep"
    )


def test_task_ids_are_stable_and_file_names():
    first = tasks()
    assert [t.id for t in first] == [t.id for t in tasks()]
    assert first[0].id == "disturbance.0.mass=1.0,seed=0-2c26213e"  # pinned: resume finds old files
    odd = sweep.expand_tasks({}, [0], sweep.parse_grid(['reference.shape="sine",steps']))
    assert odd[0].id.startswith("reference.shape=sine,seed=0-")
    strings = sweep.expand_tasks(BASE, [0], {"identifier.y_lags": [[0, 1, 2], [0, 1, 2, 3]]})
    assert all("/" not in t.id and " " not in t.id for t in strings)
    assert sweep.expand_tasks(BASE, [3], {})[0].combination == "base"


def test_a_bad_value_fails_before_anything_runs(monkeypatch, tmp_path, capsys):
    def never(*args, **kwargs):
        raise AssertionError("a task ran")

    monkeypatch.setattr(sweep, "run_scenario", never)
    with pytest.raises(ValueError, match=r"plant.mass=-1.0,seed=0: plant.mass must be a finite number > 0"):
        sweep.expand_tasks(BASE, SEEDS, sweep.parse_grid(["plant.mass=2.0,-1.0"]))
    with pytest.raises(ValueError, match="unknown setting 'plant.mas'"):
        sweep.expand_tasks(BASE, SEEDS, sweep.parse_grid(["plant.mas=2.0"]))
    with pytest.raises(ValueError, match=r"disturbance\[0\].time must be within"):
        sweep.expand_tasks(BASE, SEEDS, sweep.parse_grid(["disturbance.0.time=1.0,9.0"]))
    with pytest.raises(ValueError, match=r"workers must be an integer in \[1, 64\]"):
        sweep.run_sweep(tasks(), tmp_path / "w", workers=0)
    # Through the command line: exit code 2, one line, no output directory.
    exp = tmp_path / "experiment.toml"
    exp.write_text(BASE_TOML)
    out = tmp_path / "out"
    assert main(["sweep", str(exp), "--set", "plant.mass=2.0,-1.0", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "genfuzzy sweep: error: plant.mass=-1.0,seed=0: plant.mass must be a finite number > 0" in err
    assert not out.exists()


def test_missing_dask_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "dask", None)
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(ImportError, match=r"pip install 'genfuzzy\[dask\]'"):
        sweep.run_sweep(tasks(), tmp_path / "d", scheduler="tcp://127.0.0.1:8786")
    assert not (tmp_path / "d").exists()


# ---------------------------------------------------------------------------- running, identity
def test_sweep_files_and_aggregate(reference):
    out, agg = reference
    assert agg["complete"] and agg["tasks"] == agg["finished"] == 6 and agg["failures"] == 0
    assert sorted(p.name for p in out.iterdir()) == ["sweep.json", "sweep.md", "sweep.png", "tasks"]
    assert len(list((out / "tasks").glob("*.json"))) == 6
    assert json.loads((out / "sweep.json").read_text()) == agg
    assert [c["combination"] for c in agg["combinations"]] == [
        "disturbance.0.mass=1.0",
        "disturbance.0.mass=3.0",
    ]
    assert agg["run"]["tasks_run"] == 6 and agg["run"]["tasks_per_minute"] > 0
    md = (out / "sweep.md").read_text()
    assert "| disturbance.0.mass=3.0 | 3/3 | 0 |" in md and "![rmse_final per combination](sweep.png)" in md
    # The first period is before the change: the same for both masses (same seeds, paired).
    nominal = [c["metrics"]["rmse_nominal"] for c in agg["combinations"]]
    assert nominal[0] == nominal[1]


def test_statistics_against_seed_statistics_and_quantiles(reference):
    out, agg = reference
    summaries = {f"{r['combination']}@seed{r['seed']}": r["summary"] for r in records(out).values()}
    for key in sweep.METRICS:
        oracle = seed_statistics(summaries, key)
        for c in agg["combinations"]:
            s = c["metrics"][key]
            o = oracle[c["combination"]]
            assert (s["median"], s["worst"], s["n"], s["missing"]) == (
                o["median"],
                o["worst"],
                o["n"],
                o["missing"],
            )
            values = [summaries[f"{c['combination']}@seed{k}"][key] for k in SEEDS]
            if None not in values:
                q1, _, q3 = statistics.quantiles(values, n=4, method="inclusive")
                assert s["q1"] == pytest.approx(q1, rel=1e-12) and s["q3"] == pytest.approx(q3, rel=1e-12)
                assert (s["min"], s["max"]) == (min(values), max(values))
    # Some seeds do not recover within the 2 s left: None, missing, and then there is no worst.
    rec = [c["metrics"]["recovery_time_s"] for c in agg["combinations"]]
    assert any(r["missing"] for r in rec)
    assert all((r["worst"] is None) == (r["missing"] > 0) for r in rec)


def test_missing_values_count_as_worst():
    s = over_seeds([0.2, None, 0.1])
    assert (s["n"], s["missing"], s["median"], s["max"], s["worst"]) == (3, 1, 0.15000000000000002, 0.2, None)
    assert over_seeds([0.2, 0.1])["worst"] == 0.2
    assert over_seeds([None])["median"] is None


def test_a_task_is_what_genfuzzy_run_runs(reference):
    out, _ = reference
    task = tasks()[4]  # disturbance.0.mass=3.0, seed 1
    got = records(out)[task.id]["summary"]
    data = apply_overrides(BASE, ["disturbance.0.mass=3.0", "seed=1"])
    _, want = run_scenario(scenario_from_mapping(data), None, figures=False)
    assert {k: v for k, v in got.items() if k not in TIMING} == {
        k: v for k, v in want.items() if k not in TIMING
    }


def test_two_workers_give_the_same_aggregate(reference, tmp_path):
    agg = sweep.run_sweep(tasks(), tmp_path / "two", workers=2)
    assert agg["run"]["workers"] == 2
    assert sweep.without_timing(agg) == sweep.without_timing(reference[1])
    one, two = records(reference[0]), records(tmp_path / "two")
    assert one.keys() == two.keys()
    for k in one:
        assert {a: b for a, b in one[k]["summary"].items() if a not in TIMING} == {
            a: b for a, b in two[k]["summary"].items() if a not in TIMING
        }


# ---------------------------------------------------------------------------------------- resume
def test_a_used_out_needs_resume(reference, tmp_path):
    out = copy_of(reference, tmp_path)
    with pytest.raises(ValueError, match="pass --resume to continue it, or choose another --out"):
        sweep.run_sweep(tasks(), out)
    agg = sweep.run_sweep(tasks(), out, resume=True)
    assert agg["run"]["tasks_run"] == 0 and agg["run"]["tasks_skipped"] == 6
    assert sweep.without_timing(agg) == sweep.without_timing(reference[1])


def test_resume_runs_only_missing_and_broken_tasks(reference, tmp_path):
    out = copy_of(reference, tmp_path)
    ids = [t.id for t in tasks()]
    (out / "tasks" / f"{ids[1]}.json").unlink()
    (out / "tasks" / f"{ids[4]}.json").unlink()
    (out / "tasks" / f"{ids[5]}.json").write_text('{"format": "genfuzzy-sweep-t')  # cut short
    (out / "sweep.json").unlink()
    ran = []
    agg = sweep.run_sweep(tasks(), out, resume=True, progress=lambda r, done, total: ran.append(r["id"]))
    assert ran == [ids[1], ids[4], ids[5]]
    assert sweep.without_timing(agg) == sweep.without_timing(reference[1])


def test_stopped_sweep_is_marked_incomplete_and_resumes(reference, tmp_path):
    out = tmp_path / "stopped"
    done = []
    agg = sweep.run_sweep(
        tasks(),
        out,
        stop=lambda: "test stop" if len(done) >= 2 else "",
        progress=lambda r, d, n: done.append(d),
    )
    assert not agg["complete"] and agg["finished"] == 2 and agg["pending"] == 4
    assert agg["reason"] == "test stop"
    assert json.loads((out / "sweep.json").read_text())["complete"] is False
    assert "**Incomplete**: 2 of 6 tasks finished (test stop)" in (out / "sweep.md").read_text()
    assert len(list((out / "tasks").glob("*.json"))) == 2
    agg = sweep.run_sweep(tasks(), out, resume=True)
    assert agg["run"]["tasks_run"] == 4
    assert sweep.without_timing(agg) == sweep.without_timing(reference[1])


def test_resume_with_more_seeds_runs_only_the_new_ones(reference, tmp_path):
    out = copy_of(reference, tmp_path)
    more = sweep.expand_tasks(BASE, [*SEEDS, 3], sweep.parse_grid(GRID))
    agg = sweep.run_sweep(more, out, resume=True)
    assert agg["run"]["tasks_run"] == 2 and agg["tasks"] == 8 and agg["seeds"] == [0, 1, 2, 3]


def test_resume_refuses_files_made_with_other_settings(reference, tmp_path):
    out = copy_of(reference, tmp_path)
    other = sweep.expand_tasks({**BASE, "noise_std": 0.01}, SEEDS, sweep.parse_grid(GRID))
    with pytest.raises(ValueError, match="was made with other settings"):
        sweep.run_sweep(other, out, resume=True)


def test_an_exception_in_a_task_is_recorded_and_run_again(monkeypatch, tmp_path):
    ts = sweep.expand_tasks(BASE, [0, 1], {})
    real = sweep.run_scenario

    def flaky(scenario, *args, **kwargs):
        if scenario.seed == 1:
            raise RuntimeError("worker lost")
        return real(scenario, *args, **kwargs)

    monkeypatch.setattr(sweep, "run_scenario", flaky)
    agg = sweep.run_sweep(ts, tmp_path / "e")
    assert agg["complete"] and agg["failures"] == 1
    assert agg["combinations"][0]["failed"] == [
        {"id": ts[1].id, "status": "error", "reason": "RuntimeError: worker lost"}
    ]
    assert "RuntimeError: worker lost" in (tmp_path / "e" / "sweep.md").read_text()
    monkeypatch.setattr(sweep, "run_scenario", real)
    agg = sweep.run_sweep(ts, tmp_path / "e", resume=True)
    assert agg["run"]["tasks_run"] == 1 and agg["failures"] == 0


# ------------------------------------------------------------------------------- command line
def test_command_line(reference, tmp_path, capsys):
    exp = tmp_path / "experiment.toml"
    exp.write_text(BASE_TOML)
    argv = [
        "sweep",
        str(exp),
        "--seeds",
        "0:3",
        "--set",
        GRID[0],
        "--workers",
        "1",
        "--out",
        str(tmp_path / "o"),
    ]
    rc = main(argv)
    lines = capsys.readouterr().out.splitlines()
    assert rc == 0
    assert lines[0] == "6 tasks (2 combination(s) x 3 seed(s)) on 1 local worker(s)"
    assert lines[1].startswith("[1/6] disturbance.0.mass=1.0,seed=0-2c26213e: complete, rmse_final ")
    assert lines[-1].startswith("6/6 tasks finished, 0 failed;")
    agg = json.loads((tmp_path / "o" / "sweep.json").read_text())
    assert sweep.without_timing(agg) == sweep.without_timing(reference[1])
    assert main(argv) == 2
    errors = capsys.readouterr().err.splitlines()
    assert "--resume" in errors[0]
    assert main([*argv, "--resume"]) == 0


def test_sigint_stops_cleanly_and_resume_completes(reference, tmp_path):
    exp = tmp_path / "experiment.toml"
    exp.write_text(BASE_TOML)
    out = tmp_path / "o"
    argv = ["sweep", str(exp), "--seeds", "0:3", "--set", GRID[0], "--workers", "2", "--out", str(out)]
    script = textwrap.dedent(f"""
        import sys
        from genfuzzy.cli import main
        sys.exit(main({argv!r}))
    """)
    # Its own process group, signalled as a terminal's Ctrl-C signals the whole group.
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        for line in proc.stdout:
            if line.startswith("[1/6]"):
                os.killpg(proc.pid, signal.SIGINT)
                break
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    agg = json.loads((out / "sweep.json").read_text())
    assert not agg["complete"] and agg["reason"] == "interrupted by SIGINT"
    assert 1 <= agg["finished"] < 6
    assert len(list((out / "tasks").glob("*.json"))) == agg["finished"]
    agg = sweep.run_sweep(tasks(), out, resume=True)
    assert sweep.without_timing(agg) == sweep.without_timing(reference[1])


# ------------------------------------------------------------------------------------------ Dask
@pytest.mark.slow
@pytest.mark.parametrize("processes", [False, True], ids=["threads", "processes"])
def test_dask_cluster_gives_the_same_aggregate(reference, tmp_path, processes):
    dask = pytest.importorskip("dask")
    distributed = pytest.importorskip("dask.distributed")
    # Dask's nanny starts worker processes with one BLAS thread; give them this process's setting
    # instead, so that the bits compare (see the module docstring of genfuzzy.sweep).
    environ = {k: os.environ[k] for k in sweep.BLAS_ENV if k in os.environ}
    with dask.config.set({"distributed.nanny.pre-spawn-environ": environ}):
        with distributed.LocalCluster(
            n_workers=1 if processes else 2,
            threads_per_worker=1,
            processes=processes,
            host="127.0.0.1",
            protocol="tcp://",
            dashboard_address=None,
        ) as cluster:
            agg = sweep.run_sweep(tasks(), tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert agg["run"]["backend"] == "dask" and agg["run"]["workers"] == (1 if processes else 2)
    assert sweep.without_timing(agg) == sweep.without_timing(reference[1])
