"""Series-parallel inverse identification (paper Sections V, VI and VIII).

The one place that knows the time indices. A regressor row for measurement index ``k`` holds

    y(k - j) for j in y_lags,   u(k - j) for j in u_lags,    target u(k - 1),

so the paper's equation (10) is ``y_lags = (0, 1, 2, 3)``, ``u_lags = (2, 3)``. The inverse
controller (equation 12) calls the same :func:`regressor_rows` with the reference-model output in
place of ``y`` and ``k + 1`` in place of ``k``; its "target" is then the voltage u(k) to apply, so
identifier and controller can never disagree on time indices.

``coordinates = "differences"`` (beyond the paper) replaces the output lags by the angle and its
backward differences divided by dt, dt**2, dt**3 (rad, rad/s, rad/s^2, rad/s^3): the same
information, but in the coordinates in which the continuous inverse (equation 1) is nearly linear,
so axis-aligned triangular rules resolve it with far fewer rules.

The identifier's cost is the mean squared error between its output and the target over the data
(Section VIII). In ``mode = "hybrid"`` (beyond the paper) the output centers, which the model is
linear in, are solved by ridge-regularized least squares for every chromosome while the GA searches
centers and widths.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from . import fuzzy
from .consequents import SlidingStats, fit_linear, fit_linear_keep, fit_outputs, fit_outputs_given_slopes
from .fuzzy import LinearFuzzySystem, decode_linear, encode_linear, evaluate_linear, n_genes_linear
from .genetic import GAConfig, GAState, ask, init_state, reevaluate, replaced_rows, tell
from .settings import setting, validate

__all__ = [
    "RegressorSpec",
    "PAPER_REGRESSOR",
    "DEFAULT_REGRESSOR",
    "InputScaling",
    "IdentifierConfig",
    "regressor_rows",
    "regressor_targets",
    "query_rows",
    "valid_indices",
    "fit_scaling",
    "gene_bounds",
    "initial_population",
    "evaluate_genes",
    "Identifier",
    "IdentificationResult",
    "identify",
    "wrap_angle",
    "ExcitationConfig",
    "excitation_voltage",
    "excitation_data",
    "excitation_response",
]


def wrap_angle(theta):
    """Wrap an angle (rad) into [-pi, pi)."""
    return (np.asarray(theta) + np.pi) % (2.0 * np.pi) - np.pi


def _regressor_row(y: np.ndarray, u: np.ndarray, k: int, spec: RegressorSpec, dt: float) -> np.ndarray:
    """:func:`regressor_rows` of one index (the online loop's two calls per sample) in Python
    floats: the same IEEE operations in the same order (``%`` of floats is NumPy's remainder),
    without the small-array overhead."""
    if k - spec.max_lag < 0 or k >= y.shape[0]:  # the array path's indexing errors and wraparound
        return regressor_rows(y, u, np.array([k]), spec, dt)[0]
    two_pi = 2.0 * np.pi
    cols = []
    if spec.coordinates == "lags":
        for j in spec.y_lags:
            value = float(y[k - j])
            cols.append((value + np.pi) % two_pi - np.pi if spec.wrap and j == 0 else value)
    else:
        diff = [float(y[k - j]) for j in spec.y_lags]
        for order in range(len(spec.y_lags)):
            column = diff[0]
            if order == 0:
                column = (column + np.pi) % two_pi - np.pi if spec.wrap else column
            else:
                column = column / dt**order
            cols.append(column)
            diff = [diff[i] - diff[i + 1] for i in range(len(diff) - 1)]
    for j in spec.u_lags:
        cols.append(float(u[k - j]))
    return np.array(cols, dtype=np.float64)


@dataclass(frozen=True)
class RegressorSpec:
    """Which lags the inverse model sees and in which coordinates.

    Attributes
    ----------
    y_lags : tuple of int
        Output lags j >= 0 (y(k - j)). For ``coordinates = "differences"`` they must be 0..m.
    u_lags : tuple of int
        Input lags j > ``lead`` (u(k - j)); j = ``lead`` would be the target itself. Empty:
        outputs only.
    coordinates : {"lags", "differences"}
    wrap : bool
        Wrap the angle input into [-pi, pi) (differences are taken on the unwrapped angle), so
        that a full turn of the arm does not move the model's inputs out of range.
    lead : int
        How many samples the newest output leads the target voltage: a row with newest output
        y(k) has the target u(k - lead), and the controller computes u(k) from the reference
        at k + lead, k + lead - 1, .... The paper's equation (10) has lead 1. Under zero-order
        hold the arm answers a voltage through its sampling zeros (about (1, 4, 1)/6 on u(k),
        u(k-1), u(k-2)), so an outputs-only inverse needs lead 2 or more not to lag the
        reference; the default is lead 3 with six lags (the design notes give the measurements).
    """

    y_lags: tuple = (0, 1, 2, 3)
    u_lags: tuple = (2, 3)
    coordinates: str = "lags"
    wrap: bool = False
    lead: int = 1

    def __post_init__(self):
        object.__setattr__(self, "y_lags", tuple(self.y_lags))
        object.__setattr__(self, "u_lags", tuple(self.u_lags))
        lead = self.lead
        if isinstance(lead, bool) or not isinstance(lead, int) or not 1 <= lead <= 10:
            raise ValueError(f"identifier.lead must be an integer in [1, 10], got {lead!r}")
        for name, lags, low in (("y_lags", self.y_lags, 0), ("u_lags", self.u_lags, lead + 1)):
            if any(isinstance(j, bool) or not isinstance(j, int) or j < low or j > 50 for j in lags):
                more = (
                    " (past voltages must be older than the target u(k - identifier.lead))"
                    if name == "u_lags"
                    else ""
                )
                raise ValueError(
                    f"identifier.{name} must be integers in [{low}, 50]{more}, got {list(lags)!r}"
                )
            if len(set(lags)) != len(lags):
                raise ValueError(f"identifier.{name} must not repeat a lag, got {list(lags)!r}")
        if not self.y_lags:
            raise ValueError("identifier.y_lags must hold at least one lag")
        if not isinstance(self.wrap, bool):
            raise ValueError(f"identifier.wrap must be true or false, got {self.wrap!r}")
        if self.coordinates not in ("lags", "differences"):
            raise ValueError(
                f"identifier.coordinates must be 'lags' or 'differences', got {self.coordinates!r}"
            )
        if self.coordinates == "differences" and self.y_lags != tuple(range(len(self.y_lags))):
            raise ValueError(
                "identifier.y_lags must be 0, 1, ..., m when identifier.coordinates = 'differences', "
                f"got {list(self.y_lags)!r}"
            )

    @property
    def n_inputs(self) -> int:
        return len(self.y_lags) + len(self.u_lags)

    @property
    def max_lag(self) -> int:
        return max(self.y_lags + self.u_lags)

    @property
    def first_row(self) -> int:
        """The smallest measurement index with a full row and a target."""
        return max(self.max_lag, self.lead)

    def input_names(self) -> tuple:
        if self.coordinates == "lags":
            ys = tuple("y(k)" if j == 0 else f"y(k-{j})" for j in self.y_lags)
        else:
            ys = ("theta", "dtheta", "d2theta", "d3theta", "d4theta", "d5theta")[: len(self.y_lags)]
            ys = ys + tuple(f"d{j}theta" for j in range(6, len(self.y_lags)))
        return ys + tuple(f"u(k-{j})" for j in self.u_lags)


#: The paper's equation (10): y(k..k-3), u(k-2), u(k-3) -> u(k-1), in raw lags.
PAPER_REGRESSOR = RegressorSpec((0, 1, 2, 3), (2, 3), "lags", wrap=False)
#: Outputs only (READING-NOTES section 5), in difference coordinates, angle wrapped, six lags and
#: lead 3: y(k..k-5) -> u(k-3) (see ``RegressorSpec.lead`` and the design notes).
DEFAULT_REGRESSOR = RegressorSpec((0, 1, 2, 3, 4, 5), (), "differences", wrap=True, lead=3)


def valid_indices(n_samples: int, spec: RegressorSpec) -> np.ndarray:
    """Measurement indices k for which a full row exists in sequences of length ``n_samples``."""
    return np.arange(spec.first_row, n_samples)


def regressor_rows(y: np.ndarray, u: np.ndarray, k, spec: RegressorSpec, dt: float) -> np.ndarray:
    """Regressor rows for measurement indices ``k`` (the one function identifier and controller share).

    Parameters
    ----------
    y : (T,) ndarray
        Output sequence (rad), ``y[i]`` = y(i). The controller passes the reference-model output.
    u : (T,) ndarray
        Input sequence (V), ``u[i]`` = u(i); only ``u[k - j]`` for j in ``u_lags`` (> lead) is read.
    k : int or (M,) int ndarray
        Measurement indices; every ``k - max_lag >= 0``.
    dt : float
        Sample time (s), for difference coordinates.

    Returns
    -------
    (M, n) ndarray (or (n,) for a scalar k)
    """
    scalar = np.ndim(k) == 0
    if scalar and isinstance(y, np.ndarray) and isinstance(u, np.ndarray):
        return _regressor_row(y, u, int(k), spec, dt)
    k = np.atleast_1d(np.asarray(k, dtype=np.int64))
    y = np.asarray(y, dtype=float)
    u = np.asarray(u, dtype=float)
    cols = []
    if spec.coordinates == "lags":
        for j in spec.y_lags:
            value = y[k - j]
            cols.append(wrap_angle(value) if spec.wrap and j == 0 else value)
    else:
        lagged = [y[k - j] for j in spec.y_lags]  # y(k), y(k-1), ...
        diff = lagged
        for order in range(len(spec.y_lags)):
            column = diff[0]
            if order == 0:
                column = wrap_angle(column) if spec.wrap else column
            else:
                column = column / dt**order
            cols.append(column)
            diff = [diff[i] - diff[i + 1] for i in range(len(diff) - 1)]
    for j in spec.u_lags:
        cols.append(u[k - j])
    rows = np.stack(cols, axis=-1)
    return rows[0] if scalar else rows


def query_rows(yr: np.ndarray, u: np.ndarray, k, spec: RegressorSpec, dt: float) -> np.ndarray:
    """The inverse controller's query rows for u(k) (equation 12): the rows of index k + lead of
    the reference-model output ``yr`` (known ahead) and the past inputs ``u``; their "target" is
    the voltage u(k) to apply."""
    return regressor_rows(yr, u, np.asarray(k) + spec.lead if np.ndim(k) else k + spec.lead, spec, dt)


def regressor_targets(u: np.ndarray, k, spec: RegressorSpec | None = None) -> np.ndarray:
    """The identifier's target u(k - lead) for measurement indices ``k`` (lead 1 without ``spec``)."""
    lead = 1 if spec is None else spec.lead
    return np.asarray(u, dtype=float)[np.asarray(k) - lead]


@dataclass(frozen=True)
class InputScaling:
    """Affine input normalization x_n = (x - offset) / scale (per input), fixed once fitted."""

    offset: np.ndarray
    scale: np.ndarray

    def apply(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, dtype=float) - self.offset) / self.scale


def fit_scaling(X: np.ndarray, margin: float = 0.1) -> InputScaling:
    """Map each input's range over ``X`` (with ``margin`` of the range added each side) to [0, 1]."""
    X = np.asarray(X, dtype=float)
    lo, hi = X.min(axis=0), X.max(axis=0)
    span = np.where(hi - lo > 1e-12, hi - lo, 1.0)
    return InputScaling(offset=lo - margin * span, scale=span * (1.0 + 2.0 * margin))


#: The identifier's real-valued settings (each a finite number in [0, 1e6]).


@dataclass(frozen=True)
class IdentifierConfig:
    """Settings of the genetic-fuzzy inverse identifier (ranges in each field's metadata).

    ``mode = "ga"``: the GA searches every gene (the paper); ``"hybrid"``: the consequents are
    solved by ridge least squares for every chromosome while the GA searches centers and widths.
    ``consequent = "linear"``: first-order rules y_L + a_L . (x - c_L) (hybrid only). ``ridge``
    pulls each output center toward its prior, relative to the mean firing mass; ``slope_ridge``
    is the slopes' ridge as a multiple of it (below 1 the slopes follow the data: their columns
    carry far less mass than the output columns). ``init``: initial centers on the diagonal (the
    paper's "60 equally spaced membership functions"), at equally spaced data rows, or on a
    Latin-hypercube-like grid. Widths and steps are in normalized input units; ``output_sigma``
    is a fraction of the target's standard deviation.
    """

    n_rules: int = setting(10, key="identifier.rules", low=1, high=1000, integer=True, doc="R, rules")
    regressor: RegressorSpec = field(default_factory=lambda: DEFAULT_REGRESSOR)
    ga: GAConfig = field(default_factory=GAConfig.default)
    mode: str = setting("hybrid", key="identifier.mode", choices=("ga", "hybrid"), doc="pure GA or hybrid")
    consequent: str = setting(
        "linear",
        key="identifier.consequent",
        choices=("constant", "linear"),
        doc="zero- or first-order rules",
    )
    ridge: float = setting(
        0.1, key="identifier.ridge", low=0, high=1e6, doc="pull of the outputs to the prior"
    )
    slope_ridge: float = setting(
        0.3, key="identifier.slope_ridge", low=0, high=1e6, doc="slopes' ridge, relative"
    )
    init: str = setting(
        "data", key="identifier.init", choices=("diagonal", "data", "grid"), doc="initial centers"
    )
    init_width: float = setting(
        1.5, key="identifier.init_width", low=0, low_open=True, high=1e6, doc="initial width (normalized)"
    )
    center_sigma: float = setting(0.02, key="identifier.center_sigma", low=0, high=1e6, doc="mutation step")
    width_sigma: float = setting(0.02, key="identifier.width_sigma", low=0, high=1e6, doc="mutation step")
    output_sigma: float = setting(0.05, key="identifier.output_sigma", low=0, high=1e6, doc="mutation step")
    min_width: float = setting(
        0.02, key="identifier.min_width", low=0, low_open=True, high=1e6, doc="width bound"
    )
    max_width: float = setting(
        4.0, key="identifier.max_width", low=0, low_open=True, high=1e6, doc="width bound"
    )

    def __post_init__(self):
        validate(self)
        if not isinstance(self.regressor, RegressorSpec):
            raise ValueError(
                f"identifier.regressor must be a RegressorSpec, got {type(self.regressor).__name__}"
            )
        if (self.consequent == "linear" or self.mode == "hybrid") and self.n_rules * (
            self.regressor.n_inputs + 1 if self.consequent == "linear" else 1
        ) > 500:
            raise ValueError(
                f"identifier.rules must be at most {500 // (self.regressor.n_inputs + 1)} with linear consequents "
                f"(at most 500 least-squares unknowns per chromosome), got {self.n_rules}"
            )
        if self.consequent == "linear" and self.mode != "hybrid":
            raise ValueError(
                "identifier.consequent = 'linear' needs identifier.mode = 'hybrid' (the slopes "
                "are solved by least squares)"
            )
        if self.min_width >= self.max_width:
            raise ValueError(
                f"identifier.min_width ({self.min_width}) must be below identifier.max_width ({self.max_width})"
            )

    @classmethod
    def paper(cls) -> IdentifierConfig:
        """The paper's configuration: its regressor, pure GA, its GA preset, diagonal initial rules."""
        return cls(
            n_rules=60,
            regressor=PAPER_REGRESSOR,
            ga=GAConfig.paper(),
            mode="ga",
            consequent="constant",
            init="diagonal",
            init_width=0.5,
            ridge=1e-3,
        )

    @property
    def n_inputs(self) -> int:
        return self.regressor.n_inputs

    @property
    def linear(self) -> bool:
        return self.consequent == "linear"

    @property
    def n_genes(self) -> int:
        if self.linear:
            return n_genes_linear(self.n_rules, self.n_inputs)
        return fuzzy.n_genes(self.n_rules, self.n_inputs)

    def decode(self, genes):
        """(centers, widths, outputs, slopes or None) of genes (..., G)."""
        if self.linear:
            return decode_linear(genes, self.n_rules, self.n_inputs)
        return (*fuzzy.decode(genes, self.n_rules, self.n_inputs), None)

    def encode(self, centers, widths, outputs, slopes=None):
        if self.linear:
            return encode_linear(centers, widths, outputs, slopes)
        return fuzzy.encode(centers, widths, outputs)

    def with_consequents(self, genes, outputs, slopes=None) -> np.ndarray:
        """A copy of ``genes`` (..., G) with their rules' outputs (..., R) and, first-order,
        slopes (..., R, n) replaced: :meth:`encode` of their own antecedents, without decoding."""
        R, n = self.n_rules, self.n_inputs
        out = np.array(genes, dtype=np.float64)
        out[..., 2 * R * n : 2 * R * n + R] = outputs
        if slopes is not None:
            out[..., 2 * R * n + R :] = np.reshape(slopes, out.shape[:-1] + (R * n,))
        return out

    def system(self, genes, scaling: InputScaling, **kwargs) -> fuzzy.FuzzySystem:
        """The fuzzy system of one chromosome, with its input scaling."""
        c, w, y, a = self.decode(genes)
        common = dict(
            input_offset=scaling.offset,
            input_scale=scaling.scale,
            input_names=self.regressor.input_names(),
            **kwargs,
        )
        if self.linear:
            return LinearFuzzySystem(c, w, y, slopes=a, **common)
        return fuzzy.FuzzySystem(c, w, y, **common)


def gene_bounds(config: IdentifierConfig, target_scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-gene mutation step, lower and upper bounds for the layout of :func:`fuzzy.encode`.

    Centers may leave [0, 1] by half a unit; widths stay in [min_width, max_width]; output centers
    are unbounded (their scale is the target's, ``target_scale`` volts, for the mutation step).
    """
    R, n = config.n_rules, config.n_inputs
    rn = R * n
    sigma = np.concatenate(
        [
            np.full(rn, config.center_sigma),
            np.full(rn, config.width_sigma),
            np.full(R, config.output_sigma * target_scale),
        ]
    )
    lower = np.concatenate([np.full(rn, -0.5), np.full(rn, config.min_width), np.full(R, -np.inf)])
    upper = np.concatenate([np.full(rn, 1.5), np.full(rn, config.max_width), np.full(R, np.inf)])
    if config.linear:  # slopes: set by least squares, never mutated
        sigma = np.concatenate([sigma, np.zeros(rn)])
        lower = np.concatenate([lower, np.full(rn, -np.inf)])
        upper = np.concatenate([upper, np.full(rn, np.inf)])
    return sigma, lower, upper


def initial_population(
    config: IdentifierConfig, Xn: np.ndarray, t: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Initial genes (P, G): R rules placed by ``config.init``, jittered across the population.

    The first chromosome is the unjittered arrangement; the others add small Gaussian noise to
    centers (0.02), widths (5 %) and output centers (5 % of the target's spread) so the GA has
    diversity to select from.
    """
    P, R, n = config.ga.population, config.n_rules, config.n_inputs
    N = Xn.shape[0]
    pos = np.linspace(0.0, 1.0, R) if R > 1 else np.array([0.5])
    if config.init == "diagonal":
        centers = np.repeat(pos[:, None], n, axis=1)
    elif config.init == "data":
        idx = np.linspace(0, N - 1, R).round().astype(np.int64)
        centers = Xn[idx].copy()
    else:
        perm_rng = np.random.default_rng(rng.integers(2**63))
        centers = np.stack([perm_rng.permutation(pos) for _ in range(n)], axis=1)
    widths = np.full((R, n), config.init_width)
    # Output centers: the mean target among the samples nearest each rule's center (a data-driven
    # start for the paper's "equally spaced" rules); the mean of all targets where none is near.
    d = np.abs(Xn[None, :, :] - centers[:, None, :]).max(axis=-1)  # (R, N)
    near = d <= np.maximum(np.partition(d, min(9, N - 1), axis=1)[:, min(9, N - 1)], 1e-12)[:, None]
    outputs = np.array([t[mask].mean() if mask.any() else t.mean() for mask in near])
    spread = float(np.std(t)) or 1.0
    c = centers[None] + rng.normal(0.0, 0.02, (P, R, n))
    w = widths[None] * (1.0 + rng.normal(0.0, 0.05, (P, R, n)))
    y = outputs[None] + rng.normal(0.0, 0.05 * spread, (P, R))
    c[0], w[0], y[0] = centers, widths, outputs
    return config.encode(c, np.clip(w, config.min_width, config.max_width), y, np.zeros((P, R, n)))


def evaluate_genes(
    genes: np.ndarray, Xn: np.ndarray, t: np.ndarray, config: IdentifierConfig, weights=None, prior=None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cost (MSE, V^2) of every chromosome on normalized rows ``Xn`` with targets ``t``.

    ``weights`` (N,) weigh the rows (first-order consequents only; e.g. anchor rows online).
    ``prior``: (outputs (R,), slopes (R, n) or None) the ridge pulls the consequents toward,
    instead of each chromosome's current ones (hybrid only).

    Returns
    -------
    cost : (P,) ndarray
    genes : (P, G) ndarray
        The genes, with output centers replaced by their least-squares values in hybrid mode.
    unfired : (P,) int ndarray
        Samples where no rule of the chromosome fired (the fuzzy fallback was used).
    """
    c, w, y, a = config.decode(genes)
    y_prior, a_prior = y, a
    if prior is not None:
        y_prior = _tiled(prior[0], y.shape)
        if a is not None:
            a_prior = _tiled(prior[1], a.shape)
    if config.linear:
        y, a, cost, unfired = fit_linear(
            c, w, y_prior, a_prior, Xn, t, config.ridge, weights, config.slope_ridge
        )
        genes = config.encode(c, w, y, a)
    elif config.mode == "hybrid":
        y, cost, unfired = fit_outputs(c, w, y_prior, Xn, t, config.ridge)
        genes = fuzzy.encode(c, w, y)
    else:
        cost, unfired = fuzzy.population_cost(c, w, y, Xn, t)
    cost = np.where(np.isfinite(cost), cost, np.inf)
    return cost, genes, unfired


def _tiled(value, shape) -> np.ndarray:
    """``value`` repeated to ``shape`` in a new array (a prior for every chromosome; cheaper
    than ``np.broadcast_to`` and the copy the compiled fits would make of it)."""
    out = np.empty(shape)
    out[...] = value
    return out


def _screen(children, Xn, t, config: IdentifierConfig, weights, prior, k: int):
    """The ``k`` children of the cheapest screen cost (their outputs fitted with their slopes
    held, toward ``prior``'s outputs or, without a prior, their own), and (cost, genes) of the
    others with their screen fit."""
    c, w, y, a = config.decode(children)
    y_prior = y if prior is None else _tiled(prior[0], y.shape)
    y_held, cost, _ = fit_outputs_given_slopes(c, w, y_prior, a, Xn, t, config.ridge, weights, single=True)
    cost = np.where(np.isfinite(cost), cost, np.inf)
    order = np.argsort(cost, kind="stable")
    rest = order[k:]
    held_genes = config.with_consequents(children[rest], y_held[rest])
    return children[order[:k]], (cost[rest], held_genes)


def _evaluate(genes, Xn, t, config: IdentifierConfig, weights, prior, stats):
    """:func:`evaluate_genes`' (cost, genes) and, with ``stats``, the fits' sums (S, Rr) centered
    on ``stats.center`` (else None)."""
    if stats is None:
        cost, genes, _ = evaluate_genes(genes, Xn, t, config, weights, prior)
        return cost, genes, None
    c, w, y, a = config.decode(genes)
    if prior is not None:
        y, a = _tiled(prior[0], y.shape), _tiled(prior[1], a.shape)
    y, a, cost, _, S, Rr = fit_linear_keep(
        c, w, y, a, Xn, t, config.ridge, weights, config.slope_ridge, stats.center
    )
    cost = np.where(np.isfinite(cost), cost, np.inf)
    return cost, config.with_consequents(genes, y, a), (S, Rr)


def _refit(stats: SlidingStats, rows, genes, N: int, t, config: IdentifierConfig, weights, prior):
    """(cost, genes) of the population ``rows`` (genes ``genes``) refitted from their sums."""
    c, w, y, a = config.decode(genes)
    if prior is not None:
        y, a = _tiled(prior[0], y.shape), _tiled(prior[1], a.shape)
    if weights is None:
        tt, neff = float(t @ t), float(N)
    else:
        tt, neff = float(weights @ (t * t)), float(weights.sum())
    y, a, cost = stats.fit(rows, c, y, a, tt, neff, config.ridge, config.slope_ridge)
    cost = np.where(np.isfinite(cost), cost, np.inf)
    return cost, config.with_consequents(genes, y, a)


@dataclass(frozen=True)
class IdentificationResult:
    """Outcome of an offline identification run.

    Attributes
    ----------
    system : fuzzy.FuzzySystem
        The best chromosome, with its input scaling.
    best_cost : (G + 1,) ndarray
        Best cost (V^2) after 0, 1, ..., G generations (Fig. 9).
    snapshots : dict
        Generation -> best genes at that generation (Figs. 6-8).
    state : GAState
    scaling : InputScaling
    """

    system: fuzzy.FuzzySystem
    best_cost: np.ndarray
    snapshots: dict
    state: GAState
    scaling: InputScaling
    unfired: int


class Identifier:
    """The genetic-fuzzy inverse identifier: a GA population over fuzzy systems and its data.

    It owns the population state; the data (rows and targets) are passed to every call, so the
    same object serves offline identification and the online sliding window.
    """

    def __init__(self, config: IdentifierConfig, scaling: InputScaling, state: GAState):
        self.config = config
        self.scaling = scaling
        self.state = state
        self._best = None  # (state, config, the best chromosome's rules): decoded once per state

    def best_rules(self) -> tuple:
        """(centers, widths, outputs, slopes or None) of the best chromosome, decoded once per
        state (the online loop asks for them three times a sample): shared arrays, not to be
        written to."""
        best = self._best
        if best is None or best[0] is not self.state or best[1] is not self.config:
            best = self._best = (self.state, self.config, self.config.decode(self.state.best_genes))
        return best[2]

    @classmethod
    def create(
        cls,
        config: IdentifierConfig,
        X: np.ndarray,
        t: np.ndarray,
        rng: np.random.Generator,
        scaling: InputScaling | None = None,
    ) -> Identifier:
        """Initial population on data rows ``X`` (physical units) and targets ``t``."""
        scaling = scaling or fit_scaling(X)
        Xn = scaling.apply(X)
        genes = initial_population(config, Xn, t, rng)
        sigma, lower, upper = gene_bounds(config, float(np.std(t)) or 1.0)
        cost, genes, _ = evaluate_genes(genes, Xn, t, config)
        state = init_state(genes, cost, config.ga, sigma=sigma, lower=lower, upper=upper)
        return cls(config, scaling, state)

    def generation(
        self,
        Xn: np.ndarray,
        t: np.ndarray,
        rng: np.random.Generator,
        *,
        moved: bool,
        weights=None,
        prior=None,
        full_fits: int | None = None,
        stats: SlidingStats | None = None,
    ) -> int:
        """One GA generation on normalized data; returns unfired samples of the best chromosome.

        With ``moved`` (the online window moved since the last call), the survivors (the elite
        the generation keeps) are re-evaluated on the new data first; the population members about
        to be replaced are not, their stale costs only weigh the selection of parents.

        ``full_fits`` (first-order hybrid only; None: every child): the children are screened
        by the least squares of their output centers with their slopes held
        (:func:`~genfuzzy.consequents.fit_outputs_given_slopes`, R unknowns instead of R (n + 1))
        and only the ``full_fits`` cheapest get the full least squares; the others enter with
        their screen fit and its cost, the exact cost of the genes they carry. Survivors always
        get the full fit.

        ``stats`` (first-order only): the population's sums on the sliding window (their caller
        moves them with it); a survivor that holds them is refitted from them, and every full fit
        of this generation leaves its sums in the row it ends in.
        """
        cfg = self.config
        state = self.state
        if not cfg.linear:
            stats = None
        children = ask(state, cfg.ga, rng)
        held = None
        if full_fits is not None and cfg.linear and full_fits < children.shape[0]:
            children, held = _screen(children, Xn, t, cfg, weights, prior, full_fits)
        sums = None
        if moved:
            # survivors and children in one evaluation (each chromosome's cost is independent)
            elite = np.argsort(state.cost, kind="stable")[: cfg.ga.elite]
            cost = np.full(state.cost.shape, np.inf)
            genes = state.genes.copy()
            if stats is not None:
                ok = stats.valid(elite, state.genes[elite])
                kept, elite = elite[ok], elite[~ok]
                if kept.size:
                    cost[kept], genes[kept] = _refit(
                        stats, kept, state.genes[kept], Xn.shape[0], t, cfg, weights, prior
                    )
            n_e = elite.size
            cost_b, genes_b, sums = _evaluate(
                np.concatenate([state.genes[elite], children]), Xn, t, cfg, weights, prior, stats
            )
            cost[elite] = cost_b[:n_e]
            genes[elite] = genes_b[:n_e]
            if stats is not None:
                stats.store(elite, genes_b[:n_e], sums[0][:n_e], sums[1][:n_e])
                sums = (sums[0][n_e:], sums[1][n_e:])
            state = reevaluate(replace(state, genes=genes), cost)
            cost_c, children = cost_b[n_e:], genes_b[n_e:]
        else:
            cost_c, children, sums = _evaluate(children, Xn, t, cfg, weights, prior, stats)
        if stats is not None:
            rows = replaced_rows(state, cfg.ga)
            k = children.shape[0]
            stats.store(rows[:k], children, sums[0], sums[1])
            stats.drop(rows[k:])
        if held is not None:
            cost_c = np.concatenate([cost_c, held[0]])
            children = np.concatenate([children, held[1]])
        self.state = tell(state, children, cost_c, cfg.ga)
        return 0

    def best_output(self, xn: np.ndarray) -> tuple[float, bool]:
        """The best chromosome's output at one normalized row ``xn`` (n,), and whether no rule fired.

        The same compiled evaluation as ``best_system().evaluate(x)`` for the physical row x with
        ``scaling.apply(x) == xn`` (bit for bit, tested), without building the system: the online
        controller's query every sample.
        """
        c, w, y, a = self.best_rules()
        row = np.ascontiguousarray(xn, dtype=np.float64)[None, :]
        if a is not None:
            out, unfired = evaluate_linear(c[None], w[None], y[None], a[None], row, return_unfired=True)
            return float(out[0, 0]), bool(unfired[0, 0])
        out, unfired = fuzzy.evaluate_population(c, w, y, row, return_unfired=True)
        return float(out[0]), bool(unfired[0])

    def best_system(self) -> fuzzy.FuzzySystem:
        """The fuzzy system of the best chromosome (built every online sample).

        The first call builds it through the validating constructor; later calls reuse that
        system's validated input scaling and names and check only the genes (finite, widths
        positive), then fill a new system of the same class without running the constructor's
        checks again: 23 instead of 47 us per call, once per online sample. Genes
        that fail the check, or a changed scaling or regressor, take the validating path, so a
        bad chromosome raises the same error as before.
        """
        cfg = self.config
        genes = self.state.best_genes
        template = getattr(self, "_template", None)
        if (
            template is not None
            and template[0] is self.scaling
            and template[1] is cfg.regressor
            and template[2] == (cfg.linear, cfg.n_rules, cfg.n_inputs)
        ):
            system = _refill_system(template[3], cfg, genes)
            if system is not None:
                return system
        system = cfg.system(genes, self.scaling, output_name=f"u(k-{cfg.regressor.lead})")
        self._template = (self.scaling, cfg.regressor, (cfg.linear, cfg.n_rules, cfg.n_inputs), system)
        return system


def _refill_system(template: fuzzy.FuzzySystem, config: IdentifierConfig, genes) -> fuzzy.FuzzySystem | None:
    """A system like ``template`` (same class, scaling, names) with the rules of ``genes``.

    None where the genes would not pass the constructor's checks (not finite, a width not
    positive or so small that 2 / w overflows) or the class has fields this does not know.
    """
    g = np.asarray(genes, dtype=np.float64)
    if g.shape != (config.n_genes,) or not np.isfinite(g).all():
        return None
    c, w, y, a = config.decode(g)
    if not ((w > 0.0).all() and np.isfinite(2.0 / w).all()):
        return None
    cls = type(template)
    arrays = {"centers": c, "widths": w, "outputs": y}
    if a is not None:
        arrays["slopes"] = a
    for name in ("input_offset", "input_scale"):
        arrays[name] = getattr(template, name)
    known = frozenset(arrays) | {"input_names", "output_name", "metadata"}
    if _FIELDS.setdefault(cls, frozenset(f.name for f in fields(cls))) != known:
        return None
    system = object.__new__(cls)
    set_ = object.__setattr__
    for name, value in arrays.items():
        value = np.array(value, dtype=np.float64)  # own read-only copies, as the constructor makes
        value.setflags(write=False)
        set_(system, name, value)
    set_(system, "input_names", template.input_names)  # a tuple of str
    set_(system, "output_name", template.output_name)
    set_(system, "metadata", {})  # best_system passes none
    return system


_FIELDS: dict = {}


def identify(
    X: np.ndarray,
    t: np.ndarray,
    config: IdentifierConfig,
    rng,
    generations: int,
    *,
    snapshot_at=(5, 20),
    scaling: InputScaling | None = None,
    callback=None,
) -> IdentificationResult:
    """Offline identification on fixed data for ``generations`` generations.

    Parameters
    ----------
    X : (N, n) ndarray
        Regressor rows (physical units), e.g. from :func:`regressor_rows`.
    t : (N,) ndarray
        Targets u(k - 1) (V).
    rng : seed or numpy.random.Generator
    callback : callable(generation, best_cost) or None
        Progress reporting (the library never prints). Returning True stops the run early (the
        result then holds the generations done; ``best_cost`` is cut to them).
    """
    rng = np.random.default_rng(rng)
    init_rng, ga_rng = rng.spawn(2)
    ident = Identifier.create(config, X, t, init_rng, scaling)
    Xn = ident.scaling.apply(X)
    best = np.empty(generations + 1)
    best[0] = ident.state.best_cost
    snapshots = {0: ident.state.best_genes.copy()}
    wanted = set(snapshot_at) | {generations}
    for g in range(1, generations + 1):
        ident.generation(Xn, t, ga_rng, moved=False)
        best[g] = ident.state.best_cost
        if g in wanted:
            snapshots[g] = ident.state.best_genes.copy()
        if callback is not None and callback(g, best[g]):
            best = best[: g + 1]
            snapshots[g] = ident.state.best_genes.copy()
            break
    system = ident.best_system()
    _, unfired = system.evaluate(X, return_unfired=True)
    return IdentificationResult(
        system=system,
        best_cost=best,
        snapshots=snapshots,
        state=ident.state,
        scaling=ident.scaling,
        unfired=int(np.count_nonzero(unfired)),
    )


@dataclass(frozen=True)
class ExcitationConfig:
    """The open-loop voltage that excites the arm for the offline warm start.

    Random levels uniform in [center - level, center + level] V, each held for a random time in
    [hold_min, hold_max] s, smoothed by the critically damped filter (a/(s+a))**3 with
    a = ``smoothing`` rad/s so that the voltage, like a tracking controller's, has no jumps. At
    2 kg, +-18 V keeps the arm in about +-1.5 rad, the working range of the +-1 rad reference.
    """

    level: float = setting(18.0, low=0, low_open=True, high=1e5, unit="V", doc="largest level")
    center: float = setting(0.0, low=-1e5, high=1e5, unit="V", doc="middle of the levels")
    hold_min: float = setting(1.0, low=0, low_open=True, high=1e5, unit="s", doc="shortest hold")
    hold_max: float = setting(3.0, low=0, low_open=True, high=1e5, unit="s", doc="longest hold")
    smoothing: float = setting(3.0, low=0, low_open=True, high=1e5, unit="rad/s", doc="filter corner")
    duration: float = setting(120.0, low=0, low_open=True, high=1e5, unit="s", doc="length of the data")

    def __post_init__(self):
        validate(self, "excitation.")
        if self.hold_min > self.hold_max:
            raise ValueError("excitation.hold_min must not exceed excitation.hold_max")


def excitation_voltage(config: ExcitationConfig, dt: float, rng: np.random.Generator) -> np.ndarray:
    """Voltage samples (V) of the excitation signal for ``config.duration`` seconds."""
    from .reference import reference_model_output

    n = int(round(config.duration / dt))
    holds = []
    total = 0.0
    while total < config.duration:
        h = rng.uniform(config.hold_min, config.hold_max)
        holds.append(h)
        total += h
    levels = rng.uniform(config.center - config.level, config.center + config.level, len(holds))
    edges = np.cumsum(holds)
    t = np.arange(n) * dt
    raw = levels[np.searchsorted(edges, t, side="right").clip(0, len(levels) - 1)]
    return reference_model_output(raw, dt, config.smoothing, 3)[1:]


def excitation_data(params, dt: float, voltages: np.ndarray) -> np.ndarray:
    """Angles y(0..N-1) (rad) of the arm from rest driven by ``voltages`` (u(k) applied after y(k))."""
    from .plant import simulate

    return simulate(params, dt, voltages)[:-1, 0]


def excitation_response(plant, dt: float, voltages: np.ndarray, rng=None) -> tuple[np.ndarray, np.ndarray]:
    """The inputs applied and the outputs y(0..N-1) of a plant from its reset, driven by ``voltages``.

    For the arm's parameters (:class:`~genfuzzy.plant.ArmParams`) this is ``voltages`` and
    :func:`excitation_data`; any other plant (:class:`~genfuzzy.plant.Plant`) is reset with
    ``rng`` and stepped, and the inputs are those it applied after its own clipping.
    """
    from .plant import ArmParams

    if isinstance(plant, ArmParams):
        return voltages, excitation_data(plant, dt, voltages)
    n = voltages.shape[0]
    y, applied = np.empty(n), np.empty(n)
    y[0] = plant.reset(rng)
    for k in range(n - 1):
        y[k + 1] = plant.step(voltages[k])
        applied[k] = plant.last_input
    low, high = plant.input_limits
    applied[n - 1] = min(max(voltages[n - 1], low), high)  # the last input is never applied
    return applied, y


def excitation_rows(excitation, plant, dt: float, rng: np.random.Generator, spec) -> tuple:
    """The warm start's data: regressor rows of ``spec`` (physical units), their targets and the
    rng left for the identification, from the excitation signal drawn from ``rng`` and ``plant``'s
    response to it (the arm's parameters or a :class:`~genfuzzy.plant.Plant`)."""
    ex_rng, id_rng = rng.spawn(2)
    u = excitation_voltage(excitation, dt, ex_rng)
    u, y = excitation_response(plant, dt, u, ex_rng)
    k = valid_indices(y.size, spec)
    return regressor_rows(y, u, k, spec, dt), regressor_targets(u, k, spec), id_rng
