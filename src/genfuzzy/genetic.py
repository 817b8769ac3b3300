"""Real-coded simple genetic algorithm with an ask/tell interface (Ali & Abd 2005, Section III).

The GA works on flat float64 gene vectors and knows nothing of fuzzy systems or plants. A population
is a ``(P, G)`` array of ``P`` chromosomes with ``G`` genes; a cost (minimized, ``>= 0``, possibly
``inf`` or ``NaN`` for a failed evaluation) is a ``(P,)`` array. One generation is

    children = ask(state, config, rng)            # (P - elite, G), pure
    state = tell(state, children, cost_fn(children), config)

The paper's operators (Section III):

* selection: roulette wheel (RWS) on a weight derived from the cost;
* recombination: intermediate crossover, eqs. (3)-(4), ``child = p1 + alpha (p2 - p1)``;
* mutation: "adding a random value to the existing chromosome", probability ``p_m = 0.3``;
* replacement: ``elite = 10`` of ``P = 50`` are kept, the ``P - elite = 40`` children replace the
  40 weakest.

Online the data window moves every sample, so the survivors' costs go stale: call
:func:`reevaluate` with fresh costs of ``state.genes`` before the next :func:`ask`.

Non-finite costs (``inf``, ``NaN``) get selection weight 0, are never selected while a finite cost
exists, are replaced first, and never become the best individual while a finite cost exists.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._jit import HAVE_NUMBA
from ._jit import genetic as _kernels

__all__ = [
    "GAConfig",
    "GAState",
    "init_state",
    "ask",
    "ask_reference",
    "tell",
    "replaced_rows",
    "reevaluate",
    "minimize",
    "cost_to_weight",
    "roulette_select",
    "tournament_select",
    "intermediate_crossover",
    "mutate",
    "SELECTIONS",
    "WEIGHTINGS",
    "ALPHA_PER",
    "MUTATION_PER",
    "MUTATION_DISTRIBUTIONS",
    "PRESETS",
]

SELECTIONS = ("roulette", "tournament")
WEIGHTINGS = ("inverse", "inverse_relative", "rank")
ALPHA_PER = ("gene", "child", "generation")
MUTATION_PER = ("gene", "gene_sqrt", "child")
MUTATION_DISTRIBUTIONS = ("gaussian", "uniform")
PRESETS = ("paper", "default")


def _check_choice(name: str, value: object, allowed: tuple[str, ...]) -> None:
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}; got {value!r}")


def _check_int(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer; got {value!r}")


def _check_real(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number; got {value!r}")
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an integer beyond float range
        finite = False
    if not finite:
        raise ValueError(f"{name} must be finite; got {value!r:.40}")


#: The largest value of each bounded GA setting (beyond them memory or steps run away).
LIMITS = {"population": 10000, "tournament_size": 10000, "alpha": 10.0, "mutation_scale": 1000.0}


def _check_limits(config) -> None:
    for name in ("population", "tournament_size", "mutation_scale"):
        if getattr(config, name) > LIMITS[name]:
            raise ValueError(f"{name} must be <= {LIMITS[name]}; got {getattr(config, name)}")
    for name in ("alpha_low", "alpha_high"):
        if abs(getattr(config, name)) > LIMITS["alpha"]:
            raise ValueError(
                f"{name} must be in [-{LIMITS['alpha']:g}, {LIMITS['alpha']:g}]; got {getattr(config, name)}"
            )


@dataclass(frozen=True)
class GAConfig:
    """Settings of the simple GA. The field defaults are the ``default`` preset.

    Parameters
    ----------
    population : int
        ``P``, chromosomes per generation, ``>= 2`` (paper: 50).
    elite : int
        Best chromosomes kept unchanged by :func:`tell`, ``1 <= elite < population`` (paper: 10).
        ``population - elite`` children replace the weakest.
    selection : {"roulette", "tournament"}
        Parent selection. ``"roulette"``: roulette wheel on :func:`cost_to_weight` weights (paper).
        ``"tournament"``: the cheapest of ``tournament_size`` uniform draws among finite costs.
    weighting : {"inverse", "inverse_relative", "rank"}
        How a cost becomes a roulette weight (roulette only), see :func:`cost_to_weight`.
    tournament_size : int
        Contestants per tournament, ``>= 1`` (tournament only; 1 is uniform random selection).
    alpha_low, alpha_high : float
        Intermediate crossover ``child = p1 + alpha (p2 - p1)``, eqs. (3)-(4), with
        ``alpha ~ U(alpha_low, alpha_high)``; ``alpha_low <= alpha_high``.
    alpha_per : {"gene", "child", "generation"}
        One ``alpha`` per gene of each child, one per child (all its genes on the same line through
        the parents), or one for all children of one :func:`ask`.
    mutation_rate : float
        Mutation probability in ``[0, 1]`` (paper: ``p_m = 0.3``), read according to
        ``mutation_per``.
    mutation_per : {"gene", "gene_sqrt", "child"}
        ``"gene"``: each gene of each child independently with probability ``mutation_rate``.
        ``"gene_sqrt"``: each gene independently with probability ``mutation_rate / sqrt(G)``, so a
        child gets about ``mutation_rate sqrt(G)`` mutated genes whatever the chromosome length.
        ``"child"``: each child with probability ``mutation_rate``; a mutated child gets noise on
        all of its genes.
    mutation_scale : float
        ``>= 0``, multiplies the per-gene step size ``sigma`` given to :func:`init_state`.
    mutation_distribution : {"gaussian", "uniform"}
        Additive noise ``N(0, (scale sigma)^2)`` or ``U(-scale sigma, scale sigma)`` per gene.
    """

    population: int = 50
    elite: int = 10
    selection: str = "roulette"
    weighting: str = "rank"
    tournament_size: int = 2
    alpha_low: float = -0.25
    alpha_high: float = 1.25
    alpha_per: str = "gene"
    mutation_rate: float = 0.3
    mutation_per: str = "gene_sqrt"
    mutation_scale: float = 1.0
    mutation_distribution: str = "gaussian"

    def __post_init__(self) -> None:
        _check_int("population", self.population)
        if self.population < 2:
            raise ValueError(f"population must be >= 2; got {self.population}")
        _check_int("elite", self.elite)
        if not 1 <= self.elite < self.population:
            raise ValueError(
                f"elite must satisfy 1 <= elite < population = {self.population}; got {self.elite}"
            )
        _check_choice("selection", self.selection, SELECTIONS)
        _check_choice("weighting", self.weighting, WEIGHTINGS)
        _check_int("tournament_size", self.tournament_size)
        if self.tournament_size < 1:
            raise ValueError(f"tournament_size must be >= 1; got {self.tournament_size}")
        _check_real("alpha_low", self.alpha_low)
        _check_real("alpha_high", self.alpha_high)
        if self.alpha_low > self.alpha_high:
            raise ValueError(
                f"alpha_low must be <= alpha_high; got alpha_low={self.alpha_low}, "
                f"alpha_high={self.alpha_high}"
            )
        _check_choice("alpha_per", self.alpha_per, ALPHA_PER)
        _check_real("mutation_rate", self.mutation_rate)
        if not 0.0 <= self.mutation_rate <= 1.0:
            raise ValueError(f"mutation_rate must be in [0, 1]; got {self.mutation_rate}")
        _check_choice("mutation_per", self.mutation_per, MUTATION_PER)
        _check_real("mutation_scale", self.mutation_scale)
        if self.mutation_scale < 0.0:
            raise ValueError(f"mutation_scale must be >= 0; got {self.mutation_scale}")
        _check_choice("mutation_distribution", self.mutation_distribution, MUTATION_DISTRIBUTIONS)
        _check_limits(self)

    @property
    def children(self) -> int:
        """Children per generation, ``population - elite``."""
        return self.population - self.elite

    @classmethod
    def paper(cls) -> GAConfig:
        """The values printed in Section III.

        50 chromosomes, 10 kept, roulette wheel on ``1 / (1 + cost)`` (the conventional fitness of an
        error), ``alpha ~ U(-1.1, 1.1)`` drawn per child, mutation probability 0.3 per child with
        Gaussian noise of standard deviation ``sigma`` (the paper prints no step size).
        """
        return cls(
            population=50,
            elite=10,
            selection="roulette",
            weighting="inverse",
            alpha_low=-1.1,
            alpha_high=1.1,
            alpha_per="child",
            mutation_rate=0.3,
            mutation_per="child",
            mutation_scale=1.0,
            mutation_distribution="gaussian",
        )

    @classmethod
    def default(cls) -> GAConfig:
        """Our recommended settings (the field defaults).

        Same population, elite and roulette wheel as the paper, but rank weights (invariant to the
        scale of the cost, which moves with the data window), extended intermediate crossover
        ``alpha ~ U(-0.25, 1.25)`` per gene (Muehlenbein and Schlierkamp-Voosen's BGA), and
        per-gene Gaussian mutation with probability ``0.3 / sqrt(G)`` and step ``sigma``.
        """
        return cls()

    @classmethod
    def preset(cls, name: str) -> GAConfig:
        """The preset called ``name``, one of :data:`PRESETS`."""
        if name == "paper":
            return cls.paper()
        if name == "default":
            return cls.default()
        raise ValueError(f"GA preset must be one of {', '.join(map(repr, PRESETS))}; got {name!r}")

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any]) -> GAConfig:
        """A config from a mapping (e.g. a TOML table), rejecting unknown keys.

        An optional ``"preset"`` key names the preset the other keys override (default
        ``"default"``).
        """
        fields = {f.name for f in dataclasses.fields(cls)}
        values = dict(mapping)
        base = cls.preset(values.pop("preset", "default"))
        for key in values:
            if key not in fields:
                raise ValueError(
                    f"unknown GA setting {key!r}; allowed: 'preset', {', '.join(map(repr, sorted(fields)))}"
                )
        return dataclasses.replace(base, **values)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class GAState:
    """The GA's whole state between generations; arrays are read-only.

    Attributes
    ----------
    genes : ndarray, shape (P, G)
        Current population.
    cost : ndarray, shape (P,)
        Cost of each row of ``genes`` (may hold ``inf``/``NaN``).
    generation : int
        Completed :func:`tell` calls.
    sigma : ndarray, shape (G,)
        Per-gene mutation step size (before ``GAConfig.mutation_scale``).
    lower, upper : ndarray, shape (G,)
        Per-gene bounds (``-inf``/``inf`` allowed); children are clipped into them.
    evaluations : int
        Costs received so far (initial, children and re-evaluations).
    """

    genes: np.ndarray
    cost: np.ndarray
    generation: int
    sigma: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    evaluations: int = 0

    @property
    def best_index(self) -> int:
        """Row of the cheapest finite cost (first on ties); 0 if no cost is finite."""
        finite = np.isfinite(self.cost)
        if not finite.any():
            return 0
        return int(np.argmin(np.where(finite, self.cost, np.inf)))

    @property
    def best_genes(self) -> np.ndarray:
        """Genes of :attr:`best_index`, shape (G,)."""
        return self.genes[self.best_index]

    @property
    def best_cost(self) -> float:
        """Cost of :attr:`best_index`."""
        return float(self.cost[self.best_index])


def _as_gene_vector(name: str, value: Any, n_genes: int, fill: float) -> np.ndarray:
    if value is None:
        return np.full(n_genes, fill)
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(n_genes, float(a))
    if a.shape != (n_genes,):
        raise ValueError(f"{name} must have shape ({n_genes},) or be a scalar; got shape {a.shape}")
    return a.copy()


def init_state(
    genes0: np.ndarray,
    cost0: np.ndarray,
    config: GAConfig,
    *,
    sigma: np.ndarray | float,
    lower: np.ndarray | float | None = None,
    upper: np.ndarray | float | None = None,
) -> GAState:
    """The state of an evaluated initial population.

    Parameters
    ----------
    genes0 : ndarray, shape (P, G)
        Initial population, ``P == config.population``, finite and inside the bounds.
    cost0 : ndarray, shape (P,)
        Its costs.
    config : GAConfig
    sigma : ndarray, shape (G,), or float
        Per-gene mutation step size, finite and ``>= 0`` (the caller knows which genes are
        centers, widths or outputs).
    lower, upper : ndarray, shape (G,), or float, optional
        Per-gene bounds, default ``-inf`` and ``inf``; ``lower <= upper``.
    """
    genes = np.array(genes0, dtype=np.float64)
    if genes.ndim != 2 or genes.shape[0] != config.population or genes.shape[1] < 1:
        raise ValueError(
            f"genes0 must have shape (population={config.population}, G >= 1); got shape {genes.shape}"
        )
    n_genes = genes.shape[1]
    cost = np.array(cost0, dtype=np.float64)
    if cost.shape != (config.population,):
        raise ValueError(f"cost0 must have shape ({config.population},); got shape {cost.shape}")
    sigma_v = _as_gene_vector("sigma", sigma, n_genes, 0.0)
    if not np.all(np.isfinite(sigma_v)) or np.any(sigma_v < 0):
        raise ValueError("sigma must be finite and >= 0")
    lower_v = _as_gene_vector("lower", lower, n_genes, -np.inf)
    upper_v = _as_gene_vector("upper", upper, n_genes, np.inf)
    if np.isnan(lower_v).any() or np.isnan(upper_v).any() or np.any(lower_v > upper_v):
        raise ValueError("lower and upper must not be NaN and must satisfy lower <= upper")
    if not np.all(np.isfinite(genes)):
        raise ValueError("genes0 must be finite")
    if np.any(genes < lower_v) or np.any(genes > upper_v):
        raise ValueError("genes0 must lie inside [lower, upper]")
    return GAState(
        genes=_frozen(genes),
        cost=_frozen(cost),
        generation=0,
        sigma=_frozen(sigma_v),
        lower=_frozen(lower_v),
        upper=_frozen(upper_v),
        evaluations=config.population,
    )


# --------------------------------------------------------------------------------------------------
# Operators: small array functions; randomness only from the passed Generator.


def cost_to_weight(cost: np.ndarray, method: str) -> np.ndarray:
    """Roulette weights of costs (smaller cost, larger weight).

    Parameters
    ----------
    cost : ndarray, shape (P,)
        Costs; finite ones must be ``>= 0`` for the inverse methods.
    method : {"inverse", "inverse_relative", "rank"}
        ``"inverse"``: ``1 / (1 + cost)``, the paper's reading of fitness; nearly uniform when all
        costs are much smaller than 1. ``"inverse_relative"``: ``1 / (1 + cost / c_ref)`` with
        ``c_ref`` the smallest positive finite cost: scale-invariant, the cheapest positive cost
        gets 1/2 (a zero cost 1) and one ten times costlier 1/11; all weights 1 if every finite
        cost is 0. ``"rank"``: linear ranking, ``F - r`` where ``F`` is the number of finite
        costs and ``r`` the 0-based rank (ties share their average rank), so the best gets ``F``
        and the worst finite 1 (selection pressure ``2F / (F + 1)``).

    Returns
    -------
    ndarray, shape (P,)
        Non-negative weights, 0 for non-finite costs; all 1 if no cost is finite.
    """
    cost = np.asarray(cost, dtype=np.float64)
    finite = np.isfinite(cost)
    if not finite.any():
        return np.ones(cost.shape)
    weight = np.zeros(cost.shape)
    c = cost[finite]
    if method == "rank":
        values, inverse, counts = np.unique(c, return_inverse=True, return_counts=True)
        first = np.cumsum(counts) - counts
        rank = (first + 0.5 * (counts - 1))[inverse]
        weight[finite] = c.size - rank
        return weight
    if method not in ("inverse", "inverse_relative"):
        raise ValueError(f"weighting must be one of {', '.join(map(repr, WEIGHTINGS))}; got {method!r}")
    if np.any(c < 0):
        raise ValueError(f"weighting {method!r} needs costs >= 0; got min cost {c.min()}")
    if method == "inverse":
        weight[finite] = 1.0 / (1.0 + c)
        return weight
    positive = c[c > 0]
    if positive.size == 0:
        weight[finite] = 1.0
        return weight
    weight[finite] = 1.0 / (1.0 + c / positive.min())
    return weight


def roulette_select(weights: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` indices drawn with replacement with probability ``weights / sum(weights)``.

    Parameters
    ----------
    weights : ndarray, shape (P,)
        Finite, ``>= 0``, positive sum. Zero-weight entries are never drawn.
    n : int
    rng : numpy.random.Generator
        One ``rng.random(n)`` call.

    Returns
    -------
    ndarray of intp, shape (n,)
    """
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 1 or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be a 1-D array of finite values >= 0")
    cum = np.cumsum(w)
    total = cum[-1] if cum.size else 0.0
    if not total > 0:
        raise ValueError("weights must have a positive sum")
    index = np.searchsorted(cum, rng.random(n) * total, side="right")
    # u * total can round up to total; the last positive weight then takes the draw.
    return np.minimum(index, np.flatnonzero(w)[-1])


def tournament_select(cost: np.ndarray, n: int, size: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` winners of tournaments among ``size`` uniform draws (with replacement).

    Contestants are drawn among the finite costs (among all if none is finite); the cheapest wins,
    the first drawn on ties. Returns indices of shape (n,).
    """
    cost = np.asarray(cost, dtype=np.float64)
    pool = np.flatnonzero(np.isfinite(cost))
    if pool.size == 0:
        pool = np.arange(cost.size)
    contestants = pool[rng.integers(pool.size, size=(n, size))]
    winner = np.argmin(np.nan_to_num(cost[contestants], nan=np.inf), axis=1)
    return contestants[np.arange(n), winner]


def intermediate_crossover(
    p1: np.ndarray,
    p2: np.ndarray,
    alpha_low: float,
    alpha_high: float,
    per: str,
    rng: np.random.Generator,
) -> np.ndarray:
    """Intermediate crossover, eqs. (3)-(4): ``p1 + alpha (p2 - p1)``, ``alpha ~ U(low, high)``.

    Parameters
    ----------
    p1, p2 : ndarray, shape (n, G)
        Parent rows; child ``i`` comes from ``p1[i]`` and ``p2[i]``.
    alpha_low, alpha_high : float
    per : {"gene", "child", "generation"}
        ``alpha`` of shape (n, G), (n, 1) or (1, 1).
    rng : numpy.random.Generator
        One ``rng.uniform`` call.

    Returns
    -------
    ndarray, shape (n, G)
    """
    if per not in ALPHA_PER:
        raise ValueError(f"alpha_per must be one of {', '.join(map(repr, ALPHA_PER))}; got {per!r}")
    alpha = rng.uniform(alpha_low, alpha_high, size=_alpha_shape(per, *p1.shape))
    child = np.subtract(p2, p1)  # p1 + alpha (p2 - p1), one temporary instead of three
    child *= alpha
    child += p1
    return child


def _alpha_shape(per: str, n: int, n_genes: int) -> tuple[int, int]:
    """Shape of the crossover's alpha draws for n children of n_genes genes."""
    return {"gene": (n, n_genes), "child": (n, 1), "generation": (1, 1)}[per]


def mutate(
    children: np.ndarray,
    sigma: np.ndarray,
    rate: float,
    per: str,
    distribution: str,
    rng: np.random.Generator,
) -> np.ndarray:
    """Additive mutation: selected genes get ``N(0, sigma^2)`` or ``U(-sigma, sigma)`` noise.

    Parameters
    ----------
    children : ndarray, shape (n, G)
    sigma : ndarray, shape (G,)
        Step size per gene (already multiplied by any scale).
    rate : float
        Probability in ``[0, 1]``.
    per : {"gene", "gene_sqrt", "child"}
        Each gene with probability ``rate``; each gene with probability ``rate / sqrt(G)``; or each
        child with probability ``rate``, then all of its genes.
    distribution : {"gaussian", "uniform"}
    rng : numpy.random.Generator
        One ``rng.random`` call for the mask, then one call for the noise of the hit genes only
        (cheap at the low per-gene rates of long chromosomes).

    Returns
    -------
    ndarray, shape (n, G)
        A new array.
    """
    if per not in MUTATION_PER:
        raise ValueError(f"mutation_per must be one of {', '.join(map(repr, MUTATION_PER))}; got {per!r}")
    if distribution not in MUTATION_DISTRIBUTIONS:
        raise ValueError(
            f"mutation_distribution must be one of {', '.join(map(repr, MUTATION_DISTRIBUTIONS))}; "
            f"got {distribution!r}"
        )

    noise = _noise(distribution, rng)
    return _mutate_into(np.array(children, dtype=np.float64), sigma, rate, per, noise, rng)


def _mutation_draws(n: int, n_genes: int, rate: float, per: str, noise, rng) -> tuple[np.ndarray, np.ndarray]:
    """The mutated positions of n children of n_genes genes and their unit noise.

    ``per == "child"``: the mutated rows (h,) and noise (h, n_genes); otherwise the mutated flat
    positions (h,) in increasing order and noise (h,). One mask or gap draw, then one noise draw.
    """
    if per == "child":
        rows = np.flatnonzero(rng.random(n) < rate)
        return rows, noise((rows.size, n_genes))
    p = rate if per == "gene" else rate / np.sqrt(n_genes)
    flat = _bernoulli_positions(n * n_genes, p, rng)
    return flat, noise(flat.size)


def _mutate_into(out: np.ndarray, sigma, rate, per, noise, rng) -> np.ndarray:
    n, n_genes = out.shape
    hits, steps = _mutation_draws(n, n_genes, rate, per, noise, rng)
    if per == "child":
        out[hits] += steps * sigma
        return out
    rows, cols = np.divmod(hits, n_genes)
    out[rows, cols] += steps * sigma[cols]
    return out


def _noise(distribution: str, rng: np.random.Generator):
    if distribution == "gaussian":
        return rng.standard_normal
    return lambda shape: rng.uniform(-1.0, 1.0, size=shape)


def _bernoulli_positions(n: int, p: float, rng: np.random.Generator) -> np.ndarray:
    """Indices i < n hit by independent Bernoulli(p) trials, in increasing order.

    Exactly the distribution of ``np.nonzero(rng.random(n) < p)``, drawn as geometric gaps
    between hits: about n p draws instead of n, which matters at the low per-gene rates of long
    chromosomes (0.3 / sqrt(780) = 1 %).
    """
    if p <= 0.0 or n == 0:
        return np.empty(0, dtype=np.int64)
    if p >= 0.2:  # dense: the mask is cheaper than the gaps
        return np.flatnonzero(rng.random(n) < p)
    mean = n * p
    chunk = int(mean + 6.0 * np.sqrt(mean) + 16)
    pos = np.cumsum(rng.geometric(p, chunk)) - 1
    while pos[-1] < n:  # rare: extend with more gaps
        pos = np.concatenate([pos, pos[-1] + np.cumsum(rng.geometric(p, chunk))])
    return pos[pos < n]


# --------------------------------------------------------------------------------------------------
# ask / tell


def _select(cost: np.ndarray, n: int, config: GAConfig, rng: np.random.Generator) -> np.ndarray:
    if config.selection == "roulette":
        return roulette_select(cost_to_weight(cost, config.weighting), n, rng)
    return tournament_select(cost, n, config.tournament_size, rng)


def _select_fast(cost: np.ndarray, n: int, config: GAConfig, rng: np.random.Generator) -> np.ndarray:
    """:func:`_select` with the roulette wheel compiled: the same weights, draw and indices."""
    if config.selection != "roulette":
        return tournament_select(cost, n, config.tournament_size, rng)
    cost = np.asarray(cost, dtype=np.float64)
    weight, negative = _kernels.weights(cost, WEIGHTINGS.index(config.weighting))
    if negative:  # the error of cost_to_weight
        cost_to_weight(cost, config.weighting)
    return _kernels.roulette(weight, rng.random(n))


def ask(state: GAState, config: GAConfig, rng: np.random.Generator) -> np.ndarray:
    """Children of the current population, shape (P - elite, G). Does not modify ``state``.

    Each child has its own parent pair, both drawn independently with replacement (``2 (P -
    elite)`` selections from the whole population; a pair may repeat a parent, giving a clone
    before mutation). Then intermediate crossover, mutation with step ``mutation_scale * sigma``,
    and clipping into ``[lower, upper]``.

    With numba the crossover, mutation and clipping run as one compiled pass over the children
    (:func:`genfuzzy._jit.genetic.breed`); it draws the same random numbers in the same order and
    computes the same floating-point operations as the NumPy operators (:func:`ask_reference`), so
    both give the same children bit for bit.
    """
    if not HAVE_NUMBA:
        return ask_reference(state, config, rng)
    n = config.children
    n_genes = state.genes.shape[1]
    parents = _select_fast(state.cost, 2 * n, config, rng)
    # rng.uniform(low, high) is low + (high - low) * rng.random(): the same draws, the same values.
    u = rng.random(_alpha_shape(config.alpha_per, n, n_genes))
    noise = _noise(config.mutation_distribution, rng)
    hits, steps = _mutation_draws(n, n_genes, config.mutation_rate, config.mutation_per, noise, rng)
    if config.mutation_per != "child":
        steps = steps[:, None]
    return _kernels.breed(
        state.genes,
        np.asarray(parents, dtype=np.int64),
        u,
        float(config.alpha_low),
        float(config.alpha_high) - float(config.alpha_low),
        config.mutation_scale * state.sigma,
        np.asarray(hits, dtype=np.int64),
        np.ascontiguousarray(steps, dtype=np.float64),
        config.mutation_per == "child",
        state.lower,
        state.upper,
    )


def ask_reference(state: GAState, config: GAConfig, rng: np.random.Generator) -> np.ndarray:
    """:func:`ask` with the NumPy operators only (the oracle of the compiled path, and its fallback)."""
    n = config.children
    parents = _select(state.cost, 2 * n, config, rng)
    p1 = state.genes[parents[:n]]
    p2 = state.genes[parents[n:]]
    children = intermediate_crossover(p1, p2, config.alpha_low, config.alpha_high, config.alpha_per, rng)
    children = _mutate_into(  # in place: the children are a fresh array
        children,
        config.mutation_scale * state.sigma,
        config.mutation_rate,
        config.mutation_per,
        _noise(config.mutation_distribution, rng),
        rng,
    )
    np.maximum(children, state.lower, out=children)  # np.clip is slower for small arrays
    return np.minimum(children, state.upper, out=children)


def _order(cost: np.ndarray) -> np.ndarray:
    # Ascending cost; numpy sorts NaN after inf, so failed evaluations are replaced first.
    return np.argsort(cost, kind="stable")


def replaced_rows(state: GAState, config: GAConfig) -> np.ndarray:
    """The rows :func:`tell` overwrites, in order: child ``j`` goes to row ``replaced_rows(...)[j]``."""
    return _order(state.cost)[config.elite :]


def tell(state: GAState, children: np.ndarray, children_cost: np.ndarray, config: GAConfig) -> GAState:
    """The next generation: the ``elite`` cheapest rows stay in place, children overwrite the rest.

    Rows are ranked by ascending cost (stable, so ties go to the lower row; ``inf`` then ``NaN``
    rank last); child ``j`` overwrites the row of rank ``elite + j``. Elite rows keep their genes
    and costs bitwise.

    Parameters
    ----------
    state : GAState
    children : ndarray, shape (P - elite, G)
    children_cost : ndarray, shape (P - elite,)
    config : GAConfig
    """
    n = config.children
    children = np.asarray(children, dtype=np.float64)
    children_cost = np.asarray(children_cost, dtype=np.float64)
    if children.shape != (n, state.genes.shape[1]):
        raise ValueError(
            f"children must have shape (population - elite={n}, G={state.genes.shape[1]}); "
            f"got shape {children.shape}"
        )
    if children_cost.shape != (n,):
        raise ValueError(f"children_cost must have shape ({n},); got shape {children_cost.shape}")
    if state.genes.shape[0] != config.population:
        raise ValueError(
            f"state has {state.genes.shape[0]} chromosomes but config.population = {config.population}"
        )
    replaced = replaced_rows(state, config)
    if HAVE_NUMBA:  # one pass writing each row once (a copy, then a scatter, writes more)
        genes, cost = _kernels.replace_rows(state.genes, state.cost, children, children_cost, replaced)
    else:
        genes = state.genes.copy()
        cost = state.cost.copy()
        genes[replaced] = children
        cost[replaced] = children_cost
    return dataclasses.replace(
        state,
        genes=_frozen(genes),
        cost=_frozen(cost),
        generation=state.generation + 1,
        evaluations=state.evaluations + n,
    )


def reevaluate(state: GAState, cost: np.ndarray) -> GAState:
    """``state`` with every cost replaced by ``cost`` (shape (P,)), e.g. on a moved data window."""
    cost = np.array(cost, dtype=np.float64)
    if cost.shape != state.cost.shape:
        raise ValueError(f"cost must have shape {state.cost.shape}; got shape {cost.shape}")
    return dataclasses.replace(state, cost=_frozen(cost), evaluations=state.evaluations + cost.size)


def minimize(
    cost_fn: Callable[[np.ndarray], np.ndarray],
    genes0: np.ndarray,
    config: GAConfig,
    rng: np.random.Generator | int | None,
    generations: int,
    sigma: np.ndarray | float,
    lower: np.ndarray | float | None = None,
    upper: np.ndarray | float | None = None,
    callback: Callable[[GAState], bool | None] | None = None,
) -> tuple[GAState, np.ndarray]:
    """Run the ask/tell loop on a fixed cost (offline convenience).

    Parameters
    ----------
    cost_fn : callable
        ``cost_fn(genes)`` with genes of shape (n, G) returns costs of shape (n,).
    genes0 : ndarray, shape (P, G)
    config : GAConfig
    rng : numpy.random.Generator, int or None
        Passed through ``numpy.random.default_rng``.
    generations : int
        Number of ask/tell rounds, ``>= 0``.
    sigma, lower, upper
        As in :func:`init_state`.
    callback : callable, optional
        ``callback(state)`` after each generation; returning ``True`` stops the run.

    Returns
    -------
    state : GAState
    history : ndarray, shape (generations_run + 1,)
        Best cost after each generation, ``history[0]`` of the initial population.
    """
    _check_int("generations", generations)
    if generations < 0:
        raise ValueError(f"generations must be >= 0; got {generations}")
    rng = np.random.default_rng(rng)
    genes0 = np.asarray(genes0, dtype=np.float64)
    state = init_state(genes0, cost_fn(genes0), config, sigma=sigma, lower=lower, upper=upper)
    history = [state.best_cost]
    for _ in range(generations):
        children = ask(state, config, rng)
        state = tell(state, children, cost_fn(children), config)
        history.append(state.best_cost)
        if callback is not None and callback(state):
            break
    return state, np.asarray(history)
