"""Figures. Only this module draws; it converts radians to degrees for display.

Every function writes a PNG file (through a temporary file and a rename) and returns its path.
matplotlib runs on the non-interactive Agg backend, so no display is needed.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .estimation.log import PairEstimates, PairLog

__all__ = ["plot_pair_estimates", "save_figure"]


def save_figure(fig: Any, path: str | os.PathLike[str], dpi: int = 110) -> Path:
    """Save ``fig`` atomically as PNG and close it."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=".png", dir=target.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
        os.replace(tmp, target)
    finally:
        Path(tmp).unlink(missing_ok=True)
        plt.close(fig)
    return target


def plot_pair_estimates(
    log: PairLog,
    estimates: Mapping[str, PairEstimates] | PairEstimates,
    path: str | os.PathLike[str],
    title: str = "",
    bands: bool = True,
) -> Path:
    """Paper Fig. 5 style: actual (solid black) against estimated contact angles, per wheel.

    Args:
        log: The log; its truth columns are drawn when present.
        estimates: One run, or several by label (drawn in grey shades and colours).
        path: Output PNG path.
        title: Figure title.
        bands: Whether to shade ±2σ around the first estimate.
    """
    runs = {"estimate": estimates} if isinstance(estimates, PairEstimates) else dict(estimates)
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    wheels: Sequence[tuple[str, str, str]] = (
        ("front", "gamma_front", "gamma_front_std"),
        ("rear", "gamma_rear", "gamma_rear_std"),
    )
    colours = ["0.55", "tab:blue", "tab:orange", "tab:green", "tab:red"]
    for ax, (label, key, std_key) in zip(axes, wheels, strict=True):
        truth = getattr(log, key)
        for i, (name, est) in enumerate(runs.items()):
            value = np.degrees(getattr(est, key))
            ax.plot(est.t, value, color=colours[i % len(colours)], lw=1.2, label=name)
            if bands and i == 0:
                sd = np.degrees(getattr(est, std_key))
                ax.fill_between(est.t, value - 2 * sd, value + 2 * sd, color="0.85", lw=0)
        if truth is not None:
            ax.plot(log.t, np.degrees(truth), color="k", lw=1.4, label="actual")
        ax.set_ylabel(f"{label} contact angle [deg]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=min(4, len(runs) + 1))
    axes[-1].set_xlabel("time [s]")
    if title:
        axes[0].set_title(title)
    return save_figure(fig, path)
