"""Report figures. Every function returns a :class:`matplotlib.figure.Figure`; nothing calls ``show()``.

Figures are built on ``matplotlib.figure.Figure`` directly, without pyplot, so no GUI backend is touched
and no global figure registry grows; :func:`save_figure` writes PNG and PDF through matplotlib's Agg and
PDF canvases with timestamp-free metadata. Each algorithm keeps one :class:`Style` (colour, marker, line
style) across all figures, from the global label order (:func:`styles`).

Conventions for a paper reader: every figure has a title; axis factors are powers of ten chosen from the
data (:func:`morlbench.reports.tables.choose_scale`) and written ``×10³``; legends list every algorithm;
interval axes are padded so that no estimate sits on the frame; intervals from a row with a single run on
some task carry the mark ``‡``.
"""

from __future__ import annotations

import itertools
import math
import textwrap
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter

from morlbench.reports.tables import SINGLE_RUN, choose_scale, times_ten
from morlbench.results import atomic_write_bytes

Interval = tuple[float, float, float]
Colour = tuple[float, float, float, float]

FORMATS = ("png", "pdf")
_METADATA = {"png": {"Software": None}, "pdf": {"CreationDate": None}}
#: PNG for the page and slides (a 10-inch figure is 1200 pixels wide); the PDF is vector, its faint
#: rasterized clouds at 150 dpi.
_DPI = {"png": 120, "pdf": 150}
#: Faint per-algorithm return clouds of the front plots keep at most this many distinct points (evenly
#: spaced in storage order), so a figure of many algorithms and seeds stays light.
MAX_CLOUD = 500
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "h", "p", "*")
_LINESTYLES = ("-", "--", "-.", ":")


@dataclass(frozen=True, slots=True)
class Style:
    """How one algorithm is drawn in every figure."""

    colour: Colour
    marker: str
    linestyle: str


def colours(labels: Sequence[str]) -> dict[str, Colour]:
    """A fixed colour per label: tab10 up to ten labels; beyond, tab20's ten dark hues then its ten light
    ones (so neighbours in the label order never share a hue), then cycled."""
    if len(labels) <= 10:
        cmap = mpl.colormaps["tab10"]
        return {label: cmap(i % 10) for i, label in enumerate(labels)}
    cmap = mpl.colormaps["tab20"]
    order = [*range(0, 20, 2), *range(1, 20, 2)]
    return {label: cmap(order[i % 20]) for i, label in enumerate(labels)}


def styles(labels: Sequence[str]) -> dict[str, Style]:
    """Colour (:func:`colours`), marker and line style per label; the line style changes every ten labels,
    so labels that share a colour hue family still differ."""
    palette = colours(labels)
    return {
        label: Style(palette[label], _MARKERS[i % len(_MARKERS)], _LINESTYLES[(i // 10) % len(_LINESTYLES)])
        for i, label in enumerate(labels)
    }


def _as_styles(palette: Mapping[str, Style | Colour]) -> dict[str, Style]:
    """Accepts a colour-only palette too, giving it the markers and line styles of :func:`styles`."""
    base = styles(list(palette))
    return {
        label: value if isinstance(value, Style) else Style(tuple(value), base[label].marker, base[label].linestyle)
        for label, value in palette.items()
    }


def _darker(colour: Colour, factor: float = 0.6) -> Colour:
    r, g, b, a = colour
    return (r * factor, g * factor, b * factor, a)


def _luminance(colour: Colour) -> float:
    r, g, b, _ = colour
    return 0.299 * r + 0.587 * g + 0.114 * b


def save_figure(fig: Figure, stem: Path, formats: Sequence[str] = FORMATS) -> list[Path]:
    """Writes ``stem.png`` (120 dpi) / ``stem.pdf`` atomically; returns the paths written.

    A figure's layout engine runs once, before the first format, and is then switched off, so the formats
    share one layout (the engine's passes would otherwise run again for every format).
    """
    import io

    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)
        fig.set_layout_engine("none")
    paths = []
    for fmt in formats:
        buf = io.BytesIO()
        extra = {"pil_kwargs": {"compress_level": 3}} if fmt == "png" else {}  # 40% faster, 10% larger
        fig.savefig(buf, format=fmt, dpi=_DPI[fmt], metadata=_METADATA.get(fmt), **extra)
        path = stem.with_suffix(f".{fmt}")
        atomic_write_bytes(path, buf.getvalue())
        paths.append(path)
    return paths


def _grid(n: int, max_cols: int = 3) -> tuple[int, int]:
    cols = min(max_cols, n)
    return math.ceil(n / cols), cols


def _fixed_grid(
    rows: int,
    cols: int,
    legend: Sequence[str],
    *,
    panel: tuple[float, float],
    top: float,
    left: float = 0.85,
    bottom: float = 0.6,
    gap: tuple[float, float] = (0.85, 0.65),
) -> tuple[Figure, np.ndarray, float]:
    """A figure with a ``rows × cols`` grid of panels at fixed margins (inches), room on the right for a
    legend of ``legend`` entries; returns the figure, the axes and the legend's left edge (figure fraction).

    Fixed margins instead of a layout engine: its passes over the panels' tick labels cost more than
    drawing them, and every margin here is known in advance (numeric ticks, short axis names).
    """
    right = 0.75 + 0.085 * max([len(text) for text in legend] + [4])
    width = left + cols * panel[0] + (cols - 1) * gap[0] + right
    height = bottom + rows * panel[1] + (rows - 1) * gap[1] + top
    fig = Figure(figsize=(width, height))
    axes = fig.subplots(
        rows,
        cols,
        squeeze=False,
        gridspec_kw={
            "left": left / width,
            "right": 1 - right / width,
            "bottom": bottom / height,
            "top": 1 - top / height,
            "wspace": gap[0] / panel[0],
            "hspace": gap[1] / panel[1],
        },
    )
    return fig, axes, 1 - (right - 0.2) / width


def _factor_label(name: str, k: int) -> str:
    return f"{name} ({times_ten(k)})" if k else name


def steps_text(x: float, _pos: object = None) -> str:
    """Env-step tick labels: ``0``, ``500``, ``50k``, ``1.5M``."""
    if x == 0:
        return "0"
    for div, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(x) >= div:
            return f"{x / div:.4g}{suffix}"
    return f"{x:.4g}"


def _cloud(pts: np.ndarray, limit: int) -> tuple[np.ndarray, bool]:
    """The distinct rows of ``pts`` (at most ``limit``, evenly spaced); True if some were left out."""
    distinct = np.unique(pts, axis=0)
    if len(distinct) <= limit:
        return distinct, False
    keep = np.linspace(0, len(distinct) - 1, limit).round().astype(int)
    return distinct[keep], True


def front_figure(
    env: str,
    objectives: Sequence[str],
    points: Mapping[str, np.ndarray],
    fronts: Mapping[str, np.ndarray],
    palette: Mapping[str, Style | Colour],
    known_front: np.ndarray | None = None,
    max_cloud: int = MAX_CLOUD,
) -> Figure:
    """Final-evaluation returns per algorithm, all seeds and episodes pooled.

    Each algorithm's non-dominated returns are drawn as markers of its own shape and colour, edged in a
    darker shade; where fronts share points, the first algorithm is drawn largest and each later one
    smaller on top of it, so shared points show every algorithm as concentric markers. Every return of an
    algorithm is a faint dot beneath.

    Args:
        env: Env name (title).
        objectives: ``d`` objective names (axis labels).
        points: label -> ``ndarray[m, d]``, every stored final return (faint dots; at most ``max_cloud``
            distinct points per algorithm).
        fronts: label -> ``ndarray[k, d]``, the non-dominated points of ``points[label]`` (markers).
        palette: label -> :class:`Style` (or colour).
        known_front: ``ndarray[f, d]`` or None.
        max_cloud: Most faint dots per algorithm.

    Returns:
        One panel for ``d = 2``; for ``d >= 3`` a grid of pairwise projections (:func:`projections`).
    """
    style = _as_styles(palette)
    labels = list(points)
    d = len(objectives)
    pairs = projections(d)
    rows, cols = _grid(len(pairs))
    fig, axes, legend_x = _fixed_grid(rows, cols, [*labels, "known front"], panel=(3.6, 3.0), top=0.75)
    width, height = fig.get_size_inches()
    n = max(1, len(labels) - 1)
    # Where algorithms share front points, marker diameters shrink from 12 to 4.5 points in label order, so
    # each shows as a ring around the next; otherwise every marker is 6 points.
    shared = _shared_points(fronts)
    sizes = {label: ((12.0 - 7.5 * k / n) if shared else 6.0) ** 2 for k, label in enumerate(labels)}
    clouds = {label: _cloud(points[label], max_cloud) for label in labels}
    thinned = any(cut for _, cut in clouds.values())
    cloud_pts = np.concatenate([c for c, _ in clouds.values()]) if labels else np.zeros((0, d))
    cloud_rgba = np.concatenate(
        [np.repeat([style[lb].colour], len(clouds[lb][0]), axis=0) for lb in labels] or [np.zeros((0, 4))]
    )
    for ax, (i, j) in zip(axes.flat, pairs, strict=False):
        if len(cloud_pts):
            ax.scatter(
                cloud_pts[:, i], cloud_pts[:, j], s=5, c=cloud_rgba, alpha=0.25, linewidths=0, rasterized=True, zorder=1
            )
        for k, label in enumerate(labels):
            front, st = fronts[label], style[label]
            if d == 2 and len(front) > 1:
                order = np.argsort(front[:, i], kind="stable")
                ax.plot(front[order, i], front[order, j], color=st.colour, linewidth=0.9, linestyle=st.linestyle,
                        zorder=2)
            ax.scatter(
                front[:, i],
                front[:, j],
                s=sizes[label],
                marker=st.marker,
                color=st.colour,
                edgecolors=[_darker(st.colour)],
                linewidths=0.7,
                zorder=3 + k,
            )
        if known_front is not None:
            ax.scatter(
                known_front[:, i],
                known_front[:, j],
                s=22,
                marker="x",
                color="black",
                linewidths=0.8,
                zorder=4 + len(labels),
            )
        ax.set_xlabel(objectives[i])
        ax.set_ylabel(objectives[j])
        ax.grid(True, linewidth=0.3, alpha=0.5)
        ax.margins(0.06)
    for ax in list(axes.flat)[len(pairs) :]:
        ax.set_visible(False)
    handles = [
        Line2D(
            [],
            [],
            marker=style[lb].marker,
            markersize=7,
            color=style[lb].colour,
            markeredgecolor=_darker(style[lb].colour),
            linestyle=style[lb].linestyle if d == 2 else "none",
            label=lb,
        )
        for lb in labels
    ]
    if known_front is not None:
        handles.append(Line2D([], [], marker="x", color="black", linestyle="none", markersize=6, label="known front"))
    if handles:
        fig.legend(
            handles=handles,
            loc="center left",
            bbox_to_anchor=(legend_x, 0.5),
            fontsize=8,
            frameon=False,
            labelspacing=0.9,
        )
    cloud_text = f"returns (at most {max_cloud} per algorithm)" if thinned else "all returns"
    order = " (first algorithm largest)" if shared else ""
    shown = "" if len(pairs) == d * (d - 1) // 2 else f"; {len(pairs)} of the {d * (d - 1) // 2} objective pairs"
    subtitle = textwrap.fill(
        f"markers: non-dominated returns per algorithm{order}; dots: {cloud_text}{shown}",
        width=int(width * 72 / (9 * 0.6)),
    )
    fig.suptitle(f"{env}: final evaluation, seeds pooled\n{subtitle}", fontsize=9, y=1 - 0.1 / height, va="top")
    return fig


def _shared_points(fronts: Mapping[str, np.ndarray]) -> bool:
    """Whether two algorithms' fronts share a point."""
    stacked = [np.unique(f, axis=0) for f in fronts.values() if len(f)]
    if len(stacked) < 2:
        return False
    _, counts = np.unique(np.concatenate(stacked), axis=0, return_counts=True)
    return bool(np.any(counts > 1))


def projections(d: int) -> list[tuple[int, int]]:
    """Objective pairs of the front panels: all ``d(d−1)/2`` up to four objectives, else the ``d`` cyclic
    neighbours ``(1, 2), (2, 3), …, (d, 1)`` (every objective twice, without 10 or 15 panels)."""
    if d < 2:
        return [(0, 0)]
    if d <= 4:
        return list(itertools.combinations(range(d), 2))
    return [(k, (k + 1) % d) for k in range(d)]


def _band(frame: pd.DataFrame, column: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    grouped = frame.groupby("step", sort=True)[column]
    mean = grouped.mean()
    std = grouped.std(ddof=1).fillna(0.0)
    return mean.index.to_numpy(dtype=np.float64), mean.to_numpy(), std.to_numpy()


def curves_figure(
    env: str,
    curves: pd.DataFrame,
    palette: Mapping[str, Style | Colour],
    scales: Mapping[str, int] | None = None,
) -> Figure:
    """UT and HV of the learning-curve evaluations against env steps, mean ± std band over seeds.

    Args:
        env: Env name (title).
        curves: Columns label, seed, step, ut, hv (see :func:`morlbench.reports.load.curve_frame`).
        palette: label -> :class:`Style` (or colour).
        scales: ``{"ut": k, "hv": k}`` preferred powers of ten (the paper's); the axes use them only when
            the data read well with them (:func:`morlbench.reports.tables.choose_scale`).
    """
    style = _as_styles(palette)
    preferred = dict(scales or {})
    labels = [str(lb) for lb in curves["label"].unique()]
    fig, grid, legend_x = _fixed_grid(1, 2, labels, panel=(3.9, 2.9), top=0.45)
    axes = grid[0]
    for ax, column, name in zip(axes, ("ut", "hv"), ("UT", "HV"), strict=True):
        bands = []
        for label, sub in curves.groupby("label", sort=False):
            sub = sub[np.isfinite(sub[column])]
            if not sub.empty:
                bands.append((str(label), *_band(sub, column)))
        extent = [v for _, _, mean, std in bands for v in np.abs(mean) + std]
        k = choose_scale(extent, preferred.get(column, 0))
        factor = 10.0**k
        for label, steps, mean, std in bands:
            st = style[label]
            ax.plot(steps, mean / factor, color=st.colour, linestyle=st.linestyle, label=label, linewidth=1.3)
            ax.fill_between(
                steps, (mean - std) / factor, (mean + std) / factor, color=st.colour, alpha=0.15, linewidth=0
            )
        ax.set_xlabel("env steps")
        ax.set_ylabel(_factor_label(name, k))
        ax.xaxis.set_major_formatter(FuncFormatter(steps_text))
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.grid(True, linewidth=0.3, alpha=0.5)
        if not bands:
            ax.text(0.5, 0.5, f"no finite {name}", ha="center", va="center", transform=ax.transAxes)
    handles, names = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, names, loc="center left", bbox_to_anchor=(legend_x, 0.5), fontsize=8, frameon=False)
    fig.suptitle(f"{env}: learning curves (curve evaluation set), mean ± std over seeds", fontsize=10, y=0.985)
    return fig


def _padded(lows: Sequence[float], highs: Sequence[float]) -> tuple[float, float]:
    """Axis limits 8% of the span beyond the lowest low and the highest high (1 unit for a zero span)."""
    lo, hi = min(lows), max(highs)
    span = hi - lo
    pad = 0.08 * span if span > 0 else max(1.0, 0.05 * abs(hi))
    return lo - pad, hi + pad


def interval_figure(
    estimates: Mapping[str, Mapping[str, Interval]],
    palette: Mapping[str, Style | Colour],
    xlabel: str = "normalised UT",
    *,
    flagged: Collection[str] = (),
    title: str = "Aggregate normalised UT: point estimates and 95% stratified-bootstrap intervals",
) -> Figure:
    """rliable-style interval estimates: one panel per aggregate, a bar from low to high per algorithm.

    Args:
        estimates: ``{metric: {label: (point, low, high)}}`` as :func:`morlbench.stats.interval_estimates`.
        palette: label -> :class:`Style` (or colour).
        xlabel: Score axis label.
        flagged: Labels whose intervals come from a single run on some task (marked ``‡``).
        title: Figure title.
    """
    style = _as_styles(palette)
    names = list(estimates)
    labels = list(next(iter(estimates.values()))) if names else []
    fig = Figure(figsize=(3.3 * max(1, len(names)) + 1.2, 0.42 * len(labels) + 1.9), layout="constrained")
    axes = fig.subplots(1, max(1, len(names)), squeeze=False, sharey=True)[0]
    for ax, metric in zip(axes, names, strict=False):
        values = [estimates[metric][label] for label in labels]
        for y, (label, (point, low, high)) in enumerate(zip(labels, values, strict=True)):
            colour = style[label].colour
            ax.barh(y, high - low, left=low, height=0.6, color=colour, alpha=0.75, edgecolor=_darker(colour),
                    linewidth=0.6)
            ax.vlines(point, y - 0.34, y + 0.34, color="black", linewidth=1.6)
        if values:
            ax.set_xlim(*_padded([v[1] for v in values] + [v[0] for v in values],
                                 [v[2] for v in values] + [v[0] for v in values]))
        ax.set_yticks(range(len(labels)))
        ax.set_yticklabels([f"{lb} {SINGLE_RUN}" if lb in flagged else lb for lb in labels])
        ax.set_ylim(len(labels) - 0.4, -0.6)
        ax.set_title({"iqm": "IQM"}.get(metric, metric.replace("_", " ").capitalize()), fontsize=10)
        ax.set_xlabel(xlabel)
        ax.grid(True, axis="x", linewidth=0.3, alpha=0.5)
    fig.suptitle(title, fontsize=10)
    if flagged:
        fig.supxlabel(
            f"{SINGLE_RUN} a single run on some task: the interval misses that task's seed-to-seed variation",
            fontsize=8,
        )
    return fig


def profile_figure(
    taus: np.ndarray,
    profiles: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
    palette: Mapping[str, Style | Colour],
    *,
    flagged: Collection[str] = (),
) -> Figure:
    """rliable-style performance profiles: fraction of (run, task) normalised-UT scores above τ, with bands.

    Args:
        taus: ``ndarray[n]`` thresholds.
        profiles: label -> (profile, low, high), each ``ndarray[n]``, as :func:`morlbench.stats.performance_profile`.
        palette: label -> :class:`Style` (or colour).
        flagged: Labels with a single run on some task (marked ``‡`` in the legend).
    """
    style = _as_styles(palette)
    fig = Figure(figsize=(6.6 if len(profiles) > 6 else 5.4, 3.6), layout="constrained")
    ax = fig.subplots()
    for label, (point, low, high) in profiles.items():
        st = style[label]
        name = f"{label} {SINGLE_RUN}" if label in flagged else label
        ax.plot(taus, point, color=st.colour, linestyle=st.linestyle, linewidth=1.5, label=name)
        ax.fill_between(taus, low, high, color=st.colour, alpha=0.15, linewidth=0)
    ax.set_xlabel("normalised UT (τ)")
    ax.set_ylabel("fraction of runs with score > τ")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlim(float(taus[0]), float(taus[-1]))
    ax.grid(True, linewidth=0.3, alpha=0.5)
    if len(profiles) > 6:
        fig.legend(loc="outside right upper", fontsize=8, frameon=False)
    else:
        ax.legend(fontsize=8, frameon=False)
    ax.set_title("Performance profiles, 95% stratified-bootstrap bands", fontsize=10)
    return fig


def poi_figure(
    poi: Mapping[tuple[str, str], Interval],
    labels: Sequence[str],
    *,
    flagged: Collection[str] = (),
    title: str = "Probability of improvement P(X > Y), normalised UT",
) -> Figure:
    """Probability of improvement matrix: cell (X, Y) = P(X > Y), its interval below the point for up to six
    algorithms; the text is white on dark cells."""
    n = len(labels)
    grid = np.full((n, n), np.nan)
    for (x, y), (point, _, _) in poi.items():
        grid[labels.index(x), labels.index(y)] = point
    size = max(4.0, 0.72 * n + 2.0)
    fig = Figure(figsize=(size + 1.4, size), layout="constrained")
    ax = fig.subplots()
    cmap = mpl.colormaps["RdBu"].with_extremes(bad="0.9")
    image = ax.imshow(grid, vmin=0.0, vmax=1.0, cmap=cmap, origin="upper")
    fontsize = 8 if n <= 6 else (7 if n <= 10 else 6)
    for (x, y), (point, low, high) in poi.items():
        i, j = labels.index(x), labels.index(y)
        text = f"{point:.2f}" if n > 6 else f"{point:.2f}\n[{low:.2f}, {high:.2f}]"
        colour = "white" if _luminance(cmap(point)) < 0.5 else "black"
        ax.text(j, i, text, ha="center", va="center", fontsize=fontsize, color=colour)
    for k in range(n):
        ax.text(k, k, "–", ha="center", va="center", fontsize=fontsize, color="0.4")
    names = [f"{lb} {SINGLE_RUN}" if lb in flagged else lb for lb in labels]
    ax.set_xticks(range(n))
    ax.set_xticklabels(names, rotation=45, ha="right")
    ax.set_yticks(range(n))
    ax.set_yticklabels(names)
    ax.set_xlabel("Y (column)")
    ax.set_ylabel("X (row)")
    ax.set_title(title, fontsize=10)
    bar = fig.colorbar(image, ax=ax, shrink=0.8)
    bar.set_label("P(X > Y)")
    if flagged:
        fig.supxlabel(f"{SINGLE_RUN} a single run on some task", fontsize=8)
    return fig
