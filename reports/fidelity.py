"""The report's fidelity section: each morlbench reimplementation next to its reference implementation.

A pair is a row label ``X`` and ``ref-X`` in one env of the store (``ref-*`` runs drive morl-baselines'
agents under morlbench's protocol; docs/fidelity.md). Per pair and env: UT, HV and EUM of the final
evaluation (mean ± std over seeds), the probability of improvement of ours over the reference on UT with
its percentile-bootstrap interval (``morlbench.stats.probability_of_improvement``), the env steps per
second of training of each, and a verdict: ``equivalent`` when the POI interval contains 0.5, else
``ours better`` or ``reference better``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from morlbench import stats
from morlbench.reports.load import Store
from morlbench.reports.tables import Column, Interval, Stat, Table, seed_stat, write_csv

REF_PREFIX = "ref-"
METRICS = ("ut", "hv", "eum")
#: the metric the probability of improvement and the verdict are computed on
POI_METRIC = "ut"
EQUIVALENT, OURS_BETTER, REFERENCE_BETTER = "equivalent", "ours better", "reference better"


@dataclass(frozen=True, slots=True)
class FidelityRow:
    """One (env, ours, reference) pair."""

    env: str
    ours: str
    reference: str
    stats: Mapping[str, tuple[Stat, Stat]]
    poi: Interval | None
    steps_per_s: tuple[float | None, float | None]
    verdict: str


def verdict(poi: Interval | None) -> str:
    """``equivalent`` when the interval contains 0.5; otherwise the side it lies on; ``–`` without one."""
    if poi is None or not (math.isfinite(poi.low) and math.isfinite(poi.high)):
        return "–"
    if poi.low <= 0.5 <= poi.high:
        return EQUIVALENT
    return OURS_BETTER if poi.low > 0.5 else REFERENCE_BETTER


def pairs(store: Store) -> list[tuple[str, str, str]]:
    """``(env, ours, reference)`` for every label ``X`` with a ``ref-X`` beside it in the same env."""
    out = []
    for env, info in store.envs.items():
        labels = set(info.labels)
        for label in info.labels:
            if not label.startswith(REF_PREFIX) and REF_PREFIX + label in labels:
                out.append((env, label, REF_PREFIX + label))
    return out


def _steps_per_s(store: Store, env: str, label: str) -> float | None:
    rates = []
    for run in store.runs_of(env, label):
        m = run.manifest or {}
        train_s = (m.get("timings") or {}).get("train_s")
        if run.included and train_s and m.get("env_steps"):
            rates.append(float(m["env_steps"]) / float(train_s))
    return float(np.mean(rates)) if rates else None


def fidelity_rows(store: Store, frame: pd.DataFrame, *, reps: int, seed: int) -> list[FidelityRow]:
    """The fidelity rows of ``store``; ``frame`` is ``load.run_metric_frame(store)``."""
    rows = []
    for env, ours, ref in pairs(store):
        seeds = store.envs[env].seeds
        values: dict[tuple[str, str], dict[int, float]] = {}
        for label in (ours, ref):
            sub = frame[(frame["env"] == env) & (frame["label"] == label)]
            for metric in METRICS:
                part = sub[sub["metric"] == metric]
                values[(label, metric)] = {int(s): float(v) for s, v in zip(part["seed"], part["value"], strict=True)}
        per_metric = {m: (seed_stat(values[(ours, m)], seeds), seed_stat(values[(ref, m)], seeds)) for m in METRICS}
        scores = {}
        for label in (ours, ref):
            finite = [v for v in values[(label, POI_METRIC)].values() if math.isfinite(v)]
            if finite:
                scores[label] = np.asarray(finite, dtype=np.float64)[:, None]
        poi = None
        if len(scores) == 2:
            point, low, high = stats.probability_of_improvement(scores, seed=seed, reps=reps)[(ours, ref)]
            poi = Interval(point, low, high)
        rates = (_steps_per_s(store, env, ours), _steps_per_s(store, env, ref))
        rows.append(FidelityRow(env, ours, ref, per_metric, poi, rates, verdict(poi)))
    return rows


def fidelity_table(rows: Sequence[FidelityRow]) -> Table:
    columns = [Column("env", align="l"), Column("ours", align="l"), Column("reference", align="l")]
    for metric in METRICS:
        columns += [Column(f"{metric.upper()} ours"), Column(f"{metric.upper()} ref")]
    columns += [Column("POI ours > ref (UT) [95% CI]"), Column("steps/s ours", integer=True),
                Column("steps/s ref", integer=True), Column("verdict", align="l")]
    body: list[list[Any]] = []
    for r in rows:
        cells: list[Any] = [r.env, r.ours, r.reference]
        for metric in METRICS:
            cells += list(r.stats[metric])
        cells += [r.poi, *r.steps_per_s, r.verdict]
        body.append(cells)
    notes = [
        "Each morlbench algorithm next to its reference implementation (ref-*: morl-baselines' agent trained "
        "under morlbench's protocol, same env, budget, seeds and evaluation; docs/fidelity.md).",
        "POI: probability that a run of ours has a higher final UT than a run of the reference, with its 95% "
        "percentile-bootstrap interval. Verdict: equivalent when the interval contains 0.5, else the side it "
        "lies on. steps/s: training env steps per second of wall time (evaluations excluded).",
    ]
    return Table("Fidelity: ours vs the reference implementation", columns, body, notes, label="fidelity")


def fidelity_csv(rows: Sequence[FidelityRow]) -> str:
    header = ["env", "ours", "reference"]
    for metric in METRICS:
        for side in ("ours", "ref"):
            header += [f"{metric}_{side}_mean", f"{metric}_{side}_std", f"{metric}_{side}_n"]
    header += ["poi", "poi_low", "poi_high", "steps_per_s_ours", "steps_per_s_ref", "verdict"]
    records = []
    for r in rows:
        rec: list[Any] = [r.env, r.ours, r.reference]
        for metric in METRICS:
            for st in r.stats[metric]:
                rec += [st.mean, st.std, st.n]
        poi = (r.poi.point, r.poi.low, r.poi.high) if r.poi else (None, None, None)
        rec += [*poi, *r.steps_per_s, r.verdict]
        records.append(rec)
    return write_csv(header, records)


def write(out: Any, store: Store, frame: pd.DataFrame, *, reps: int, seed: int) -> Table | None:
    """Write ``tables/fidelity.*`` through the report's output ``out``; the table, or None without a pair."""
    from morlbench.reports.tables import latex_document, markdown_document

    rows = fidelity_rows(store, frame, reps=reps, seed=seed)
    if not rows:
        return None
    table = fidelity_table(rows)
    out.table("fidelity", fidelity_csv(rows), markdown_document(table.title, [table]), latex_document([table]))
    return table


def sections(ctx: Any) -> list[Any]:
    """The report's fidelity section (``reports.build.EXTRA_MODULES``); none without an X / ref-X pair."""
    from morlbench.reports.build import ExtraSection

    table = write(ctx.out, ctx.store, ctx.metric_frame, reps=ctx.reps, seed=ctx.seed)
    return [ExtraSection(table.title, (table,))] if table is not None else []
