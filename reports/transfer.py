"""The report's zero-shot transfer section (the MORL-FB paper's tab:objective_transfer and
fig:objective_transform_bar): runs trained on one env, evaluated without retraining on another.

Read from the store alone: every included run's ``transfer/<target>/`` folder (``returns.parquet`` and
``transfer.json``, written by ``morlbench eval RUN --env TARGET`` or ``morlbench run --transfer-to``); a folder
whose record is unreadable or does not match its table (sha256) is left out with a note. Per (source, target)
one table: per row label UT, HV (the paper's scale factors for Hopper3d / Hopper4d) and ED(·, MORL-FB) over
matched seeds, mean ± std over seeds, beside the paper's figures of the same cell. Rows are run labels; a
transfer evaluated under another protocol than its run's carries ``[transfer <protocol>]``.
"""

from __future__ import annotations

import hashlib
import json
import math
import textwrap
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from morlbench import metrics, results
from morlbench.reports.load import BASE_ALGO, Store, algo_of, label_sort_key, protocol_of_label
from morlbench.reports.tables import Column, Stat, Table, seed_stat, write_csv

TRANSFER = "transfer"
TRANSFER_JSON = "transfer.json"
METRICS = ("ut", "hv", "ed")

#: MORL-FB paper, tab:objective_transfer (Hopper2d to Hopper3d / Hopper4d): (mean, std) in the table's units.
PAPER: Mapping[tuple[str, str, str], Mapping[str, tuple[float, float] | None]] = {
    ("hopper2d", "hopper3d", "fb"): {"ut": (0.02, 0.00), "hv": (0.40, 0.00), "ed": (0.07, 0.03)},
    ("hopper2d", "hopper3d", "morl-fb"): {"ut": (1.77, 0.00), "hv": (7.81, 0.06), "ed": None},
    ("hopper2d", "hopper4d", "fb"): {"ut": (0.06, 0.00), "hv": (0.05, 0.00), "ed": (0.05, 0.01)},
    ("hopper2d", "hopper4d", "morl-fb"): {"ut": (1.59, 0.00), "hv": (7.78, 0.10), "ed": None},
}
#: The table's powers of ten per target: (UT, HV).
PAPER_SCALES: Mapping[str, tuple[int, int]] = {"hopper3d": (3, 10), "hopper4d": (3, 13)}
PAPER_LABEL = "tab:objective_transfer"


@dataclass(slots=True)
class TransferRun:
    """One stored transfer evaluation of an included run."""

    label: str
    seed: int
    source: str
    target: str
    prefs: np.ndarray
    returns: np.ndarray
    ref: np.ndarray | None
    record: dict[str, Any] = field(repr=False)


def _row_label(label: str, protocol: str) -> str:
    return label if protocol == protocol_of_label(label) else f"{label} [transfer {protocol}]"


def load_transfers(store: Store) -> tuple[list[TransferRun], list[str]]:
    """Every readable transfer evaluation of the store's included runs, and notes on the unreadable ones."""
    found: list[TransferRun] = []
    notes: list[str] = []
    for run in sorted(store.runs, key=lambda r: r.rel_path):
        if not run.included:
            continue
        base = Path(store.root) / run.rel_path / TRANSFER
        if not base.is_dir():
            continue
        for folder in sorted(p for p in base.iterdir() if p.is_dir()):
            rel = f"{run.rel_path}/{TRANSFER}/{folder.name}"
            try:
                record = json.loads((folder / TRANSFER_JSON).read_text())
                data = (folder / results.RETURNS).read_bytes()
                if record.get("returns_sha256") != hashlib.sha256(data).hexdigest():
                    raise ValueError("its record does not match its return table")
                prefs, g, _ = results.final_arrays(results.load_returns(folder))
            except (OSError, ValueError, KeyError, AttributeError, results.StoreError) as err:
                notes.append(f"{rel}: transfer evaluation left out ({type(err).__name__}: {err})")
                continue
            ref = record.get("ref_point")
            protocol = str((record.get("protocol") or {}).get("name", "custom"))
            found.append(TransferRun(_row_label(run.label, protocol), run.seed, str(record["source"]),
                                     str(record["target"]), prefs, g,
                                     None if ref is None else np.asarray(ref, dtype=float), record))
    return found, notes


def _safe(fn: Any) -> float:
    try:
        return float(fn())
    except (ValueError, IndexError):
        return math.nan


@dataclass(slots=True)
class TransferRow:
    """One (source, target, label) cell group: per-seed metrics and their statistics."""

    source: str
    target: str
    label: str
    values: dict[str, dict[int, float]]
    stats: dict[str, Stat]
    paper: Mapping[str, tuple[float, float] | None] | None
    base: str | None = None
    """The MORL-FB row ED is measured against (``None``: no ED, e.g. the MORL-FB row itself)."""


def _protocol(label: str) -> str:
    return protocol_of_label(label.replace(" [transfer ", " ["))


def _base_of(label: str, labels: Sequence[str]) -> str | None:
    """The one MORL-FB row of the same protocol as ``label`` (ED's base), or ``None``."""
    bases = [lb for lb in labels if algo_of(lb) == BASE_ALGO and _protocol(lb) == _protocol(label)]
    return bases[0] if len(bases) == 1 and bases[0] != label else None


def transfer_rows(runs: Sequence[TransferRun]) -> list[TransferRow]:
    """The rows of every (source, target) table, in (source, target, label) order."""
    groups: dict[tuple[str, str], dict[str, dict[int, TransferRun]]] = defaultdict(lambda: defaultdict(dict))
    for r in runs:
        groups[(r.source, r.target)][r.label][r.seed] = r
    rows = []
    for (source, target), by_label in sorted(groups.items()):
        labels = sorted(by_label, key=label_sort_key)
        seeds = sorted({s for runs_of in by_label.values() for s in runs_of})
        for label in labels:
            values: dict[str, dict[int, float]] = {m: {} for m in METRICS}
            base = _base_of(label, labels)
            for seed, r in by_label[label].items():
                values["ut"][seed] = _safe(lambda r=r: metrics.utility(r.returns, r.prefs))
                if r.ref is not None:
                    values["hv"][seed] = _safe(lambda r=r: metrics.hypervolume(r.returns, r.ref))
                other = by_label[base].get(seed) if base is not None else None
                if (other is not None and other.returns.shape == r.returns.shape
                        and np.array_equal(other.prefs, r.prefs)):
                    values["ed"][seed] = _safe(
                        lambda r=r, o=other: metrics.expected_dominance(r.returns, o.returns, r.prefs))
            stats = {m: seed_stat(values[m], seeds) for m in METRICS}
            paper = PAPER.get((source, target, algo_of(label)))
            rows.append(TransferRow(source, target, label, values, stats, paper, base))
    return rows


def _paper_cell(paper: Mapping[str, tuple[float, float] | None] | None, metric: str) -> str:
    if paper is None or paper.get(metric) is None:
        return "–"
    mean, std = paper[metric]  # type: ignore[misc]
    return f"{mean:.2f} ± {std:.2f}"


def _scales(target: str, rows: Sequence[TransferRow]) -> tuple[int, int]:
    from morlbench.reports.tables import choose_scale

    if target in PAPER_SCALES:
        return PAPER_SCALES[target]
    return (choose_scale([r.stats["ut"].mean for r in rows]), choose_scale([r.stats["hv"].mean for r in rows]))


def transfer_table(source: str, target: str, rows: Sequence[TransferRow]) -> Table:
    ut_k, hv_k = _scales(target, rows)
    columns = [Column("algorithm", align="l"), Column("UT", scale=ut_k), Column("UT paper"),
               Column("HV", scale=hv_k), Column("HV paper"), Column(f"ED(·, {BASE_ALGO})"), Column("ED paper")]
    body = [[r.label, r.stats["ut"], _paper_cell(r.paper, "ut"), r.stats["hv"], _paper_cell(r.paper, "hv"),
             r.stats["ed"] if r.base is not None else "–", _paper_cell(r.paper, "ed")] for r in rows]
    notes = [
        f"Trained on {source}, evaluated zero-shot on {target}: z_λ inferred for {target}'s λ from the run's replay "
        f"data with its rewards relabelled into {target}'s objectives; the final checkpoint, {target}'s Λ. "
        "Mean ± std over training seeds.",
        f"Paper: the MORL-FB paper's {PAPER_LABEL}, in the units of its columns (UT ×10³, HV ×10¹⁰ on hopper3d, "
        "×10¹³ on hopper4d); ED(FB, MORL-FB) matched by seed.",
    ]
    return Table(f"Zero-shot transfer {source} → {target}", columns, body, notes, label=f"transfer-{source}-{target}")


def transfer_csv(rows: Sequence[TransferRow]) -> str:
    header = ["source", "target", "label"]
    for m in METRICS:
        header += [f"{m}_mean", f"{m}_std", f"{m}_n", f"{m}_paper_mean", f"{m}_paper_std"]
    records = []
    for r in rows:
        rec: list[Any] = [r.source, r.target, r.label]
        for m in METRICS:
            st = r.stats[m]
            paper = (r.paper or {}).get(m)
            scale = 10.0 ** _paper_power(r.target, m)
            rec += [st.mean, st.std, st.n, None if paper is None else paper[0] * scale,
                    None if paper is None else paper[1] * scale]
        records.append(rec)
    return write_csv(header, records)


def _paper_power(target: str, metric: str) -> int:
    if metric == "ed":
        return 0
    ut_k, hv_k = PAPER_SCALES.get(target, (0, 0))
    return ut_k if metric == "ut" else hv_k


def transfer_figure(rows: Sequence[TransferRow]) -> Any:
    """Bars per (target, metric): ours (mean ± std over seeds) per label, the paper's value as a black diamond."""
    from matplotlib.figure import Figure

    from morlbench.reports import plots
    from morlbench.reports.tables import times_ten

    pairs = sorted({(r.source, r.target) for r in rows})
    labels = sorted({r.label for r in rows}, key=label_sort_key)
    palette = plots.styles(labels)
    fig = Figure(figsize=(8.0, 3.0 * len(pairs)), layout="constrained")
    axes = fig.subplots(len(pairs), 2, squeeze=False)
    for i, (source, target) in enumerate(pairs):
        sub = [r for r in rows if (r.source, r.target) == (source, target)]
        ut_k, hv_k = _scales(target, sub)
        for j, (metric, k) in enumerate((("ut", ut_k), ("hv", hv_k))):
            ax = axes[i][j]
            for x, r in enumerate(sub):
                st = r.stats[metric]
                if st.mean is not None:
                    ax.bar(x, st.mean / 10.0**k, yerr=None if st.std is None else st.std / 10.0**k, capsize=4,
                           color=palette[r.label].colour)
                paper = (r.paper or {}).get(metric)
                if paper is not None:
                    scale = 10.0 ** (_paper_power(target, metric) - k)
                    ax.errorbar(x, paper[0] * scale, yerr=paper[1] * scale, fmt="D", color="black", capsize=3)
            short = [algo_of(r.label) for r in sub]  # the legend holds the full labels
            ticks = short if len(set(short)) == len(short) else [textwrap.fill(r.label, 16) for r in sub]
            ax.set_xticks(range(len(sub)), ticks)
            ax.set_title(f"{source} → {target}: {metric.upper()}")
            ax.set_ylabel(f"{metric.upper()} ({times_ten(k)})" if k else metric.upper())
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Patch(color=palette[lb].colour, label=lb) for lb in labels]
    handles.append(Line2D([], [], color="black", marker="D", linestyle="none", label="paper"))
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 4))
    fig.suptitle("Zero-shot cross-objective transfer (paper: fig:objective_transform_bar)")
    return fig


def sections(ctx: Any) -> list[Any]:
    """The report's transfer section (``reports.build.EXTRA_MODULES``); none without a stored transfer evaluation."""
    from morlbench.reports.build import ExtraSection
    from morlbench.reports.tables import latex_document, markdown_document

    runs, notes = load_transfers(ctx.store)
    if not runs:
        return [ExtraSection("Zero-shot transfer", notes=tuple(notes))] if notes else []
    rows = transfer_rows(runs)
    tables = []
    for source, target in sorted({(r.source, r.target) for r in rows}):
        tables.append(transfer_table(source, target, [r for r in rows if (r.source, r.target) == (source, target)]))
    ctx.out.table("transfer", transfer_csv(rows), markdown_document("Zero-shot transfer", tables),
                  latex_document(tables))
    figures: list[tuple[str, str]] = []
    if ctx.plots:
        from morlbench.reports import plots

        for path in plots.save_figure(transfer_figure(rows), ctx.out.out_dir / "plots" / "transfer"):
            rel = path.relative_to(ctx.out.out_dir).as_posix()
            ctx.out.files.append(rel)
            if rel.endswith(".png"):
                figures.append(("Zero-shot cross-objective transfer: ours (bars, ± std over seeds) and the paper "
                                "(black diamonds)", rel))
    return [ExtraSection("Zero-shot transfer", tuple(tables), tuple(figures), notes=tuple(notes))]


__all__ = ["PAPER", "PAPER_SCALES", "TransferRow", "TransferRun", "load_transfers", "sections", "transfer_rows"]

