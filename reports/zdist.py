"""The report's z-distribution and training-stage sections (the ``z-tsne`` sweep; the MORL-FB paper's
fig:z_distribution, fig:walker, fig:hopper, fig:ant, fig:z_distribution_add and fig:walker_73).

**z distributions.** Runs trained with ``record_z`` > 0 (morl-fb, fb) store a uniform reservoir sample of
the z they used in training in ``RUN/artifacts/z.npz`` (``morlbench.core.zrecord``), with the test-time z
of a few probe λ. Per env, the z of every row (label) are pooled over its included runs, warm-up z left
out (drawn before the first update, Gaussian whatever the sampling), at most :data:`MAX_PER_ROW` per row
kept (a seeded uniform subsample), and all rows and their probe z are embedded together by one
scikit-learn t-SNE (:data:`TSNE_SEED`), then drawn coloured by row with density contours (Gaussian KDE,
the regions holding 25 / 50 / 75% of the row's points), the probe z as stars labelled with their λ. A
table gives the counts and the mean pairwise cosine of each row's z (0 for directions spread uniformly on
the sphere; larger for z concentrated in a few directions).

**Returns at training stages.** Runs with ``track_prefs`` store phase ``track`` rows in their return table:
at every learning-curve evaluation and at the end, each tracked λ evaluated over several fresh test-time z
samples. Per env, row and tracked λ a scatter of the return vectors (first two objectives), one colour per
training stage (at most :data:`MAX_STAGES`, evenly chosen, first and last always), with the line of the
best scalarised return λᵀG over the points shown.

Both sections are built from the store alone and absent when it holds no recorded z / no tracked λ.
scikit-learn is imported only here, and only when there are z to embed.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from morlbench import results
from morlbench.reports import load
from morlbench.reports.tables import Column, Table, write_csv

#: The artifact file of a run's recorded z, relative to its folder.
Z_FILE = ("artifacts", "z.npz")
#: The ``kind`` code of a warm-up rollout z (``morlbench.core.zrecord.WARMUP``; reports never import core).
WARMUP_KIND = 0
#: Recorded z per row and env entering the embedding (t-SNE is quadratic in memory below Barnes-Hut's
#: cut-over and its cost grows with n log n; 1000 per row: ~25 s per env of two rows on a loaded 2-core CPU).
MAX_PER_ROW = 1000
#: ``random_state`` of the t-SNE and of the subsampling: the figure is reproducible from the store.
TSNE_SEED = 0
#: Training stages drawn in a scatter.
MAX_STAGES = 6
#: Probability mass inside the density contours, innermost last.
CONTOUR_MASS = (0.75, 0.5, 0.25)


@dataclass(slots=True)
class _RowZ:
    """The recorded z of one (env, row), pooled over its included runs."""

    z: list[np.ndarray] = field(default_factory=list)
    seeds: list[int] = field(default_factory=list)
    kept: int = 0
    seen: int = 0
    probe_prefs: np.ndarray | None = None
    probe_z: np.ndarray | None = None


def _run_dir(store: load.Store, run: load.RunData) -> Any:
    return store.root / run.info.rel_path


def recorded_z(store: load.Store) -> tuple[dict[str, dict[str, _RowZ]], list[str]]:
    """``{env: {label: _RowZ}}`` for every included run with a readable ``artifacts/z.npz``, and notes."""
    out: dict[str, dict[str, _RowZ]] = defaultdict(dict)
    notes: list[str] = []
    for (env, label, seed), run in sorted(store.data.items()):
        path = _run_dir(store, run).joinpath(*Z_FILE)
        if not path.is_file():
            continue
        try:
            with np.load(path) as f:
                arrays = {k: f[k] for k in f.files}
            z, kind = arrays["z"].astype(np.float64), arrays["kind"]
        except Exception as err:  # a truncated or foreign file: say so, never fail the report
            notes.append(f"{env} {label} seed {seed}: unreadable {'/'.join(Z_FILE)} ({type(err).__name__})")
            continue
        row = out[env].setdefault(label, _RowZ())
        row.z.append(z[kind != WARMUP_KIND])
        row.seeds.append(seed)
        row.kept += len(z)
        row.seen += int(arrays.get("seen", len(z)))
        if row.probe_z is None and "probe_z" in arrays:
            row.probe_prefs, row.probe_z = arrays["probe_prefs"], arrays["probe_z"].astype(np.float64)
    return dict(out), notes


def mean_pairwise_cosine(z: np.ndarray) -> float:
    """Mean cosine similarity over the distinct pairs of rows of ``z`` (nan below two rows)."""
    n = len(z)
    if n < 2:
        return math.nan
    u = z / np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-12)
    s = u.sum(axis=0)
    return float((s @ s - n) / (n * (n - 1)))


def _subsample(z: np.ndarray, limit: int, rng: np.random.Generator) -> np.ndarray:
    if len(z) <= limit:
        return z
    return z[np.sort(rng.choice(len(z), size=limit, replace=False))]


def embed(points: np.ndarray, seed: int = TSNE_SEED) -> np.ndarray:
    """2-D t-SNE of ``points`` (scikit-learn; PCA initialisation, perplexity 30 or less for few points)."""
    from sklearn.manifold import TSNE

    n = len(points)
    if n < 4:
        return np.zeros((n, 2))
    perplexity = float(min(30.0, (n - 1) / 3.0))
    tsne = TSNE(n_components=2, perplexity=perplexity, init="pca", learning_rate="auto", random_state=seed)
    return np.asarray(tsne.fit_transform(points), dtype=np.float64)


@dataclass(frozen=True, slots=True)
class Embedding:
    """The t-SNE of one env: coordinates per row label, and the probe z per row."""

    env: str
    rows: Mapping[str, np.ndarray]
    probes: Mapping[str, tuple[np.ndarray, np.ndarray]]
    cosine: Mapping[str, float]


def env_embedding(env: str, rows: Mapping[str, _RowZ], labels: Sequence[str]) -> Embedding | None:
    """Pool, subsample and embed the rows of ``env`` (``None`` without a z to embed or of mixed d_z)."""
    rng = np.random.default_rng(TSNE_SEED)
    parts: list[tuple[str, str, np.ndarray]] = []
    cosine: dict[str, float] = {}
    for label in labels:
        row = rows.get(label)
        if row is None:
            continue
        pooled = np.concatenate(row.z) if row.z else np.zeros((0, 0))
        if len(pooled) == 0:
            continue
        sample = _subsample(pooled, MAX_PER_ROW, rng)
        cosine[label] = mean_pairwise_cosine(sample)
        parts.append(("z", label, sample))
        if row.probe_z is not None:
            parts.append(("probe", label, row.probe_z))
    if not parts or len({p[2].shape[1] for p in parts}) != 1:
        return None
    coords = embed(np.concatenate([p[2] for p in parts]))
    out_rows: dict[str, np.ndarray] = {}
    probes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    start = 0
    for what, label, pts in parts:
        block = coords[start:start + len(pts)]
        start += len(pts)
        if what == "z":
            out_rows[label] = block
        else:
            probe_prefs = rows[label].probe_prefs
            probes[label] = (np.asarray(probe_prefs), block)
    return Embedding(env, out_rows, probes, cosine)


# ---------------------------------------------------------------------------- figures


def kde(points: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Gaussian kernel density of ``points`` (``(n, 2)``) at ``at`` (``(m, 2)``): kernel covariance the
    points' covariance × Scott's factor² (n^(-1/3) in 2-D), as ``scipy.stats.gaussian_kde`` by default."""
    n = len(points)
    cov = np.cov(points.T) * n ** (-1.0 / 3.0)
    white = np.linalg.cholesky(np.linalg.inv(cov))  # Mahalanobis distance = Euclidean after x @ white
    norm = 1.0 / (n * 2.0 * math.pi * math.sqrt(np.linalg.det(cov)))
    p = points @ white
    pp = (p * p).sum(1)
    out = np.empty(len(at))
    for start in range(0, len(at), 2048):  # bounded memory: 2048 × n distances at a time
        q = at[start:start + 2048] @ white
        d2 = np.maximum((q * q).sum(1)[:, None] + pp[None, :] - 2.0 * q @ p.T, 0.0)
        out[start:start + 2048] = np.exp(-0.5 * d2).sum(1) * norm
    return out


def _contours(ax: Any, pts: np.ndarray, colour: Any) -> None:
    """Density contours of ``pts`` enclosing :data:`CONTOUR_MASS` of them (Gaussian KDE)."""
    if len(pts) < 10 or np.linalg.matrix_rank(pts - pts.mean(0)) < 2:
        return
    dens = kde(pts, pts)
    levels = sorted({float(np.quantile(dens, 1.0 - m)) for m in CONTOUR_MASS})
    lo, hi = pts.min(0), pts.max(0)
    pad = 0.1 * (hi - lo)
    gx, gy = np.meshgrid(np.linspace(lo[0] - pad[0], hi[0] + pad[0], 120),
                         np.linspace(lo[1] - pad[1], hi[1] + pad[1], 120))
    grid = kde(pts, np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
    if len(levels) >= 1 and grid.max() > levels[0]:
        ax.contour(gx, gy, grid, levels=[lv for lv in levels if lv < grid.max()], colors=[colour], linewidths=1.2)


def tsne_figure(emb: Embedding, palette: Mapping[str, Any]) -> Any:
    """Scatter of the embedded z of every row with its density contours and the probe z as stars."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 5.6), layout="constrained")
    ax = fig.add_subplot()
    for label, pts in emb.rows.items():
        colour = palette[label].colour
        ax.scatter(pts[:, 0], pts[:, 1], s=5, color=colour, alpha=0.25, linewidths=0, rasterized=True,
                   label=f"{label} ({len(pts)} z)")
        _contours(ax, pts, colour)
    for label, (prefs, pts) in emb.probes.items():
        colour = palette[label].colour
        ax.scatter(pts[:, 0], pts[:, 1], s=90, marker="*", color=colour, edgecolors="black", linewidths=0.7,
                   zorder=5)
        for p, (x, y) in zip(prefs, pts, strict=True):
            ax.annotate("[" + ", ".join(f"{v:g}" for v in p) + "]", (x, y), xytext=(4, 4),
                        textcoords="offset points", fontsize=6.5, color="black", zorder=6)
    ax.set_title(f"{emb.env}: training z under t-SNE")
    ax.set_xlabel("t-SNE 1")
    ax.set_ylabel("t-SNE 2")
    handles, names = ax.get_legend_handles_labels()
    if emb.probes:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], marker="*", linestyle="none", color="grey", markeredgecolor="black",
                              markersize=5))
        names.append("test-time z of λ (stars)")
    leg = ax.legend(handles, names, loc="best", fontsize=8, markerscale=2)
    for handle in leg.legend_handles:
        if handle is not None and hasattr(handle, "set_alpha"):
            handle.set_alpha(1.0)
    return fig


@dataclass(frozen=True, slots=True)
class Tracked:
    """The ``track`` rows of one (env, row, λ): return vectors by training step."""

    env: str
    label: str
    pref: np.ndarray
    by_step: Mapping[int, np.ndarray]


def tracked_returns(store: load.Store) -> tuple[list[Tracked], list[str]]:
    """Every (env, row, tracked λ) of the included runs whose manifest lists ``track_prefs``."""
    pooled: dict[tuple[str, str, tuple[float, ...]], dict[int, list[np.ndarray]]] = defaultdict(
        lambda: defaultdict(list))
    notes: list[str] = []
    for (env, label, seed), run in sorted(store.data.items()):
        schedule = (run.info.manifest or {}).get("schedule") or {}
        if not schedule.get("track_prefs"):
            continue
        try:
            frame = results.load_returns(_run_dir(store, run))
        except results.StoreError as err:
            notes.append(f"{env} {label} seed {seed}: tracked returns unreadable ({load.short_reason(err)})")
            continue
        rows = frame[frame["phase"] == "track"]
        d = results.reward_dim_of(frame)
        lam = rows[[f"lambda_{k + 1}" for k in range(d)]].to_numpy(dtype=np.float64)
        g = rows[[f"G_{k + 1}" for k in range(d)]].to_numpy(dtype=np.float64)
        steps = rows["step"].to_numpy(dtype=np.int64)
        for key in {tuple(np.round(x, 6)) for x in lam}:
            match = np.all(np.isclose(lam, key, atol=1e-6), axis=1)
            for step in np.unique(steps[match]):
                pooled[(env, label, key)][int(step)].append(g[match & (steps == step)])
    out = [Tracked(env, label, np.asarray(key), {s: np.concatenate(v) for s, v in sorted(by.items())})
           for (env, label, key), by in sorted(pooled.items())]
    return out, notes


def stages(steps: Sequence[int], limit: int = MAX_STAGES) -> list[int]:
    """At most ``limit`` of ``steps`` (sorted), evenly spaced by index, first and last always kept."""
    steps = sorted(steps)
    if len(steps) <= limit:
        return steps
    idx = np.unique(np.round(np.linspace(0, len(steps) - 1, limit)).astype(int))
    return [steps[i] for i in idx]


def stage_figure(env: str, items: Sequence[Tracked], objectives: Sequence[str]) -> Any:
    """One panel per (row, tracked λ): return vectors coloured by training stage."""
    import matplotlib as mpl
    from matplotlib.figure import Figure

    from morlbench.reports.plots import steps_text

    n = len(items)
    cols = min(n, 2)
    rows_n = math.ceil(n / cols)
    fig = Figure(figsize=(5.2 * cols, 4.4 * rows_n), layout="constrained")
    cmap = mpl.colormaps["viridis"]
    for i, item in enumerate(items):
        ax = fig.add_subplot(rows_n, cols, i + 1)
        chosen = stages(list(item.by_step))
        best = -math.inf
        for j, step in enumerate(chosen):
            g = item.by_step[step]
            colour = cmap(j / max(len(chosen) - 1, 1))
            ax.scatter(g[:, 0], g[:, 1], s=22, color=colour, edgecolors="black", linewidths=0.3, alpha=0.85,
                       label=f"step {steps_text(step)}")
            best = max(best, float(np.max(g[:, : len(item.pref)] @ item.pref)))
        lam = item.pref
        if len(lam) == 2 and lam[1] > 0 and math.isfinite(best):
            xs = np.asarray(ax.get_xlim())
            ax.plot(xs, (best - lam[0] * xs) / lam[1], color="grey", linestyle="--", linewidth=1,
                    label="best λᵀG")
            ax.set_xlim(*xs)
        lam_text = "[" + ", ".join(f"{v:g}" for v in lam) + "]"
        ax.set_title(f"{item.label}, λ = {lam_text}", fontsize=10)
        ax.set_xlabel(objectives[0] if objectives else "objective 1")
        ax.set_ylabel(objectives[1] if len(objectives) > 1 else "objective 2")
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(f"{env}: return vectors at training stages")
    return fig


# ---------------------------------------------------------------------------- section


def _save(ctx: Any, fig: Any, stem: str) -> str | None:
    from morlbench.reports import plots

    png = None
    for path in plots.save_figure(fig, ctx.out.out_dir / "plots" / stem, plots.FORMATS):
        rel = path.relative_to(ctx.out.out_dir).as_posix()
        ctx.out.files.append(rel)
        if rel.endswith(".png"):
            png = rel
    return png


def _palette(store: load.Store) -> Mapping[str, Any]:
    from morlbench.reports import plots

    labels = sorted({lb for e in store.envs.values() for lb in e.labels}, key=load.label_sort_key)
    return plots.styles(labels)


def _z_section(ctx: Any) -> list[Any]:
    from morlbench.reports.build import ExtraSection
    from morlbench.reports.tables import latex_document, markdown_document

    store = ctx.store
    zs, notes = recorded_z(store)
    if not zs:
        return []
    body: list[list[Any]] = []
    figures: list[tuple[str, str]] = []
    coords: list[list[Any]] = []
    palette = _palette(store) if ctx.plots else {}
    for env in store.envs:
        if env not in zs:
            continue
        labels = [lb for lb in store.envs[env].labels if lb in zs[env]]
        emb = env_embedding(env, zs[env], labels)
        if emb is None:
            notes.append(f"{env}: recorded z of different sizes d_z cannot share a t-SNE; no z figure.")
        for label in labels:
            row = zs[env][label]
            body.append([env, label, len(row.seeds), sum(len(z) for z in row.z), row.kept, row.seen,
                         None if emb is None else emb.cosine.get(label)])
        if emb is None:
            continue
        for label, pts in emb.rows.items():
            coords += [[env, label, "z", "", float(x), float(y)] for x, y in pts]
        for label, (prefs, pts) in emb.probes.items():
            coords += [[env, label, "probe", " ".join(f"{v:g}" for v in p), float(x), float(y)]
                       for p, (x, y) in zip(prefs, pts, strict=True)]
        if ctx.plots:
            png = _save(ctx, tsne_figure(emb, palette), f"zdist_{env}")
            if png is not None:
                figures.append((f"{env}: t-SNE of the recorded training z (warm-up z left out), contours at "
                                "25/50/75% of each row's points; stars: test-time z of the probe λ", png))
    columns = [Column("env", align="l"), Column("row", align="l"), Column("runs", integer=True),
               Column("z embedded (pool)", integer=True), Column("z kept", integer=True),
               Column("z drawn in training", integer=True), Column("mean pairwise cos")]
    table = Table("z distributions: PG-Explore vs Gaussian sampling", columns, body, [
        "Recorded training z (record_z reservoir sample; warm-up z excluded from the pool). Mean pairwise cos: "
        f"over at most {MAX_PER_ROW} of each row's pooled z; 0 for directions spread uniformly on the sphere.",
    ], label="zdist")
    header = ["env", "row", "runs", "z_pool", "z_kept", "z_seen", "mean_pairwise_cos"]
    ctx.out.table("zdist", write_csv(header, body), markdown_document(table.title, [table]),
                  latex_document([table]))
    if coords:
        ctx.out.text("tables/zdist_tsne.csv", write_csv(["env", "row", "kind", "lambda", "x", "y"], coords))
    return [ExtraSection(table.title, (table,), tuple(figures), notes=tuple(notes))]


def _stage_section(ctx: Any) -> list[Any]:
    from morlbench.reports.build import ExtraSection

    store = ctx.store
    items, notes = tracked_returns(store)
    if not items:
        return []
    records: list[list[Any]] = []
    for it in items:
        for step, g in it.by_step.items():
            records += [[it.env, it.label, " ".join(f"{v:g}" for v in it.pref), step, *map(float, row)] for row in g]
    width = max(len(r) for r in records) - 4
    ctx.out.text("tables/tracked_returns.csv",
                 write_csv(["env", "row", "lambda", "step", *(f"G_{k + 1}" for k in range(width))], records))
    figures: list[tuple[str, str]] = []
    if ctx.plots:
        by_env: dict[str, list[Tracked]] = defaultdict(list)
        for it in items:
            by_env[it.env].append(it)
        for env, its in by_env.items():
            objectives = store.envs[env].objectives if env in store.envs else ()
            png = _save(ctx, stage_figure(env, its, objectives), f"stages_{env}")
            if png is not None:
                figures.append((f"{env}: return vectors of the tracked preferences at training stages "
                                "(each stage: fresh test-time z samples × episodes)", png))
    text = ("Tracked preferences (track_prefs): the return vectors at each learning-curve evaluation and at the end; "
            "tables/tracked_returns.csv holds every episode.",)
    return [ExtraSection("Returns at training stages (tracked preferences)", (), tuple(figures), text,
                         tuple(notes))]


def sections(ctx: Any) -> list[Any]:
    """The z-distribution and training-stage sections (``reports.build.EXTRA_MODULES``); none when the store
    holds no recorded z and no tracked preference."""
    return [*_z_section(ctx), *_stage_section(ctx)]


__all__ = ["embed", "env_embedding", "mean_pairwise_cosine", "recorded_z", "sections", "stages", "tracked_returns"]
