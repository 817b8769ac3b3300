"""An animation of a run: the arm swinging, the reference pose as a ghost, the voltage beside it.

Reads the time series a run writes (``<name>.csv``) and writes a GIF (Pillow, which matplotlib
already needs) or an MP4 (when ffmpeg is on the PATH). The figure is a
:class:`matplotlib.figure.Figure` without pyplot: it renders headless and leaves the caller's
backend as it was. The angle is measured from the downward vertical, so the tip of a link of
length d is at (d sin theta, -d cos theta).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import animation
from matplotlib.figure import Figure

__all__ = ["read_timeseries", "animate_run"]


def read_timeseries(path) -> dict:
    """Columns of a run's CSV as arrays (time, reference_output, angle, voltage, ...)."""
    try:
        data = np.genfromtxt(path, delimiter=",", names=True)
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot read the time series {str(path)!r}: {exc}") from None
    names = data.dtype.names or ()
    for column in ("time", "reference_output", "angle", "voltage"):
        if column not in names:
            raise ValueError(f"{str(path)!r} is not a genfuzzy time series: no column {column!r}")
    data = np.atleast_1d(data)
    if data.size < 2:
        raise ValueError(f"{str(path)!r} holds fewer than two samples")
    return {name: np.asarray(data[name], dtype=float) for name in names}


def animate_run(csv_path, out_path, *, max_frames: int = 300, fps: int = 15, length: float = 1.0) -> dict:
    """Write an animation of the run in ``csv_path`` to ``out_path`` (.gif or .mp4).

    Parameters
    ----------
    max_frames : int
        At most this many frames, equally spaced in time over the run.
    fps : int
        Frames per second of the file.
    length : float
        Link length d (m) for the drawing.

    Returns
    -------
    dict with ``frames``, ``samples_per_frame`` and ``path``.
    """
    if not isinstance(max_frames, int) or max_frames < 2:
        raise ValueError(f"max_frames must be an integer >= 2, got {max_frames!r}")
    if not isinstance(fps, int) or not 1 <= fps <= 60:
        raise ValueError(f"fps must be an integer in [1, 60], got {fps!r}")
    out_path = Path(out_path)
    if out_path.suffix not in (".gif", ".mp4"):
        raise ValueError(f"the animation must be a .gif or .mp4 file, got {out_path.name!r}")
    ts = read_timeseries(csv_path)
    t, yr, theta, u = ts["time"], ts["reference_output"], ts["angle"], ts["voltage"]
    step = max(1, int(np.ceil(t.size / max_frames)))
    idx = np.arange(0, t.size, step)

    fig = Figure(figsize=(9, 4))
    ax_arm, ax_u = fig.subplots(1, 2, width_ratios=[1, 1.4])
    lim = 1.25 * length
    ax_arm.set_xlim(-lim, lim)
    ax_arm.set_ylim(-lim, lim)
    ax_arm.set_aspect("equal")
    ax_arm.set_xticks([])
    ax_arm.set_yticks([])
    ax_arm.plot([0], [0], "ko")
    (ghost,) = ax_arm.plot([], [], color="0.7", lw=6, alpha=0.6, label="reference pose")
    (link,) = ax_arm.plot([], [], color="tab:blue", lw=4, marker="o", markevery=[1], label="arm")
    label = ax_arm.text(0.02, 0.96, "", transform=ax_arm.transAxes, va="top", fontsize=9)
    ax_arm.legend(loc="lower right", fontsize=8)
    ax_u.plot(t, u, color="tab:green", lw=0.8)
    ax_u.set_xlabel("time (s)")
    ax_u.set_ylabel("voltage (V)")
    ax_u.grid(alpha=0.3)
    cursor = ax_u.axvline(t[0], color="tab:red", lw=1)
    ax_u.set_title("applied voltage")
    fig.tight_layout()

    def tip(angle):
        return [0.0, length * np.sin(angle)], [0.0, -length * np.cos(angle)]

    def frame(j):
        k = idx[j]
        link.set_data(*tip(theta[k]))
        ghost.set_data(*tip(yr[k]))
        cursor.set_xdata([t[k], t[k]])
        label.set_text(f"t = {t[k]:6.2f} s\ntheta = {theta[k]:+.3f} rad\nyr = {yr[k]:+.3f} rad")
        return link, ghost, cursor, label

    anim = animation.FuncAnimation(fig, frame, frames=idx.size, blit=True)
    if out_path.suffix == ".gif":
        writer = animation.PillowWriter(fps=fps)
    else:
        if not animation.writers.is_available("ffmpeg"):
            raise ValueError("MP4 needs ffmpeg on the PATH; write a .gif instead")
        writer = animation.FFMpegWriter(fps=fps)
    anim.save(out_path, writer=writer)
    return {"frames": int(idx.size), "samples_per_frame": step, "path": str(out_path)}
