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

from .errors import ConfigError
from .estimation.log import PairEstimates, PairLog
from .estimation.rover_log import RoverEstimates, RoverLog
from .io import give_file_mode, replaceable_target

__all__ = ["plot_pair_estimates", "save_figure"]


#: The figure formats :func:`save_figure` writes, by file suffix.
FIGURE_FORMATS = (".png", ".pdf", ".svg")


def figure_format(path: str | os.PathLike[str]) -> str:
    """The format a figure path's suffix names (``"png"``, ``"pdf"``, ``"svg"``).

    Raises:
        ConfigError: for another suffix.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in FIGURE_FORMATS:
        raise ConfigError(
            f"{path}: a figure's name must end in {', '.join(FIGURE_FORMATS)} (it names the format)"
        )
    return suffix[1:]


def save_figure(fig: Any, path: str | os.PathLike[str], dpi: int = 110) -> Path:
    """Save ``fig`` atomically in the format its suffix names (:func:`figure_format`) and
    close it.

    Raises:
        ConfigError: for another suffix.
    """
    try:
        fmt = figure_format(Path(path))
        target = replaceable_target(path)
    except (ConfigError, OSError):
        plt.close(fig)
        raise
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=f".{fmt}", dir=target.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format=fmt)
        give_file_mode(tmp, target)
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
        estimates: One run, or several by label (drawn in grey shades and colours), each with
            one row per log row, at the log's time stamps.
        path: Output PNG path.
        title: Figure title.
        bands: Whether to shade ±2σ around the first estimate.

    Raises:
        ValueError: for estimates at other time stamps than the log's.
    """
    runs = {"estimate": estimates} if isinstance(estimates, PairEstimates) else dict(estimates)
    for name, est in runs.items():
        if not np.array_equal(est.t, log.t):
            raise ValueError(f"estimates {name!r} are not at the log's time stamps, row for row")
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    wheels: Sequence[tuple[str, str, str]] = (
        ("front", "gamma_front", "gamma_front_std"),
        ("rear", "gamma_rear", "gamma_rear_std"),
    )
    colours = ["0.55", "tab:blue", "tab:orange", "tab:green", "tab:red"]
    for ax, (label, key, std_key) in zip(axes, wheels, strict=True):
        truth = getattr(log, key)
        curves: list[tuple[str, np.ndarray, dict[str, Any]]] = []
        shaded: list[tuple[np.ndarray, np.ndarray]] = []
        for i, (name, est) in enumerate(runs.items()):
            value = np.degrees(getattr(est, key))
            curves.append((name, value, {"color": colours[i % len(colours)], "lw": 1.2}))
            if bands and i == 0:
                sd = np.degrees(getattr(est, std_key))
                shaded.append((value - 2 * sd, value + 2 * sd))
        if truth is not None:
            curves.append(("actual", np.degrees(truth), {"color": "k", "lw": 1.4}))
        # Every run has one row per log row; lines break at gaps in the log, not join them.
        t, curves, shaded = _broken_at_gaps(log.t, curves, shaded)
        for low, high in shaded:
            ax.fill_between(t, low, high, color="0.85", lw=0)
        for name, values, style in curves:
            ax.plot(t, values, label=name, **style)
        ax.set_ylabel(f"{label} contact angle [deg]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=min(4, len(runs) + 1))
    axes[-1].set_xlabel("time [s]")
    if title:
        axes[0].set_title(title)
    return save_figure(fig, path)


WHEEL_LABELS = tuple(
    f"{side} {wheel}" for side in ("left", "right") for wheel in ("rear", "middle", "front")
)


def _broken_at_gaps(
    t: np.ndarray,
    curves: Sequence[tuple[str, np.ndarray, dict[str, Any]]],
    bands: Sequence[tuple[np.ndarray, np.ndarray]],
) -> tuple[
    np.ndarray,
    list[tuple[str, np.ndarray, dict[str, Any]]],
    list[tuple[np.ndarray, np.ndarray]],
]:
    """The series with a NaN row inserted in every gap longer than five median time steps, so
    that a plot breaks its lines there instead of joining the two sides."""
    t = np.asarray(t, dtype=float)
    steps = np.diff(t)
    gaps = np.flatnonzero(steps > 5.0 * np.median(steps)) + 1 if steps.size else steps
    if gaps.size == 0:
        return t, list(curves), list(bands)

    def cut(values: np.ndarray) -> np.ndarray:
        return np.insert(np.asarray(values, dtype=float), gaps, np.nan, axis=0)

    return (
        np.insert(t, gaps, t[gaps - 1] + 0.5 * steps[gaps - 1]),
        [(label, cut(values), style) for label, values, style in curves],
        [(cut(low), cut(high)) for low, high in bands],
    )


def _per_wheel(
    t: np.ndarray,
    path: str | os.PathLike[str],
    title: str,
    ylabel: str,
    curves: Sequence[tuple[str, np.ndarray, dict[str, Any]]],
    bands: Sequence[tuple[np.ndarray, np.ndarray]] = (),
) -> Path:
    t, curves, bands = _broken_at_gaps(t, curves, bands)
    fig, axes = plt.subplots(3, 2, figsize=(11, 7), sharex=True)
    for w in range(6):
        ax = axes[w % 3, w // 3]
        for low, high in bands:
            ax.fill_between(t, low[:, w], high[:, w], color="0.88", lw=0)
        for label, values, style in curves:
            ax.plot(t, values[:, w], label=label, **style)
        ax.set_title(WHEEL_LABELS[w], fontsize=9)
        ax.grid(alpha=0.3)
        if w // 3 == 0:
            ax.set_ylabel(ylabel)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    return save_figure(fig, path)


def plot_trial_angles(series: Any, path: str | os.PathLike[str], title: str) -> Path:
    """Per-wheel true (black) against estimated (grey) contact angles: paper Figs. 5/7; in
    red, where the force model was given other angles than the estimates (traction-qp's
    stall observer)."""
    t = series.array("t")
    estimated = series.array("estimated_angles")
    curves: list[tuple[str, np.ndarray, dict[str, Any]]] = [
        ("actual", np.degrees(series.array("true_angles")), {"color": "k", "lw": 1.3}),
        ("estimated", np.degrees(estimated), {"color": "0.55", "lw": 1.1}),
    ]
    model = series.array("model_angles").reshape(estimated.shape)
    replaced = np.isfinite(model) & (model != estimated)
    if replaced.any():
        curves.append(
            (
                "force model (stalled)",
                np.degrees(np.where(replaced, model, np.nan)),
                {"color": "tab:red", "lw": 1.1},
            )
        )
    return _per_wheel(t, path, title, "contact angle [deg]", curves)


def plot_rover_estimates(
    log: RoverLog, estimates: RoverEstimates, path: str | os.PathLike[str], title: str
) -> Path:
    """Per-wheel estimated contact angles (grey, with a ±2σ band) and, where the log holds
    them, the actual ones (black)."""
    value = np.degrees(estimates.contact_angles)
    sd = np.degrees(estimates.contact_angle_std)
    curves: list[tuple[str, np.ndarray, dict[str, Any]]] = [
        ("estimated", value, {"color": "0.45", "lw": 1.1})
    ]
    if log.contact_angles is not None:
        curves.append(("actual", np.degrees(log.contact_angles), {"color": "k", "lw": 1.3}))
    bands = [(value - 2 * sd, value + 2 * sd)]
    return _per_wheel(estimates.t, path, title, "contact angle [deg]", curves, bands)


def plot_trial_slip(series: Any, path: str | os.PathLike[str], title: str) -> Path:
    """Per-wheel slip ratio."""
    return _per_wheel(
        series.array("t"),
        path,
        title,
        "slip ratio",
        [("slip", series.array("slip"), {"color": "tab:red", "lw": 1.0})],
    )


def plot_trial_torques(series: Any, path: str | os.PathLike[str], title: str) -> Path:
    """Per-wheel commanded torque."""
    return _per_wheel(
        series.array("t"),
        path,
        title,
        "torque [N·m]",
        [("torque", series.array("torques"), {"color": "tab:blue", "lw": 1.0})],
    )


def plot_compare(rows: Sequence[Any], path: str | os.PathLike[str], title: str) -> Path:
    """Bar charts of a comparison: mean slip (95 % CI), success rate, energy."""
    labels = [r.label.replace(" + ", "\n+ ") for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    x = np.arange(len(rows))
    ci = [0.0 if not np.isfinite(r.slip_ci) else r.slip_ci for r in rows]
    axes[0].bar(x, [r.mean_slip for r in rows], yerr=ci, capsize=4, color="tab:red")
    axes[0].set_ylabel("mean |slip ratio|")
    axes[1].bar(x, [100 * r.success_rate for r in rows], color="tab:green")
    axes[1].set_ylabel("success [%]")
    axes[1].set_ylim(0, 105)
    axes[2].bar(x, [r.energy for r in rows], color="tab:blue")
    axes[2].set_ylabel("energy [J]")
    for ax in axes:
        ax.set_xticks(x, labels, fontsize=8)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_sweep(
    values: Sequence[float],
    curves: Mapping[str, Sequence[float]],
    param: str,
    path: str | os.PathLike[str],
    title: str,
) -> Path:
    """Success rate against a swept parameter, one line per controller configuration."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, rates in curves.items():
        ax.plot(values, [100 * r for r in rates], marker="o", label=label)
    ax.set_xlabel(param)
    ax.set_ylabel("success [%]")
    ax.set_ylim(-5, 105)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    return save_figure(fig, path)
