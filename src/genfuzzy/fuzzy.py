"""The fuzzy system of the inverse model (paper Section IV, equations 5-8), zero and first order.

A system has R rules over n inputs. Rule L has, for every input i, a triangular membership function
with center ``c_iL`` and full base width ``w_iL`` (equation 6),

    mu_iL(x_i) = max(0, 1 - 2 |x_i - c_iL| / w_iL),

which is 1 at the center and 0 from ``c_iL +/- w_iL / 2`` outwards; its firing is the product of
its memberships (equation 7), and the output is the center average of the rules' outputs
(equations 5 and 8),

    f(x) = sum_L g_L(x) fire_L(x) / sum_L fire_L(x).

The paper's rules are zero order, ``g_L = y_L`` (:class:`FuzzySystem`). First-order rules
(Takagi-Sugeno-Kang, beyond the paper; :class:`LinearFuzzySystem`) output
``g_L(x) = y_L + a_L . (x - c_L)``: the inverse of the arm (equation 1) is linear in the angle's
derivatives with angle-dependent coefficients, which a handful of first-order rules represent and
dozens of constant rules only approximate. ``slopes = 0`` is the paper's system.

Floating point: the membership is computed as ``1 - |x - c| * h`` with ``h = 2 / w``, the product in
input order and the sums in rule order, identically in the plain reference
(:func:`evaluate_population_reference`), the NumPy fallback and the compiled kernel, which therefore
agree bit for bit.
First-order rules are evaluated by :func:`evaluate_linear` (compiled when numba is present), equal
to its dense NumPy reference :func:`evaluate_linear_reference` to rounding.

No rule fires
-------------
The paper is silent on a sample where every firing is exactly 0 (the sum is 0). Here the output
is then the output of the *nearest* rule, nearest meaning the smallest normalized Chebyshev
distance ``max_i 2 |x_i - c_iL| / w_iL`` (the factor by which the rule's widths would have to grow
for it to fire; ties go to the lowest rule index). An inverse controller thus still produces a
sensible voltage just outside the region it has learned instead of 0 V. Such samples are reported:
``return_unfired`` of :func:`evaluate_population` gives the mask, :func:`population_cost` the count
per chromosome.

Gene layout
-----------
The genetic algorithm works on flat float64 gene vectors of ``G = 2 R n + R`` genes (780 for
R = 60, n = 6): ``[centers (R n, rule-major), widths (R n, rule-major), outputs (R)]``; see
:func:`encode` and :func:`decode`, which take a leading population axis. First-order chromosomes
append the slopes (R n, rule-major): :func:`encode_linear`, :func:`decode_linear`.

The evaluation functions trust the caller for the widths (positive, with ``2 / w`` finite: the GA
repairs them); the system classes validate everything at their boundary.

Rule-table files
----------------
``save`` writes a JSON rule table tagged with its class (``"format"``: :data:`FORMAT_TAG` or
:data:`LINEAR_FORMAT_TAG`); :func:`load_system` returns an instance of the class a file was saved
from, and each class's ``load`` refuses a table of the other order, so slopes are never dropped or
invented. A first-order table tagged :data:`FORMAT_TAG` with ``"consequent": "linear"`` (or slopes
in its rules) is read as first order.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from os import PathLike
from typing import Any

import numpy as np

from ._jit import fuzzy as _kernels

__all__ = [
    "FORMAT_TAG",
    "FORMAT_VERSION",
    "FuzzySystem",
    "LINEAR_FORMAT_TAG",
    "LinearFuzzySystem",
    "decode",
    "decode_linear",
    "encode",
    "encode_linear",
    "evaluate_linear",
    "evaluate_linear_reference",
    "evaluate_population",
    "evaluate_population_reference",
    "load_system",
    "n_genes",
    "n_genes_linear",
    "normalized_firing",
    "population_cost",
    "system_from_dict",
    "triangular_membership",
]

#: Version of the JSON rule-table format written by ``save`` (both orders).
FORMAT_VERSION = 1
#: ``"format"`` of a zero-order rule table (:class:`FuzzySystem`).
FORMAT_TAG = "genfuzzy.FuzzySystem"
#: ``"format"`` of a first-order rule table (:class:`LinearFuzzySystem`).
LINEAR_FORMAT_TAG = "genfuzzy.LinearFuzzySystem"


# ----------------------------------------------------------------------------------------------
# Membership and gene layout
# ----------------------------------------------------------------------------------------------


def triangular_membership(x, center, width) -> np.ndarray:
    """Triangular membership ``max(0, 1 - 2 |x - center| / width)`` (equation 6), broadcasting.

    Parameters
    ----------
    x, center, width : array_like
        Input value(s), the triangle's peak and its full base width (> 0), in the same units.

    Returns
    -------
    ndarray
        Membership in [0, 1]: 1 at ``center``, 0 from ``center +/- width / 2`` outwards.
    """
    x, center, width = (np.asarray(a, dtype=np.float64) for a in (x, center, width))
    return np.maximum(1.0 - np.abs(x - center) * (2.0 / width), 0.0)


def n_genes(n_rules: int, n_inputs: int) -> int:
    """Genes of one chromosome, ``2 R n + R`` (780 for 60 rules and 6 inputs)."""
    for name, value in (("n_rules", n_rules), ("n_inputs", n_inputs)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return 2 * int(n_rules) * int(n_inputs) + int(n_rules)


def encode(centers, widths, outputs) -> np.ndarray:
    """Flat gene vectors from rule parameters.

    Parameters
    ----------
    centers, widths : (..., R, n) array_like
    outputs : (..., R) array_like
        Leading axes (a population, or none) must agree.

    Returns
    -------
    genes : (..., 2 R n + R) ndarray, float64
        ``[centers (R n, rule-major), widths (R n, rule-major), outputs (R)]``.
    """
    c = np.asarray(centers, dtype=np.float64)
    w = np.asarray(widths, dtype=np.float64)
    y = np.asarray(outputs, dtype=np.float64)
    if c.ndim < 2 or w.shape != c.shape or y.shape != c.shape[:-1]:
        raise ValueError(
            "encode needs centers and widths of one shape (..., R, n) and outputs (..., R), got "
            f"{c.shape}, {w.shape} and {y.shape}"
        )
    return _join(c, w, y, None)


def _join(c, w, y, a) -> np.ndarray:
    """The genes of validated rule arrays (``a``: slopes or None), filled into one new array."""
    lead, (R, n) = c.shape[:-2], c.shape[-2:]
    Rn = R * n
    out = np.empty(lead + (2 * Rn + R + (0 if a is None else Rn),))
    out[..., :Rn] = c.reshape(*lead, Rn)
    out[..., Rn : 2 * Rn] = w.reshape(*lead, Rn)
    out[..., 2 * Rn : 2 * Rn + R] = y
    if a is not None:
        out[..., 2 * Rn + R :] = a.reshape(*lead, Rn)
    return out


def decode(genes, n_rules: int, n_inputs: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rule parameters from flat gene vectors (the inverse of :func:`encode`).

    Parameters
    ----------
    genes : (..., 2 R n + R) array_like
    n_rules, n_inputs : int
        R and n.

    Returns
    -------
    centers, widths : (..., R, n) ndarray
    outputs : (..., R) ndarray
        C-contiguous float64 copies, ready for :func:`population_cost`.
    """
    G = n_genes(n_rules, n_inputs)
    g = np.asarray(genes, dtype=np.float64)
    if g.ndim < 1 or g.shape[-1] != G:
        raise ValueError(
            f"genes must have {G} genes on the last axis for {n_rules} rules and {n_inputs} inputs, "
            f"got shape {g.shape}"
        )
    return _split(g, n_rules, n_inputs)


def _split(g: np.ndarray, R: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centers, widths and outputs (C-contiguous) of float64 genes of either layout."""
    lead, Rn = g.shape[:-1], R * n
    centers = np.ascontiguousarray(g[..., :Rn].reshape(*lead, R, n))
    widths = np.ascontiguousarray(g[..., Rn : 2 * Rn].reshape(*lead, R, n))
    outputs = np.ascontiguousarray(g[..., 2 * Rn : 2 * Rn + R])
    return centers, widths, outputs


def n_genes_linear(n_rules: int, n_inputs: int) -> int:
    """Genes of a first-order chromosome, ``2 R n + R + R n``: the zero-order layout, then slopes."""
    return n_genes(n_rules, n_inputs) + n_rules * n_inputs


def encode_linear(centers, widths, outputs, slopes) -> np.ndarray:
    """Genes (..., G) of first-order rules: :func:`encode`'s layout, then the slopes (..., R, n) rule-major."""
    c = np.asarray(centers, dtype=np.float64)
    w = np.asarray(widths, dtype=np.float64)
    y = np.asarray(outputs, dtype=np.float64)
    a = np.asarray(slopes, dtype=np.float64)
    if c.ndim < 2 or w.shape != c.shape or a.shape != c.shape or y.shape != c.shape[:-1]:
        raise ValueError(
            "encode_linear needs centers, widths and slopes of one shape (..., R, n) and outputs "
            f"(..., R), got {c.shape}, {w.shape}, {a.shape} and {y.shape}"
        )
    return _join(c, w, y, a)


def decode_linear(genes, n_rules: int, n_inputs: int):
    """Inverse of :func:`encode_linear`: centers, widths (..., R, n), outputs (..., R), slopes (..., R, n)."""
    genes = np.asarray(genes, dtype=np.float64)
    G = n_genes_linear(n_rules, n_inputs)
    if genes.ndim < 1 or genes.shape[-1] != G:
        raise ValueError(f"genes must have {G} entries, got {genes.shape[-1] if genes.ndim else 'a scalar'}")
    c, w, y = _split(genes, n_rules, n_inputs)
    slopes = genes[..., G - n_rules * n_inputs :].reshape(genes.shape[:-1] + (n_rules, n_inputs))
    return c, w, y, slopes


# ----------------------------------------------------------------------------------------------
# Population evaluation
# ----------------------------------------------------------------------------------------------


def _as_population(centers, widths, outputs, inputs, *, allow_single: bool):
    """float64 C-contiguous (P, R, n), (P, R, n), (P, R), (N, n) and whether one system was given."""
    c = np.ascontiguousarray(centers, dtype=np.float64)
    w = np.ascontiguousarray(widths, dtype=np.float64)
    y = np.ascontiguousarray(outputs, dtype=np.float64)
    x = np.ascontiguousarray(inputs, dtype=np.float64)
    single = allow_single and c.ndim == 2
    if single:
        c, w, y = c[None], w[None], y[None]
    expected = "(R, n) or (P, R, n)" if allow_single else "(P, R, n)"
    if c.ndim != 3 or c.shape[1] < 1 or c.shape[2] < 1:
        raise ValueError(f"centers must have shape {expected} with R, n >= 1, got {np.shape(centers)}")
    P, R, n = c.shape
    if w.shape != c.shape:
        raise ValueError(f"widths must have the shape of centers {c.shape}, got {np.shape(widths)}")
    if y.shape != (P, R):
        raise ValueError(f"outputs must have shape {(P, R)} (one per rule), got {np.shape(outputs)}")
    if x.ndim != 2 or x.shape[1] != n:
        raise ValueError(f"inputs must have shape (N, {n}), got {np.shape(inputs)}")
    return c, w, y, x, single


def evaluate_population(centers, widths, outputs, inputs, *, return_unfired: bool = False):
    """Outputs of P fuzzy systems on N samples (equations 5-8), nearest-rule fallback included.

    Parameters
    ----------
    centers, widths : (P, R, n) array_like
        Membership centers ``c_iL`` and full base widths ``w_iL`` (> 0) of every chromosome, in
        the (normalized) units of ``inputs``. A single system may be given as (R, n).
    outputs : (P, R) array_like
        Output centers ``y_L`` ((R,) for a single system).
    inputs : (N, n) array_like
        Samples, one per row.
    return_unfired : bool
        Also return the mask of samples where no rule fired (the fallback was used).

    Returns
    -------
    out : (P, N) ndarray, or (N,) for a single system
    unfired : (P, N) or (N,) bool ndarray
        Only with ``return_unfired``.
    """
    c, w, y, x, single = _as_population(centers, widths, outputs, inputs, allow_single=True)
    if x.shape[0] == 0:
        out, unfired = np.empty((c.shape[0], 0)), np.zeros((c.shape[0], 0), dtype=bool)
    elif _kernels.HAVE_NUMBA:
        out, unfired = _kernels.evaluate_jit(c, w, y, x)
    else:
        out, unfired = _kernels.evaluate_numpy(c, w, y, x)
    if single:
        out, unfired = out[0], unfired[0]
    return (out, unfired) if return_unfired else out


def population_cost(centers, widths, outputs, inputs, targets, *, parallel: bool = False):
    """Mean squared error of every chromosome against the targets: the GA's cost.

    One fused pass per chromosome (no (P, N) temporaries in the compiled path).

    Parameters
    ----------
    centers, widths : (P, R, n) array_like
    outputs : (P, R) array_like
    inputs : (N, n) array_like
        N >= 1 samples (the identification window).
    targets : (N,) array_like
        Desired outputs (for the inverse model: the applied voltages, V).
    parallel : bool
        Spread the chromosomes over numba's threads. Off by default; the results are identical
        either way (every chromosome is computed by one thread in the same order).

    Returns
    -------
    cost : (P,) ndarray
        ``mean((f(x) - t)**2)`` over the samples, in the squared units of ``targets``.
    unfired : (P,) int ndarray
        Samples where no rule fired (the nearest-rule fallback was used).
    """
    c, w, y, x, _ = _as_population(centers, widths, outputs, inputs, allow_single=False)
    t = np.ascontiguousarray(targets, dtype=np.float64)
    if t.shape != (x.shape[0],) or x.shape[0] == 0:
        raise ValueError(f"targets must have shape ({x.shape[0]},) with at least one sample, got {t.shape}")
    if not _kernels.HAVE_NUMBA:
        return _kernels.cost_numpy(c, w, y, x, t)
    if parallel:
        return _kernels.cost_jit_parallel(c, w, y, x, t)
    return _kernels.cost_jit_cached(c, w, y, x, t)


def evaluate_population_reference(centers, widths, outputs, inputs, *, return_unfired: bool = False):
    """Plain loops over chromosomes, samples, rules and inputs: slow, obviously right; the oracle.

    Same parameters, returns and floating-point operations as :func:`evaluate_population`.
    """
    c, w, y, x, single = _as_population(centers, widths, outputs, inputs, allow_single=True)
    P, R, n = c.shape
    N = x.shape[0]
    c, w, y, x = c.tolist(), w.tolist(), y.tolist(), x.tolist()  # Python floats: IEEE doubles
    out = np.empty((P, N))
    unfired = np.zeros((P, N), dtype=bool)
    for p in range(P):
        for s in range(N):
            num = 0.0
            den = 0.0
            for L in range(R):
                fire = 1.0
                for i in range(n):
                    mu = 1.0 - abs(x[s][i] - c[p][L][i]) * (2.0 / w[p][L][i])
                    fire *= max(mu, 0.0)
                num += y[p][L] * fire
                den += fire
            if den > 0.0:
                out[p, s] = num / den
            else:
                dist = [
                    max(abs(x[s][i] - c[p][L][i]) * (2.0 / w[p][L][i]) for i in range(n)) for L in range(R)
                ]
                out[p, s] = y[p][dist.index(min(dist))]  # index(): the first, lowest rule, on ties
                unfired[p, s] = True
    if single:
        out, unfired = out[0], unfired[0]
    return (out, unfired) if return_unfired else out


def normalized_firing(centers, widths, X) -> tuple[np.ndarray, np.ndarray]:
    """Dense normalized firing with the nearest-rule fallback, plain NumPy.

    Parameters
    ----------
    centers, widths : (P, R, n) ndarray
    X : (N, n) ndarray
        Normalized inputs.

    Returns
    -------
    phi : (P, N, R) ndarray
        ``fire_L / sum_L fire_L``; rows sum to one (all weight on the nearest rule where none fires).
    unfired : (P, N) bool ndarray
    """
    d = np.abs(X[None, None, :, :] - centers[:, :, None, :]) * (2.0 / widths[:, :, None, :])  # (P,R,N,n)
    fire = np.prod(np.maximum(0.0, 1.0 - d), axis=-1)  # (P, R, N)
    total = fire.sum(axis=1)  # (P, N)
    phi = np.zeros_like(fire)
    ok = total > 0
    np.divide(fire, total[:, None, :], out=phi, where=ok[:, None, :])
    nearest = np.argmin(d.max(axis=-1), axis=1)  # (P, N), ties -> lowest index
    p_idx, n_idx = np.nonzero(~ok)
    phi[p_idx, nearest[p_idx, n_idx], n_idx] = 1.0
    return np.transpose(phi, (0, 2, 1)), (~ok)


def evaluate_linear(centers, widths, outputs, slopes, inputs, *, return_unfired: bool = False):
    """Outputs (P, N) of P first-order systems on N normalized samples, nearest-rule fallback included.

    Parameters
    ----------
    centers, widths, slopes : (P, R, n) array_like
        Slopes ``a_L`` in output units per normalized input unit.
    outputs : (P, R) array_like
    inputs : (N, n) array_like
    return_unfired : bool
        Also return the (P, N) mask of samples where no rule fired.

    Compiled when numba is present; equal to :func:`evaluate_linear_reference` to rounding.
    """
    c = np.ascontiguousarray(centers, dtype=np.float64)
    w = np.ascontiguousarray(widths, dtype=np.float64)
    y = np.ascontiguousarray(outputs, dtype=np.float64)
    a = np.ascontiguousarray(slopes, dtype=np.float64)
    x = np.ascontiguousarray(inputs, dtype=np.float64)
    if not _kernels.HAVE_NUMBA:
        return evaluate_linear_reference(c, w, y, a, x, return_unfired=return_unfired)
    out, unfired = _kernels.evaluate_linear_jit(c, w, y, a, x)
    return (out, unfired) if return_unfired else out


def evaluate_linear_reference(centers, widths, outputs, slopes, inputs, *, return_unfired: bool = False):
    """:func:`evaluate_linear` by dense NumPy broadcasting: the oracle, and the path without numba."""
    c = np.asarray(centers, dtype=np.float64)
    a = np.asarray(slopes, dtype=np.float64)
    y = np.asarray(outputs, dtype=np.float64)
    x = np.asarray(inputs, dtype=np.float64)
    phi, unfired = normalized_firing(c, np.asarray(widths, dtype=np.float64), x)  # (P, N, R)
    rule_out = y[:, None, :] + np.einsum("prj,psrj->psr", a, x[None, :, None, :] - c[:, None, :, :])
    out = np.einsum("psr,psr->ps", phi, rule_out)
    return (out, unfired) if return_unfired else out


# ----------------------------------------------------------------------------------------------
# One fuzzy system with its input scaling, saved as a JSON rule table
# ----------------------------------------------------------------------------------------------


def _checked_array(value, name: str, shape: tuple, *, positive: bool = False) -> np.ndarray:
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of numbers, got {value!r:.80}") from exc
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a[~np.isfinite(a)][0]!r}")
    if positive and not (np.all(a > 0.0) and np.all(np.isfinite(2.0 / a))):
        raise ValueError(f"{name} must be positive (and not subnormal), got {a[~(a > 0.0)].ravel()[:1]!r}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False, repr=False)
class FuzzySystem:
    """A fuzzy system (R rules over n inputs) with the scaling of its inputs.

    The rules work on normalized inputs ``(x - input_offset) / input_scale``; calling the system
    applies the scaling, so it takes and returns physical units.

    Attributes
    ----------
    centers : (R, n) ndarray
        Membership centers ``c_iL`` (normalized units).
    widths : (R, n) ndarray
        Full base widths ``w_iL`` > 0 (normalized units).
    outputs : (R,) ndarray
        Output centers ``y_L`` (units of the output, e.g. V).
    input_offset, input_scale : (n,) ndarray
        Normalization of the physical inputs; default 0 and 1 (inputs already normalized).
    input_names : tuple of str
        One name per input; default ``("x0", "x1", ...)``.
    output_name : str
    metadata : dict
        Free-form, JSON-serializable information saved with the system (e.g. how it was trained).
    """

    centers: np.ndarray
    widths: np.ndarray
    outputs: np.ndarray
    input_offset: np.ndarray | None = None
    input_scale: np.ndarray | None = None
    input_names: tuple = ()
    output_name: str = "y"
    metadata: dict = field(default_factory=dict)

    _format_tag = FORMAT_TAG  # the "format" of its rule table (a class attribute, not a field)

    def __post_init__(self):
        c = np.asarray(self.centers)
        if c.ndim != 2 or c.shape[0] < 1 or c.shape[1] < 1:
            raise ValueError(f"centers must have shape (R, n) with R, n >= 1, got {c.shape}")
        R, n = c.shape
        offset = np.zeros(n) if self.input_offset is None else self.input_offset
        scale = np.ones(n) if self.input_scale is None else self.input_scale
        names = tuple(self.input_names) if len(self.input_names) else tuple(f"x{i}" for i in range(n))
        if len(names) != n or not all(isinstance(s, str) for s in names):
            raise ValueError(f"input_names must be {n} strings, got {self.input_names!r}")
        if not isinstance(self.output_name, str):
            raise ValueError(f"output_name must be a string, got {self.output_name!r}")
        if not isinstance(self.metadata, dict):
            raise ValueError(f"metadata must be a dict, got {type(self.metadata).__name__}")
        set_ = object.__setattr__
        set_(self, "centers", _checked_array(self.centers, "centers", (R, n)))
        set_(self, "widths", _checked_array(self.widths, "widths", (R, n), positive=True))
        set_(self, "outputs", _checked_array(self.outputs, "outputs", (R,)))
        set_(self, "input_offset", _checked_array(offset, "input_offset", (n,)))
        set_(self, "input_scale", _checked_array(scale, "input_scale", (n,), positive=True))
        set_(self, "input_names", names)
        set_(self, "metadata", dict(self.metadata))

    @property
    def n_rules(self) -> int:
        return self.centers.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.centers.shape[1]

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(n_rules={self.n_rules}, n_inputs={self.n_inputs}, "
            f"input_names={self.input_names!r}, output_name={self.output_name!r})"
        )

    def normalize(self, x) -> np.ndarray:
        """Inputs in the rules' units: ``(x - input_offset) / input_scale``; x (..., n)."""
        return (np.asarray(x, dtype=np.float64) - self.input_offset) / self.input_scale

    def evaluate(self, x, *, return_unfired: bool = False):
        """Output for physical inputs x (N, n) -> (N,), or x (n,) -> float.

        With ``return_unfired`` also the mask (N,) (or a bool) of samples where no rule fired
        and the nearest rule's output was used.
        """
        xa = np.asarray(x, dtype=np.float64)
        n = self.n_inputs
        if xa.shape not in ((n,),) and (xa.ndim != 2 or xa.shape[1] != n):
            raise ValueError(f"x must have shape (N, {n}) or ({n},), got {xa.shape}")
        if not np.all(np.isfinite(xa)):
            raise ValueError("x must be finite")
        out, unfired = self._evaluate_normalized(np.atleast_2d(self.normalize(xa)))
        if xa.ndim == 1:
            out, unfired = float(out[0]), bool(unfired[0])
        return (out, unfired) if return_unfired else out

    def _evaluate_normalized(self, xn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Outputs (N,) and the unfired mask (N,) at normalized inputs xn (N, n)."""
        return evaluate_population(self.centers, self.widths, self.outputs, xn, return_unfired=True)

    def __call__(self, x):
        """Output for physical inputs x (N, n) -> (N,), or x (n,) -> float."""
        return self.evaluate(x)

    # -- genes ----------------------------------------------------------------------------------

    def to_genes(self) -> np.ndarray:
        """The chromosome of this system, (2 R n + R,); see :func:`encode`."""
        return encode(self.centers, self.widths, self.outputs)

    @classmethod
    def _rule_arrays(cls, genes: np.ndarray, n_rules: int, n_inputs: int) -> dict:
        c, w, y = decode(genes, n_rules, n_inputs)
        return {"centers": c, "widths": w, "outputs": y}

    @classmethod
    def from_genes(
        cls,
        genes,
        n_rules: int,
        n_inputs: int,
        *,
        input_offset=None,
        input_scale=None,
        input_names: tuple = (),
        output_name: str = "y",
        metadata: dict | None = None,
    ) -> FuzzySystem:
        """The system of one chromosome (its class's layout: :func:`encode` or :func:`encode_linear`)."""
        genes = np.asarray(genes, dtype=np.float64)
        if genes.ndim != 1:
            raise ValueError(f"genes must be one chromosome (G,), got shape {genes.shape}")
        return cls(
            **cls._rule_arrays(genes, n_rules, n_inputs),
            input_offset=input_offset,
            input_scale=input_scale,
            input_names=input_names,
            output_name=output_name,
            metadata={} if metadata is None else metadata,
        )

    # -- JSON rule table ------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """JSON-ready rule table: its class's format tag, per rule its parameters, scaling, metadata."""
        rules = [
            {"centers": c, "widths": w, "output": y}
            for c, w, y in zip(
                self.centers.tolist(), self.widths.tolist(), self.outputs.tolist(), strict=True
            )
        ]
        return {
            "format": self._format_tag,
            "version": FORMAT_VERSION,
            "n_rules": self.n_rules,
            "n_inputs": self.n_inputs,
            "input_names": list(self.input_names),
            "output_name": self.output_name,
            "input_scaling": {"offset": self.input_offset.tolist(), "scale": self.input_scale.tolist()},
            "metadata": _json_ready(self.metadata),
            "rules": rules,
        }

    @classmethod
    def from_dict(cls, data: dict) -> FuzzySystem:
        """Inverse of :meth:`to_dict`; ValueError on bad data or on a table of the other order.

        :func:`system_from_dict` takes a table of either order.
        """
        found = _table_class(data)
        if found is not cls:
            raise ValueError(_other_order(cls, found))
        return cls(**_table_fields(data, linear=found is LinearFuzzySystem))

    def save(self, path: str | PathLike) -> None:
        """Write the rule table as JSON (one rule per line; floats round-trip exactly)."""
        d = self.to_dict()
        rules = d.pop("rules")
        try:
            head = [f"  {json.dumps(k)}: {json.dumps(v, allow_nan=False)}" for k, v in d.items()]
        except (TypeError, ValueError) as exc:
            raise ValueError(f"metadata must be JSON-serializable: {exc}") from exc
        body = ",\n".join(f"    {json.dumps(r, allow_nan=False)}" for r in rules)
        text = "{\n" + ",\n".join(head) + ',\n  "rules": [\n' + body + "\n  ]\n}\n"
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)

    @classmethod
    def load(cls, path: str | PathLike) -> FuzzySystem:
        """Read a rule table of this class written by :meth:`save` (see :func:`load_system`).

        ValueError on a corrupted or invalid file, or on a table of the other order.
        """
        data = _read_table(path)
        try:
            return cls.from_dict(data)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc


@dataclass(frozen=True, eq=False, repr=False)
class LinearFuzzySystem(FuzzySystem):
    """A :class:`FuzzySystem` with first-order rules: rule L outputs ``y_L + a_L . (x_n - c_L)``.

    ``x_n`` are the normalized inputs. ``slopes`` (R, n), the ``a_L``, are in output units per
    normalized input unit; None means zero (the zero-order system's outputs, in this class).
    """

    slopes: np.ndarray | None = None

    _format_tag = LINEAR_FORMAT_TAG

    def __post_init__(self):
        super().__post_init__()
        slopes = np.zeros(self.centers.shape) if self.slopes is None else self.slopes
        object.__setattr__(self, "slopes", _checked_array(slopes, "slopes", self.centers.shape))

    def _evaluate_normalized(self, xn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out, unfired = evaluate_linear(
            self.centers[None],
            self.widths[None],
            self.outputs[None],
            self.slopes[None],
            xn,
            return_unfired=True,
        )
        return out[0], unfired[0]

    def to_genes(self) -> np.ndarray:
        """The chromosome of this system, (2 R n + R + R n,); see :func:`encode_linear`."""
        return encode_linear(self.centers, self.widths, self.outputs, self.slopes)

    @classmethod
    def _rule_arrays(cls, genes: np.ndarray, n_rules: int, n_inputs: int) -> dict:
        c, w, y, a = decode_linear(genes, n_rules, n_inputs)
        return {"centers": c, "widths": w, "outputs": y, "slopes": a}

    def to_dict(self) -> dict:
        data = super().to_dict()
        for rule, a in zip(data["rules"], self.slopes.tolist(), strict=True):
            rule["slopes"] = a
        return data


def system_from_dict(data: dict) -> FuzzySystem:
    """The system of a rule table of either order, as an instance of the class that wrote it."""
    cls = _table_class(data)
    return cls(**_table_fields(data, linear=cls is LinearFuzzySystem))


def load_system(path: str | PathLike) -> FuzzySystem:
    """Read a rule-table file of either order: a :class:`FuzzySystem` or a :class:`LinearFuzzySystem`.

    The class is the one the file was saved from (its ``"format"`` tag); ValueError on a corrupted
    or invalid file.
    """
    data = _read_table(path)
    try:
        return system_from_dict(data)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc


def _read_table(path) -> Any:
    """The parsed JSON of a rule-table file; ValueError naming the path if it is not JSON text."""
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a fuzzy-system JSON file (not UTF-8 text; a binary file?)") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(
            f"{path}: not a valid fuzzy-system JSON file (truncated or corrupted?): {exc}"
        ) from exc


def _table_class(data) -> type:
    """The class a rule table holds: by its format tag; a zero-order tag with slopes is first order."""
    if not isinstance(data, dict):
        raise ValueError(f"a fuzzy system must be a JSON object, got {type(data).__name__}")
    tag = data.get("format")
    if tag not in (FORMAT_TAG, LINEAR_FORMAT_TAG):
        raise ValueError(
            f"not a fuzzy system: 'format' must be {FORMAT_TAG!r} or {LINEAR_FORMAT_TAG!r}, got {tag!r}"
        )
    if data.get("version") != FORMAT_VERSION:
        raise ValueError(
            f"unsupported fuzzy-system format version {data.get('version')!r} "
            f"(this genfuzzy reads version {FORMAT_VERSION})"
        )
    allowed = ("linear",) if tag == LINEAR_FORMAT_TAG else ("constant", "linear")
    consequent = data.get("consequent", allowed[0])
    if consequent not in allowed:
        raise ValueError(f"'consequent' must be one of {allowed} in a {tag!r} table, got {consequent!r}")
    rules = data.get("rules")
    with_slopes = isinstance(rules, list) and any(isinstance(r, dict) and "slopes" in r for r in rules)
    linear = tag == LINEAR_FORMAT_TAG or consequent == "linear" or with_slopes
    return LinearFuzzySystem if linear else FuzzySystem


def _other_order(cls: type, found: type) -> str:
    if found is LinearFuzzySystem:
        return (
            f"the table holds a first-order system (slopes), which {cls.__name__} would drop: "
            "read it with LinearFuzzySystem.load or genfuzzy.fuzzy.load_system"
        )
    return (
        f"the table holds a zero-order system (no slopes), not a {cls.__name__}: "
        "read it with FuzzySystem.load or genfuzzy.fuzzy.load_system"
    )


def _table_fields(data: dict, *, linear: bool) -> dict:
    """Validated constructor arguments of a rule table (with ``slopes`` if ``linear``)."""
    missing = [k for k in ("n_rules", "n_inputs", "input_scaling", "rules") if k not in data]
    if missing:
        raise ValueError(f"fuzzy system is missing {', '.join(map(repr, missing))}")
    scaling = data["input_scaling"]
    if not isinstance(scaling, dict) or not {"offset", "scale"} <= scaling.keys():
        raise ValueError("'input_scaling' must be an object with 'offset' and 'scale'")
    R, n = data["n_rules"], data["n_inputs"]
    n_genes(R, n)  # positive integers
    rules = data["rules"]
    if not isinstance(rules, list) or len(rules) != R:
        got = len(rules) if isinstance(rules, list) else type(rules).__name__
        raise ValueError(f"'rules' must be a list of n_rules = {R} rules, got {got}")
    for L, rule in enumerate(rules):
        if not isinstance(rule, dict) or not {"centers", "widths", "output"} <= rule.keys():
            raise ValueError(f"rule {L} must be an object with 'centers', 'widths' and 'output'")
        if linear and "slopes" not in rule:
            raise ValueError(f"rule {L} must have 'slopes' (a first-order table)")
    centers = [_numbers(r["centers"], f"rule {L} centers") for L, r in enumerate(rules)]
    widths = [_numbers(r["widths"], f"rule {L} widths") for L, r in enumerate(rules)]
    outputs = [_number(r["output"], f"rule {L} output") for L, r in enumerate(rules)]
    slopes = [_numbers(r["slopes"], f"rule {L} slopes") for L, r in enumerate(rules)] if linear else None
    for L in range(R):
        if len(centers[L]) != n or len(widths[L]) != n:
            raise ValueError(
                f"rule {L} must have n_inputs = {n} centers and widths, "
                f"got {len(centers[L])} and {len(widths[L])}"
            )
        if linear and len(slopes[L]) != n:
            raise ValueError(f"rule {L} must have n_inputs = {n} slopes, got {len(slopes[L])}")
    names = data.get("input_names", [])
    if not isinstance(names, list) or not all(isinstance(x, str) for x in names):
        raise ValueError(f"'input_names' must be a list of strings, got {names!r:.80}")
    fields = dict(
        centers=_checked_array(centers, "centers", (R, n)),
        widths=_checked_array(widths, "widths", (R, n), positive=True),
        outputs=outputs,
        input_offset=_numbers(scaling["offset"], "input_scaling offset"),
        input_scale=_numbers(scaling["scale"], "input_scaling scale"),
        input_names=tuple(names),
        output_name=data.get("output_name", "y"),
        metadata=data.get("metadata", {}),
    )
    if linear:
        fields["slopes"] = slopes
    return fields


def _number(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number, got {value!r:.80}")
    return float(value)


def _numbers(value, name: str) -> list:
    if not isinstance(value, list):
        raise ValueError(f"{name} must be a list of numbers, got {value!r:.80}")
    return [_number(v, f"{name}[{i}]") for i, v in enumerate(value)]


def _json_ready(value: Any) -> Any:
    """NumPy scalars and arrays in metadata become plain JSON values."""
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"metadata must be JSON-serializable: non-finite float {value!r}")
    return value
