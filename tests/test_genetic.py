"""Tests of the real-coded simple GA (genfuzzy.genetic); every numerical check has an oracle."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from genfuzzy.genetic import (
    GAConfig,
    GAState,
    ask,
    ask_reference,
    cost_to_weight,
    init_state,
    intermediate_crossover,
    minimize,
    mutate,
    reevaluate,
    roulette_select,
    tell,
    tournament_select,
)

# --------------------------------------------------------------------------------------------------
# helpers


def binomial_tolerance(n: int, p: float, k: float = 5.0) -> float:
    """``k`` standard deviations of a binomial proportion over ``n`` trials."""
    return k * np.sqrt(p * (1.0 - p) / n)


def random_state(config: GAConfig, n_genes: int, seed: int = 0, **kwargs) -> GAState:
    rng = np.random.default_rng(seed)
    genes = rng.uniform(-1.0, 1.0, (config.population, n_genes))
    cost = rng.uniform(0.0, 10.0, config.population)
    kwargs.setdefault("sigma", 0.1)
    return init_state(genes, cost, config, **kwargs)


def sphere(x):
    return np.sum(x**2, axis=1)


ROSENBROCK_SHIFT = np.array([1.5, -2.0, 0.5, 2.5, -1.0])


def shifted_rosenbrock(x):
    # minimum 0 at x = ROSENBROCK_SHIFT
    z = x - ROSENBROCK_SHIFT + 1.0
    return np.sum(100.0 * (z[:, 1:] - z[:, :-1] ** 2) ** 2 + (1.0 - z[:, :-1]) ** 2, axis=1)


def rastrigin(x):
    return 10.0 * x.shape[1] + np.sum(x**2 - 10.0 * np.cos(2.0 * np.pi * x), axis=1)


def run_benchmark(f, n_genes, config, seed, generations, sigma):
    rng = np.random.default_rng(seed)
    genes0 = rng.uniform(-5.0, 5.0, (config.population, n_genes))
    return minimize(f, genes0, config, rng, generations, sigma, -5.0, 5.0)


# --------------------------------------------------------------------------------------------------
# configuration


def test_paper_preset_has_the_printed_values():
    c = GAConfig.paper()
    assert (c.population, c.elite, c.children) == (50, 10, 40)
    assert (c.selection, c.weighting) == ("roulette", "inverse")
    assert (c.alpha_low, c.alpha_high, c.alpha_per) == (-1.1, 1.1, "child")
    assert (c.mutation_rate, c.mutation_per, c.mutation_distribution) == (0.3, "child", "gaussian")
    assert c.mutation_scale == 1.0


def test_default_preset_is_the_field_defaults():
    assert GAConfig.default() == GAConfig()
    c = GAConfig.default()
    assert (c.population, c.elite, c.selection, c.weighting) == (50, 10, "roulette", "rank")
    assert (c.alpha_low, c.alpha_high, c.alpha_per) == (-0.25, 1.25, "gene")
    assert (c.mutation_rate, c.mutation_per, c.mutation_scale) == (0.3, "gene_sqrt", 1.0)


def test_preset_by_name():
    assert GAConfig.preset("paper") == GAConfig.paper()
    assert GAConfig.preset("default") == GAConfig.default()
    with pytest.raises(ValueError, match="GA preset must be one of 'paper', 'default'; got 'fast'"):
        GAConfig.preset("fast")


def test_from_mapping_overrides_a_preset_and_rejects_unknown_keys():
    c = GAConfig.from_mapping({"preset": "paper", "mutation_rate": 0.1})
    assert c == dataclasses.replace(GAConfig.paper(), mutation_rate=0.1)
    assert GAConfig.from_mapping({"elite": 5}) == dataclasses.replace(GAConfig(), elite=5)
    with pytest.raises(ValueError, match="unknown GA setting 'mutation_prob'"):
        GAConfig.from_mapping({"mutation_prob": 0.1})
    with pytest.raises(ValueError, match="mutation_rate must be in"):
        GAConfig.from_mapping({"mutation_rate": 2})


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"population": 1}, r"population must be >= 2; got 1"),
        ({"population": 50.0}, r"population must be an integer"),
        ({"population": True}, r"population must be an integer"),
        ({"elite": 0}, r"elite must satisfy 1 <= elite < population = 50; got 0"),
        ({"elite": 50}, r"elite must satisfy 1 <= elite < population = 50; got 50"),
        ({"selection": "rank"}, r"selection must be one of 'roulette', 'tournament'; got 'rank'"),
        ({"weighting": "linear"}, r"weighting must be one of 'inverse', 'inverse_relative', 'rank'"),
        ({"tournament_size": 0}, r"tournament_size must be >= 1"),
        ({"alpha_low": 2.0}, r"alpha_low must be <= alpha_high"),
        ({"alpha_high": np.inf}, r"alpha_high must be finite"),
        ({"alpha_low": "0"}, r"alpha_low must be a real number"),
        ({"alpha_per": "pair"}, r"alpha_per must be one of 'gene', 'child', 'generation'"),
        ({"mutation_rate": -0.1}, r"mutation_rate must be in \[0, 1\]; got -0.1"),
        ({"mutation_rate": 1.5}, r"mutation_rate must be in \[0, 1\]; got 1.5"),
        ({"mutation_per": "chromosome"}, r"mutation_per must be one of 'gene', 'gene_sqrt', 'child'"),
        ({"mutation_scale": -1.0}, r"mutation_scale must be >= 0"),
        ({"mutation_distribution": "cauchy"}, r"mutation_distribution must be one of 'gaussian', 'uniform'"),
    ],
)
def test_config_validation(changes, message):
    with pytest.raises(ValueError, match=message):
        GAConfig(**changes)


def test_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        GAConfig().population = 10


# --------------------------------------------------------------------------------------------------
# init_state and the best individual


def test_init_state_validates_shapes_and_bounds():
    c = GAConfig()
    genes = np.zeros((50, 3))
    cost = np.zeros(50)
    with pytest.raises(
        ValueError, match=r"genes0 must have shape \(population=50, G >= 1\); got shape \(40, 3\)"
    ):
        init_state(np.zeros((40, 3)), cost, c, sigma=1.0)
    with pytest.raises(ValueError, match=r"cost0 must have shape \(50,\)"):
        init_state(genes, np.zeros(49), c, sigma=1.0)
    with pytest.raises(ValueError, match=r"sigma must have shape \(3,\)"):
        init_state(genes, cost, c, sigma=np.ones(4))
    with pytest.raises(ValueError, match="sigma must be finite and >= 0"):
        init_state(genes, cost, c, sigma=-1.0)
    with pytest.raises(ValueError, match="lower <= upper"):
        init_state(genes, cost, c, sigma=1.0, lower=1.0, upper=0.0)
    with pytest.raises(ValueError, match=r"genes0 must lie inside \[lower, upper\]"):
        init_state(genes, cost, c, sigma=1.0, lower=[-1.0, 0.5, -1.0])
    state = init_state(genes, cost, c, sigma=[0.1, 0.2, 0.3], lower=[-1.0, 0.0, -np.inf])
    np.testing.assert_array_equal(state.sigma, [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(state.lower, [-1.0, 0.0, -np.inf])
    np.testing.assert_array_equal(state.upper, [np.inf] * 3)
    assert (state.generation, state.evaluations) == (0, 50)


def test_state_arrays_are_read_only_copies():
    genes = np.zeros((50, 2))
    state = init_state(genes, np.zeros(50), GAConfig(), sigma=1.0)
    genes[0, 0] = 5.0
    assert state.genes[0, 0] == 0.0
    with pytest.raises(ValueError):
        state.genes[0, 0] = 1.0


def test_non_finite_costs_never_become_best():
    cost = np.array([np.nan, np.inf, 3.0, -np.inf, 2.0, np.nan] + [5.0] * 44)
    state = init_state(np.arange(100.0).reshape(50, 2), cost, GAConfig(), sigma=1.0)
    assert state.best_index == 4
    assert state.best_cost == 2.0
    np.testing.assert_array_equal(state.best_genes, [8.0, 9.0])
    all_bad = init_state(np.zeros((50, 2)), np.full(50, np.nan), GAConfig(), sigma=1.0)
    assert all_bad.best_index == 0


# --------------------------------------------------------------------------------------------------
# operators


def test_cost_to_weight_closed_forms():
    cost = np.array([0.0, 1.0, 3.0, np.nan, np.inf, 1.0])
    np.testing.assert_allclose(
        cost_to_weight(cost, "inverse"), [1.0, 0.5, 0.25, 0.0, 0.0, 0.5], rtol=0, atol=0
    )
    # c_ref = smallest positive finite cost = 1
    np.testing.assert_array_equal(cost_to_weight(cost, "inverse_relative"), [1.0, 0.5, 0.25, 0.0, 0.0, 0.5])
    np.testing.assert_array_equal(cost_to_weight(2.0 * cost, "inverse_relative"), [1.0, 0.5, 0.25, 0, 0, 0.5])
    # F = 4 finite; ranks 0, 1.5, 3, -, -, 1.5 (the tie at 1.0 shares ranks 1 and 2)
    np.testing.assert_array_equal(cost_to_weight(cost, "rank"), [4.0, 2.5, 1.0, 0.0, 0.0, 2.5])
    np.testing.assert_array_equal(cost_to_weight(np.array([5.0, -1.0, 2.0]), "rank"), [1.0, 3.0, 2.0])
    np.testing.assert_array_equal(cost_to_weight(np.zeros(3), "inverse_relative"), [1.0, 1.0, 1.0])
    np.testing.assert_array_equal(cost_to_weight(np.array([np.nan, np.inf]), "rank"), [1.0, 1.0])
    with pytest.raises(ValueError, match="weighting 'inverse' needs costs >= 0"):
        cost_to_weight(np.array([1.0, -2.0]), "inverse")
    with pytest.raises(ValueError, match="weighting must be one of"):
        cost_to_weight(np.array([1.0]), "fitness")


def test_rank_weights_are_scale_invariant_and_monotone():
    rng = np.random.default_rng(3)
    cost = rng.exponential(size=50)
    w = cost_to_weight(cost, "rank")
    np.testing.assert_array_equal(w, cost_to_weight(1e-6 * cost, "rank"))
    order = np.argsort(cost)
    np.testing.assert_array_equal(w[order], np.arange(50, 0, -1))


def test_roulette_frequencies_match_probabilities():
    weights = np.array([1.0, 2.0, 0.0, 3.0, 4.0, 0.5])
    p = weights / weights.sum()
    n = 200_000
    index = roulette_select(weights, n, np.random.default_rng(11))
    assert index.shape == (n,)
    freq = np.bincount(index, minlength=weights.size) / n
    assert freq[2] == 0.0
    for k in range(weights.size):
        assert abs(freq[k] - p[k]) <= binomial_tolerance(n, p[k]) + 1e-12, k


class _MaxUniform:
    """A stand-in Generator whose uniforms are the largest double below 1."""

    def random(self, n):
        return np.full(n, np.nextafter(1.0, 0.0))


def test_roulette_never_returns_a_trailing_zero_weight():
    weights = np.array([0.1, 0.7, 0.2, 0.0, 0.0])
    assert set(roulette_select(weights, 10, _MaxUniform())) == {2}


def test_roulette_rejects_bad_weights():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="positive sum"):
        roulette_select(np.zeros(3), 5, rng)
    with pytest.raises(ValueError, match="finite values >= 0"):
        roulette_select(np.array([1.0, np.nan]), 5, rng)
    with pytest.raises(ValueError, match="finite values >= 0"):
        roulette_select(np.array([1.0, -1.0]), 5, rng)


def test_tournament_of_two_matches_its_closed_form():
    # Distinct finite costs, F = 5: rank r (0 = best) wins with P = ((F - r)^2 - (F - r - 1)^2) / F^2.
    cost = np.array([3.0, np.nan, 1.0, 4.0, np.inf, 0.5, 2.0])
    n = 200_000
    index = tournament_select(cost, n, 2, np.random.default_rng(5))
    freq = np.bincount(index, minlength=cost.size) / n
    assert freq[1] == 0.0 and freq[4] == 0.0
    rank = {5: 0, 2: 1, 6: 2, 0: 3, 3: 4}
    for k, r in rank.items():
        p = ((5 - r) ** 2 - (4 - r) ** 2) / 25
        assert abs(freq[k] - p) <= binomial_tolerance(n, p), k


def test_crossover_with_fixed_alpha_is_the_closed_form():
    rng = np.random.default_rng(0)
    p1 = rng.normal(size=(7, 4))
    p2 = rng.normal(size=(7, 4))
    for per in ("gene", "child", "generation"):
        for a in (-1.1, 0.0, 0.3, 1.0, 1.25):
            child = intermediate_crossover(p1, p2, a, a, per, rng)
            np.testing.assert_array_equal(child, p1 + a * (p2 - p1))
    np.testing.assert_array_equal(intermediate_crossover(p1, p2, 0.0, 0.0, "gene", rng), p1)
    np.testing.assert_allclose(intermediate_crossover(p1, p2, 1.0, 1.0, "gene", rng), p2, rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    ("per", "distinct_per_row", "distinct_total"), [("gene", 5, 30), ("child", 1, 6), ("generation", 1, 1)]
)
def test_crossover_alpha_shapes(per, distinct_per_row, distinct_total):
    p1 = np.zeros((6, 5))
    p2 = np.ones((6, 5))  # child = alpha exactly
    alpha = intermediate_crossover(p1, p2, -0.25, 1.25, per, np.random.default_rng(1))
    assert alpha.shape == (6, 5)
    assert all(np.unique(row).size == distinct_per_row for row in alpha)
    assert np.unique(alpha).size == distinct_total
    assert alpha.min() >= -0.25 and alpha.max() < 1.25
    with pytest.raises(ValueError, match="alpha_per must be one of"):
        intermediate_crossover(p1, p2, 0.0, 1.0, "pair", np.random.default_rng(1))


@pytest.mark.parametrize(
    ("per", "rate", "n_genes"), [("gene", 0.3, 8), ("gene", 0.05, 8), ("gene_sqrt", 0.3, 16)]
)
def test_per_gene_mutation_frequency(per, rate, n_genes):
    n = 25_000
    children = np.zeros((n, n_genes))
    out = mutate(children, np.ones(n_genes), rate, per, "gaussian", np.random.default_rng(2))
    p = rate if per == "gene" else rate / np.sqrt(n_genes)
    hit = out != 0.0
    trials = n * n_genes
    assert abs(hit.mean() - p) <= binomial_tolerance(trials, p)
    # genes are hit independently: per-column frequencies all agree
    assert np.all(np.abs(hit.mean(axis=0) - p) <= binomial_tolerance(n, p))


def test_per_child_mutation_hits_whole_children():
    n, n_genes, rate = 100_000, 6, 0.3
    out = mutate(
        np.zeros((n, n_genes)), np.ones(n_genes), rate, "child", "gaussian", np.random.default_rng(3)
    )
    hit = out != 0.0
    rows = hit.any(axis=1)
    np.testing.assert_array_equal(hit, np.repeat(rows[:, None], n_genes, axis=1))
    assert abs(rows.mean() - rate) <= binomial_tolerance(n, rate)


def test_mutation_noise_distributions_and_sigma():
    n = 100_000
    sigma = np.array([0.0, 0.5, 2.0])
    gauss = mutate(np.ones((n, 3)), sigma, 1.0, "gene", "gaussian", np.random.default_rng(4)) - 1.0
    np.testing.assert_array_equal(gauss[:, 0], 0.0)
    # sample std of n normals: relative standard error 1 / sqrt(2n)
    np.testing.assert_allclose(gauss[:, 1:].std(axis=0), sigma[1:], rtol=5 / np.sqrt(2 * n))
    unif = mutate(np.ones((n, 3)), sigma, 1.0, "gene", "uniform", np.random.default_rng(4)) - 1.0
    assert np.all(np.abs(unif) <= sigma)
    # U(-s, s) has std s / sqrt(3)
    np.testing.assert_allclose(unif[:, 1:].std(axis=0), sigma[1:] / np.sqrt(3), rtol=0.01)
    np.testing.assert_array_equal(
        mutate(np.ones((5, 3)), sigma, 0.0, "gene", "gaussian", np.random.default_rng(4)), 1.0
    )


def test_mutate_returns_a_new_array_and_validates():
    children = np.zeros((4, 3))
    out = mutate(children, np.ones(3), 1.0, "gene", "gaussian", np.random.default_rng(0))
    assert out is not children and np.all(children == 0.0)
    with pytest.raises(ValueError, match="mutation_per must be one of"):
        mutate(children, np.ones(3), 0.5, "row", "gaussian", np.random.default_rng(0))
    with pytest.raises(ValueError, match="mutation_distribution must be one of"):
        mutate(children, np.ones(3), 0.5, "gene", "cauchy", np.random.default_rng(0))


# --------------------------------------------------------------------------------------------------
# ask / tell


def test_ask_shape_purity_and_bounds():
    config = dataclasses.replace(
        GAConfig(), mutation_per="gene", mutation_rate=1.0, alpha_low=-1.1, alpha_high=2.0
    )
    lower = np.array([-1.0, 0.0, -np.inf, 0.2])
    upper = np.array([1.0, np.inf, 0.0, 0.3])
    rng = np.random.default_rng(0)
    genes = np.clip(rng.uniform(-1, 1, (50, 4)), lower, upper)
    state = init_state(genes, rng.random(50), config, sigma=10.0, lower=lower, upper=upper)
    before = (state.genes.copy(), state.cost.copy())
    children = ask(state, config, np.random.default_rng(1))
    assert children.shape == (40, 4)
    np.testing.assert_array_equal(state.genes, before[0])
    np.testing.assert_array_equal(state.cost, before[1])
    assert np.all(children >= lower) and np.all(children <= upper)
    # the huge mutations push many genes to the bounds exactly
    assert np.any(children[:, 0] == 1.0) and np.any(children[:, 0] == -1.0)
    assert np.any(children[:, 1] == 0.0) and np.any(children[:, 3] == 0.3)


@pytest.mark.parametrize("alpha_per", ["gene", "child", "generation"])
@pytest.mark.parametrize(
    "mutation", [("gene", 0.3), ("gene_sqrt", 0.3), ("child", 0.5), ("gene", 1.0), ("gene", 0.0)]
)
@pytest.mark.parametrize("distribution", ["gaussian", "uniform"])
@pytest.mark.parametrize(
    "selection",
    [("roulette", "inverse"), ("roulette", "inverse_relative"), ("roulette", "rank"), ("tournament", "rank")],
)
def test_compiled_ask_equals_numpy_operators_bit_for_bit(alpha_per, mutation, distribution, selection):
    """The compiled crossover/mutation/clip pass draws and computes exactly what the NumPy
    operators do: the same children and the same generator state afterwards."""
    per, rate = mutation
    config = GAConfig(
        selection=selection[0],
        weighting=selection[1],
        alpha_per=alpha_per,
        mutation_per=per,
        mutation_rate=rate,
        mutation_distribution=distribution,
        mutation_scale=3.0,
    )
    lower = np.full(37, -0.9)
    upper = np.full(37, 0.95)
    lower[:5] = -np.inf
    state = random_state(config, 37, seed=5, sigma=np.linspace(0.0, 0.5, 37), lower=-1.0, upper=1.0)
    state = dataclasses.replace(state, lower=lower, upper=upper)
    cost = state.cost.copy()
    cost[[3, 9]] = [np.inf, np.nan]
    cost[[4, 5, 11]] = cost[6]  # ties share their rank
    cost[12] = 0.0
    state = reevaluate(state, cost)
    for seed in range(3):
        rng_a, rng_b = np.random.default_rng(seed), np.random.default_rng(seed)
        fast = ask(state, config, rng_a)
        slow = ask_reference(state, config, rng_b)
        assert fast.shape == slow.shape == (config.children, 37)
        np.testing.assert_array_equal(fast, slow)
        assert rng_a.bit_generator.state == rng_b.bit_generator.state


@pytest.mark.parametrize("selection", ["roulette", "tournament"])
@pytest.mark.parametrize("weighting", ["inverse", "inverse_relative", "rank"])
@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_non_finite_costs_are_never_selected(selection, weighting, alpha):
    # With alpha fixed and no mutation, a child is a copy of one parent (p1 for 0, p2 for 1),
    # so each child's row tells which individual was selected.
    config = GAConfig(
        selection=selection, weighting=weighting, alpha_low=alpha, alpha_high=alpha, mutation_rate=0.0
    )
    genes = np.arange(50.0)[:, None] * np.ones((1, 3))
    cost = np.linspace(0.0, 5.0, 50)
    bad = np.array([0, 3, 17, 49])
    cost[bad] = [np.nan, np.inf, np.nan, np.inf]
    state = init_state(genes, cost, config, sigma=1.0)
    rng = np.random.default_rng(7)
    chosen = np.concatenate([ask(state, config, rng)[:, 0] for _ in range(250)])
    assert not np.isin(chosen, bad).any()
    np.testing.assert_array_equal(chosen, np.round(chosen))


def test_tell_keeps_elites_bitwise_and_replaces_the_weakest():
    config = GAConfig(population=8, elite=3)
    rng = np.random.default_rng(0)
    genes = rng.normal(size=(8, 4))
    cost = np.array([5.0, np.nan, 1.0, 7.0, 0.5, np.inf, 1.0, 2.0])
    state = init_state(genes, cost, config, sigma=1.0)
    children = rng.normal(size=(5, 4))
    children_cost = np.array([10.0, 11.0, 12.0, 13.0, 14.0])
    new = tell(state, children, children_cost, config)
    elite = [4, 2, 6]  # costs 0.5, 1.0, 1.0 (tie: lower row first)
    np.testing.assert_array_equal(new.genes[elite], state.genes[elite])
    np.testing.assert_array_equal(new.cost[elite], state.cost[elite])
    # weakest in cost order: 7 (2.0), 0 (5.0), 3 (7.0), 5 (inf), 1 (NaN)
    np.testing.assert_array_equal(new.genes[[7, 0, 3, 5, 1]], children)
    np.testing.assert_array_equal(new.cost[[7, 0, 3, 5, 1]], children_cost)
    assert (new.generation, new.evaluations) == (1, 8 + 5)
    assert new.best_index == 4
    # the old state is untouched
    np.testing.assert_array_equal(state.genes, genes)


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.one_of(st.floats(0.0, 1e6), st.just(np.nan), st.just(np.inf)), min_size=12, max_size=12),
    st.integers(1, 11),
)
def test_tell_elites_are_the_cheapest(cost, elite):
    config = GAConfig(population=12, elite=elite)
    cost = np.array(cost)
    state = init_state(np.arange(24.0).reshape(12, 2), cost, config, sigma=1.0)
    new = tell(state, np.full((12 - elite, 2), -1.0), np.full(12 - elite, np.nan), config)
    kept = np.flatnonzero(new.genes[:, 0] >= 0)
    assert kept.size == elite
    # the kept costs are the `elite` smallest, in numpy's order (finite, then inf, then NaN)
    np.testing.assert_array_equal(np.sort(cost[kept]), np.sort(cost)[:elite])


def test_tell_validates_shapes():
    config = GAConfig()
    state = random_state(config, 3)
    with pytest.raises(ValueError, match=r"children must have shape \(population - elite=40, G=3\)"):
        tell(state, np.zeros((39, 3)), np.zeros(39), config)
    with pytest.raises(ValueError, match=r"children_cost must have shape \(40,\)"):
        tell(state, np.zeros((40, 3)), np.zeros(41), config)
    with pytest.raises(ValueError, match="state has 50 chromosomes but config.population = 20"):
        tell(state, np.zeros((10, 3)), np.zeros(10), GAConfig(population=20))


def test_reevaluate_replaces_all_costs():
    state = random_state(GAConfig(), 3)
    cost = np.linspace(1.0, 2.0, 50)
    new = reevaluate(state, cost)
    np.testing.assert_array_equal(new.cost, cost)
    np.testing.assert_array_equal(new.genes, state.genes)
    assert (new.generation, new.evaluations) == (state.generation, state.evaluations + 50)
    with pytest.raises(ValueError, match=r"cost must have shape \(50,\)"):
        reevaluate(state, np.zeros(49))


# --------------------------------------------------------------------------------------------------
# whole runs


@pytest.mark.parametrize("preset", ["default", "paper"])
def test_same_seed_same_run_different_seed_different_run(preset):
    config = GAConfig.preset(preset)

    def run(seed):
        states = []
        rng = np.random.default_rng(seed)
        genes0 = rng.uniform(-5.0, 5.0, (50, 6))
        state = init_state(genes0, rastrigin(genes0), config, sigma=0.5, lower=-5.0, upper=5.0)
        for _ in range(50):
            children = ask(state, config, rng)
            state = tell(state, children, rastrigin(children), config)
            states.append(state)
        return states

    a, b, c = run(42), run(42), run(43)
    assert all(
        np.array_equal(x.genes, y.genes) and np.array_equal(x.cost, y.cost) for x, y in zip(a, b, strict=True)
    )
    assert not np.array_equal(a[-1].genes, c[-1].genes)


def test_the_global_numpy_random_state_is_not_used():
    # the legacy global state is exactly what must stay untouched
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    run_benchmark(sphere, 5, GAConfig(selection="tournament"), 0, 5, 0.1)
    run_benchmark(sphere, 5, GAConfig.paper(), 0, 5, 0.1)
    np.testing.assert_array_equal(np.random.get_state()[1], before)  # noqa: NPY002


def test_minimize_history_is_the_best_cost_and_never_increases():
    seen = []
    state, history = minimize(
        sphere,
        np.random.default_rng(0).uniform(-5, 5, (50, 4)),
        GAConfig(),
        1,
        30,
        0.1,
        callback=lambda s: seen.append(s.best_cost),
    )
    assert history.shape == (31,)
    np.testing.assert_array_equal(history[1:], seen)
    assert history[-1] == state.best_cost == sphere(state.best_genes[None])[0]
    assert np.all(np.diff(history) <= 0)  # fixed cost + elitism
    assert state.generation == 30 and state.evaluations == 50 + 30 * 40


def test_minimize_callback_can_stop_the_run():
    _, history = minimize(
        sphere, np.zeros((50, 2)) + 1.0, GAConfig(), 0, 100, 0.1, callback=lambda s: s.generation == 7
    )
    assert history.shape == (8,)
    with pytest.raises(ValueError, match="generations must be >= 0"):
        minimize(sphere, np.zeros((50, 2)), GAConfig(), 0, -1, 0.1)


# Benchmark thresholds, measured on the test seeds 0-7 and on seeds 1000-1019 (28 runs each, worst
# case quoted) and asserted with margin. Initial populations U(-5, 5), bounds [-5, 5], sigma as given.
SEEDS = range(8)


@pytest.mark.parametrize("seed", SEEDS)
def test_default_solves_sphere_20d(seed):
    # sigma = 0.1: best < 1e-3 by generation 142 at the latest, at most 2.8e-4 at generation 200
    _, history = run_benchmark(sphere, 20, GAConfig.default(), seed, 200, 0.1)
    assert history[0] > 50.0
    assert history[-1] < 1e-3


@pytest.mark.parametrize("seed", SEEDS)
def test_default_solves_rastrigin_5d(seed):
    # sigma = 1 matches the spacing of Rastrigin's local minima: best < 1e-3 (the global basin) by
    # generation 158 at the latest, at most 9.0e-5 at generation 250
    _, history = run_benchmark(rastrigin, 5, GAConfig.default(), seed, 250, 1.0)
    assert history[-1] < 1e-3


@pytest.mark.parametrize("seed", SEEDS)
def test_default_on_shifted_rosenbrock_5d(seed):
    # sigma = 0.1. The per-gene operators suit this curved valley poorly: from 194 or more, the best
    # falls below 10 by generation 25 at the latest, then often stalls near the local minimum
    # (f about 3.9); at most 4.4 at generation 150. (The paper preset, per-child alpha and mutation,
    # does better here: median 1.1 at generation 150 and 0.07 at generation 600.)
    _, history = run_benchmark(shifted_rosenbrock, 5, GAConfig.default(), seed, 150, 0.1)
    assert history[0] > 100.0
    assert history[-1] < 10.0


@pytest.mark.parametrize("seed", SEEDS)
def test_paper_preset_makes_progress_on_sphere_20d(seed):
    # sigma = 0.1: best < 0.05 by generation 199 at the latest, at most 7.9e-3 at generation 300
    # (the default preset: at most 2.8e-4 at generation 200)
    _, history = run_benchmark(sphere, 20, GAConfig.paper(), seed, 300, 0.1)
    assert history[-1] < 0.05


@pytest.mark.parametrize("weighting", ["inverse", "inverse_relative", "rank"])
def test_compiled_roulette_weights_equal_cost_to_weight(weighting):
    from genfuzzy import genetic
    from genfuzzy._jit import genetic as kernels

    if not genetic.HAVE_NUMBA:
        pytest.skip("numba disabled")
    rng = np.random.default_rng(3)
    for trial in range(30):
        cost = rng.choice([0.0, 0.5, 1.0, 2.5], 17) if trial % 3 == 0 else rng.exponential(2.0, 17)
        cost[rng.integers(0, 17, trial % 4)] = rng.choice([np.inf, np.nan, -np.inf])
        if trial == 29:
            cost[:] = np.nan
        weight, negative = kernels.weights(cost, genetic.WEIGHTINGS.index(weighting))
        assert not negative
        np.testing.assert_array_equal(weight, cost_to_weight(cost, weighting))


def test_compiled_ask_rejects_negative_costs_like_cost_to_weight():
    config = GAConfig(weighting="inverse")
    state = random_state(config, 4)
    cost = state.cost.copy()
    cost[2] = -1.0
    with pytest.raises(ValueError, match="needs costs >= 0"):
        ask(reevaluate(state, cost), config, np.random.default_rng(0))


@pytest.mark.parametrize("population, elite, n_genes", [(11, 2, 37), (5, 4, 1), (50, 10, 780), (7, 1, 300)])
@pytest.mark.parametrize("alpha_per", ["gene", "child", "generation"])
@pytest.mark.parametrize("bounded", [False, True])
def test_compiled_ask_matches_the_reference_over_generations(population, elite, n_genes, alpha_per, bounded):
    """Odd numbers of selection draws, unbounded genes (no clipping pass) and other bit generators:
    children and generator state equal ask_reference's generation after generation."""
    config = GAConfig(population=population, elite=elite, weighting="inverse", alpha_per=alpha_per)
    state = random_state(config, n_genes, seed=n_genes, sigma=0.2)
    if bounded:  # tighter than the initial genes: many children are clipped
        state = dataclasses.replace(state, lower=np.full(n_genes, -0.8), upper=np.full(n_genes, 0.9))
    for make in (np.random.default_rng, lambda s: np.random.Generator(np.random.MT19937(s))):
        rng_a, rng_b = make(7), make(7)
        s = state
        for _ in range(4):
            fast = ask(s, config, rng_a)
            slow = ask_reference(s, config, rng_b)
            np.testing.assert_array_equal(fast, slow)
            np.testing.assert_array_equal(rng_a.random(3), rng_b.random(3))
            cost = np.sum(fast**2, axis=1)
            s = tell(s, fast, cost, config)


def test_tell_compiled_rows_equal_the_numpy_scatter():
    from genfuzzy import genetic
    from genfuzzy._jit import genetic as kernels

    if not genetic.HAVE_NUMBA:
        pytest.skip("numba disabled")
    rng = np.random.default_rng(4)
    genes = rng.normal(size=(12, 9))
    cost = rng.choice([0.5, 1.0, np.inf, np.nan], 12)
    children = rng.normal(size=(7, 18))[:, ::2]  # not contiguous
    children[0, 0] = np.float64(np.nan) * -1.0  # NaN bits are copied as they are
    children_cost = np.array([np.nan, 1.0, 2.0, np.inf, 0.0, -0.0, 3.0])
    replaced = np.argsort(cost, kind="stable")[5:]
    g, c = kernels.replace_rows(genes, cost, children, children_cost, replaced)
    g_ref, c_ref = genes.copy(), cost.copy()
    g_ref[replaced] = children
    c_ref[replaced] = children_cost
    np.testing.assert_array_equal(g.view(np.int64), g_ref.view(np.int64))
    np.testing.assert_array_equal(c.view(np.int64), c_ref.view(np.int64))
