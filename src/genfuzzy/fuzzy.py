"""Fuzzy systems with per-rule triangular memberships (paper Section IV, equations 5-8).

Each of R rules has, for each of n inputs, its own triangle ``mu(x) = max(0, 1 - 2|x - c|/w)``
(peak 1 at the center c, zero at c +/- w/2, w the full base width), fires with the product of its
memberships, and the output is the center-average ``sum_L y_L fire_L / sum_L fire_L``.

No rule fires. The paper is silent; dividing by zero is not an option. For a sample where every
firing is exactly 0 the output is the output center of the *nearest* rule, nearest meaning the
smallest normalized Chebyshev distance ``max_i 2|x_i - c_iL| / w_iL`` (ties: the lowest rule
index). An inverse controller just outside its learned region then still gives the voltage of the
closest situation it knows instead of 0 V. Such samples are flagged (``return_unfired``) and
counted.

The population functions take a whole population of P chromosomes in one call; a compiled kernel
does the work when numba is available (``GENFUZZY_DISABLE_JIT=1`` forces the NumPy path), and
:func:`evaluate_population_reference` is the plain loop the tests hold both against.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import _kernels

__all__ = [
    "evaluate_population",
    "evaluate_population_reference",
    "population_cost",
    "encode",
    "decode",
    "n_genes",
    "FuzzySystem",
    "FORMAT_VERSION",
]

FORMAT_VERSION = 1


def n_genes(n_rules: int, n_inputs: int) -> int:
    """Genes of one chromosome: centers and widths (R n each) and output centers (R)."""
    return 2 * n_rules * n_inputs + n_rules


def encode(centers: np.ndarray, widths: np.ndarray, outputs: np.ndarray) -> np.ndarray:
    """Flat genes (..., G) from centers (..., R, n), widths (..., R, n), outputs (..., R).

    Layout: [centers rule-major (R n), widths rule-major (R n), outputs (R)].
    """
    centers = np.asarray(centers, dtype=np.float64)
    widths = np.asarray(widths, dtype=np.float64)
    outputs = np.asarray(outputs, dtype=np.float64)
    lead = centers.shape[:-2]
    return np.concatenate(
        [centers.reshape(lead + (-1,)), widths.reshape(lead + (-1,)), outputs.reshape(lead + (-1,))], axis=-1
    )


def decode(genes: np.ndarray, n_rules: int, n_inputs: int):
    """Inverse of :func:`encode`: (centers (..., R, n), widths (..., R, n), outputs (..., R))."""
    genes = np.asarray(genes, dtype=np.float64)
    R, n = n_rules, n_inputs
    if genes.shape[-1] != n_genes(R, n):
        raise ValueError(f"genes must have {n_genes(R, n)} entries for {R} rules and {n} inputs, "
                         f"got {genes.shape[-1]}")
    lead = genes.shape[:-1]
    rn = R * n
    return (
        genes[..., :rn].reshape(lead + (R, n)),
        genes[..., rn : 2 * rn].reshape(lead + (R, n)),
        genes[..., 2 * rn :].reshape(lead + (R,)),
    )


def _population_arrays(centers, widths, outputs, inputs):
    c = np.ascontiguousarray(centers, dtype=np.float64)
    w = np.ascontiguousarray(widths, dtype=np.float64)
    y = np.ascontiguousarray(outputs, dtype=np.float64)
    x = np.ascontiguousarray(inputs, dtype=np.float64)
    single = c.ndim == 2
    if single:
        c, w, y = c[None], w[None], y[None]
    if c.ndim != 3 or w.shape != c.shape or y.shape != c.shape[:2]:
        raise ValueError(f"centers (P, R, n), widths (P, R, n) and outputs (P, R) must agree, got "
                         f"{c.shape}, {w.shape}, {y.shape}")
    if x.ndim != 2 or x.shape[1] != c.shape[2]:
        raise ValueError(f"inputs must be (N, {c.shape[2]}), got {x.shape}")
    return c, w, y, x, single


def evaluate_population(centers, widths, outputs, inputs, *, return_unfired: bool = False):
    """Outputs of a population of fuzzy systems on N samples (equation 8).

    Parameters
    ----------
    centers : (P, R, n) ndarray
        c_iL of every chromosome.
    widths : (P, R, n) ndarray
        w_iL, > 0 (the GA keeps them positive).
    outputs : (P, R) ndarray
        y_L, the rules' output centers.
    inputs : (N, n) ndarray
    return_unfired : bool
        Also return the (P, N) mask of samples where no rule fired (fallback used).

    Returns
    -------
    (P, N) ndarray, and the mask if asked. A single system ((R, n), (R, n), (R,)) gives (N,).
    """
    c, w, y, x, single = _population_arrays(centers, widths, outputs, inputs)
    evaluate = _kernels.evaluate_jit if _kernels.HAVE_NUMBA else _kernels.evaluate_numpy
    out, unfired = evaluate(c, w, y, x)
    if single:
        out, unfired = out[0], unfired[0]
    return (out, unfired) if return_unfired else out


def population_cost(centers, widths, outputs, inputs, targets):
    """Mean squared error of every chromosome over the samples, fused (the GA's hot path).

    Returns
    -------
    cost : (P,) ndarray
    unfired : (P,) int ndarray
        Samples where no rule fired.
    """
    c, w, y, x, _ = _population_arrays(centers, widths, outputs, inputs)
    t = np.ascontiguousarray(targets, dtype=np.float64)
    if t.shape != (x.shape[0],):
        raise ValueError(f"targets must be ({x.shape[0]},), got {t.shape}")
    cost = _kernels.cost_jit if _kernels.HAVE_NUMBA else _kernels.cost_numpy
    return cost(c, w, y, x, t)


def evaluate_population_reference(centers, widths, outputs, inputs):
    """Plain per-chromosome, per-sample, per-rule loop: obviously correct, slow; the test oracle.

    Returns ``(out (P, N), unfired (P, N))``.
    """
    c, w, y, x, _ = _population_arrays(centers, widths, outputs, inputs)
    P, R, n = c.shape
    N = x.shape[0]
    out = np.empty((P, N))
    unfired = np.zeros((P, N), dtype=bool)
    for p in range(P):
        for s in range(N):
            num = 0.0
            den = 0.0
            for r in range(R):
                fire = 1.0
                for i in range(n):
                    fire *= max(0.0, 1.0 - abs(x[s, i] - c[p, r, i]) * (2.0 / w[p, r, i]))
                num += y[p, r] * fire
                den += fire
            if den > 0.0:
                out[p, s] = num / den
            else:
                dist = [max(abs(x[s, i] - c[p, r, i]) * (2.0 / w[p, r, i]) for i in range(n)) for r in range(R)]
                out[p, s] = y[p, int(np.argmin(dist))]
                unfired[p, s] = True
    return out, unfired


def _check_array(name, value, shape, *, positive=False) -> np.ndarray:
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"FuzzySystem.{name} must be numbers") from None
    if a.shape != shape:
        raise ValueError(f"FuzzySystem.{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"FuzzySystem.{name} must be finite")
    if positive and not np.all(a > 0):
        raise ValueError(f"FuzzySystem.{name} must be > 0 everywhere")
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class FuzzySystem:
    """One fuzzy system: the rule table and the input scaling, in physical units at the boundary.

    Inputs are normalized as ``(x - input_offset) / input_scale`` before the rules see them;
    centers and widths live in normalized units, output centers in the output's units.
    """

    centers: np.ndarray
    widths: np.ndarray
    outputs: np.ndarray
    input_offset: np.ndarray | None = None
    input_scale: np.ndarray | None = None
    input_names: tuple = ()
    output_name: str = "y"
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        c = np.asarray(self.centers)
        if c.ndim != 2 or c.shape[0] < 1 or c.shape[1] < 1:
            raise ValueError(f"FuzzySystem.centers must be (R, n) with R, n >= 1, got shape {c.shape}")
        R, n = c.shape
        object.__setattr__(self, "centers", _check_array("centers", self.centers, (R, n)))
        object.__setattr__(self, "widths", _check_array("widths", self.widths, (R, n), positive=True))
        object.__setattr__(self, "outputs", _check_array("outputs", self.outputs, (R,)))
        off = np.zeros(n) if self.input_offset is None else self.input_offset
        scale = np.ones(n) if self.input_scale is None else self.input_scale
        object.__setattr__(self, "input_offset", _check_array("input_offset", off, (n,)))
        object.__setattr__(self, "input_scale", _check_array("input_scale", scale, (n,), positive=True))
        names = tuple(self.input_names) or tuple(f"x{i}" for i in range(n))
        if len(names) != n or not all(isinstance(s, str) for s in names):
            raise ValueError(f"FuzzySystem.input_names must be {n} strings, got {names!r}")
        object.__setattr__(self, "input_names", names)
        if not isinstance(self.metadata, dict):
            raise ValueError("FuzzySystem.metadata must be a dict")

    @property
    def n_rules(self) -> int:
        return self.centers.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.centers.shape[1]

    def normalize(self, x) -> np.ndarray:
        return (np.asarray(x, dtype=np.float64) - self.input_offset) / self.input_scale

    def evaluate(self, x, *, return_unfired: bool = False):
        """Output for physical inputs x (N, n) -> (N,) (and the unfired mask if asked)."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        return evaluate_population(self.centers, self.widths, self.outputs, self.normalize(x),
                                   return_unfired=return_unfired)

    def __call__(self, x):
        x = np.asarray(x, dtype=np.float64)
        out = self.evaluate(x)
        return float(out[0]) if x.ndim == 1 else out

    def to_genes(self) -> np.ndarray:
        return encode(self.centers, self.widths, self.outputs)

    @classmethod
    def from_genes(cls, genes, n_rules: int, n_inputs: int, **kwargs) -> FuzzySystem:
        c, w, y = decode(genes, n_rules, n_inputs)
        return cls(centers=c, widths=w, outputs=y, **kwargs)

    def to_dict(self) -> dict:
        return {
            "format": "genfuzzy.FuzzySystem",
            "version": FORMAT_VERSION,
            "n_rules": self.n_rules,
            "n_inputs": self.n_inputs,
            "input_names": list(self.input_names),
            "output_name": self.output_name,
            "input_scaling": {"offset": self.input_offset.tolist(), "scale": self.input_scale.tolist()},
            "rules": [
                {"centers": self.centers[r].tolist(), "widths": self.widths[r].tolist(),
                 "output": float(self.outputs[r])}
                for r in range(self.n_rules)
            ],
            "metadata": self.metadata,
        }

    @classmethod
    def from_dict(cls, data) -> FuzzySystem:
        if not isinstance(data, dict) or data.get("format") != "genfuzzy.FuzzySystem":
            raise ValueError("not a genfuzzy fuzzy-system file (missing format 'genfuzzy.FuzzySystem')")
        if data.get("version") != FORMAT_VERSION:
            raise ValueError(f"unsupported fuzzy-system file version {data.get('version')!r}")
        try:
            rules = data["rules"]
            R, n = int(data["n_rules"]), int(data["n_inputs"])
            if not isinstance(rules, list) or len(rules) != R:
                raise ValueError(f"the file says {R} rules but holds {len(rules) if isinstance(rules, list) else 0}")
            centers = [r["centers"] for r in rules]
            widths = [r["widths"] for r in rules]
            outputs = [r["output"] for r in rules]
            scaling = data["input_scaling"]
            return cls(
                centers=np.array(centers, dtype=float).reshape(R, n) if np.size(centers) == R * n else centers,
                widths=np.array(widths, dtype=float).reshape(R, n) if np.size(widths) == R * n else widths,
                outputs=outputs,
                input_offset=scaling["offset"],
                input_scale=scaling["scale"],
                input_names=tuple(data.get("input_names", ())),
                output_name=str(data.get("output_name", "y")),
                metadata=dict(data.get("metadata", {})),
            )
        except (KeyError, TypeError) as exc:
            raise ValueError(f"corrupted fuzzy-system file: missing or malformed {exc}") from None

    def save(self, path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n")

    @classmethod
    def load(cls, path) -> FuzzySystem:
        try:
            text = Path(path).read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"cannot read fuzzy-system file {str(path)!r}: {exc}") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"fuzzy-system file {str(path)!r} is not valid JSON (truncated?): {exc}") from None
        return cls.from_dict(data)

