import numpy as np
import pytest

from genfuzzy.identification import (
    DEFAULT_REGRESSOR,
    PAPER_REGRESSOR,
    ExcitationConfig,
    IdentifierConfig,
    RegressorSpec,
    excitation_data,
    excitation_voltage,
    fit_scaling,
    identify,
    initial_population,
    regressor_rows,
    regressor_targets,
    valid_indices,
    wrap_angle,
)
from genfuzzy.plant import ArmParams


def test_paper_regressor_columns_are_equation_10():
    y = np.arange(100.0) * 10  # y(i) = 10 i
    u = np.arange(100.0) + 0.5  # u(i) = i + 0.5
    k = np.array([5, 17, 99])
    X = regressor_rows(y, u, k, PAPER_REGRESSOR, dt=0.05)
    # y(k), y(k-1), y(k-2), y(k-3), u(k-2), u(k-3)
    expected = np.stack([10 * k, 10 * (k - 1), 10 * (k - 2), 10 * (k - 3), k - 2 + 0.5, k - 3 + 0.5], axis=1)
    assert np.array_equal(X, expected)
    assert np.array_equal(regressor_targets(u, k), k - 1 + 0.5)


def test_controller_and_identifier_share_time_indices():
    """Equation (12) is equation (10) with yr for y and k + 1 for k: one function serves both."""
    rng = np.random.default_rng(0)
    yr = rng.normal(size=50)
    u = rng.normal(size=50)
    k = 20
    row = regressor_rows(yr, u, k + 1, PAPER_REGRESSOR, dt=0.05)
    assert np.array_equal(row, [yr[k + 1], yr[k], yr[k - 1], yr[k - 2], u[k - 1], u[k - 2]])


def test_lead_shifts_the_target_and_the_controller_query_together():
    """With lead L a row with newest output y(k) has target u(k - L); the controller's row for
    u(k) is the same function at k + L, so the voltage it computes is the row's target."""
    rng = np.random.default_rng(3)
    y = rng.normal(size=60)
    u = rng.normal(size=60)
    spec = RegressorSpec((0, 1, 2), (3, 4), "lags", lead=2)
    k = valid_indices(60, spec)
    assert k[0] == 4 and spec.first_row == 4
    assert np.array_equal(regressor_targets(u, k, spec), u[k - 2])
    X = regressor_rows(y, u, k, spec, 0.05)
    assert np.array_equal(X[:, :3], np.stack([y[k], y[k - 1], y[k - 2]], axis=1))
    assert np.array_equal(X[:, 3:], np.stack([u[k - 3], u[k - 4]], axis=1))
    # The controller at sample m asks for u(m) with the row at m + 2: y(m+2), y(m+1), y(m), u(m-1), u(m-2).
    m = 30
    assert np.array_equal(
        regressor_rows(y, u, m + 2, spec, 0.05), [y[m + 2], y[m + 1], y[m], u[m - 1], u[m - 2]]
    )
    assert DEFAULT_REGRESSOR.lead == 3 and PAPER_REGRESSOR.lead == 1
    assert DEFAULT_REGRESSOR.y_lags == (0, 1, 2, 3, 4, 5) and DEFAULT_REGRESSOR.u_lags == ()


@pytest.mark.parametrize("dt", [0.02, 0.05, 0.1])
@pytest.mark.parametrize("mass", [1.0, 2.0, 4.0])
def test_zoh_arm_answers_a_voltage_one_sample_late_on_average(dt, mass):
    """Why the default lead is 2 (oracle: the exact ZOH discretization of the linearized arm).

    y(k+1) = ... + b1 u(k) + b2 u(k-1) + b3 u(k-2): the weights b/sum(b) are about (1, 4, 1)/6,
    so their centre of mass is u(k-1), one sample later than the paper's target u(k)."""
    import scipy.signal

    from genfuzzy.plant import discretize, linearize

    ad, bd, cd = discretize(*linearize(ArmParams(mass=mass), 0.5), dt)
    num, _ = scipy.signal.ss2tf(ad, bd, cd, np.zeros((1, 1)))
    b = num[0][1:]  # the leading coefficient is zero: relative degree one in discrete time
    w = b / b.sum()
    np.testing.assert_allclose(w, [1 / 6, 4 / 6, 1 / 6], atol=0.02)
    assert abs(np.dot(w, [0, 1, 2]) - 1.0) < 0.02


def test_difference_coordinates_match_numpy_diff():
    rng = np.random.default_rng(1)
    y = np.cumsum(rng.normal(size=60)) * 0.01
    u = np.zeros(60)
    dt = 0.05
    k = np.arange(3, 60)
    X = regressor_rows(y, u, k, RegressorSpec((0, 1, 2, 3), (), "differences", wrap=False), dt)
    d1 = np.diff(y) / dt
    d2 = np.diff(y, 2) / dt**2
    d3 = np.diff(y, 3) / dt**3
    np.testing.assert_allclose(X[:, 0], y[k])
    np.testing.assert_allclose(X[:, 1], d1[k - 1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(X[:, 2], d2[k - 2], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(X[:, 3], d3[k - 3], rtol=1e-10, atol=1e-7)


def test_wrap_keeps_differences_across_a_full_turn():
    y = np.linspace(3.0, 3.4, 10)  # crosses pi
    X = regressor_rows(y, np.zeros(10), np.arange(3, 10), DEFAULT_REGRESSOR, 0.05)
    assert np.all(X[:, 0] < np.pi) and np.all(X[:, 0] >= -np.pi)
    np.testing.assert_allclose(X[:, 1], (y[1] - y[0]) / 0.05)
    assert wrap_angle(np.pi) == pytest.approx(-np.pi)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"u_lags": (1,)}, "u_lags"),
        ({"y_lags": ()}, "y_lags"),
        ({"y_lags": (0, 2), "coordinates": "differences"}, "y_lags"),
        ({"coordinates": "polar"}, "coordinates"),
        ({"y_lags": (0, 0)}, "repeat"),
        ({"lead": 0}, "identifier.lead"),
        ({"lead": 11}, "identifier.lead"),
        ({"lead": True}, "identifier.lead"),
        ({"lead": 2.0}, "identifier.lead"),
        ({"lead": 2, "u_lags": (2, 3)}, "older than the target"),
    ],
)
def test_regressor_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RegressorSpec(**kwargs)


def test_identifier_config_validation():
    with pytest.raises(ValueError, match="identifier.consequent"):
        IdentifierConfig(consequent="linear", mode="ga")
    with pytest.raises(ValueError, match="identifier.rules"):
        IdentifierConfig(n_rules=0)
    with pytest.raises(ValueError, match="min_width"):
        IdentifierConfig(min_width=5.0, max_width=4.0)


def _data(spec, seed=0, duration=30.0):
    rng = np.random.default_rng(seed)
    u = excitation_voltage(ExcitationConfig(duration=duration), 0.05, rng)
    y = excitation_data(ArmParams(), 0.05, u)
    k = valid_indices(y.size, spec)
    return regressor_rows(y, u, k, spec, 0.05), regressor_targets(u, k)


def test_paper_initial_population_is_equally_spaced_diagonal():
    cfg = IdentifierConfig.paper()
    X, t = _data(cfg.regressor)
    Xn = fit_scaling(X).apply(X)
    genes = initial_population(cfg, Xn, t, np.random.default_rng(0))
    c, w, y, _ = cfg.decode(genes)
    assert genes.shape == (50, 780)
    np.testing.assert_allclose(c[0], np.repeat(np.linspace(0, 1, 60)[:, None], 6, axis=1))
    assert np.all(w > 0)


def test_excitation_keeps_the_arm_in_its_working_range():
    rng = np.random.default_rng(3)
    u = excitation_voltage(ExcitationConfig(), 0.05, rng)
    y = excitation_data(ArmParams(), 0.05, u)
    assert np.max(np.abs(u)) <= 18.0 + 1e-9
    assert np.max(np.abs(y)) < 2.0
    assert np.max(np.abs(np.diff(u))) < 3.0  # smoothed: no voltage jumps


@pytest.mark.parametrize("preset", ["default", "paper"])
def test_identification_reduces_cost_and_is_reproducible(preset):
    cfg = IdentifierConfig.paper() if preset == "paper" else IdentifierConfig()
    X, t = _data(cfg.regressor)
    a = identify(X, t, cfg, 7, 15, snapshot_at=(5,))
    b = identify(X, t, cfg, 7, 15, snapshot_at=(5,))
    assert np.array_equal(a.best_cost, b.best_cost)
    assert np.all(np.diff(a.best_cost) <= 1e-12)  # elitism: the best never gets worse on fixed data
    assert a.best_cost[-1] < a.best_cost[0]
    assert set(a.snapshots) == {0, 5, 15}
    # The saved best system reproduces the best cost.
    pred = a.system(X)
    assert np.mean((pred - t) ** 2) == pytest.approx(a.best_cost[-1], rel=1e-9)


def test_hybrid_beats_pure_ga_on_the_same_budget():
    # On four inputs (four lags, lead 2): 20 generations give the
    # hybrid less than half the pure GA's cost (on six inputs 0.6 of it, a smaller gap).
    four = RegressorSpec((0, 1, 2, 3), (), "differences", wrap=True, lead=2)
    X, t = _data(four)
    base = IdentifierConfig(regressor=four, consequent="constant", n_rules=20, init_width=0.5)
    from dataclasses import replace

    ga = identify(X, t, replace(base, mode="ga"), 1, 20, snapshot_at=())
    hy = identify(X, t, replace(base, mode="hybrid"), 1, 20, snapshot_at=())
    assert hy.best_cost[-1] < 0.5 * ga.best_cost[-1]


@pytest.mark.parametrize(
    "spec",
    [
        PAPER_REGRESSOR,
        DEFAULT_REGRESSOR,
        RegressorSpec((0, 1, 2), (2, 5), "lags", wrap=True),
        RegressorSpec((0, 1, 2, 3, 4), (3,), "differences", wrap=False),
    ],
)
def test_scalar_regressor_row_equals_the_array_path_bit_for_bit(spec):
    """One index (the online loop's calls) takes a Python-float path; it must equal the rows of
    the vectorized path exactly, including angles at the wrap boundary and negative indices."""
    rng = np.random.default_rng(4)
    y = np.cumsum(rng.normal(0, 0.7, 300))
    y[[40, 41, 42]] = [np.pi, -np.pi, 3 * np.pi]
    u = rng.normal(0, 3, 300)
    for dt in (0.05, np.float64(0.01)):
        for k in [spec.max_lag, 40, 41, 42, 43, 299, -1, *rng.integers(spec.max_lag, 300, 50)]:
            one = regressor_rows(y, u, k, spec, dt)
            ref = regressor_rows(y, u, np.array([k]), spec, dt)[0]
            assert one.shape == (spec.n_inputs,) and one.dtype == np.float64
            np.testing.assert_array_equal(one, ref)
    with pytest.raises(IndexError):
        regressor_rows(y, u, 300, spec, 0.05)


def _fields(obj):
    from dataclasses import fields

    return {f.name: getattr(obj, f.name) for f in fields(obj)}


@pytest.mark.parametrize("consequent", ["linear", "constant"])
def test_best_system_fast_path_equals_the_validating_constructor(consequent):
    """From the second call on, best_system fills the system without the constructor's checks:
    it must give the same class and fields (read-only copies) as the validating path, and genes
    that fail the checks must still raise its error."""
    from dataclasses import replace

    from genfuzzy.genetic import GAState
    from genfuzzy.identification import Identifier

    cfg = IdentifierConfig(consequent=consequent)
    X, t = _data(cfg.regressor)
    result = identify(X, t, cfg, 3, 2, snapshot_at=())
    ident = Identifier(cfg, result.scaling, result.state)
    first = ident.best_system()
    for state in (result.state, replace(result.state, genes=result.state.genes[::-1].copy())):
        ident.state = state
        fast = ident.best_system()
        slow = cfg.system(state.best_genes, ident.scaling, output_name=fast.output_name)
        assert type(fast) is type(slow) is type(first)
        got, want = _fields(fast), _fields(slow)
        assert got.keys() == want.keys()
        for name, value in want.items():
            if isinstance(value, np.ndarray):
                assert np.array_equal(got[name], value) and not got[name].flags.writeable, name
                assert not np.shares_memory(got[name], state.genes), name
            else:
                assert got[name] == value, name
        np.testing.assert_array_equal(fast(X[:50]), slow(X[:50]))
    bad = result.state.genes.copy()
    bad[:, cfg.n_rules * cfg.n_inputs] = 0.0  # first width of every chromosome
    ident.state = GAState(**{**_fields(result.state), "genes": bad})
    with pytest.raises(ValueError, match="widths must be positive"):
        ident.best_system()


@pytest.mark.parametrize("consequent", ["linear", "constant"])
def test_best_output_equals_the_best_systems_evaluation(consequent):
    """The online controller's query without building the system: bit for bit the system's
    output and unfired flag, on the data's rows and on rows far outside every rule."""
    from genfuzzy.genetic import GAState
    from genfuzzy.identification import Identifier

    cfg = IdentifierConfig(consequent=consequent)
    X, t = _data(cfg.regressor)
    result = identify(X, t, cfg, 5, 3, snapshot_at=())
    ident = Identifier(cfg, result.scaling, result.state)
    system = ident.best_system()
    far = X[:5] + 1e3 * np.abs(X[:5]).max()
    rows = np.concatenate([X[:200], far])
    unfired_seen = False
    for x in rows:
        want, want_unfired = system.evaluate(x[None, :], return_unfired=True)
        got, got_unfired = ident.best_output(ident.scaling.apply(x))
        assert got == float(want[0]) and got_unfired == bool(want_unfired[0])
        unfired_seen |= got_unfired
    assert unfired_seen
    # a new state (another best chromosome) is decoded afresh, not served from the last one's
    cost = result.state.cost.copy()
    cost[np.argsort(cost)[1]] = -1.0
    ident.state = GAState(**{**_fields(result.state), "cost": cost})
    other = ident.best_system()
    want = other.evaluate(X[:20])
    got = [ident.best_output(ident.scaling.apply(x))[0] for x in X[:20]]
    assert np.array_equal(got, want) and not np.array_equal(want, system.evaluate(X[:20]))


@pytest.mark.parametrize("consequent", ["linear", "constant"])
def test_with_consequents_is_encode_of_the_genes_own_antecedents(consequent):
    """Replacing the consequents in place of the genes equals decoding, swapping them and
    encoding again, bit for bit; the genes given are not changed."""
    cfg = IdentifierConfig(consequent=consequent, n_rules=4)
    rng = np.random.default_rng(2)
    genes = rng.normal(size=(5, cfg.n_genes))
    keep = genes.copy()
    c, w, _, a = cfg.decode(genes)
    y2 = rng.normal(size=(5, cfg.n_rules))
    a2 = None if a is None else rng.normal(size=a.shape)
    got = cfg.with_consequents(genes, y2, a2)
    np.testing.assert_array_equal(got, cfg.encode(c, w, y2, a2))
    np.testing.assert_array_equal(genes, keep)


def test_slope_ridge_reaches_the_least_squares(monkeypatch):
    """``identifier.slope_ridge`` from a scenario file is the factor evaluate_genes hands to the
    least squares (whose result against a dense oracle is tested in test_consequents)."""
    from dataclasses import replace

    import genfuzzy.identification as ident_mod
    from genfuzzy.scenarios import scenario_from_mapping

    cfg = scenario_from_mapping({"identifier": {"slope_ridge": 0.1}}).loop.identifier
    assert cfg.slope_ridge == 0.1
    rng = np.random.default_rng(5)
    X = rng.uniform(0, 1, (120, cfg.n_inputs))
    t = 10 * np.sin(3 * X[:, 0]) + 4 * X[:, 1] * X[:, 2]
    genes = initial_population(cfg, X, t, rng)
    cost_one, _, _ = ident_mod.evaluate_genes(genes, X, t, replace(cfg, slope_ridge=1.0))
    seen = []
    original = ident_mod.fit_linear

    def spy(*args, **kwargs):
        seen.append(args[8])
        return original(*args, **kwargs)

    monkeypatch.setattr(ident_mod, "fit_linear", spy)
    cost_low, _, _ = ident_mod.evaluate_genes(genes, X, t, cfg)
    assert seen == [0.1]
    assert not np.array_equal(cost_low, cost_one)


def _screen_case(full_fits, weighted=True, seed=7):
    """One online-style generation (``moved``) of the default identifier on a 200-row window."""
    from genfuzzy.identification import Identifier

    cfg = IdentifierConfig()
    X, t = _data(cfg.regressor, duration=20.0)
    result = identify(X, t, cfg, 3, 2, snapshot_at=())
    ident = Identifier(cfg, result.scaling, result.state)
    Xn, tw = ident.scaling.apply(X[-200:]), t[-200:]
    weights = np.linspace(0.5, 1.0, 200) if weighted else None
    _, _, y0, a0 = cfg.decode(ident.state.best_genes)
    ident.generation(
        Xn, tw, np.random.default_rng(seed), moved=True, weights=weights, prior=(y0, a0), full_fits=full_fits
    )
    return cfg, ident.state, Xn, tw, weights


@pytest.mark.parametrize("weighted", [False, True])
def test_screened_generation_costs_are_the_costs_of_the_genes(weighted):
    """Screened children (outputs fitted with their slopes held) and fully fitted ones alike:
    every chromosome's cost is the weighted mean squared error of the model its genes encode,
    evaluated on the window by the fuzzy system itself (an oracle independent of both fits)."""
    from genfuzzy.fuzzy import evaluate_linear

    cfg, state, Xn, tw, weights = _screen_case(4, weighted)
    c, w, y, a = cfg.decode(state.genes)
    pred = evaluate_linear(c, w, y, a, Xn)
    wts = np.ones(tw.size) if weights is None else weights
    mse = ((pred - tw) ** 2) @ wts / wts.sum()
    fresh = np.isfinite(state.cost)
    # the screen runs in single precision: its children's costs are theirs to about 1e-5, the
    # full fits' (the survivors and 4 children) to rounding
    held = np.zeros(fresh.size, dtype=bool)
    for g in _held_children(cfg, Xn, tw, weights, 4)[0]:
        held |= (state.genes == g).all(axis=1)
    assert held.sum() >= 30
    np.testing.assert_allclose(state.cost[fresh & held], mse[fresh & held], rtol=1e-4)
    np.testing.assert_allclose(state.cost[fresh & ~held], mse[fresh & ~held], rtol=1e-9)


def _held_children(cfg, Xn, tw, weights, k):
    """The genes and screen costs of :func:`_screen_case`'s children not fully fitted."""
    from genfuzzy.consequents import fit_outputs_given_slopes
    from genfuzzy.genetic import ask

    X, t = _data(cfg.regressor, duration=20.0)
    result = identify(X, t, cfg, 3, 2, snapshot_at=())
    children = ask(result.state, cfg.ga, np.random.default_rng(7))
    c, w, y, a = cfg.decode(children)
    _, _, y0, _ = cfg.decode(result.state.best_genes)
    y_held, screen, _ = fit_outputs_given_slopes(
        c, w, np.broadcast_to(y0, y.shape), a, Xn, tw, cfg.ridge, weights, single=True
    )
    rest = np.argsort(screen, kind="stable")[k:]
    return cfg.encode(c[rest], w[rest], y_held[rest], a[rest]), screen[rest]


def test_screened_generation_fits_the_cheapest_screens_and_all_is_the_full_fit():
    """full_fits >= children is the unscreened generation bit for bit; with fewer, the children
    fully fitted are those of the cheapest screen, and a screened child's outputs are the held-
    slopes fit of its genes (its slopes untouched)."""

    _, every, *_ = _screen_case(None)
    _, forty, *_ = _screen_case(40)
    assert np.array_equal(every.genes, forty.genes) and np.array_equal(every.cost, forty.cost)
    cfg, state, Xn, tw, weights = _screen_case(4)
    assert not np.array_equal(every.genes, state.genes)
    # the screened children are there, unchanged but for their outputs
    held, screen = _held_children(cfg, Xn, tw, weights, 4)
    for g, cost in zip(held, screen, strict=True):
        hit = np.flatnonzero((state.genes == g).all(axis=1))
        if hit.size:  # each held child found in the population carries its screen cost
            assert state.cost[hit[0]] == cost
    assert sum((state.genes == g).all(axis=1).any() for g in held) >= 30
