"""Figures: functions of results, saved to files (never shown); the library computes nothing here.

Figures are built with :class:`matplotlib.figure.Figure`, not pyplot: saving one needs no
backend, so importing or calling these functions leaves the caller's matplotlib backend and
pyplot's figure list as they were.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from .runlog import pose_angle

__all__ = [
    "plot_identification_snapshot",
    "plot_cost_history",
    "plot_tracking",
    "plot_overlay",
    "plot_case_periods",
    "plot_membership_snapshots",
    "plot_rule_firing",
    "plot_identifier_cost",
    "plot_sweep",
]


def _save(fig, path, *, palette: bool = False) -> Path:
    """Save as PNG; ``palette`` stores the PNG with 256 colors (a third of the size for
    figures of many thin lines, indistinguishable at this resolution)."""
    path = Path(path)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    if palette:
        from PIL import Image

        with Image.open(path) as im:
            small = im.convert("RGB").quantize(colors=256)
        small.save(path, optimize=True)
    return path


def plot_identification_snapshot(t, target, model, generation: int, path, *, title_extra: str = "") -> Path:
    """The identifier's output against the plant input it inverts (the paper's Figs. 6-8)."""
    fig = Figure(figsize=(8, 3.6))
    ax = fig.subplots()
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
    fig = Figure(figsize=(7, 3.6))
    ax = fig.subplots()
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
    fig = Figure(figsize=(8, 5))
    ax, axu = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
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
    fig = Figure(figsize=(9, 5.5))
    ax, axu = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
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
        pose = pose_angle(res.theta, res.yr)  # full turns removed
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


def plot_case_periods(
    runs: dict,
    path,
    *,
    title: str,
    period: float,
    disturbances=(),
    bound=None,
    periods: int = 3,
    factor: float = 2.0,
) -> Path:
    """One suite case at a glance: every run's RMSE per reference period (a step over the period,
    log scale) beside its recovery threshold (``factor`` x its nominal RMSE, dashed, its color),
    the exact-model inverse's periods (``bound``, black), the changes (red) and the deadline the
    recovery is judged against (``periods`` periods after each change, grey).

    ``runs``: label -> summary (``period_rmse`` rows ``[start, rmse]``, ``rmse_nominal``,
    ``recovery_time_s``), as :func:`genfuzzy.experiments.run_scenario` returns; ``bound`` the
    same for the exact-model inverse, or None. Runs without period RMSEs are left out."""
    fig = Figure(figsize=(9, 4.2))
    ax = fig.subplots()
    floor = []
    colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    for n, (label, summary) in enumerate(runs.items()):
        rows = np.asarray(summary.get("period_rmse") or [], dtype=float).reshape(-1, 2)
        if not rows.size:
            continue
        color = colors[n % len(colors)]
        rec = summary.get("recovery_time_s")
        tag = "never" if rec is None else f"{rec:g} s"
        edges = np.append(rows[:, 0], rows[-1, 0] + period)
        ax.stairs(rows[:, 1], edges, baseline=None, color=color, lw=1.3, label=f"{label} (recovery {tag})")
        nominal = summary.get("rmse_nominal")
        if nominal is not None and nominal > 0:
            ax.axhline(factor * nominal, color=color, ls="--", lw=0.8)
        floor.append(rows[:, 1])
    if bound is not None and bound.get("period_rmse"):
        rows = np.asarray(bound["period_rmse"], dtype=float).reshape(-1, 2)
        edges = np.append(rows[:, 0], rows[-1, 0] + period)
        ax.stairs(rows[:, 1], edges, baseline=None, color="k", lw=2.0, label="exact-model inverse (bound)")
        floor.append(rows[:, 1])
    for d in disturbances:
        ax.axvline(d.time, color="tab:red", ls=":", lw=1.2)
        ax.axvline(d.time + periods * period, color="0.5", ls="-.", lw=1.0)
    values = np.concatenate(floor) if floor else np.array([])
    values = values[np.isfinite(values) & (values > 0)]  # a diverged run's periods set no limit
    if values.size:
        ax.set_yscale("log")
        ax.set_ylim(values.min() / 2, values.max() * 2)
    ax.set_xlabel("time (s): each step is one reference period")
    ax.set_ylabel("tracking RMSE (rad)")
    ax.set_title(
        f"{title}\ndashed: each run's threshold ({factor:g} x its nominal); red: a change; grey: "
        f"{periods} periods after it",
        fontsize=9,
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper right")
    return _save(fig, path)


_PARAM_UNITS = {
    "mass": "kg",
    "length": "m",
    "inertia": "kg m$^2$",
    "friction": "N m s/rad",
    "resistance": "ohm",
    "inductance": "H",
    "back_emf": "V s/rad",
    "torque_constant": "N m/A",
    "gravity": "m/s$^2$",
}


def _mark_disturbances(axes, disturbances, *, label_ax=None) -> None:
    for d in disturbances:
        for a in axes:
            a.axvline(d.time, color="tab:red", ls=":", lw=1.2)
        if label_ax is not None:
            label_ax.annotate(
                ", ".join(f"{k} = {v:g} {_PARAM_UNITS.get(k, '')}".rstrip() for k, v in d.changes.items()),
                (d.time, 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(3, -3),
                textcoords="offset points",
                va="top",
                fontsize=8,
                color="tab:red",
            )


def _rule_colors(R: int):
    cmap = matplotlib.colormaps["tab10" if R <= 10 else "tab20" if R <= 20 else "viridis"]
    return [cmap(L if R <= 20 else L / max(R - 1, 1)) for L in range(R)]


def plot_membership_snapshots(snapshots, path, *, title: str = "Membership functions") -> Path:
    """The rules' triangular membership functions, one column per input, one row per snapshot.

    ``snapshots``: :class:`genfuzzy.views.RuleSnapshot` list (e.g. warm start, before a change,
    end). Rule L keeps its color (and its number at the peak) in every row; the previous row's
    triangles are drawn in light gray behind. The bottom row shows every rule's center (marker)
    and support (line) per snapshot side by side, so one reads off how far each rule moved. The
    dotted lines bound the inputs' scaled range (the data the scaling was fitted to, with its
    margins).
    """
    from .views import input_units

    snapshots = list(snapshots)
    first = snapshots[0]
    names = first.input_names
    units = input_units(names)
    R, n = first.centers.shape
    colors = _rule_colors(R)
    S = len(snapshots)
    fig = Figure(figsize=(3.1 * n, 1.8 * S + 0.25 * R + 1.2))
    axes = fig.subplots(
        S + 1,
        n,
        squeeze=False,
        sharex="col",
        height_ratios=[1] * S + [max(1.0, 0.14 * R)],
    )
    snap_colors = ["0.45", "tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown"]
    snap_colors = [snap_colors[j % len(snap_colors)] for j in range(S - 1)] + ["tab:red"]
    markers = ["o", "s", "D", "v", "P", "X"]
    offset, scale = first.system.input_offset, first.system.input_scale
    for i in range(n):
        cn = np.concatenate([(s.centers[:, i] - offset[i]) / scale[i] for s in snapshots])
        lo_n = max(min(0.0, float(cn.min())), -0.5) - 0.05
        hi_n = min(max(1.0, float(cn.max())), 1.5) + 0.05
        lo, hi = offset[i] + lo_n * scale[i], offset[i] + hi_n * scale[i]
        for row, snap in enumerate(snapshots):
            ax = axes[row, i]
            if row > 0:
                prev = snapshots[row - 1]
                for L in range(R):
                    c, w = prev.centers[L, i], prev.widths[L, i]
                    ax.plot([c - w / 2, c, c + w / 2], [0, 1, 0], color="0.82", lw=1.4, zorder=1)
            for L in range(R):
                c, w = snap.centers[L, i], snap.widths[L, i]
                ax.plot([c - w / 2, c, c + w / 2], [0, 1, 0], color=colors[L], lw=0.9, zorder=2)
                if R <= 20 and lo <= c <= hi:
                    ax.annotate(str(L), (c, 1.0), fontsize=6, ha="center", va="bottom", color=colors[L])
            ax.set_ylim(0, 1.18)
            if i == 0:
                ax.set_ylabel(f"{snap.label}\nmembership", fontsize=9)
            else:
                ax.set_yticklabels([])
            if row == 0:
                ax.set_title(names[i], fontsize=10)
        ax = axes[S, i]
        for j, snap in enumerate(snapshots):
            yy = np.arange(R) + (j - (S - 1) / 2) * (0.6 / max(S, 1))
            c, w = snap.centers[:, i], snap.widths[:, i]
            ax.hlines(yy, c - w / 2, c + w / 2, color=snap_colors[j], lw=0.6, alpha=0.5)
            ax.plot(c, yy, markers[j % len(markers)], color=snap_colors[j], ms=3.5, label=snap.label)
        ax.set_ylim(-0.6, R - 0.4)
        if R <= 20:
            ax.set_yticks(range(R))
            ax.tick_params(axis="y", labelsize=7)
        if i == 0:
            ax.set_ylabel("rule (center, support)", fontsize=9)
        else:
            ax.set_yticklabels([])
        ax.set_xlabel(f"{names[i]} ({units[i]})" if units[i] else names[i])
        for row in range(S + 1):
            for edge in (offset[i], offset[i] + scale[i]):
                axes[row, i].axvline(edge, color="k", ls=":", lw=0.7)
            axes[row, i].grid(alpha=0.3)
            axes[row, i].set_xlim(lo, hi)
    axes[S, n - 1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    fig.suptitle(title + (" (gray triangles: the row above)" if S > 1 else ""), fontsize=11)
    fig.tight_layout()
    return _save(fig, path, palette=True)


def plot_rule_firing(
    phi, t, path, *, title: str = "Rule firing", disturbances=(), result=None, unfired=None
) -> Path:
    """Heat map of the rules' normalized firing (rules x time) for the controller's query.

    ``phi`` (M, R) rows of normalized firing at times ``t`` (M,) s. With ``result`` (a
    :class:`~genfuzzy.results.RunResult`) a panel above shows the reference and the plant angle;
    ``unfired`` (M,) marks samples where no rule fired (the nearest rule's output was used).
    """
    phi = np.asarray(phi, dtype=float)
    t = np.asarray(t, dtype=float)
    M, R = phi.shape
    if result is not None:
        fig = Figure(figsize=(9, 5.2), layout="constrained")
        axr, ax = fig.subplots(2, 1, sharex=True, height_ratios=[1, 2.2])
        axr.plot(result.t, result.yr, color="k", lw=1.0, label="reference model output $y_r$")
        axr.plot(result.t, result.theta, color="tab:blue", lw=0.9, ls="--", label="plant angle $\\theta$")
        axr.set_ylabel("angle (rad)")
        axr.grid(alpha=0.3)
        axr.legend(loc="upper right", fontsize=7)
        axr.set_title(title)
        axes = (axr, ax)
    else:
        fig = Figure(figsize=(9, 3.8), layout="constrained")
        ax = fig.subplots()
        ax.set_title(title)
        axes = (ax,)
    step = float(np.median(np.diff(t))) if M > 1 else 1.0
    im = ax.imshow(
        phi.T,
        aspect="auto",
        origin="lower",
        interpolation="nearest",
        extent=(t[0] - step / 2, t[-1] + step / 2, -0.5, R - 0.5) if M else None,
        cmap="magma",
        vmin=0.0,
        vmax=float(min(1.0, max(phi.max(), 1e-6))) if M else 1.0,
    )
    if unfired is not None and np.any(unfired):
        ax.plot(
            t[unfired],
            np.full(np.count_nonzero(unfired), R - 0.5),
            "|",
            color="tab:cyan",
            ms=6,
            label="no rule fired (nearest rule used)",
        )
        ax.legend(loc="upper right", fontsize=7)
    ax.set_ylabel("rule")
    ax.set_yticks(range(R) if R <= 20 else np.linspace(0, R - 1, 7).round().astype(int))
    ax.set_xlabel("time (s)")
    fig.colorbar(im, ax=ax, label="normalized firing $\\phi_L$", pad=0.01)
    _mark_disturbances(axes, disturbances, label_ax=axes[0])
    return _save(fig, path, palette=True)


def plot_identifier_cost(result, path, *, title: str = "Identifier cost", disturbances=()) -> Path:
    """The identifier's best cost (MSE on its sliding window, V^2) after each sample, log scale,
    with the warm start's cost and the disturbances marked."""
    fig = Figure(figsize=(8, 3.6))
    ax = fig.subplots()
    cost = np.asarray(result.best_cost, dtype=float)
    ok = np.isfinite(cost) & (cost > 0)
    ax.semilogy(result.t[ok], cost[ok], color="tab:purple", lw=1.0, label="best cost on the window")
    warm = (result.warm_start or {}).get("best_cost")
    if warm is not None and warm > 0:
        ax.axhline(warm, color="gray", ls="--", lw=1, label="after the warm start (excitation data)")
    if not ok.any():
        ax.text(0.5, 0.5, "no online cost (identifier frozen)", transform=ax.transAxes, ha="center")
    _mark_disturbances((ax,), disturbances, label_ax=ax)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("best cost, MSE (V$^2$)")
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="lower right", fontsize=8)
    return _save(fig, path, palette=True)


def plot_sweep(agg: dict, path) -> Path:
    """Box plots of ``rmse_final`` (rad, log scale) per grid combination over seeds, each seed a dot.

    ``agg``: a sweep's aggregate (:func:`genfuzzy.sweep.aggregate`); a combination's missing
    values (a run that gave none) are counted in its label.
    """
    combos = agg["combinations"]
    fig = Figure(figsize=(max(5.0, 1.1 * len(combos) + 2.0), 4.2))
    ax = fig.subplots()
    data, labels = [], []
    for c in combos:
        values = [v for v in (t["rmse_final"] for t in c["per_task"]) if v is not None and v > 0]
        data.append(values)
        s = c["metrics"]["rmse_final"]
        labels.append(c["combination"] + (f"\n({s['missing']} missing)" if s["missing"] else ""))
    if any(data):
        ax.boxplot([d if d else [np.nan] for d in data], showfliers=False)
        for i, values in enumerate(data, start=1):  # every seed, spread sideways so none hides another
            ax.plot(i + np.linspace(-0.15, 0.15, len(values)), values, "o", ms=3, color="k", alpha=0.6)
        ax.set_yscale("log")
    else:
        ax.text(0.5, 0.5, "no finished task with an RMSE", ha="center", va="center", transform=ax.transAxes)
    ax.set_xticks(
        range(1, len(combos) + 1),
        labels,
        rotation=30 if len(combos) > 4 else 0,
        ha="right" if len(combos) > 4 else "center",
        fontsize=8,
    )
    ax.set_ylabel("RMSE over the last period (rad)")
    ax.set_xlabel("combination")
    ax.set_title(f"rmse_final over {len(agg['seeds'])} seed(s) per combination")
    ax.grid(alpha=0.3, axis="y", which="both")
    return _save(fig, path)
