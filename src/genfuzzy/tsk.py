"""First-order (Takagi-Sugeno-Kang) consequents: beyond the paper's constant rule outputs.

The paper's rules output constants y_L (a zero-order system). Here rule L outputs the linear
function ``y_L + a_L . (x - c_L)`` of the (normalized) inputs, and the system output is the same
center-average of the rule outputs, with the same memberships, product firing and nearest-rule
fallback as :mod:`genfuzzy.fuzzy`; ``slopes = 0`` is exactly the paper's system. The inverse of the
arm (equation 1) is linear in the angle's derivatives with angle-dependent coefficients, which a
handful of first-order rules represent and dozens of constant rules only approximate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._jit import HAVE_NUMBA
from ._jit.fuzzy import nearest_rule
from .consequents import normalized_firing
from .fuzzy import FuzzySystem, decode, encode, n_genes

if HAVE_NUMBA:
    import numba

__all__ = [
    "LinearFuzzySystem",
    "evaluate_linear",
    "evaluate_linear_reference",
    "encode_linear",
    "decode_linear",
    "n_genes_linear",
]


def n_genes_linear(n_rules: int, n_inputs: int) -> int:
    """Genes of a first-order chromosome: the zero-order layout then the slopes (R n)."""
    return n_genes(n_rules, n_inputs) + n_rules * n_inputs


def encode_linear(centers, widths, outputs, slopes) -> np.ndarray:
    """Genes (..., G): [centers, widths, outputs] as :func:`fuzzy.encode`, then slopes rule-major."""
    slopes = np.asarray(slopes, dtype=np.float64)
    return np.concatenate(
        [encode(centers, widths, outputs), slopes.reshape(slopes.shape[:-2] + (-1,))], axis=-1
    )


def decode_linear(genes, n_rules: int, n_inputs: int):
    """Inverse of :func:`encode_linear`: (centers, widths, outputs, slopes (..., R, n))."""
    genes = np.asarray(genes, dtype=np.float64)
    g0 = n_genes(n_rules, n_inputs)
    if genes.shape[-1] != n_genes_linear(n_rules, n_inputs):
        raise ValueError(
            f"genes must have {n_genes_linear(n_rules, n_inputs)} entries, got {genes.shape[-1]}"
        )
    c, w, y = decode(genes[..., :g0], n_rules, n_inputs)
    return c, w, y, genes[..., g0:].reshape(genes.shape[:-1] + (n_rules, n_inputs))


def evaluate_linear(centers, widths, outputs, slopes, inputs, *, return_unfired: bool = False):
    """Outputs (P, N) of P first-order systems on normalized inputs (N, n).

    centers, widths, slopes (P, R, n); outputs (P, R). Compiled when numba is present
    (:func:`_evaluate_linear_jit`, equal to :func:`evaluate_linear_reference` to rounding).
    """
    c = np.ascontiguousarray(centers, dtype=np.float64)
    w = np.ascontiguousarray(widths, dtype=np.float64)
    y = np.ascontiguousarray(outputs, dtype=np.float64)
    a = np.ascontiguousarray(slopes, dtype=np.float64)
    x = np.ascontiguousarray(inputs, dtype=np.float64)
    if not HAVE_NUMBA:
        return evaluate_linear_reference(c, w, y, a, x, return_unfired=return_unfired)
    out, unfired = _evaluate_linear_jit(c, w, y, a, x)
    return (out, unfired) if return_unfired else out


def evaluate_linear_reference(centers, widths, outputs, slopes, inputs, *, return_unfired: bool = False):
    """:func:`evaluate_linear` by dense NumPy broadcasting (the oracle, and the path without numba)."""
    c = np.asarray(centers, dtype=np.float64)
    a = np.asarray(slopes, dtype=np.float64)
    y = np.asarray(outputs, dtype=np.float64)
    x = np.asarray(inputs, dtype=np.float64)
    phi, unfired = normalized_firing(c, np.asarray(widths, dtype=np.float64), x)  # (P, N, R)
    rule_out = y[:, None, :] + np.einsum("prj,psrj->psr", a, x[None, :, None, :] - c[:, None, :, :])
    out = np.einsum("psr,psr->ps", phi, rule_out)
    return (out, unfired) if return_unfired else out


if HAVE_NUMBA:

    @numba.njit(cache=True)
    def _evaluate_linear_jit(c, w, y, a, x):
        """Outputs (P, N) and unfired mask (P, N): firing, nearest-rule fallback, rule outputs."""
        P, R, n = c.shape
        N = x.shape[0]
        out = np.empty((P, N))
        unfired = np.zeros((P, N), dtype=np.bool_)
        fire = np.empty(R)
        for p in range(P):
            for s in range(N):
                total = 0.0
                for r in range(R):
                    f = 1.0
                    for i in range(n):
                        f *= max(1.0 - abs(x[s, i] - c[p, r, i]) * (2.0 / w[p, r, i]), 0.0)
                    fire[r] = f
                    total += f
                if total == 0.0:
                    unfired[p, s] = True
                    fire[:] = 0.0
                    fire[nearest_rule(x[s], c[p], 2.0 / w[p])] = 1.0
                    total = 1.0
                acc = 0.0
                for r in range(R):
                    if fire[r] != 0.0:
                        v = y[p, r]
                        for i in range(n):
                            v += a[p, r, i] * (x[s, i] - c[p, r, i])
                        acc += (fire[r] / total) * v
                out[p, s] = acc
        return out, unfired


@dataclass(frozen=True, eq=False, repr=False)
class LinearFuzzySystem(FuzzySystem):
    """A :class:`fuzzy.FuzzySystem` whose rules output ``y_L + a_L . (x_n - c_L)``.

    ``slopes`` (R, n) are in output units per normalized input unit.
    """

    slopes: np.ndarray | None = None

    def __post_init__(self):
        super().__post_init__()
        slopes = np.zeros(self.centers.shape) if self.slopes is None else np.array(self.slopes, dtype=float)
        if slopes.shape != self.centers.shape or not np.all(np.isfinite(slopes)):
            raise ValueError(f"slopes must be finite with shape {self.centers.shape}, got {slopes.shape}")
        slopes.flags.writeable = False
        object.__setattr__(self, "slopes", slopes)

    def __repr__(self) -> str:
        return f"LinearFuzzySystem(n_rules={self.n_rules}, n_inputs={self.n_inputs})"

    def evaluate(self, x, *, return_unfired: bool = False):
        xa = np.asarray(x, dtype=np.float64)
        if not np.all(np.isfinite(xa)):
            raise ValueError("x must be finite")
        out, unfired = evaluate_linear(
            self.centers[None],
            self.widths[None],
            self.outputs[None],
            self.slopes[None],
            np.atleast_2d(self.normalize(xa)),
            return_unfired=True,
        )
        out, unfired = out[0], unfired[0]
        if xa.ndim == 1:
            out, unfired = float(out[0]), bool(unfired[0])
        return (out, unfired) if return_unfired else out

    def to_genes(self) -> np.ndarray:
        return encode_linear(self.centers, self.widths, self.outputs, self.slopes)

    def to_dict(self) -> dict:
        data = super().to_dict()
        data["consequent"] = "linear"
        for rule, a in zip(data["rules"], self.slopes.tolist(), strict=True):
            rule["slopes"] = a
        return data

    @classmethod
    def from_dict(cls, data: dict) -> LinearFuzzySystem:
        base = FuzzySystem.from_dict(data)
        try:
            slopes = [rule["slopes"] for rule in data["rules"]]
        except (KeyError, TypeError):
            raise ValueError("a linear fuzzy system needs 'slopes' in every rule") from None
        return cls(
            base.centers,
            base.widths,
            base.outputs,
            input_offset=base.input_offset,
            input_scale=base.input_scale,
            input_names=base.input_names,
            output_name=base.output_name,
            metadata=base.metadata,
            slopes=slopes,
        )

    @classmethod
    def load(cls, path) -> LinearFuzzySystem:
        import json
        from pathlib import Path

        try:
            data = json.loads(Path(path).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"cannot read fuzzy-system file {str(path)!r}: {exc}") from None
        return cls.from_dict(data)
