"""The sensor model: the encoder's quantization and the measurement delay, each against an oracle."""

import math

import numpy as np
import pytest

from genfuzzy.experiments import summarize_run
from genfuzzy.loop import run_online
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
