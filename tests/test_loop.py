import pickle

import numpy as np
import pytest

import genfuzzy.loop as loop_mod
import genfuzzy.online as online_mod
from _shared import computed_once, session_folder
from genfuzzy.detect import DetectConfig
from genfuzzy.experiments import pose_output, summarize_run
from genfuzzy.loop import run_online
from genfuzzy.results import RunResult
from genfuzzy.scenarios import scenario_from_mapping

TINY = {
    "duration": 8.0,
    "reference": {"period": 4.0},
    "identifier": {"window": 40, "warm_generations": 3},
    "excitation": {"duration": 10.0},
}


def _scenario(**extra):
    data = {**TINY, **extra}
    return scenario_from_mapping(data, "t")


def test_exact_inverse_tracks_the_reference_model():
    """Equation (1) with the true parameters: the upper bound any inverse controller can reach."""
    sc = _scenario(controller="exact", duration=40.0, reference={"period": 20.0})
    res = run_online(sc.loop, 0)
    err = res.theta[100:] - res.yr[100:]
    assert res.status == "complete"
    assert np.sqrt(np.mean(err**2)) < 0.005


def test_fuzzy_loop_runs_and_is_reproducible():
    sc = _scenario()
    a = run_online(sc.loop, 3)
    b = run_online(sc.loop, 3)
    assert a.status == "complete" and a.n == sc.loop.n_samples
    for name in ("theta", "u", "best_cost", "yr"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True)
    assert np.all(np.isfinite(a.u))
    c = run_online(sc.loop, 4)
    assert not np.array_equal(a.u, c.u)


def test_disturbance_takes_effect_at_its_sample():
    sc = _scenario(disturbance=[{"time": 4.0, "mass": 3.0}], controller="exact")
    res = run_online(sc.loop, 0)
    k = int(round(4.0 / sc.loop.dt))
    assert np.all(res.mass[:k] == 2.0) and np.all(res.mass[k:] == 3.0)


def test_stop_keeps_everything_so_far():
    sc = _scenario()
    calls = []

    def stop():
        calls.append(1)
        return "interrupted by test" if len(calls) >= 25 else ""

    res = run_online(sc.loop, 0, stop=stop)
    # The flag is polled during the warm start (once per generation) and after every sample.
    n = 25 - sc.loop.warm_generations
    assert res.status == "interrupted" and res.status_sample == n - 1 and res.n == n
    assert res.reason == "interrupted by test"
    assert all(getattr(res, f).shape == (n,) for f in ("t", "theta", "u", "yr", "sensor"))


def test_diverging_plant_is_reported_not_raised():
    sc = _scenario(controller="pid", pid={"kp": 5000.0, "ki": 0.0, "kd": 0.0}, angle_bound=50.0)
    res = run_online(sc.loop, 0)
    assert res.status == "diverged"
    assert "sample" in res.reason and res.status_sample is not None
    assert res.n == res.status_sample + 1


def _constructed(errors_per_period, period=4.0, dt=0.05, disturbance=None):
    """A run whose tracking error is a known constant in each period."""
    n_per = int(round(period / dt))
    n = n_per * len(errors_per_period)
    t = np.arange(n) * dt
    yr = np.sin(t)
    err = np.repeat(errors_per_period, n_per)
    zeros = np.zeros(n)
    res = RunResult(
        t=t,
        y=yr + err,
        theta=yr + err,
        yr=yr,
        r=yr,
        u=np.linspace(-3, 5, n),
        u_command=zeros + 1,
        best_cost=zeros,
        unfired=np.zeros(n, bool),
        mass=zeros + 2,
        sensor=np.zeros(n, np.int8),
        status="complete",
        status_sample=None,
        reason="",
        seconds=1.0,
        loop_seconds=0.5,
        warm_start={},
    )
    data = {"duration": n * dt, "reference": {"period": period}}
    if disturbance is not None:
        data["disturbance"] = [{"time": disturbance, "mass": 3.0}]
    return scenario_from_mapping(data, "c"), res


def test_summary_metrics_on_a_constructed_trajectory():
    sc, res = _constructed([0.02, 0.01, 0.5, 0.1, 0.03, 0.015, 0.012], disturbance=8.0)
    s = summarize_run(sc, res)
    assert s["rmse_nominal"] == pytest.approx(0.01)
    assert s["rmse_after_change"] == pytest.approx(0.5)
    assert s["rmse_final"] == pytest.approx(0.012)
    # First period at or below 2 x 0.01 after which all stay so: the one ending at 24 s.
    assert s["recovery_time_s"] == pytest.approx(24.0 - 8.0)
    assert s["max_abs_voltage"] == pytest.approx(1.0)
    assert s["ms_per_sample"] == pytest.approx(1e3 * 0.5 / res.n)


def test_summary_without_disturbance_has_null_change_metrics():
    sc, res = _constructed([0.3, 0.2, 0.04])
    s = summarize_run(sc, res)
    assert s["rmse_nominal"] == pytest.approx(0.04) and s["rmse_final"] == pytest.approx(0.04)
    assert s["rmse_after_change"] is None and s["recovery_time_s"] is None


def test_pose_output_treats_full_turns_as_the_same_pose():
    sc, res = _constructed([0.0, 0.0])
    from dataclasses import replace

    res = replace(res, theta=res.yr + 2 * np.pi + 0.01)
    np.testing.assert_allclose(pose_output(res) - res.yr, 0.01, atol=1e-12)


@pytest.mark.parametrize(
    "faults, flag",
    [
        ({"dropout_rate": 0.05}, 1),
        ({"spike_rate": 0.05, "spike_size": 3.0}, 2),
        ({"stuck_at": 3.0, "stuck_for": 2.0}, 3),
    ],
)
def test_sensor_faults_are_flagged_and_the_loop_goes_on(faults, flag):
    sc = _scenario(faults=faults)
    res = run_online(sc.loop, 0)
    assert res.status == "complete" and res.n == sc.loop.n_samples
    assert np.count_nonzero(res.sensor == flag) > 0
    assert np.all(np.isfinite(res.y)) and np.all(np.isfinite(res.u))
    bad = res.sensor != 0
    # A flagged sample is recorded as the last good measurement before it.
    for k in np.flatnonzero(bad)[:20]:
        good = np.flatnonzero(~bad[:k])
        if good.size:
            assert res.y[k] == res.y[good[-1]]


def test_fault_stream_is_separate_from_the_noise_and_ga_streams():
    """Turning fault injection on changes nothing but the faults: the noise realization is the same."""
    a = run_online(_scenario(noise_std=0.001).loop, 5)
    b = run_online(_scenario(noise_std=0.001, faults={"dropout_rate": 0.02}).loop, 5)
    ok = b.sensor == 0
    first_bad = np.flatnonzero(~ok)[0]
    np.testing.assert_array_equal((a.y - a.theta)[:first_bad], (b.y - b.theta)[:first_bad])


def test_a_dead_sensor_stops_the_run_cleanly():
    sc = _scenario(faults={"dropout_rate": 1.0}, max_invalid_samples=30)
    res = run_online(sc.loop, 0)
    assert res.status == "sensor_fault" and res.status_sample == 30  # the 31st invalid one in a row
    assert "invalid measurements" in res.reason and res.n == 30


def test_window_ages_count_from_the_newest_row():
    """Oracle: push rows numbered 0, 1, 2, ...; a row's age is the newest number minus its own."""
    from genfuzzy.online import Window as _Window

    win = _Window(5, 1)
    for j in range(12):
        win.push(np.array([float(j)]), float(j))
        _, t = win.view()
        assert np.array_equal(win.ages(), j - t.astype(int))
        assert sorted(win.ages().tolist()) == list(range(min(j + 1, 5)))


def _outside_prepare(monkeypatch):
    """A function telling whether the run is outside ``OnlineIdentifier.prepare``, whose
    learning on a copy of the identifier, before the first sample, calls the spied methods too."""
    inside = []
    original = online_mod.OnlineIdentifier.prepare

    def prepare(self):
        inside.append(True)
        try:
            original(self)
        finally:
            inside.pop()

    monkeypatch.setattr(online_mod.OnlineIdentifier, "prepare", prepare)
    return lambda: not inside


def _spy_generation(monkeypatch, record) -> None:
    """Wrap ``Identifier.generation``: ``record(self, Xn, t, weights, prior, full_fits)`` sees
    every call's arguments before it runs (the run's samples' calls, not ``prepare``'s)."""
    from genfuzzy.identification import Identifier

    original = Identifier.generation
    outside = _outside_prepare(monkeypatch)

    def spy(self, Xn, t, rng, *, moved, weights=None, prior=None, full_fits=None, stats=None):
        if outside():
            record(self, Xn, t, weights, prior, full_fits)
        return original(
            self, Xn, t, rng, moved=moved, weights=weights, prior=prior, full_fits=full_fits, stats=stats
        )

    monkeypatch.setattr(Identifier, "generation", spy)


def test_forgetting_weighs_rows_by_their_age(monkeypatch):
    """With ``forgetting`` the identifier gets weights exp(-age dt / tau) over its window, the
    newest row (target u(k - lead), the voltage applied lead samples before) weighing 1."""
    tau = 0.5
    sc = _scenario(identifier={"window": 40, "warm_generations": 3, "forgetting": tau}, duration=4.0)
    seen = []

    def record(self, Xn, t, weights, prior, full_fits):
        if t.size == 40:  # the online window (the warm start's offline generations have more rows)
            seen.append((t.copy(), None if weights is None else weights.copy()))

    _spy_generation(monkeypatch, record)
    res = run_online(sc.loop, 0)
    assert res.status == "complete" and len(seen) > 10
    dt, lead = sc.loop.dt, sc.loop.identifier.regressor.lead
    expected = np.exp(-dt / tau * np.arange(40))
    for t, w in seen:
        assert w is not None and w.shape == t.shape
        assert np.allclose(np.sort(w)[::-1], expected, rtol=1e-15, atol=0)
    # the last call's newest row: its target is the voltage applied ``lead`` samples before the end
    t, w = seen[-1]
    assert t[np.argmax(w)] == res.u[res.n - 1 - lead]


def test_forgetting_off_passes_no_weights(monkeypatch):
    seen = []

    def record(self, Xn, t, weights, prior, full_fits):
        if t.size == 40:
            seen.append(weights)

    _spy_generation(monkeypatch, record)
    run_online(_scenario(duration=4.0).loop, 0)
    assert seen and all(w is None for w in seen)


# ------------------------------------------------------------------------------ the catch
#: A short setup for the catch and the detector's mechanics. One GA generation per sample (the
#: default runs two): the spies below take the identifier's generation calls (window of 100 rows)
#: as one per sample. Its runs share their warm start (:func:`_shared_warm_start`).
CATCH_BASE = {
    "duration": 24.0,
    "reference": {"period": 8.0},
    "identifier": {"window": 100, "warm_generations": 30, "generations_per_sample": 1},
    "excitation": {"duration": 30.0},
}


def _catch_run(catch=None, **extra):
    data = {**CATCH_BASE, **extra, "catch": catch or {}}
    sc = scenario_from_mapping(data, "t")
    return sc, _run_on_shared_warm_start(sc.loop, 0)


#: The session's folder for the warm starts and runs below, shared by the test workers.
_FOLDER: list = []


@pytest.fixture(autouse=True, scope="module")
def _shared_folder(tmp_path_factory):
    _FOLDER[:] = [session_folder(tmp_path_factory)]


def _shared_warm_start(config, rng, scaling_rows=None, stop=None):
    """The warm start, with the random state it leaves, computed once per session by everything
    it depends on (the settings it reads, the scaling rows, the random state): runs that differ
    only online (the catch, the duration, the change) share one, as the same run would compute it."""
    if stop is not None:  # it may stop early: not the same
        return online_mod.warm_start(config, rng, scaling_rows=scaling_rows, stop=stop)
    key = pickle.dumps(
        (
            config.identifier,
            config.excitation,
            config.plant,
            config.dt,
            config.warm_generations,
            None if scaling_rows is None else scaling_rows.tobytes(),
            rng.bit_generator.state,
        )
    )

    def compute():
        out = online_mod.warm_start(config, rng, scaling_rows=scaling_rows)
        return out, rng.bit_generator.state

    out, state = computed_once(_FOLDER[0], b"warm start" + key, compute)
    rng.bit_generator.state = state
    return out


def _run_on_shared_warm_start(config, seed, **kwargs):
    """run_online, its warm start the session's shared one of the same settings."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(loop_mod, "warm_start", _shared_warm_start)
        return run_online(config, seed, **kwargs)


#: The load change of the default runs below (s): a reference period and a half of tracking first.
CHANGE = 30.0


def _default_run(catch, mass, seed=0, duration=70.0, identifier=None):
    """The default identifier (with ``identifier`` settings), ``duration`` s, 2 -> ``mass`` kg at
    :data:`CHANGE` s (None: no change); computed once per session, on the shared warm start."""
    data = {"duration": duration, "catch": catch, "identifier": identifier or {}}
    if mass is not None:
        data["disturbance"] = [{"time": CHANGE, "mass": mass}]

    def compute():
        return _run_on_shared_warm_start(scenario_from_mapping(data, "t").loop, seed)

    return computed_once(_FOLDER[0], b"default run" + pickle.dumps((data, seed)), compute)


def _last_rms(r, samples=400):
    e = np.angle(np.exp(1j * (r.theta - r.yr)))[-samples:]
    return float(np.sqrt(np.mean(e**2)))


@pytest.mark.parametrize(
    ("catch", "identifier", "turns", "duration"),
    [
        pytest.param({"speed": 0.0}, None, None, 45.0, id="without-catch"),
        pytest.param({}, None, 3, 90.0, id="default"),
        pytest.param({}, {"slope_ridge": 1.0}, 3, 90.0, id="stiff-slopes"),
    ],
)
def test_catch_stops_the_runaway_arm_after_a_load_drop(catch, identifier, turns, duration):
    """2 -> 0.5 kg with the default identifier: without the catch the arm spins (turns away from
    the reference); with it the arm stops and tracks again. 90 s: with six lags and lead 3 the
    last 20 s of a 70 s run are still re-learning; those of 90 s track (seed 0: 0.0046 rad at
    the default slopes' ridge 0.3, 0.012 at 1). The arm may first swing up to about one turn
    (largest error 6.38 rad at 0.3, 4.59 at 1; 154 and 173 braked samples; seed 0). Without the
    catch 45 s show the spin (largest error 44.6 rad, 1.53 rad over the last 20 s; seed 0)."""
    run = _default_run(catch, 0.5, duration=duration, identifier=identifier)
    assert run.status == "complete"
    largest = np.max(np.abs(run.theta - run.yr))
    if catch.get("speed") == 0.0:
        assert run.catch_samples == 0
        assert largest > 4 * np.pi and _last_rms(run) > 0.05
    else:
        assert run.catch_samples > 0
        assert largest < turns * np.pi and _last_rms(run) < 0.05


@pytest.mark.parametrize("lead", [0.0, 1.0, 0.3])
def test_catch_brakes_with_its_gain(lead):
    """On a braking sample the command is the fuzzy inverse's voltage minus
    gain x (speed error + lead x its backward difference / dt)."""
    from genfuzzy.fuzzy import evaluate_linear

    ff = []

    class Feedforward:  # the fuzzy inverse's own voltage at every sample, from what it evaluated
        def on_warm_start(self, system, info):
            pass

        def on_sample(self, k, t, system, xn):
            out = evaluate_linear(
                system.centers[None],
                system.widths[None],
                system.outputs[None],
                system.slopes[None],
                xn[None, :],
            )
            ff.append(float(out[0][0]))

    catch = {"lead": lead}
    data = {
        **CATCH_BASE,
        "catch": catch,
        "feedback": {"kd": 0.5},
        "disturbance": [{"time": 8.0, "mass": 0.5}],
    }
    sc = scenario_from_mapping(data, "t")
    assert sc.loop.catch.lead == lead
    res = _run_on_shared_warm_start(sc.loop, 0, observer=Feedforward())
    assert res.catch_samples > 0
    ff = np.array(ff)
    dt = sc.loop.dt
    speed_err = np.diff(res.y) / dt - np.diff(res.yr) / dt
    rate = np.diff(speed_err, prepend=0.0) / dt  # the loop's speed error starts from 0
    # The feedback term set here, kd x the tracking error's rate (= -speed_err), is on every sample.
    kd = sc.loop.feedback_gains[1]
    assert kd == 0.5
    fed = ff[1:] - kd * speed_err
    braked = ~np.isclose(res.u_command[1:], fed, rtol=0, atol=1e-9)
    assert braked.sum() == res.catch_samples
    expected = fed[braked] - 10.0 * (speed_err[braked] + lead * rate[braked])
    assert np.allclose(res.u_command[1:][braked], expected, rtol=1e-12, atol=1e-9)
    release = sc.loop.catch.release * sc.loop.catch.speed
    assert np.all(np.abs(speed_err[braked]) >= release)  # released below half the threshold


def test_catch_lead_shortens_the_braking_after_a_load_drop():
    """The armature lag (La/Ra = 1 s) makes a plain velocity brake act late; the lead that
    cancels it stops the runaway with fewer braking samples, and the arm tracks better in the
    20 s after (2 -> 1 kg at 30 s, seed 0, a stiff slopes' ridge of 1 where the plain brake pumps
    the swing: 102 braked samples against 15; the design notes give the measurements over seeds)."""
    stiff = {"slope_ridge": 1.0}
    plain = _default_run({"lead": 0.0, "speed": 2.0}, 1.0, duration=50.0, identifier=stiff)
    lead = _default_run({"lead": 1.0, "speed": 2.0}, 1.0, duration=50.0, identifier=stiff)
    assert 0 < lead.catch_samples < 0.5 * plain.catch_samples
    assert _last_rms(lead) < 0.7 * _last_rms(plain)


def test_the_loop_runs_blas_on_one_thread():
    """Inside run_online every BLAS library is limited to LOOP_BLAS_THREADS (threadpoolctl)."""
    from threadpoolctl import threadpool_info

    from genfuzzy.loop import LOOP_BLAS_THREADS

    seen = []

    def record():
        seen.append([p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"])

    class Probe:
        def on_warm_start(self, system, info):
            record()

        def on_sample(self, k, t, system, xn):
            if k == 5:
                record()

    sc = scenario_from_mapping({**CATCH_BASE, "duration": 8.0}, "t")
    run_online(sc.loop, 0, observer=Probe())
    assert len(seen) == 2 and all(seen)
    assert all(n == LOOP_BLAS_THREADS for threads in seen for n in threads)


def test_catch_ignores_sensor_spikes():
    """Spikes of 0.5 rad pass the measurement guard (1 rad) but give speed errors of opposite
    signs on consecutive samples: with confirm = 3 the catch does not act; with 1 it would.
    (The short setup's crude model, 30 warm generations, tracks with speed errors near the
    default 1 rad/s threshold, so this test of the sign check uses 2 rad/s.)"""
    faults = {"spike_rate": 0.05}
    _, plain = _catch_run({"speed": 0.0}, faults=faults)
    _, guarded = _catch_run({"speed": 2.0}, faults=faults)
    _, eager = _catch_run({"speed": 2.0, "confirm": 1}, faults=faults)
    assert guarded.catch_samples == 0 and eager.catch_samples > 0
    assert np.array_equal(plain.u, guarded.u)


def test_catch_never_acts_while_tracking_so_the_run_is_unchanged():
    """With the default identifier and the default threshold, a run is the same with and without
    the catch while it tracks: the 30 s before the load drop (a reference period and a half) of
    the runs without and with the catch above are bit-identical (a braking sample would change
    the voltage: it brakes only at a speed error of at least the threshold); after it, it acts."""
    off = _default_run({"speed": 0.0}, 0.5, duration=45.0)
    on = _default_run({}, 0.5, duration=90.0)
    k = int(np.count_nonzero(on.t < CHANGE - 1e-9))
    assert k == 600 and np.all(on.mass[:k] == 2.0) and np.all(off.mass[:k] == 2.0)
    for name in ("theta", "u", "u_command", "best_cost"):
        assert np.array_equal(getattr(off, name)[:k], getattr(on, name)[:k], equal_nan=True), name
    assert off.catch_samples == 0 and on.catch_samples > 0
    assert not np.array_equal(off.u, on.u[: off.n])


@pytest.mark.parametrize("gains", [(0.0, 1.0), (2.0, 0.5)])
def test_feedback_term_is_added_to_the_exact_inverse(gains):
    """The exact inverse's feedforward depends on the reference only, so the difference between
    a run with feedback and one without is the feedback term, recomputed here from the run's own
    measured angle and reference: Kp e + Kd (e(k) - e(k-1)) / dt, e = yr - y (0 rate at k = 0).
    A load change at 4 s keeps the tracking error away from zero."""
    base = {"controller": "exact", "duration": 12.0, "disturbance": [{"time": 4.0, "mass": 3.0}]}
    plain = _scenario(**base, feedback={"kp": 0.0, "kd": 0.0})
    fed = _scenario(**base, feedback={"kp": gains[0], "kd": gains[1]})
    assert fed.loop.feedback_gains == gains
    a = run_online(plain.loop, 0)
    b = run_online(fed.loop, 0)
    e = b.yr - b.y
    term = gains[0] * e + gains[1] * np.diff(e, prepend=e[0]) / fed.loop.dt
    assert np.max(np.abs(term)) > 0.1  # the term is not negligible
    assert np.allclose(b.u_command - a.u_command, term, rtol=1e-9, atol=1e-9)
    assert not np.allclose(a.theta, b.theta)


def test_feedback_is_off_by_default_and_in_the_paper_preset_and_reaches_compare():
    """No feedback by default (the pure inverse feedforward), nor in the paper preset unless set;
    compare's exact-model inverse gets the same term as genfuzzy when one is set (like for like)."""
    from genfuzzy.suites import compare_scenarios

    assert scenario_from_mapping({}).loop.feedback_gains == (0.0, 0.0)
    paper = {"identifier": {"preset": "paper"}}
    assert scenario_from_mapping(paper).loop.feedback_gains == (0.0, 0.0)
    assert scenario_from_mapping({**paper, "feedback": {"kd": 2.0}}).loop.feedback_gains == (0.0, 2.0)
    runs = compare_scenarios(quick=True, base={"feedback": {"kd": 1.0}}, masses=(3.0,))
    gains = {v: sc.loop.feedback_gains for (_, v), sc in runs.items()}
    assert gains == {
        "genfuzzy": (0.0, 1.0),
        "paper-preset": (0.0, 1.0),  # set explicitly: the user's setting wins over the preset's
        "frozen": (0.0, 1.0),
        "pid": (0.0, 1.0),  # not read by the PID controller
        "exact-inverse": (0.0, 1.0),
        "adaptive-physics": (0.0, 1.0),
        "adaptive-linear": (0.0, 1.0),
    }
    assert runs[(3.0, "exact-inverse")].loop.controller == "exact"
    assert runs[(3.0, "adaptive-physics")].loop.controller == "adaptive-physics"
    plain = compare_scenarios(quick=True, masses=(3.0,))
    assert all(sc.loop.feedback_gains == (0.0, 0.0) for sc in plain.values())


def test_paper_preset_has_no_catch():
    assert scenario_from_mapping({"identifier": {"preset": "paper"}}).loop.catch.speed == 0.0
    assert scenario_from_mapping({}).loop.catch.speed == 1.0


# ------------------------------------------------------------------ the controller's mean over bests


# ------------------------------------------------------------------------------ the change detector
def _detect_run(detect, **extra):
    """2 -> 4 kg at 12 s in the catch tests' short setup, the catch off, with these detector settings."""
    data = {
        **CATCH_BASE,
        **extra,
        "detect": detect,
        "catch": {"speed": 0.0},
        "disturbance": [{"time": 12.0, "mass": 4.0}],
    }
    sc = scenario_from_mapping(data, "t")
    return sc, _run_on_shared_warm_start(sc.loop, 0)


def test_detector_forgets_the_window_right_after_a_load_change(monkeypatch):
    """2 -> 4 kg at 12 s: detected within half a second; from then on the rows held at the
    detection weigh ``discount`` in the identifier's fits and newer rows weigh 1; nothing is
    detected in the hold-off after the start or after the detection."""

    seen = []

    def record(self, Xn, t, weights, prior, full_fits):
        if t.size == 100:
            seen.append(None if weights is None else weights.copy())

    _spy_generation(monkeypatch, record)
    # ratio 50: at 20 this short setup's model fires again at 22.7 s while it re-learns
    detect = {"ratio": 50.0, "holdoff": 6.0, "discount": 0.125}
    sc, res = _detect_run(detect)
    assert res.status == "complete"
    assert len(res.detections) == 1 and 12.0 < res.detections[0] <= 12.5
    k_det = int(round(res.detections[0] / sc.loop.dt))
    first = sc.loop.identifier.regressor.first_row + 1  # the first sample that pushes a row
    before, after = seen[: k_det - first], seen[k_det - first :]
    assert all(w is None for w in before)
    # the rows held at the detection weigh the discount; the detecting sample's row and every
    # later one weigh 1
    for j, w in enumerate(after[:99]):
        assert np.count_nonzero(w == 1.0) == j + 1 and np.count_nonzero(w == 0.125) == 99 - j
    summary = summarize_run(sc, res)
    assert summary["change_detections"] == list(res.detections)


def test_detector_on_by_default_off_in_the_paper_preset_and_silent_while_tracking():
    """On by default (ratio 400, discount 0.03, rescale 10 s), off (ratio 0) in the paper preset;
    on, it does not fire in a run without a change, which is then bit-identical to the run
    without it (the innovation is computed, nothing acts on it)."""
    default = scenario_from_mapping({}).loop.detect
    assert (default.ratio, default.memory, default.holdoff) == (400.0, 0.5, 30.0)
    assert (default.discount, default.rescale, default.filter_scale) == (0.03, 10.0, 0.05)
    assert default == DetectConfig()  # the library's default is the scenario file's
    assert scenario_from_mapping({"identifier": {"preset": "paper"}}).loop.detect.ratio == 0.0
    _, off = _catch_run(detect={"ratio": 0.0})
    # the default ratio after a 2 s hold-off instead of 30 (this short setup's model, still
    # learning, fires at 4.25 s at ratios 20-50 with six lags and up to 200 with the slopes'
    # ridge of 0.3; four lags did not at 20)
    _, on = _catch_run(detect={"ratio": 400.0, "holdoff": 2.0})
    _, by_default = _catch_run()
    assert off.detections == on.detections == by_default.detections == ()
    for name in ("theta", "u", "best_cost"):
        assert np.array_equal(getattr(off, name), getattr(on, name), equal_nan=True)
        assert np.array_equal(getattr(off, name), getattr(by_default, name), equal_nan=True)


def test_detector_fires_on_every_change_after_its_holdoff():
    """A low ratio fires again and again; consecutive detections are at least the hold-off apart."""
    _, res = _catch_run(detect={"ratio": 1e-6, "holdoff": 3.0, "confirm": 2})
    times = np.array(res.detections)
    assert times.size >= 3
    assert times[0] >= 3.0 and np.all(np.diff(times) >= 3.0 - 1e-9)


@pytest.mark.parametrize("memory", [0.0, 0.3])
def test_detector_rule_recomputed_from_the_innovations(monkeypatch, memory):
    """The detections equal those of the rule recomputed here from the identifier's own
    predictions: the innovation u - f(x) of every new row (the first best_output call of a
    sample), its exponential average, the lowest best cost over the last ``memory`` s of those
    moments (memory 0: the cost at that moment), confirm and hold-off."""
    from genfuzzy.identification import Identifier

    calls = []  # (row, prediction, best cost) of every best_output call of a sample, in order
    original = Identifier.best_output
    outside = _outside_prepare(monkeypatch)

    def spy(self, xn):
        out = original(self, xn)
        if outside():
            calls.append((np.array(xn), out[0], self.state.best_cost))
        return out

    monkeypatch.setattr(Identifier, "best_output", spy)
    det = {"ratio": 20.0, "holdoff": 3.0, "confirm": 4, "time_constant": 0.4, "memory": memory}
    sc, res = _detect_run(det)
    dt, lead = sc.loop.dt, sc.loop.identifier.regressor.lead
    first = sc.loop.identifier.regressor.first_row + 1
    n = res.n
    # samples k >= first make two calls (the innovation, then the control); earlier ones one
    assert len(calls) == first + 2 * (n - first)
    innov = [calls[first + 2 * j] for j in range(n - first)]
    gain = dt / det["time_constant"]
    level, run, rest, found = None, 0, int(round(det["holdoff"] / dt)), []
    span = int(round(memory / dt))  # earlier moments the lowest cost is taken over
    costs = [cost for _, _, cost in innov]
    lowered = False  # the memory held a lower cost than the current one at some moment
    for j, (_, pred, cost) in enumerate(innov):
        k = first + j
        e2 = (res.u[k - lead] - pred) ** 2
        level = e2 if level is None else level + gain * (e2 - level)
        bar = min(costs[max(0, j - span) : j + 1])
        lowered = lowered or bar < cost
        if rest > 0:
            rest, run = rest - 1, 0
        elif level > det["ratio"] * max(bar, 0.01):
            run += 1
            if run >= det["confirm"]:
                found.append(k * dt)
                run, rest = 0, int(round(det["holdoff"] / dt))
        else:
            run = 0
    assert found and found == list(res.detections)
    assert lowered == (memory > 0)


def test_detector_filter_scale_applies_only_under_the_measurement_filter():
    """Under the measurement filter the detector fires at ratio * filter_scale: the run equals
    the one with that product as its ratio and no scale; without the filter the scale changes
    nothing (bit-identical runs)."""
    filt = {"measurement_filter": 10.0, "measurement_filter_order": 5}
    _, scaled = _detect_run({"ratio": 40.0, "filter_scale": 0.125, "holdoff": 6.0}, **filt)
    _, product = _detect_run({"ratio": 5.0, "filter_scale": 1.0, "holdoff": 6.0}, **filt)
    _, unscaled = _detect_run({"ratio": 40.0, "filter_scale": 1.0, "holdoff": 6.0}, **filt)
    assert len(scaled.detections) >= 2 and scaled.detections == product.detections
    assert unscaled.detections != scaled.detections  # the scale acted
    _, plain_scaled = _detect_run({"ratio": 50.0, "filter_scale": 0.4})
    _, plain = _detect_run({"ratio": 50.0, "filter_scale": 1.0})
    assert plain_scaled.detections == plain.detections
    for name in ("theta", "u", "best_cost"):
        assert np.array_equal(getattr(scaled, name), getattr(product, name), equal_nan=True)
        assert np.array_equal(getattr(plain_scaled, name), getattr(plain, name), equal_nan=True)


def test_detector_rescales_the_prior_by_the_least_squares_gain(monkeypatch):
    """With ``rescale``: after a detection the prior handed to the least squares is the prior
    held at the detection times g = sum(u f) / sum(f f) over the rows pushed since, f the best
    chromosome's rules with the held consequents (recomputed here with the public evaluator);
    once the rescale has run out, the slow average goes on from the rescaled prior."""
    from genfuzzy.fuzzy import evaluate_linear

    calls = []

    def record(self, Xn, t, weights, prior, full_fits):
        if t.size == 100:
            calls.append(
                (
                    Xn.copy(),
                    t.copy(),
                    None if weights is None else weights.copy(),
                    prior,
                    self.state.best_genes.copy(),
                    self.config,
                )
            )

    _spy_generation(monkeypatch, record)
    detect = {"ratio": 50.0, "holdoff": 6.0, "discount": 0.125, "rescale": 2.0}
    sc, res = _detect_run(detect)
    assert len(res.detections) == 1
    dt = sc.loop.dt
    k_det = int(round(res.detections[0] / dt))
    first = sc.loop.identifier.regressor.first_row + 1
    j0 = k_det - first  # the detecting sample's call: one new row, no rescale yet
    base = calls[j0][3]
    steps = int(round(2.0 / dt))
    gains = []
    for j in range(j0 + 2, j0 + steps + 1):  # three or more rows since the detection
        Xn, t, w, prior, genes, cfg = calls[j]
        new = w == 1.0
        assert new.sum() == j - j0 + 1
        c, wd, _, _ = cfg.decode(genes)
        f = evaluate_linear(c[None], wd[None], base[0][None], base[1][None], Xn[new])[0]
        g = min(10.0, max(0.1, float(t[new] @ f) / float(f @ f)))
        np.testing.assert_allclose(prior[0], g * base[0], rtol=1e-12, atol=0)
        np.testing.assert_allclose(prior[1], g * base[1], rtol=1e-12, atol=0)
        gains.append(g)
    assert len(set(gains)) > 1 and all(0.1 <= g <= 10.0 for g in gains)  # refitted every sample
    # after the rescale the slow average resumes from the last rescaled prior
    after = calls[j0 + steps + 2][3]
    assert not np.allclose(after[0], gains[-1] * base[0], rtol=1e-9)


@pytest.mark.parametrize("steady, after", [(3, 7), (9, 9)])
def test_search_widens_for_the_rescale_period_after_a_detection(monkeypatch, steady, after):
    """Each online generation fully fits ``identifier.online_full_fits`` children, and at least
    ``detect.full_fits`` (7 here) from the detecting sample on for ``detect.rescale`` s (one
    call per sample here: one generation per sample); a larger budget is never narrowed."""

    budgets = []

    def record(self, Xn, t, weights, prior, full_fits):
        if t.size == 100:
            budgets.append(full_fits)

    _spy_generation(monkeypatch, record)
    detect = {"ratio": 50.0, "holdoff": 6.0, "rescale": 2.0, "full_fits": 7}
    sc, res = _detect_run(detect, identifier={**CATCH_BASE["identifier"], "online_full_fits": steady})
    assert len(res.detections) == 1
    dt = sc.loop.dt
    j0 = int(round(res.detections[0] / dt)) - (sc.loop.identifier.regressor.first_row + 1)
    steps = int(round(2.0 / dt))
    assert set(budgets[:j0]) == {steady}
    assert set(budgets[j0 : j0 + steps + 1]) == {after}
    assert set(budgets[j0 + steps + 1 :]) == {steady} and len(budgets) > j0 + steps + 1
    assert (DetectConfig().full_fits, scenario_from_mapping({}).loop.online_full_fits) == (8, 4)


def test_rescale_gain_matches_the_physics_of_the_load_change(monkeypatch):
    """2 -> 4 kg at 20 s with the default identifier: the fitted gain settles between the growth
    of the inertia (J_total 2.5 -> 4.5 kg m^2: 1.8x) and of gravity (2x), the two terms that
    carry the arm's inverse on the reference's transitions and plateaus (seed 0: detected at
    20.3 s, gains 1.90-1.95 from 3 s after). 40 s: the catch runs' warm start (the scaling of
    the inputs is that of any run of 40 s or more)."""
    gains = []
    original = online_mod._rescaled_prior

    def spy(ident, base, window, rows):
        out = original(ident, base, window, rows)
        gains.append(float(np.median(out[0] / base[0])))
        return out

    monkeypatch.setattr(online_mod, "_rescaled_prior", spy)
    data = {
        "duration": 40.0,
        "detect": {"ratio": 400.0, "discount": 0.03, "rescale": 10.0, "holdoff": 15.0},
        "disturbance": [{"time": 20.0, "mass": 4.0}],
    }
    res = _run_on_shared_warm_start(scenario_from_mapping(data, "t").loop, 0)
    assert res.detections and 20.0 < res.detections[0] <= 20.5
    settled = np.array(gains[60:])  # 3 s after the detection on
    assert settled.size > 100 and np.all((settled > 1.6) & (settled < 2.2))


#: The run of the BLAS thread test: 15 rules, a 100-row window and a 600-row warm start.
BLAS_RUN = {
    "duration": 8.0,
    "reference": {"period": 8.0},
    "excitation": {"duration": 30.0},
    "identifier": {"window": 100, "warm_generations": 30, "rules": 15},
    "disturbance": [{"time": 4.0, "mass": 3.0}],
}


@pytest.mark.slow
def test_a_run_does_not_depend_on_the_blas_thread_count_of_the_environment(tmp_path):
    """With OPENBLAS_NUM_THREADS 1 and 2 (and MKL/OMP alike) the same run gives the same time
    series bit for bit: the loop pins BLAS itself. One run in this process, the other in a fresh
    process started with the other count (the count a process's BLAS starts with)."""
    import os
    import subprocess
    import sys

    from threadpoolctl import threadpool_info

    here = {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}
    other = "2" if here == {1} else "1"
    assert here and {int(other)} != here
    code = (
        "import sys, numpy as np\n"
        "from genfuzzy.scenarios import scenario_from_mapping\n"
        "from genfuzzy.loop import run_online\n"
        f"r = run_online(scenario_from_mapping({BLAS_RUN!r}, 't').loop, 3)\n"
        "np.save(sys.argv[1], np.stack([r.theta, r.u, r.best_cost]))\n"
    )
    env = dict(os.environ, OPENBLAS_NUM_THREADS=other, OMP_NUM_THREADS=other, MKL_NUM_THREADS=other)
    path = tmp_path / f"run{other}.npy"
    subprocess.run([sys.executable, "-c", code, str(path)], check=True, env=env)
    r = run_online(scenario_from_mapping(BLAS_RUN, "t").loop, 3)
    assert np.array_equal(np.stack([r.theta, r.u, r.best_cost]), np.load(path), equal_nan=True)
