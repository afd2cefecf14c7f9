"""Side-view GIF of a trial: terrain profile, the left side's links and wheels, and the true and
estimated contact normals at each wheel."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.patches import Circle

from .io import replaceable_target
from .rover import RockerBogie
from .sim.profiles import Profile

__all__ = ["animate_trial"]


def animate_trial(
    series: Any,
    rover: RockerBogie,
    profile: Profile,
    path: str | os.PathLike[str],
    title: str = "",
    fps: int = 10,
    max_frames: int = 150,
) -> Path:
    """Write a GIF of the left side climbing.

    Args:
        series: A :class:`~traction.trials.runner.TrialSeries`.
        rover: The geometry (wheel radius, body size).
        profile: The terrain profile under the left track.
        path: Output ``.gif`` path.
        title: Figure title.
        fps: Frames per second of the GIF.
        max_frames: Frames are subsampled evenly to at most this many.
    """
    target = replaceable_target(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    points = series.array("side_points")[:, 0]  # left side: (n, 5, 2)
    true = series.array("true_angles")[:, :3]
    est = series.array("estimated_angles")[:, :3]
    t = series.array("t")
    n = len(t)
    frames = np.unique(np.linspace(0, n - 1, min(n, max_frames)).astype(int))
    r = rover.wheel_radius
    x_lo = float(points[:, :, 0].min()) - 3 * r
    x_hi = float(points[:, :, 0].max()) + 3 * r
    xs = np.linspace(x_lo, x_hi, 600)
    ground = profile.height(xs)
    z_lo = float(min(ground.min(), points[:, :, 1].min())) - 2 * r
    z_hi = float(points[:, :, 1].max()) + 3 * r + rover.body_size[2]

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.fill_between(xs, ground, z_lo, color="0.85")
    ax.plot(xs, ground, color="0.3", lw=1.2)
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(z_lo, z_hi)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    (rocker_line,) = ax.plot([], [], color="tab:blue", lw=2.5)
    (bogie_line,) = ax.plot([], [], color="tab:orange", lw=2.5)
    wheels = [Circle((0, 0), r, fill=False, lw=1.5, color="k") for _ in range(3)]
    for c in wheels:
        ax.add_patch(c)
    normal_len = 2.5 * r
    true_lines = [ax.plot([], [], color="k", lw=1.5)[0] for _ in range(3)]
    est_lines = [ax.plot([], [], color="tab:red", lw=1.5, ls="--")[0] for _ in range(3)]
    ax.plot([], [], color="k", lw=1.5, label="true normal")
    ax.plot([], [], color="tab:red", lw=1.5, ls="--", label="estimated normal")
    ax.legend(loc="upper left", fontsize=8)
    stamp = ax.text(0.99, 0.97, "", transform=ax.transAxes, ha="right", va="top", fontsize=9)
    if title:
        ax.set_title(title, fontsize=10)

    def draw(k: int) -> list[Any]:
        pivot, bogie, rear, mid, front = points[k]
        rocker_line.set_data([rear[0], pivot[0], bogie[0]], [rear[1], pivot[1], bogie[1]])
        bogie_line.set_data([mid[0], bogie[0], front[0]], [mid[1], bogie[1], front[1]])
        for w, axle in enumerate((rear, mid, front)):
            wheels[w].center = (float(axle[0]), float(axle[1]))
            for lines, angle in ((true_lines, true[k, w]), (est_lines, est[k, w])):
                if not math.isfinite(angle):
                    lines[w].set_data([], [])
                    continue
                n_vec = np.array([-math.sin(angle), math.cos(angle)])
                foot = axle - r * n_vec
                tip = foot + normal_len * n_vec
                lines[w].set_data([foot[0], tip[0]], [foot[1], tip[1]])
        stamp.set_text(f"t = {t[k]:.1f} s")
        return [rocker_line, bogie_line, *wheels, *true_lines, *est_lines, stamp]

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    tmp = target.with_name(f".{target.stem}.tmp.gif")
    try:
        anim.save(tmp, writer=PillowWriter(fps=fps))
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
        plt.close(fig)
    return target
