"""Report figures. Every function returns a :class:`matplotlib.figure.Figure`; nothing calls ``show()``.

Figures are built on ``matplotlib.figure.Figure`` directly, without pyplot, so no GUI backend is touched
and no global figure registry grows; :func:`save_figure` writes PNG and PDF through matplotlib's Agg and
PDF canvases with timestamp-free metadata. Colours follow the global label order (one fixed colour per
algorithm across all figures).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from morlbench.results import atomic_write_bytes

Interval = tuple[float, float, float]

FORMATS = ("png", "pdf")
_METADATA = {"png": {"Software": None}, "pdf": {"CreationDate": None}}


def colours(labels: Sequence[str]) -> dict[str, tuple[float, float, float, float]]:
    """A fixed colour per label (tab10 up to ten labels, tab20 beyond, then cycled)."""
    cmap = mpl.colormaps["tab10" if len(labels) <= 10 else "tab20"]
    n = cmap.N
    return {label: cmap(i % n) for i, label in enumerate(labels)}


def save_figure(fig: Figure, stem: Path, formats: Sequence[str] = FORMATS) -> list[Path]:
    """Writes ``stem.png`` / ``stem.pdf`` atomically; returns the paths written."""
    import io

    paths = []
    for fmt in formats:
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=150, metadata=_METADATA.get(fmt))
        path = stem.with_suffix(f".{fmt}")
        atomic_write_bytes(path, buf.getvalue())
        paths.append(path)
    return paths


def _grid(n: int, max_cols: int = 3) -> tuple[int, int]:
    cols = min(max_cols, n)
    return math.ceil(n / cols), cols


def front_figure(
    env: str,
    objectives: Sequence[str],
    points: Mapping[str, np.ndarray],
    fronts: Mapping[str, np.ndarray],
    palette: Mapping[str, tuple[float, float, float, float]],
    known_front: np.ndarray | None = None,
) -> Figure:
    """Final-evaluation returns per algorithm, all seeds and episodes pooled.

    Args:
        env: Env name (title).
        objectives: ``d`` objective names (axis labels).
        points: label -> ``ndarray[m, d]``, every stored final return (drawn faintly).
        fronts: label -> ``ndarray[k, d]``, the non-dominated points of ``points[label]`` (drawn solid).
        palette: label -> colour.
        known_front: ``ndarray[f, d]`` or None.

    Returns:
        One panel for ``d = 2``; for ``d >= 3`` a grid of the ``d(d−1)/2`` pairwise projections.
    """
    d = len(objectives)
    pairs = list(itertools.combinations(range(d), 2)) or [(0, 0)]
    rows, cols = _grid(len(pairs))
    fig = Figure(figsize=(4.2 * cols + 1.6, 3.6 * rows + 0.4), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, (i, j) in zip(axes.flat, pairs, strict=False):
        for label, pts in points.items():
            colour = palette[label]
            ax.scatter(pts[:, i], pts[:, j], s=4, color=colour, alpha=0.2, linewidths=0, rasterized=True)
            front = fronts[label]
            if d == 2 and len(front) > 1:
                order = np.argsort(front[:, i], kind="stable")
                ax.plot(front[order, i], front[order, j], color=colour, linewidth=0.8)
            ax.scatter(
                front[:, i], front[:, j], s=14, color=colour, label=label, edgecolors="black", linewidths=0.3
            )
        if known_front is not None:
            ax.scatter(
                known_front[:, i],
                known_front[:, j],
                s=28,
                marker="x",
                color="black",
                linewidths=0.8,
                label="known front",
            )
        ax.set_xlabel(objectives[i])
        ax.set_ylabel(objectives[j])
        ax.grid(True, linewidth=0.3, alpha=0.5)
    for ax in list(axes.flat)[len(pairs) :]:
        ax.set_visible(False)
    handles, names = axes.flat[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, names, loc="outside right upper", fontsize=8, frameon=False)
    fig.suptitle(f"{env}: final evaluation, seeds pooled (solid: non-dominated)", fontsize=10)
    return fig


def _band(frame: pd.DataFrame, column: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    grouped = frame.groupby("step", sort=True)[column]
    mean = grouped.mean()
    std = grouped.std(ddof=1).fillna(0.0)
    return mean.index.to_numpy(dtype=np.float64), mean.to_numpy(), std.to_numpy()


def curves_figure(
    env: str,
    curves: pd.DataFrame,
    palette: Mapping[str, tuple[float, float, float, float]],
    scales: Mapping[str, int] | None = None,
) -> Figure:
    """UT and HV of the learning-curve evaluations against env steps, mean ± std band over seeds.

    Args:
        env: Env name (title).
        curves: Columns label, seed, step, ut, hv (see :func:`morlbench.reports.load.curve_frame`).
        palette: label -> colour.
        scales: ``{"ut": k, "hv": k}`` powers of ten for the axis labels.
    """
    scales = dict(scales or {})
    fig = Figure(figsize=(10.0, 3.8), layout="constrained")
    axes = fig.subplots(1, 2, squeeze=False)[0]
    for ax, column, name in zip(axes, ("ut", "hv"), ("UT", "HV"), strict=True):
        factor = 10.0 ** scales.get(column, 0)
        for label, sub in curves.groupby("label", sort=False):
            sub = sub[np.isfinite(sub[column])]
            if sub.empty:
                continue
            steps, mean, std = _band(sub, column)
            colour = palette[str(label)]
            ax.plot(steps, mean / factor, color=colour, label=str(label), linewidth=1.2)
            ax.fill_between(
                steps, (mean - std) / factor, (mean + std) / factor, color=colour, alpha=0.2, linewidth=0
            )
        unit = f" (×10^{scales[column]})" if scales.get(column) else ""
        ax.set_xlabel("env steps")
        ax.set_ylabel(name + unit)
        ax.grid(True, linewidth=0.3, alpha=0.5)
    handles, names = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, names, loc="outside right upper", fontsize=8, frameon=False)
    fig.suptitle(f"{env}: learning curves (curve evaluation set), mean ± std over seeds", fontsize=10)
    return fig


def interval_figure(
    estimates: Mapping[str, Mapping[str, Interval]],
    palette: Mapping[str, tuple[float, float, float, float]],
    xlabel: str = "normalised UT",
) -> Figure:
    """rliable-style interval estimates: one panel per aggregate, a bar from low to high per algorithm.

    Args:
        estimates: ``{metric: {label: (point, low, high)}}`` as :func:`morlbench.stats.interval_estimates`.
        palette: label -> colour.
        xlabel: Score axis label.
    """
    names = list(estimates)
    labels = list(next(iter(estimates.values()))) if names else []
    fig = Figure(figsize=(3.2 * max(1, len(names)), 0.45 * len(labels) + 1.4), layout="constrained")
    axes = fig.subplots(1, max(1, len(names)), squeeze=False)[0]
    for ax, metric in zip(axes, names, strict=False):
        for y, label in enumerate(labels):
            point, low, high = estimates[metric][label]
            colour = palette[label]
            ax.barh(y, high - low, left=low, height=0.6, color=colour, alpha=0.75)
            ax.vlines(point, y - 0.3, y + 0.3, color="black", linewidth=1.5)
        ax.set_yticks(range(len(labels)))
        ax.set_yticklabels(labels if ax is axes[0] else [""] * len(labels))
        ax.invert_yaxis()
        ax.set_title({"iqm": "IQM"}.get(metric, metric.replace("_", " ").capitalize()))
        ax.set_xlabel(xlabel)
        ax.grid(True, axis="x", linewidth=0.3, alpha=0.5)
    return fig


def profile_figure(
    taus: np.ndarray,
    profiles: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
    palette: Mapping[str, tuple[float, float, float, float]],
) -> Figure:
    """rliable-style performance profiles: fraction of (run, task) normalised-UT scores above τ, with bands.

    Args:
        taus: ``ndarray[n]`` thresholds.
        profiles: label -> (profile, low, high), each ``ndarray[n]``, as :func:`morlbench.stats.performance_profile`.
        palette: label -> colour.
    """
    fig = Figure(figsize=(5.2, 3.4), layout="constrained")
    ax = fig.subplots()
    for label, (point, low, high) in profiles.items():
        colour = palette[label]
        ax.plot(taus, point, color=colour, linewidth=1.5, label=label)
        ax.fill_between(taus, low, high, color=colour, alpha=0.2, linewidth=0)
    ax.set_xlabel("normalised UT (τ)")
    ax.set_ylabel("fraction of runs with score > τ")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=8, frameon=False)
    ax.set_title("Performance profiles, 95% stratified-bootstrap bands", fontsize=10)
    return fig


def poi_figure(poi: Mapping[tuple[str, str], Interval], labels: Sequence[str]) -> Figure:
    """Probability of improvement matrix: cell (X, Y) = P(X > Y), interval below the point."""
    n = len(labels)
    grid = np.full((n, n), np.nan)
    for (x, y), (point, _, _) in poi.items():
        grid[labels.index(x), labels.index(y)] = point
    size = max(3.5, 0.9 * n + 1.5)
    fig = Figure(figsize=(size + 1.0, size), layout="constrained")
    ax = fig.subplots()
    image = ax.imshow(grid, vmin=0.0, vmax=1.0, cmap="RdBu", origin="upper")
    for (x, y), (point, low, high) in poi.items():
        i, j = labels.index(x), labels.index(y)
        text = f"{point:.2f}" if n > 6 else f"{point:.2f}\n[{low:.2f}, {high:.2f}]"
        ax.text(j, i, text, ha="center", va="center", fontsize=7)
    ax.set_xticks(range(n))
    ax.set_xticklabels(labels, rotation=45, ha="right")
    ax.set_yticks(range(n))
    ax.set_yticklabels(labels)
    ax.set_xlabel("Y")
    ax.set_ylabel("X")
    ax.set_title("P(X > Y), normalised UT")
    fig.colorbar(image, ax=ax, shrink=0.8)
    return fig
