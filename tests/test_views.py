"""The researcher's views: rule snapshots, per-sample firing, figures, ``--views``."""

import json
import subprocess
import sys

import numpy as np
import pytest

from genfuzzy.experiments import run_scenario, view_figures
from genfuzzy.fuzzy import FuzzySystem, LinearFuzzySystem
from genfuzzy.identification import regressor_rows
from genfuzzy.loop import run_online
from genfuzzy.reference import reference_trajectory
from genfuzzy.scenarios import scenario_from_mapping
from genfuzzy.views import RuleRecorder, RuleSnapshot, input_units

TINY = {
    "duration": 8.0,
    "reference": {"period": 4.0},
    "identifier": {"window": 40, "warm_generations": 3},
    "excitation": {"duration": 10.0},
    "disturbance": [{"time": 4.0, "mass": 3.0}],
}
#: :data:`TINY` with three lags and four rules, for the tests that draw the views: the figure of
#: the membership functions has a column per input and a line per rule (the paper preset's test
#: below draws six inputs).
SMALL = {**TINY, "identifier": {**TINY["identifier"], "y_lags": [0, 1, 2], "rules": 4}}


def _plain_firing(centers, widths, x):
    """Product of triangles, normalized: plain NumPy, no genfuzzy code. centers, widths (R, n)."""
    mu = np.clip(1.0 - 2.0 * np.abs(x[None, :] - centers) / widths, 0.0, None)
    fire = mu.prod(axis=1)
    return fire / fire.sum() if fire.sum() > 0 else None


def _query_rows(loop, ks):
    """The controller's physical query rows at samples ks, rebuilt from the reference alone
    (outputs-only regressor: the rows hold no past voltages)."""
    spec = loop.identifier.regressor
    assert spec.u_lags == ()
    n, pad = loop.n_samples, spec.max_lag + 2
    _, yr = reference_trajectory(loop.reference, loop.dt, n + spec.lead - 1)
    yr_h = np.concatenate([np.zeros(pad), yr])
    ks = np.asarray(ks)
    return regressor_rows(yr_h, np.zeros_like(yr_h), pad + ks + spec.lead, spec, loop.dt)


def _random_system(rng, R=5, n=3, linear=True):
    c = rng.uniform(0, 1, (R, n))
    w = rng.uniform(0.3, 1.2, (R, n))
    y = rng.normal(0, 5, R)
    kw = dict(input_offset=rng.normal(0, 2, n), input_scale=rng.uniform(0.5, 20, n))
    if linear:
        return LinearFuzzySystem(c, w, y, slopes=rng.normal(0, 3, (R, n)), **kw)
    return FuzzySystem(c, w, y, **kw)


class _Config:
    dt = 0.1
    disturbances = ()


@pytest.mark.parametrize("linear", [True, False])
def test_snapshot_in_physical_units_is_the_system(linear):
    rng = np.random.default_rng(1)
    system = _random_system(rng, linear=linear)
    snap = RuleSnapshot.of(system, "x", 3, 0.3)
    np.testing.assert_allclose(snap.centers, system.input_offset + system.centers * system.input_scale)
    x = system.input_offset + rng.uniform(-0.3, 1.3, (200, 3)) * system.input_scale
    np.testing.assert_allclose(snap.evaluate(x), system(x), rtol=1e-10, atol=1e-9)
    assert (snap.slopes is None) == (not linear)


def test_firing_rows_are_normalized_and_match_plain_numpy():
    rng = np.random.default_rng(2)
    system = _random_system(rng)
    rec = RuleRecorder(_Config())
    rec.on_warm_start(system, {})
    xs = rng.uniform(-0.5, 1.5, (300, 3))
    for k, x in enumerate(xs):
        rec.on_sample(k, k * 0.1, system, x)
    phi, t, unfired = rec.firing_matrix()
    assert phi.shape == (300, 5) and np.allclose(t, np.arange(300) * 0.1)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0, rtol=1e-6)
    assert unfired.any() and not unfired.all()
    for row, x, u in zip(phi, xs, unfired, strict=True):
        ref = _plain_firing(system.centers, system.widths, x)
        if ref is None:  # no rule fires: the nearest rule (Chebyshev) carries the output alone
            assert u
            d = (2 * np.abs(x - system.centers) / system.widths).max(axis=1)
            np.testing.assert_array_equal(row, np.eye(5)[d.argmin()])
        else:
            assert not u
            np.testing.assert_allclose(row, ref, rtol=1e-6, atol=1e-7)


def test_decimation_and_bounded_memory():
    rng = np.random.default_rng(3)
    system = _random_system(rng)
    rec = RuleRecorder(_Config(), every=3)
    rec.on_warm_start(system, {})
    for k in range(30):
        rec.on_sample(k, k * 0.1, system, rng.uniform(0, 1, 3))
    assert list(rec.samples()) == list(range(0, 30, 3))
    rec = RuleRecorder(_Config(), max_rows=16)
    rec.on_warm_start(system, {})
    for k in range(1000):
        rec.on_sample(k, k * 0.1, system, rng.uniform(0, 1, 3))
    ks = rec.samples()
    assert len(ks) < 16 and ks[0] == 0 and np.all(np.diff(ks) == rec.every)
    assert ks[-1] > 1000 - 2 * rec.every
    with pytest.raises(ValueError):
        RuleRecorder(_Config(), every=0)


def test_snapshots_are_the_controllers_system_at_those_samples():
    sc = scenario_from_mapping(TINY, "t")
    loop = sc.loop
    rec = RuleRecorder(loop, times=(6.0,))
    res = run_online(loop, 0, observer=rec)
    assert res.status == "complete"
    snaps = rec.snapshots
    assert [s.label for s in snaps] == ["warm start", "before change at 4 s", "t = 6 s", "end"]
    kb = int(round(4.0 / loop.dt)) - 1
    assert [s.k for s in snaps] == [-1, kb, 120, loop.n_samples - 1]
    assert res.mass[kb] == 2.0 and res.mass[kb + 1] == 3.0  # the last sample before the change
    # Oracle: each snapshot, evaluated from its physical-unit fields on the query the loop
    # evaluated, gives the voltage the loop recorded (no feedback term: u_command = f(query)).
    # The warm-start system is the one that computed u(0) (no generation runs at sample 0).
    ks = [max(s.k, 0) for s in snaps]
    X = _query_rows(loop, ks)
    phi, _, _ = rec.firing_matrix()
    for s, k, x in zip(snaps, ks, X, strict=True):
        np.testing.assert_allclose(s.evaluate(x), res.u_command[k], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(s.system(x), res.u_command[k], rtol=1e-12, atol=1e-12)
        ref = _plain_firing(s.system.centers, s.system.widths, s.system.normalize(x))
        if ref is not None:
            np.testing.assert_allclose(phi[k], ref, rtol=1e-6, atol=1e-7)
    # The rules moved online (the identifier learns), and the recorder stored no copy of them.
    assert not np.array_equal(snaps[0].centers, snaps[-1].centers)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0, rtol=1e-6)
    assert phi.shape == (loop.n_samples, loop.identifier.n_rules)


def test_frozen_run_every_firing_row_and_voltage():
    sc = scenario_from_mapping({**TINY, "identifier": {**TINY["identifier"], "generations_per_sample": 0}})
    rec = RuleRecorder(sc.loop)
    res = run_online(sc.loop, 1, observer=rec)
    warm = rec.snapshot("warm start")
    assert np.array_equal(warm.centers, rec.snapshot("end").centers)
    X = _query_rows(sc.loop, np.arange(res.n))
    np.testing.assert_allclose(warm.evaluate(X), res.u_command, rtol=1e-9, atol=1e-9)
    phi, _, unfired = rec.firing_matrix()
    for row, x, u in zip(phi, warm.system.normalize(X), unfired, strict=True):
        ref = _plain_firing(warm.system.centers, warm.system.widths, x)
        assert (ref is None) == u
        if ref is not None:
            np.testing.assert_allclose(row, ref, rtol=1e-6, atol=1e-7)


def test_observer_changes_nothing_and_figures_are_written(tmp_path):
    """The time series is the same with and without the views; only the views' files are added
    (the tracking figures, the same with and without, are not drawn here)."""
    sc = scenario_from_mapping(SMALL, "tiny")
    plain, views = tmp_path / "plain", tmp_path / "views"
    plain.mkdir()
    views.mkdir()
    run_scenario(sc, plain, figures=False)
    res, _ = run_scenario(sc, views, figures=False, views=True)
    assert (plain / "tiny.csv").read_text() == (views / "tiny.csv").read_text()
    for suffix in ("-rules.png", "-firing.png", "-identifier-cost.png", "-rules.json"):
        assert not (plain / f"tiny{suffix}").exists()
        assert (views / f"tiny{suffix}").stat().st_size > 0
    data = json.loads((views / "tiny-rules.json").read_text())
    assert [s["label"] for s in data["snapshots"]] == ["warm start", "before change at 4 s", "end"]
    assert data["firing_rows"] == res.n and len(data["mean_firing"]) == sc.loop.identifier.n_rules
    assert sc.loop.identifier.n_inputs == 3
    assert data["snapshots"][0]["input_units"] == ["rad", "rad/s", "rad/s$^2$"]
    moves = [(m["from"], m["to"]) for m in data["movement"]]
    assert moves == [
        ("warm start", "before change at 4 s"),
        ("before change at 4 s", "end"),
        ("warm start", "end"),
    ]
    # A baseline has no rules: no views, no error.
    pid = scenario_from_mapping({**TINY, "controller": "pid"}, "pid")
    run_scenario(pid, views, figures=False, views=True)
    assert not (views / "pid-rules.png").exists()


def test_view_figures_of_the_paper_preset(tmp_path):
    """Six inputs (lags and past voltages), constant rules: the figures still draw."""
    sc = scenario_from_mapping(
        {**TINY, "duration": 5.0, "identifier": {**TINY["identifier"], "preset": "paper", "rules": 4}},
        "paper",
    )
    rec = RuleRecorder(sc.loop, every=2)
    res = run_online(sc.loop, 0, observer=rec)
    assert rec.snapshots[-1].slopes is None
    assert input_units(rec.snapshots[0].input_names) == ("rad",) * 4 + ("V", "V")
    files = view_figures(sc, res, rec, tmp_path)
    assert len(files) == 3 and all(f.stat().st_size > 0 for f in files)


@pytest.mark.slow
def test_cli_run_views(tmp_path):
    f = tmp_path / "tiny.toml"
    f.write_text(
        "duration = 8.0\n[reference]\nperiod = 4.0\n[identifier]\nwindow = 40\nwarm_generations = 3\n"
        "y_lags = [0, 1, 2]\nrules = 4\n"
        "[excitation]\nduration = 10.0\n[[disturbance]]\ntime = 4.0\nmass = 3.0\n"
    )
    out = tmp_path / "out"
    p = subprocess.run(
        [sys.executable, "-m", "genfuzzy.cli", "run", str(f), "--out", str(out), "--views"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    report = (out / "report.md").read_text()
    for name in ("tiny-rules.png", "tiny-firing.png", "tiny-identifier-cost.png"):
        assert (out / name).stat().st_size > 0
        assert f"({name})" in report
    assert (out / "tiny-rules.json").exists()


def test_paper_worker_passes_views(tmp_path):
    """``paper --views`` runs each scenario through the worker function with the flag."""
    from genfuzzy.cli import _run_one

    sc = scenario_from_mapping(SMALL, "w")
    name, summary = _run_one((sc, tmp_path, True))
    assert name == "w" and summary["status"] == "complete"
    assert (tmp_path / "w-rules.png").stat().st_size > 0
