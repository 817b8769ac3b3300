import numpy as np
import pytest
from scipy import integrate

from genfuzzy.reference import (
    ReferenceConfig,
    reference_derivatives,
    reference_input,
    reference_model_output,
    reference_trajectory,
)


def _continuous_oracle(r, dt, a, order=3):
    """Integrate (a/(s+a))^order with solve_ivp, r held over each sample, from rest."""

    def rhs(_, x, rk):
        dx = np.empty_like(x)
        dx[0] = a * (rk - x[0])
        for j in range(1, order):
            dx[j] = a * (x[j - 1] - x[j])
        return dx

    x = np.zeros(order)
    out = [x[-1]]
    for rk in r:
        sol = integrate.solve_ivp(rhs, (0, dt), x, args=(rk,), method="DOP853", rtol=1e-12, atol=1e-14)
        x = sol.y[:, -1]
        out.append(x[-1])
    return np.array(out)


@pytest.mark.parametrize("dt", [0.01, 0.05, 0.2])
def test_reference_model_matches_continuous_integration(dt):
    rng = np.random.default_rng(3)
    r = np.repeat(rng.uniform(-1, 1, 10), 8)
    r[0] = 0.0  # start at rest at zero
    ours = reference_model_output(r, dt, bandwidth=2.0, order=3)
    oracle = _continuous_oracle(r, dt, 2.0)
    np.testing.assert_allclose(ours, oracle, atol=1e-10)


def test_unit_dc_gain_and_causality():
    r = np.ones(2000)
    r[0] = 0.0
    y = reference_model_output(r, 0.05, 2.0)
    assert abs(y[-1] - 1.0) < 1e-10
    # y(k+1) depends on r(0..k) only: changing r[k] leaves y[0..k] unchanged.
    r2 = r.copy()
    r2[500] = -5
    y2 = reference_model_output(r2, 0.05, 2.0)
    assert np.array_equal(y[:501], y2[:501]) and not np.array_equal(y[501:], y2[501:])


def test_square_wave_shape():
    cfg = ReferenceConfig(period=20.0, amplitude=1.0)
    t = np.array([0.0, 5.0, 9.99, 10.0, 15.0, 20.0, 30.0])
    assert list(reference_input(cfg, t)) == [1, 1, 1, -1, -1, 1, -1]


def test_trajectory_lengths_and_one_step_ahead():
    cfg = ReferenceConfig()
    r, yr = reference_trajectory(cfg, 0.05, 100)
    assert r.shape == (101,) and yr.shape == (102,)
    assert yr[0] == 0.0


def test_reference_derivatives_match_finite_differences():
    cfg = ReferenceConfig(bandwidth=2.0)
    dt = 0.05
    n = 800
    # Dense sampling of the same trajectory: the derivative at mid-sample from central differences.
    fine = 50
    r, _ = reference_trajectory(cfg, dt, n)
    r_fine = np.repeat(np.concatenate([[0.0], r[:n]]), fine)
    y_fine = reference_model_output(r_fine, dt / fine, 2.0)
    d = reference_derivatives(cfg, dt, n)
    h = dt / fine
    for k in (37, 150, 401, 612):
        i = (k + 1) * fine + fine // 2  # mid-sample of sample k (the fine run is one sample ahead)
        v = (y_fine[i + 1] - y_fine[i - 1]) / (2 * h)
        acc = (y_fine[i + 1] - 2 * y_fine[i] + y_fine[i - 1]) / h**2
        assert abs(d[k, 0] - y_fine[i]) < 1e-9
        assert abs(d[k, 1] - v) < 1e-5
        assert abs(d[k, 2] - acc) < 1e-3


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"shape": "triangle"}, "reference.shape"),
        ({"amplitude": 0.0}, "reference.amplitude"),
        ({"period": float("nan")}, "reference.period"),
        ({"bandwidth": -1.0}, "reference.bandwidth"),
        ({"order": 2}, "reference.order"),
        ({"shape": "csv"}, "reference.csv_path"),
    ],
)
def test_reference_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ReferenceConfig(**kwargs)


def test_csv_reference(tmp_path):
    f = tmp_path / "ref.csv"
    f.write_text("time,value\n0,0.5\n2,-0.5\n")
    cfg = ReferenceConfig(shape="csv", csv_path=str(f))
    assert list(reference_input(cfg, np.array([0.0, 1.0, 2.0, 3.0]))) == [0.5, 0.5, -0.5, -0.5]
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="csv_path"):
        ReferenceConfig(shape="csv", csv_path=str(bad))


@pytest.mark.parametrize("bandwidth", [2.0, 10.0, 40.0])
def test_low_pass_filter_is_the_zoh_of_the_continuous_filter(bandwidth):
    """Oracle: scipy.signal.lsim of (a/(s+a))^3 with the input held between samples."""
    from scipy import signal

    from genfuzzy.reference import LowPassFilter

    dt = 0.05
    rng = np.random.default_rng(5)
    v = rng.normal(size=200)
    filt = LowPassFilter(bandwidth, 3, dt)
    w = filt.apply(v)
    sys = signal.lti([], [-bandwidth] * 3, bandwidth**3)
    t = np.arange(v.size + 1) * dt
    _, yout, _ = signal.lsim(sys, np.append(v, 0.0), t, interp=False)
    # w(k) is the output after sample k has been held for one period: the continuous y((k+1) dt).
    np.testing.assert_allclose(w, yout[1:], rtol=1e-9, atol=1e-12)


def test_low_pass_filter_has_unit_dc_gain_and_streams_like_batch():
    from genfuzzy.reference import LowPassFilter

    a = LowPassFilter(10.0, 3, 0.05)
    w = a.apply(np.ones(400))
    assert w[-1] == pytest.approx(1.0, abs=1e-12)
    b = LowPassFilter(10.0, 3, 0.05)
    assert np.array_equal(np.array([b.step(1.0) for _ in range(400)]), w)
    with pytest.raises(ValueError, match="bandwidth"):
        LowPassFilter(0.0, 3, 0.05)


# --- The streamed reference (long runs in fixed memory) -------------------------------------------


def _shapes(tmp_path):
    f = tmp_path / "ref.csv"
    f.write_text("time,value\n0,0.3\n1.7,-0.8\n3.1,0.5\n5.55,1.1\n7.0,-0.2\n")
    return {
        "square": ReferenceConfig(period=4.0),
        "sine-order5": ReferenceConfig(shape="sine", period=3.0, order=5),
        "steps": ReferenceConfig(shape="steps", period=4.0, seed=3),
        "steps-short-holds": ReferenceConfig(shape="steps", step_time=0.37, seed=11, amplitude=0.7),
        "csv": ReferenceConfig(shape="csv", csv_path=str(f)),
        "square-order8": ReferenceConfig(period=2.0, order=8, bandwidth=3.0),
    }


def _in_chunks(next_chunk, total, sizes):
    """Concatenated ``next_chunk(m)`` outputs over ``total`` samples, m cycling through ``sizes``."""
    parts, done, i = [], 0, 0
    while done < total:
        m = min(sizes[i % len(sizes)], total - done)
        parts.append(next_chunk(m))
        done, i = done + m, i + 1
    return parts


CHUNKINGS = [[1], [7], [3, 64, 1, 129], [1000]]


def test_uniform_draws_do_not_depend_on_the_batch():
    """What the streamed ``steps`` shape relies on: NumPy's ``Generator.uniform`` values do not
    depend on how many are drawn per call (the first m of a draw of n are a draw of m)."""
    n = 1001
    whole = np.random.default_rng(7).uniform(-1.5, 1.5, n)
    for m in (1, 2, 500, n):
        assert np.array_equal(np.random.default_rng(7).uniform(-1.5, 1.5, m), whole[:m])
    g = np.random.default_rng(7)
    assert np.array_equal(np.concatenate(_in_chunks(lambda m: g.uniform(-1.5, 1.5, m), n, [1, 3, 64])), whole)


@pytest.mark.parametrize("n", [1, 2, 63, 1000, 4001])
def test_reference_stream_is_reference_trajectory_bit_for_bit(tmp_path, n):
    """Oracle: the whole-run reference_trajectory, for every shape, for chunk sizes that do not
    divide the run (n + 2 samples: the trajectory's yr has one sample more than its r)."""
    from genfuzzy.reference import ReferenceStream

    for name, cfg in _shapes(tmp_path).items():
        r, yr = reference_trajectory(cfg, 0.05, n)
        for sizes in CHUNKINGS:
            s = ReferenceStream(cfg, 0.05)
            parts = _in_chunks(s.next, n + 2, sizes)
            assert s.position == n + 2
            got_r = np.concatenate([p[0] for p in parts])
            got_yr = np.concatenate([p[1] for p in parts])
            assert np.array_equal(got_r[: n + 1], r), (name, sizes)
            assert np.array_equal(got_yr, yr), (name, sizes)


@pytest.mark.parametrize("n", [1, 64, 65, 129, 1001, 4097])
def test_derivative_stream_is_reference_derivatives_bit_for_bit(tmp_path, monkeypatch, n):
    """Oracle: the whole-run reference_derivatives under one BLAS thread (as in the loop), for
    every shape and orders 3, 4, 5 and 8, with products of 128 rows (several blocks) and of the
    default 4096."""
    from threadpoolctl import threadpool_limits

    from genfuzzy import reference
    from genfuzzy.reference import DerivativeStream

    configs = {**_shapes(tmp_path), "sine-order4": ReferenceConfig(shape="sine", period=3.0, order=4)}
    with threadpool_limits(limits=1, user_api="blas"):
        for block in (128, reference._DERIVATIVE_BLOCK):
            monkeypatch.setattr(reference, "_DERIVATIVE_BLOCK", block)
            for name, cfg in configs.items():
                d = reference_derivatives(cfg, 0.05, n)
                for sizes in CHUNKINGS:
                    got = np.concatenate(_in_chunks(DerivativeStream(cfg, 0.05, n).next, n, sizes))
                    assert np.array_equal(got, d), (name, block, sizes, int(np.sum(got != d)))


def test_streams_reject_bad_requests():
    from genfuzzy.reference import DerivativeStream, ReferenceStream

    s = ReferenceStream(ReferenceConfig(), 0.05)
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="integer >= 0"):
            s.next(bad)
    r, yr = s.next(0)
    assert r.shape == yr.shape == (0,) and s.position == 0
    d = DerivativeStream(ReferenceConfig(), 0.05, 10)
    d.next(7)
    with pytest.raises(ValueError, match="only 3 of the 10 rows"):
        d.next(4)


def test_steps_stream_holds_only_the_current_levels():
    """The streamed ``steps`` shape keeps the levels of the chunk at hand, not one per hold."""
    from genfuzzy.reference import ReferenceStream

    s = ReferenceStream(ReferenceConfig(shape="steps", step_time=0.1), 0.05)
    for _ in range(100):
        s.next(50)  # 25 new levels per chunk
    assert s._levels.size == 1 and s._level0 == int(np.floor(4999 * 0.05 / 0.1 + 1e-9))
