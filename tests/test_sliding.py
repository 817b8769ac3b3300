"""The online identifier's sliding least-squares sums against their definition on its window."""

import numpy as np
import pytest

from genfuzzy import online
from genfuzzy._jit import HAVE_NUMBA
from genfuzzy.consequents import linear_stats_reference
from genfuzzy.identification import ExcitationConfig, IdentifierConfig
from genfuzzy.loop import LoopConfig, _start_identifier

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="the sliding sums are the compiled path's")


def _learned(forgetting: float, detect_at: int, samples: int, sliding: bool = True):
    """An online identifier after ``samples`` learn calls on a made-up history (a detection
    forced at sample ``detect_at``), and its window's rows, targets and weights."""
    config = LoopConfig(
        duration=20.0,
        window=80,
        forgetting=forgetting,
        warm_generations=2,
        excitation=ExcitationConfig(duration=20.0),
        identifier=IdentifierConfig(n_rules=4),
    )
    rng = np.random.default_rng(3)
    old = online.OnlineIdentifier.sliding
    online.OnlineIdentifier.sliding = sliding
    try:
        ident, _ = _start_identifier(config, rng, None)
    finally:
        online.OnlineIdentifier.sliding = old
    hits = iter(k == detect_at for k in range(10**6))
    ident.detector.update = lambda innovation, cost: next(hits)
    n = samples + 20
    time = np.arange(n) * config.dt
    y = np.sin(0.7 * time) + 0.3 * np.sin(2.3 * time)
    u = 2.0 * np.cos(0.7 * time) + rng.normal(0, 0.1, n)
    ga_rng = np.random.default_rng(4)
    for k in range(samples):
        ident.learn(y, u, k + 10, k, ga_rng)
    return ident


@pytest.mark.parametrize("forgetting, detect_at", [(0.0, 10**6), (0.0, 100), (2.0, 100)])
def test_every_held_sum_is_the_sum_over_the_window_as_it_is(forgetting, detect_at):
    """After rows entered and left, a detection's discount and forgetting, every population row
    that holds sums for its antecedents holds the sums of its rules on the window's weighted
    rows, computed afresh (the rows are never passed over to keep them)."""
    ident = _learned(forgetting, detect_at, 150)
    stats = ident.stats
    genes = ident.ident.state.genes
    rows = np.flatnonzero(stats.valid(np.arange(genes.shape[0]), genes))
    assert rows.size >= ident.config.online_full_fits  # the last generation's full fits at least
    Xw, tw, weights = ident._data()
    weights = np.ones(tw.size) if weights is None else weights
    if detect_at < 150:
        assert weights.min() < 0.05  # the discount is in the window's weights
    c, w, _, _ = ident.ident.config.decode(genes[rows])
    S, Rr = linear_stats_reference(c, w, Xw, tw, weights, stats.center)
    np.testing.assert_allclose(stats.S[rows], S, rtol=1e-9, atol=1e-10 * np.abs(S).max())
    np.testing.assert_allclose(stats.Rr[rows], Rr, rtol=1e-9, atol=1e-10 * np.abs(Rr).max())


def test_survivor_costs_from_sums_are_the_costs_of_their_genes():
    """The elite's costs, refitted from their sums, are the weighted mean squared errors of the
    models their genes encode on the window (the fuzzy system itself as the oracle)."""
    from genfuzzy.fuzzy import evaluate_linear

    ident = _learned(2.0, 30, 120)
    state = ident.ident.state
    cfg = ident.ident.config
    Xw, tw, weights = ident._data()
    c, w, y, a = cfg.decode(state.genes)
    mse = ((evaluate_linear(c, w, y, a, Xw) - tw) ** 2) @ weights / weights.sum()
    elite = np.argsort(state.cost, kind="stable")[: cfg.ga.elite]
    # the last generation of the sample did not move the window: its elite's costs are current
    np.testing.assert_allclose(state.cost[elite], mse[elite], rtol=1e-7)


def test_sliding_off_passes_over_the_rows_and_learns_alike():
    """With the sums off every fit passes over the rows; the two identifiers solve the same
    problems, so their best costs agree closely while their searches have not drifted apart."""
    on = _learned(0.0, 10**6, 3)
    off = _learned(0.0, 10**6, 3, sliding=False)
    assert off.stats is None and on.stats is not None
    np.testing.assert_allclose(on.ident.state.best_cost, off.ident.state.best_cost, rtol=1e-6)


def test_prepare_leaves_the_identifier_and_its_learning_as_they_were():
    """:meth:`~genfuzzy.online.OnlineIdentifier.prepare` (run once by the loop before the first
    sample) learns on a copy: the identifier pickles to the same bytes after it, and learns
    the same genes afterwards as one prepared once only."""
    import pickle

    config = LoopConfig(
        duration=20.0,
        window=80,
        warm_generations=2,
        excitation=ExcitationConfig(duration=20.0),
        identifier=IdentifierConfig(n_rules=4),
    )
    once, _ = _start_identifier(config, np.random.default_rng(3), None)
    again, _ = _start_identifier(config, np.random.default_rng(3), None)
    before = pickle.dumps(again)
    again.prepare()
    again.prepare()
    assert pickle.dumps(again) == before
    X, t = once.window.view()
    for k in range(4):
        for ident, g in ((once, np.random.default_rng(k)), (again, np.random.default_rng(k))):
            ident.learn_row(X[k].copy(), float(t[k]), k, g)
    np.testing.assert_array_equal(once.ident.state.genes, again.ident.state.genes)
    np.testing.assert_array_equal(once.ident.state.cost, again.ident.state.cost)
