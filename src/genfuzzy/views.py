"""What a researcher wants to see of a run: how the rules moved and which of them fired.

:class:`RuleRecorder` is an observer for :func:`genfuzzy.loop.run_online` (``observer=``). It
records, for the fuzzy controller,

* snapshots of the controller's rules (:class:`RuleSnapshot`: centers, widths, output centers and
  slopes, in the inputs' physical units) after the warm start, at the last sample before each
  disturbance, at any extra times asked for, and at the end of the run;
* the normalized firing strength of every rule for the controller's query each sample (R numbers
  a sample, every ``every``-th sample, at most ``max_rows`` rows: when full, every other stored
  row is dropped and ``every`` doubles, so memory stays bounded on runs of any length).

The identifier's cost per sample is already in :class:`~genfuzzy.results.RunResult` ``best_cost``.
Pure data; the figures are in :mod:`genfuzzy.plots`.

Normalized firing: ``phi_L = fire_L / sum_M fire_M`` with ``fire_L`` the product of rule L's
triangular memberships (equations 6-7), so that the controller's output is
``sum_L phi_L * (rule L's output)``. At a sample where no rule fires, the controller uses the
nearest rule's output (see :mod:`genfuzzy.fuzzy`); its row is then 1 for that rule and 0 for the
others, and the sample is flagged in ``unfired``. Every row therefore sums to 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .fuzzy import FuzzySystem, normalized_firing

__all__ = ["RuleSnapshot", "RuleRecorder", "input_units", "rule_movement"]

_DIFF_UNITS = ("rad", "rad/s", "rad/s$^2$", "rad/s$^3$", "rad/s$^4$", "rad/s$^5$")


def input_units(names) -> tuple:
    """Physical unit of each regressor input, from its name (``theta``, ``d2theta``, ``y(k-1)``,
    ``u(k-2)``...); "" for a name it does not know."""
    units = []
    for name in names:
        if name.startswith("u("):
            units.append("V")
        elif name.startswith("y(") or name == "theta":
            units.append("rad")
        elif name.startswith("d") and name.endswith("theta"):
            order = name[1:-5]
            order = int(order) if order.isdigit() else 1
            units.append(_DIFF_UNITS[order] if order < len(_DIFF_UNITS) else f"rad/s$^{order}$")
        else:
            units.append("")
    return tuple(units)


@dataclass(frozen=True, eq=False)
class RuleSnapshot:
    """The controller's rules at one sample, in physical units.

    Attributes
    ----------
    label : str
        ``warm start``, ``before change at 60 s``, ``t = 100 s``, ``end``.
    k : int
        Sample index (-1: after the warm start, before the first sample).
    t : float
        Time (s); 0 for the warm start.
    centers, widths : (R, n) ndarray
        Membership peaks and full base widths in the inputs' units (``input_names``).
    outputs : (R,) ndarray
        Output centers y_L (V).
    slopes : (R, n) ndarray or None
        First-order consequents in V per input unit: rule L outputs
        ``y_L + slopes_L . (x - centers_L)`` (None for the paper's constant rules).
    system : FuzzySystem
        The controller's system itself (normalized rules and their input scaling).
    """

    label: str
    k: int
    t: float
    centers: np.ndarray
    widths: np.ndarray
    outputs: np.ndarray
    slopes: np.ndarray | None
    system: FuzzySystem

    @classmethod
    def of(cls, system: FuzzySystem, label: str, k: int, t: float) -> RuleSnapshot:
        scale, offset = system.input_scale, system.input_offset
        a = getattr(system, "slopes", None)
        return cls(
            label=label,
            k=int(k),
            t=float(t),
            centers=offset + system.centers * scale,
            widths=system.widths * scale,
            outputs=np.array(system.outputs),
            slopes=None if a is None else a / scale,
            system=system,
        )

    @property
    def input_names(self) -> tuple:
        return self.system.input_names

    def evaluate(self, x) -> np.ndarray:
        """The rules' output for physical inputs x (N, n), computed from the physical-unit fields
        (plain NumPy; equals ``system(x)``)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        mu = np.maximum(0.0, 1.0 - 2.0 * np.abs(x[:, None, :] - self.centers) / self.widths)
        fire = mu.prod(axis=-1)  # (N, R)
        rule_out = np.broadcast_to(self.outputs, fire.shape).copy()
        if self.slopes is not None:
            rule_out += np.einsum("rj,nrj->nr", self.slopes, x[:, None, :] - self.centers)
        total = fire.sum(axis=1)
        out = np.empty(x.shape[0])
        ok = total > 0
        out[ok] = (fire[ok] * rule_out[ok]).sum(axis=1) / total[ok]
        if not ok.all():  # nearest rule (normalized Chebyshev distance), as the controller
            d = (2.0 * np.abs(x[~ok, None, :] - self.centers) / self.widths).max(axis=-1)
            nearest = d.argmin(axis=1)
            out[~ok] = rule_out[np.flatnonzero(~ok), nearest]
        return out

    def to_dict(self) -> dict:
        return {
            "label": self.label,
            "sample": self.k,
            "time": self.t,
            "input_names": list(self.input_names),
            "input_units": list(input_units(self.input_names)),
            "centers": self.centers.tolist(),
            "widths": self.widths.tolist(),
            "outputs": self.outputs.tolist(),
            "slopes": None if self.slopes is None else self.slopes.tolist(),
        }


def rule_movement(before: RuleSnapshot, after: RuleSnapshot) -> dict:
    """How far the rules moved between two snapshots.

    Returns per input (by name) the center shifts of every rule (physical units), their largest
    absolute value, and the largest as a fraction of the input's scaled range (the width of the
    normalized [0, 1] interval, i.e. the data range with its margins), plus the relative change
    of the widths and the output-center shifts (V).
    """
    dc = after.centers - before.centers
    scale = before.system.input_scale
    names = before.input_names
    return {
        "from": before.label,
        "to": after.label,
        "center_shift": {nm: dc[:, i].tolist() for i, nm in enumerate(names)},
        "max_center_shift": {nm: float(np.max(np.abs(dc[:, i]))) for i, nm in enumerate(names)},
        "max_center_shift_fraction_of_range": {
            nm: float(np.max(np.abs(dc[:, i])) / scale[i]) for i, nm in enumerate(names)
        },
        "max_width_change_fraction": float(np.max(np.abs(after.widths / before.widths - 1.0))),
        "output_shift_V": (after.outputs - before.outputs).tolist(),
    }


class RuleRecorder:
    """Observer for :func:`~genfuzzy.loop.run_online`: rule snapshots and per-sample firing.

    Parameters
    ----------
    config : LoopConfig
        The run's configuration (sample time and disturbance times).
    every : int
        Record the firing of every ``every``-th sample (1: all).
    times : sequence of float
        Extra snapshot times (s): the first sample at or after each.
    max_rows : int
        Upper bound on stored firing rows (see the module docstring).

    After the run: :attr:`snapshots` (list of :class:`RuleSnapshot`, in time order, ending with
    ``end``), :meth:`firing_matrix` (rows, time, unfired), :meth:`snapshot` by label.
    """

    def __init__(self, config, *, every: int = 1, times=(), max_rows: int = 20000):
        if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
            raise ValueError(f"every must be a positive integer, got {every!r}")
        if isinstance(max_rows, bool) or not isinstance(max_rows, (int, np.integer)) or max_rows < 2:
            raise ValueError(f"max_rows must be an integer >= 2, got {max_rows!r}")
        self.dt = float(config.dt)
        self.every = int(every)
        self.max_rows = int(max_rows)
        # Snapshot at the last sample k before each disturbance: (k + 1) dt reaches its time
        # (the loop applies a change at the first sample with k dt >= time - 1e-9).
        self._before = {}
        for d in sorted(config.disturbances, key=lambda d: d.time):
            k = int(math.ceil((d.time - 1e-9) / self.dt)) - 1
            if k >= 0:  # a change at t = 0 acts before the first sample: the warm start is "before"
                self._before.setdefault(k, f"before change at {d.time:g} s")
        self._at = {}
        for t in sorted(times):
            k = max(int(math.ceil((float(t) - 1e-9) / self.dt)), 0)
            self._at.setdefault(k, f"t = {float(t):g} s")
        self._snapshots: list = []
        self._last = None
        self._rows: list = []
        self._k: list = []
        self._unfired: list = []

    # -- the observer protocol ------------------------------------------------------------------

    def on_warm_start(self, system: FuzzySystem, info: dict) -> None:
        self._snapshots.append(RuleSnapshot.of(system, "warm start", -1, 0.0))

    def on_sample(self, k: int, t: float, system: FuzzySystem, xn: np.ndarray) -> None:
        self._last = (k, t, system)
        if k in self._at:
            self._snapshots.append(RuleSnapshot.of(system, self._at[k], k, t))
        if k in self._before:
            self._snapshots.append(RuleSnapshot.of(system, self._before[k], k, t))
        if k % self.every:
            return
        phi, unfired = normalized_firing(system.centers[None], system.widths[None], np.atleast_2d(xn))
        self._rows.append(phi[0, 0].astype(np.float32))
        self._k.append(k)
        self._unfired.append(bool(unfired[0, 0]))
        if len(self._rows) >= self.max_rows:  # bounded memory: keep every other row
            self._rows = self._rows[::2]
            self._k = self._k[::2]
            self._unfired = self._unfired[::2]
            self.every *= 2

    # -- results --------------------------------------------------------------------------------

    @property
    def snapshots(self) -> list:
        """Snapshots in time order; the last is the system of the last sample (``end``)."""
        snaps = list(self._snapshots)
        if self._last is not None:
            k, t, system = self._last
            snaps.append(RuleSnapshot.of(system, "end", k, t))
        return snaps

    def snapshot(self, label: str) -> RuleSnapshot:
        """The snapshot with this label (``warm start``, ``end``, ``before change at 60 s``...)."""
        for s in self.snapshots:
            if s.label == label:
                return s
        raise KeyError(f"no snapshot {label!r}; have {[s.label for s in self.snapshots]}")

    def firing_matrix(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(phi (M, R) float32, t (M,) s, unfired (M,) bool) of the recorded samples."""
        k = np.asarray(self._k, dtype=np.int64)
        R = self._snapshots[0].system.n_rules if self._snapshots else 0
        phi = np.array(self._rows, dtype=np.float32).reshape(-1, R) if self._rows else np.zeros((0, R))
        return phi, k * self.dt, np.asarray(self._unfired, dtype=bool)

    def samples(self) -> np.ndarray:
        """Sample indices of the firing rows."""
        return np.asarray(self._k, dtype=np.int64)

    def to_dict(self) -> dict:
        """JSON-ready: the snapshots, the rules' movement between consecutive snapshots and from
        the warm start to the end, and the share of the run each rule carried (mean firing)."""
        snaps = self.snapshots
        phi, _, unfired = self.firing_matrix()
        moves = [rule_movement(a, b) for a, b in zip(snaps[:-1], snaps[1:], strict=True)]
        if len(snaps) > 2:
            moves.append(rule_movement(snaps[0], snaps[-1]))
        return {
            "snapshots": [s.to_dict() for s in snaps],
            "movement": moves,
            "firing_every": self.every,
            "firing_rows": int(phi.shape[0]),
            "mean_firing": phi.mean(axis=0).tolist() if phi.size else [],
            "unfired_rows": int(np.count_nonzero(unfired)),
        }
