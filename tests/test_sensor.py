"""The sensor model: the encoder's quantization and the measurement delay, each against an oracle."""

import math

import numpy as np
import pytest

from genfuzzy.experiments import summarize_run
from genfuzzy.loop import run_online
from genfuzzy.noise import CALIBRATION_NOISE, CUTOFF_AT_CALIBRATION, NOISE_FLOOR, estimate_noise, noise_cutoff
from genfuzzy.scenarios import scenario_from_mapping
from genfuzzy.sensor import FaultConfig, Sensor, quantize

TINY = {
    "duration": 8.0,
    "reference": {"period": 4.0},
    "controller": "pid",
    "disturbance": [{"time": 4.0, "mass": 3.0}],
}


def _sensor(noise=0.0, counts=0, delay=0, seed=0):
    rng = np.random.default_rng(seed)
    return Sensor(noise, FaultConfig(), 1.0, 20, 100, rng, np.random.default_rng(99), counts, delay)


def _readings(sensor, theta):
    return np.array([sensor.measure(float(x), k, 0.05 * k)[0] for k, x in enumerate(theta)])


@pytest.mark.parametrize("counts", [1024, 4096, 7])
def test_quantize_is_the_nearest_encoder_step(counts):
    theta = np.random.default_rng(1).uniform(-7.0, 7.0, 2000)
    step = 2.0 * math.pi / counts
    q = quantize(theta, counts)
    oracle = np.floor(theta / step + 0.5) * step  # round half up: ties have probability 0 here
    assert np.allclose(q, oracle, rtol=0, atol=1e-12)
    assert np.all(np.abs(q - theta) <= step / 2 + 1e-12)
    assert np.allclose(q / step, np.round(q / step), atol=1e-9)  # whole counts
    assert quantize(float(theta[0]), counts) == pytest.approx(oracle[0], abs=1e-12)
    assert quantize(0.3, 0) == 0.3


def test_encoder_sensor_reads_the_quantized_noisy_angle():
    theta = np.sin(np.linspace(0, 6, 300))
    noisy = _readings(_sensor(noise=0.002, seed=4), theta)  # the same noise draws
    coded = _readings(_sensor(noise=0.002, counts=1024, seed=4), theta)
    assert np.array_equal(coded, quantize(noisy, 1024))


@pytest.mark.parametrize("delay", [1, 3])
def test_delay_is_the_shifted_sequence(delay):
    theta = 0.4 + np.cumsum(np.random.default_rng(2).normal(0, 0.01, 200))
    now = _readings(_sensor(noise=0.003, counts=4096, seed=5), theta)
    late = _readings(_sensor(noise=0.003, counts=4096, delay=delay, seed=5), theta)
    assert np.array_equal(late[delay:], now[:-delay])
    assert np.all(late[:delay] == now[0])  # at rest, read as at sample 0, before the first arrives


def test_loop_records_the_encoder_and_delayed_measurement():
    base = run_online(scenario_from_mapping(TINY, "t").loop, 0)
    sc = scenario_from_mapping({**TINY, "encoder_counts": 1024, "measurement_delay": 2}, "t")
    res = run_online(sc.loop, 0)
    assert res.status == "complete"
    q = quantize(res.theta, 1024)
    assert np.array_equal(res.y[2:], q[:-2])
    assert np.all(res.y[:2] == q[0])
    assert not np.array_equal(res.theta, base.theta)  # the controller acted on what it measured
    summary = summarize_run(sc, res)
    assert summary["settings"]["encoder_counts"] == 1024
    assert summary["settings"]["measurement_delay"] == 2


def test_ideal_sensor_at_the_defaults_is_theta_plus_noise():
    theta = np.linspace(0.0, 1.0, 50)
    noise = np.random.default_rng(6).normal(0.0, 0.01, 50)
    assert np.array_equal(_readings(_sensor(noise=0.01, seed=6), theta), theta + noise)


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("encoder_counts", -1, r"^encoder_counts must be >= 0"),
        ("encoder_counts", 10.5, r"^encoder_counts must be an integer"),
        ("measurement_delay", -2, r"^measurement_delay must be >= 0"),
        ("measurement_delay", 1.0, r"^measurement_delay must be an integer"),
        ("measurement_delay", 5000, r"^measurement_delay must be <= 1000"),
    ],
)
def test_sensor_settings_are_validated(key, value, match):
    with pytest.raises(ValueError, match=match):
        scenario_from_mapping({**TINY, key: value}, "t")


# ----------------------------------------------------------------------- the noise and its filter
@pytest.mark.parametrize("sigma", [0.001, 0.005])
def test_estimate_noise_finds_white_noise_on_a_smooth_motion(sigma):
    t = np.arange(2000) * 0.05
    smooth = np.sin(0.5 * t) + 0.3 * np.sin(1.3 * t)
    noise = np.random.default_rng(0).normal(0.0, sigma, t.size)
    assert estimate_noise(smooth + noise) == pytest.approx(sigma, rel=0.05)
    assert estimate_noise(smooth) < 1e-3 * sigma  # the motion's own fifth difference


def test_estimate_noise_of_a_moving_encoder_is_its_quantization():
    """Uniform quantization error of step q has standard deviation q / sqrt(12). The fifth
    difference of uniform errors has lighter tails than a normal variable's, so the median reads
    it up to a third high (the cutoff, as the power 2/11 of it, moves by 5 %)."""
    t = np.arange(2000) * 0.05
    theta = 3.0 * np.sin(0.2 * t) + 0.01 * t
    q = 2 * math.pi / 1024
    ratio = estimate_noise(quantize(theta, 1024)) / (q / math.sqrt(12))
    assert 0.9 < ratio < 1.35


def test_estimate_noise_leaves_out_differences_over_invalid_samples():
    y = np.random.default_rng(1).normal(0.0, 0.002, 300)
    valid = np.ones(300, dtype=bool)
    y_bad = y.copy()
    y_bad[100:140] = 5.0  # a fault held for 40 samples
    valid[100:140] = False
    assert estimate_noise(y_bad, valid=valid) == pytest.approx(estimate_noise(np.r_[y[:100]]), rel=0.3)
    kept = np.r_[np.diff(y[:100], 5), np.diff(y[140:], 5)]
    oracle = np.median(np.abs(kept)) / 0.6744897501960817 / math.sqrt(252)
    assert estimate_noise(y_bad, valid=valid) == pytest.approx(oracle, rel=1e-12)


def test_noise_cutoff_holds_the_highest_derivative_noise():
    """sigma * a^(m + 1/2) is constant above the floor, at the calibration point's value."""
    m = 5
    level = CALIBRATION_NOISE * CUTOFF_AT_CALIBRATION ** (m + 0.5)
    for sigma in (2e-5, 0.0004, 0.002, 0.005, 0.03):
        assert sigma * noise_cutoff(sigma, m) ** (m + 0.5) == pytest.approx(level, rel=1e-12)
    assert noise_cutoff(CALIBRATION_NOISE, 3) == pytest.approx(CUTOFF_AT_CALIBRATION)
    assert noise_cutoff(0.5 * NOISE_FLOOR, m) == 0.0
    assert noise_cutoff(0.0, m) == 0.0


FUZZY = {
    "duration": 8.0,
    "reference": {"period": 4.0},
    "identifier": {"window": 40, "warm_generations": 3},
    "excitation": {"duration": 10.0},
}


def test_the_loop_filters_a_noisy_sensor_and_not_an_ideal_one():
    ideal = run_online(scenario_from_mapping(FUZZY, "t").loop, 0)
    off = run_online(scenario_from_mapping({**FUZZY, "measurement_filter": 0.0}, "t").loop, 0)
    assert ideal.warm_start["sensor_noise"]["measurement_filter"] == 0.0
    assert np.array_equal(ideal.u, off.u)  # no noise: the unfiltered run, bit for bit
    noisy = run_online(scenario_from_mapping({**FUZZY, "noise_std": 0.003}, "t").loop, 0)
    found = noisy.warm_start["sensor_noise"]
    assert found["noise_estimate"] == pytest.approx(0.003, rel=0.3)
    assert found["measurement_filter"] == pytest.approx(noise_cutoff(found["noise_estimate"], 5))
    fixed = run_online(
        scenario_from_mapping({**FUZZY, "noise_std": 0.003, "measurement_filter": 5.0}, "t").loop, 0
    )
    assert "sensor_noise" not in fixed.warm_start


@pytest.mark.parametrize("chunk", [1000, 7], ids=["one-chunk", "shifted"])
def test_history_start_filter_is_the_filter_run_from_the_start(chunk):
    """Started at sample 20 from the first 21 samples it kept, the filter gives what it would
    have given from the start, also when the histories have shifted before it starts."""
    from genfuzzy.identification import DEFAULT_REGRESSOR
    from genfuzzy.loop import History
    from genfuzzy.reference import LowPassFilter, ReferenceConfig

    rng = np.random.default_rng(2)
    y, u = rng.normal(size=30), rng.normal(size=30)
    late = History(ReferenceConfig(), 0.05, DEFAULT_REGRESSOR, chunk=chunk, head=21)
    for k in range(30):
        i = late.index(k)
        late.record_y(i, y[k])
        if k == 20:
            late.start_filter(7.0, 4, 0.05, i)
        late.record_u(i, u[k])
    assert late.off == (0 if chunk == 1000 else 28)
    fy, fu = LowPassFilter(7.0, 4, 0.05), LowPassFilter(7.0, 4, 0.05)
    held = min(30, i + 1)  # samples 30 - held .. 29 end at index i
    assert np.allclose(late.yf[i + 1 - held : i + 1], fy.apply(y)[30 - held :], rtol=0, atol=1e-14)
    assert np.allclose(late.uf[i + 1 - held : i + 1], fu.apply(u)[30 - held :], rtol=0, atol=1e-14)
