"""Figures: functions of results, saved to files (never shown); the library computes nothing here."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = [
    "plot_identification_snapshot",
    "plot_cost_history",
    "plot_tracking",
    "plot_overlay",
]


def _save(fig, path) -> Path:
    path = Path(path)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_identification_snapshot(t, target, model, generation: int, path, *, title_extra: str = "") -> Path:
    """The identifier's output against the plant input it inverts (the paper's Figs. 6-8)."""
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.plot(t, target, color="k", lw=1.2, label="plant input u(k-1)")
    ax.plot(t, model, color="tab:red", lw=1.0, ls="--", label="inverse identifier output")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("voltage (V)")
    ax.set_title(f"Inverse identifier after {generation} generations{title_extra}")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right")
    return _save(fig, path)


def plot_cost_history(
    histories: dict, path, *, title: str = "Identifier cost per generation (Fig. 9)", marks=()
) -> Path:
    """Best cost (MSE, V^2) against generation (or sample) for one or more runs, log scale."""
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for label, h in histories.items():
        h = np.asarray(h, dtype=float)
        ax.semilogy(np.arange(h.size), h, lw=1.2, label=label)
    for x, text in marks:
        ax.axvline(x, color="gray", ls=":", lw=1)
        ax.annotate(text, (x, 1), xycoords=("data", "axes fraction"), va="top", fontsize=8, rotation=90)
    ax.set_xlabel("generation")
    ax.set_ylabel("best cost, MSE (V$^2$)")
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    return _save(fig, path)


def plot_tracking(result, path, *, title: str, disturbances=(), t0=None, t1=None, angle=None) -> Path:
    """Plant output and reference-model output (rad), and the voltage (V), over [t0, t1].

    ``angle`` replaces ``result.theta`` (e.g. the pose with full turns removed).
    """
    t = result.t
    theta = result.theta if angle is None else angle
    turns = angle is not None and not np.allclose(angle, result.theta)
    sel = np.ones(t.size, dtype=bool)
    if t0 is not None:
        sel &= t >= t0
    if t1 is not None:
        sel &= t <= t1
    fig, (ax, axu) = plt.subplots(2, 1, figsize=(8, 5), sharex=True, height_ratios=[2, 1])
    ax.plot(t[sel], result.yr[sel], color="k", lw=1.2, label="reference model output $y_r$")
    label = "plant output $\\theta$" + (" (as a pose: full turns removed)" if turns else "")
    ax.plot(t[sel], theta[sel], color="tab:blue", lw=1.0, ls="--", label=label)
    ax.set_ylabel("angle (rad)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    axu.plot(t[sel], result.u[sel], color="tab:green", lw=1.0, label="voltage $u$")
    axu.set_ylabel("voltage (V)")
    axu.set_xlabel("time (s)")
    axu.grid(alpha=0.3)
    for d in disturbances:
        if (t0 is None or d.time >= t0) and (t1 is None or d.time <= t1):
            for a in (ax, axu):
                a.axvline(d.time, color="tab:red", ls=":", lw=1)
            ax.annotate(
                ", ".join(f"{k} = {v:g}" for k, v in d.changes.items()),
                (d.time, 0.02),
                xycoords=("data", "axes fraction"),
                fontsize=8,
                color="tab:red",
            )
    ax.legend(loc="upper right", fontsize=8)
    axu.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def plot_overlay(results: dict, path, *, title: str, disturbances=(), t0=None, t1=None) -> Path:
    """Several controllers' plant outputs over one reference (baseline comparisons)."""
    fig, (ax, axu) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True, height_ratios=[2, 1])
    first = next(iter(results.values()))
    t = first.t
    sel = np.ones(t.size, dtype=bool)
    if t0 is not None:
        sel &= t >= t0
    if t1 is not None:
        sel &= t <= t1
    ax.plot(t[sel], first.yr[sel], color="k", lw=1.5, label="reference model output")
    for label, res in results.items():
        s = sel[: res.t.size]
        pose = res.yr + (res.theta - res.yr + np.pi) % (2 * np.pi) - np.pi  # full turns removed
        diverged = getattr(res, "status", "complete") == "diverged"
        ax.plot(res.t[s], pose[s], lw=1.0, label=label + (" (diverged)" if diverged else ""))
        axu.plot(res.t[s], res.u[s], lw=0.8, label=label)
    # A diverging baseline must not flatten the others: the axes span the reference and the
    # voltages of the runs that stayed bounded.
    span = float(np.max(np.abs(first.yr[sel]))) if sel.any() else 1.0
    ax.set_ylim(-1.6 * span - 0.2, 1.6 * span + 0.2)
    bounded = [
        np.max(np.abs(r.u)) for r in results.values() if getattr(r, "status", "") != "diverged" and r.n
    ]
    if bounded:
        vmax = 1.15 * max(bounded)
        axu.set_ylim(-vmax, vmax)
    for d in disturbances:
        for a in (ax, axu):
            a.axvline(d.time, color="tab:red", ls=":", lw=1)
    ax.set_ylabel("angle (rad)")
    axu.set_ylabel("voltage (V)")
    axu.set_xlabel("time (s)")
    ax.set_title(title)
    for a in (ax, axu):
        a.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    return _save(fig, path)
