"""The online identifier of Fig. 4: a sliding window of regressor rows and the GA that keeps
learning on it, warm-started offline.

Each sample the newest row enters the window (after the change detector has seen its
innovation), the GA runs its generations on the window, and the controller copies the best
chromosome. In hybrid mode the least squares pulls the consequents toward a prior (the warm
model, slowly averaged, rescaled after a detected change); see :class:`~genfuzzy.loop.LoopConfig`.
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from . import fuzzy
from ._jit import HAVE_NUMBA
from .consequents import SlidingStats
from .detect import ChangeDetector
from .fuzzy import evaluate_linear
from .identification import (
    Identifier,
    excitation_rows,
    fit_scaling,
    identify,
    query_rows,
    regressor_rows,
    regressor_targets,
)
from .reference import ReferenceStream

if TYPE_CHECKING:
    from .loop import LoopConfig

__all__ = ["Window", "warm_start", "reference_row_range", "OnlineIdentifier"]


class Window:
    """Ring buffer of the last ``size`` normalized regressor rows, their targets and weights."""

    def __init__(self, size: int, n_inputs: int):
        self.X = np.zeros((size, n_inputs))
        self.t = np.zeros(size)
        self.w = np.ones(size)
        self.count = 0
        self.size = size
        self.discounted = False

    def push(self, x: np.ndarray, target: float) -> None:
        i = self.count % self.size
        self.X[i] = x
        self.t[i] = target
        self.w[i] = 1.0
        self.count += 1

    def discount(self, factor: float) -> None:
        """Multiply the weight of every row held now by ``factor`` (rows pushed later weigh 1)."""
        self.w *= factor
        self.discounted = True

    def weights(self) -> np.ndarray | None:
        """Each row's own weight, in :meth:`view`'s order (None while every row weighs 1)."""
        if not self.discounted:
            return None
        return self.w[: min(self.count, self.size)]

    def view(self) -> tuple[np.ndarray, np.ndarray]:
        n = min(self.count, self.size)
        return self.X[:n], self.t[:n]

    def ages(self) -> np.ndarray:
        """Age in rows (0: the newest) of every row of :meth:`view`, in its order."""
        n = min(self.count, self.size)
        return (self.count - 1 - np.arange(n)) % self.size


def warm_start(
    config: LoopConfig, rng: np.random.Generator, scaling_rows: np.ndarray | None = None, stop=None
):
    """Offline identification on excitation data: the identifier the online loop starts from.

    Returns the :class:`~genfuzzy.identification.Identifier` (whole population), a dict
    describing the warm start, and the normalized excitation rows and targets (the online window
    starts from their tail). ``scaling_rows`` (physical units) widen the input scaling.
    """
    ident_cfg = config.identifier
    spec = ident_cfg.regressor
    X, t, id_rng = excitation_rows(config.excitation, config.plant, config.dt, rng, spec)
    scaling = fit_scaling(X if scaling_rows is None else np.concatenate([X, scaling_rows]))
    if config.warm_generations > 0:
        result = identify(
            X,
            t,
            ident_cfg,
            id_rng,
            config.warm_generations,
            scaling=scaling,
            snapshot_at=(),
            callback=None if stop is None else (lambda g, cost: bool(stop())),
        )
        ident = Identifier(ident_cfg, scaling, result.state)
        info = {
            "generations": len(result.best_cost) - 1,
            "best_cost": float(result.best_cost[-1]),
            "rmse": float(math.sqrt(result.best_cost[-1])),
            "target_std": float(np.std(t)),
        }
    else:
        ident = Identifier.create(ident_cfg, X, t, id_rng, scaling)
        info = {"generations": 0, "best_cost": float(ident.state.best_cost), "target_std": float(np.std(t))}
    info["nrmse"] = float(math.sqrt(info["best_cost"]) / (np.std(t) or 1.0))
    return ident, info, (scaling.apply(X), t)


def reference_row_range(reference, spec, dt: float, n: int, chunk: int = 10_000) -> np.ndarray:
    """Minima and maxima (2, n_inputs) of the controller's query rows of samples 0..n-1.

    The rows are the query rows of the padded reference (zeros before sample 0; outputs only:
    ``spec`` has no ``u_lags``), built from a fresh reference stream ``chunk`` rows at a time, so
    a long run never holds all of its reference rows at once.
    """
    pad = spec.max_lag + 2
    lead = spec.lead
    stream = ReferenceStream(reference, dt)
    seg = np.full(pad, reference.offset)  # yr_h[a0 : a0 + seg.size]; yr_h[pad + j] = yr(j)
    a0 = 0
    lo = hi = None
    for k0 in range(0, n, chunk):
        k1 = min(n, k0 + chunk)
        end = pad + k1 + lead  # the block's rows read yr_h up to index end - 1
        _, yr = stream.next(end - (a0 + seg.size))
        seg = np.concatenate([seg, yr])
        block = query_rows(seg, seg, np.arange(pad + k0, end - lead) - a0, spec, dt)
        bmin, bmax = block.min(axis=0), block.max(axis=0)
        lo = bmin if lo is None else np.minimum(lo, bmin)
        hi = bmax if hi is None else np.maximum(hi, bmax)
        cut = end - spec.max_lag - a0  # the next block reads from index end - max_lag on
        seg = seg[cut:]
        a0 += cut
    return np.stack([lo, hi])


def _rescaled_prior(ident: Identifier, base: tuple, window: Window, rows: int) -> tuple:
    """``base`` (outputs, slopes or None) times the gain that best maps the best chromosome's
    rules with ``base``'s consequents onto the targets of the newest ``rows`` rows of ``window``
    (least squares through the origin, limited to [0.1, 10])."""
    X, t = window.view()
    newest = window.ages() < rows
    Xr, tr = X[newest], t[newest]
    c, w, _, _ = ident.best_rules()
    y0, a0 = base
    if a0 is not None:
        f = evaluate_linear(c[None], w[None], y0[None], a0[None], Xr)[0]
    else:
        f = fuzzy.evaluate_population(c, w, y0, Xr)
    ff = float(f @ f)
    if not (ff > 0 and math.isfinite(ff)):
        return base
    g = min(10.0, max(0.1, float(tr @ f) / ff))
    return (g * y0, None if a0 is None else g * a0)


class OnlineIdentifier:
    """The warm-started identifier learning on its sliding window, one :meth:`learn` per sample.

    ``ident``, ``Xe``, ``te`` come from :func:`warm_start`; the window starts full of the tail of
    the warm-start rows and slides into closed-loop data, so the online GA never fits a handful
    of rows.

    First-order rules keep each population row's least-squares sums on the window
    (:class:`~genfuzzy.consequents.SlidingStats`, centered on the first window's mean), moved by
    the row that enters and the row that leaves; :attr:`sliding` (class attribute, True) turns
    that off, for comparisons: every fit then passes over the window's rows.
    """

    sliding = True

    def __init__(self, config: LoopConfig, ident: Identifier, Xe: np.ndarray, te: np.ndarray):
        self.config = config
        self.spec = spec = config.identifier.regressor
        self.dt = config.dt
        self.window = Window(config.window, spec.n_inputs)
        for x_row, target in zip(Xe[-config.window :], te[-config.window :], strict=True):
            self.window.push(x_row, target)
        self.decay = None
        if config.forgetting > 0:
            self.decay = np.exp(-config.dt / config.forgetting * np.arange(config.window))
        self.prior = None
        if config.ridge_target == "warm" and ident.config.mode == "hybrid":
            _, _, y0, a0 = ident.config.decode(ident.state.best_genes)
            self.prior = (y0.copy(), None if a0 is None else a0.copy())
        if config.online_mutation_scale != 1.0:
            ga = ident.config.ga
            scale = ga.mutation_scale * config.online_mutation_scale
            ident.config = replace(ident.config, ga=replace(ga, mutation_scale=scale))
        self.ident = ident
        self.detector = ChangeDetector(config.detect, config.dt, filtered=bool(config.measurement_filter))
        self.detections: list[float] = []
        self._rescale_base = None  # the prior held at the last detection, while the rescale lasts
        self._rescale_rows = 0
        self._rescale_end = -1
        self._widened_end = -1  # the last sample of the widened search after a detection
        self.stats = None
        cfg = ident.config
        if self.sliding and HAVE_NUMBA and cfg.linear and config.generations_per_sample > 0:
            X0, _ = self.window.view()
            self.stats = SlidingStats(
                cfg.ga.population, cfg.n_rules, cfg.n_inputs, X0.mean(axis=0), config.window
            )

    @property
    def scaling(self):
        return self.ident.scaling

    def learn(self, yf: np.ndarray, uf: np.ndarray, i: int, k: int, ga_rng) -> bool:
        """Take the row of history index ``i`` (sample ``k``) from the identifier's histories
        ``yf``, ``uf`` and run the sample's generations; True if they ran."""
        row_n = self.ident.scaling.apply(regressor_rows(yf, uf, i, self.spec, self.dt))
        return self.learn_row(row_n, float(regressor_targets(uf, i, self.spec)), k, ga_rng)

    def learn_row(self, row_n: np.ndarray, target: float, k: int, ga_rng) -> bool:
        """:meth:`learn` given sample ``k``'s normalized row ``row_n`` and its target (V)."""
        spec, config = self.spec, self.config
        leaving = self._leaving() if self.stats is not None else None
        detected = False
        if self.detector.active:
            innovation = target - self.ident.best_output(row_n)[0]
            if self.detector.update(innovation, self.ident.state.best_cost):
                self._on_detection(k)
                detected = True
        self.window.push(row_n, target)
        if leaving is not None:
            scale = self.config.detect.discount if detected else 1.0
            if self.decay is not None:
                scale *= self.decay[1] if self.decay.size > 1 else 1.0
            self.stats.slide(row_n, target, 1.0, *leaving, scale)
        self._update_rescale(k)
        Xw, tw, weights = self._data()
        full_fits = config.online_full_fits
        if k <= self._widened_end:  # widest while the model re-forms after a detected change
            full_fits = max(full_fits, config.detect.full_fits)
        ran = False
        if Xw.shape[0] >= min(config.window, 4 * spec.n_inputs):
            for g in range(config.generations_per_sample):
                self.ident.generation(
                    Xw,
                    tw,
                    ga_rng,
                    moved=(g == 0),
                    weights=weights,
                    prior=self.prior,
                    full_fits=full_fits,
                    stats=self.stats,
                )
            self._average_prior()
            ran = True
        return ran

    def prepare(self) -> None:
        """Load every compiled kernel a sample calls (from numba's cache, or compile it) before
        the first sample, by two samples' learning and a query on a copy of this identifier: in a
        new process the first samples then cost what the others do, not the 50 ms or more of
        loading them (late against dt = 50 ms). This identifier is left as it was."""
        if not HAVE_NUMBA:
            return
        shared = (self.config, self.ident.config, self.ident.scaling)
        twin = copy.deepcopy(self, memo={id(obj): obj for obj in shared})
        X, t = twin.window.view()
        rng = np.random.default_rng(0)
        for k in range(2):  # the second refits survivors from the sums the first left
            twin.learn_row(X[-1].copy(), float(t[-1]), k, rng)
        twin.output(X[-1])

    def _leaving(self) -> tuple:
        """(row, target, weight) of the row the next push overwrites (weight 0: none leaves)."""
        window = self.window
        if window.count < window.size:
            return np.zeros(window.X.shape[1]), 0.0, 0.0
        j = window.count % window.size
        weight = window.w[j] * (1.0 if self.decay is None else self.decay[window.size - 1])
        return window.X[j].copy(), float(window.t[j]), float(weight)

    def _on_detection(self, k: int) -> None:
        detect = self.config.detect
        self.window.discount(detect.discount)
        self.detections.append(k * self.dt)
        self._widened_end = k + int(round(detect.rescale / self.dt))
        if detect.rescale > 0 and self.prior is not None:
            self._rescale_base, self._rescale_rows = self.prior, 0
            self._rescale_end = self._widened_end

    def _update_rescale(self, k: int) -> None:
        if self._rescale_base is None:
            return
        if k > self._rescale_end:
            self._rescale_base = None
            return
        self._rescale_rows += 1
        if self._rescale_rows >= 3:
            self.prior = _rescaled_prior(self.ident, self._rescale_base, self.window, self._rescale_rows)

    def _data(self):
        """The window's rows, targets and weights (forgetting and discounts)."""
        window = self.window
        Xw, tw = window.view()
        weights = None if self.decay is None else self.decay[window.ages()]
        own = window.weights()
        if own is not None:
            weights = own if weights is None else weights * own
        return Xw, tw, weights

    def _average_prior(self) -> None:
        """The slow exponential average of the best consequents (``prior_time_constant``)."""
        tc = self.config.prior_time_constant
        if self.prior is None or tc <= 0 or self._rescale_base is not None:
            return
        _, _, yb, ab = self.ident.best_rules()
        gain = min(1.0, self.dt / tc)
        p = self.prior
        self.prior = (p[0] + gain * (yb - p[0]), None if ab is None else p[1] + gain * (ab - p[1]))

    def output(self, xqn: np.ndarray) -> tuple[float, bool]:
        """The best chromosome's voltage (V) at the normalized query row ``xqn`` and whether no
        rule fired: the controller's copy of the identifier."""
        return self.ident.best_output(xqn)
