"""``build_report``: a results store -> the MORL-FB paper's tables and plots, from stored artefacts only.

Output layout (``out_dir``)::

    README.md               summary, every table in Markdown, excluded runs, notes, file index
    index.html              every table and figure on one page (no network: inline style, relative images)
    report_manifest.json    reps, bootstrap seed, runs included / excluded, files (the only timestamp)
    tables/metrics.{csv,md,tex}     per env × algorithm: UT, HV, ED(·, morl-fb), CVaR@0.1, EUM, cardinality,
                                    IGD and MUL (known front), sparsity; CSV long and raw, also normalised UT
    tables/ed_matrix.{csv,md,tex}   pairwise ED(A, B) per env
    tables/aggregate.{csv,md,tex}   normalised UT IQM / median / mean, 95% stratified-bootstrap CIs
    tables/poi.{csv,md,tex}         probability of improvement on normalised UT, with CIs
    tables/runtime.{csv,md,tex}     budget, env steps, internal eval steps, wall-clock, throughput per row
    tables/runs.csv                 every run: status, reason, per-run metrics
    tables/envs.csv                 per env: reference point (and whether derived), scales, data sources
    tables/profiles.csv             performance profiles of normalised UT (fraction of runs > τ, 95% CI)
    plots/front_<env>.{png,pdf}     final-evaluation points and non-dominated fronts per algorithm
    plots/curves_<env>.{png,pdf}    UT and HV learning curves, mean ± std over seeds
    plots/aggregate.{png,pdf}       interval estimates
    plots/profiles.{png,pdf}        performance profiles (score distributions) with bootstrap bands
    plots/poi.{png,pdf}             probability-of-improvement matrix

Only complete runs are reported; every other run is listed as excluded and neither defines a configuration
nor creates an env (see :mod:`morlbench.reports.load`). Rows of a non-full evaluation protocol are labelled
``algo [smoke]`` / ``algo [custom]``; the aggregate pools one protocol only.

Tables are byte-identical across builds of the same store (sorted envs and labels, fixed number formats,
bootstrap seeded, no timestamps). Files listed by a previous build's manifest and not written again are
removed, so a report folder never mixes two builds.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from morlbench import results
from morlbench.reports import load
from morlbench.reports.load import EnvInfo, Store
from morlbench.reports.tables import SINGLE_RUN, Column, Interval, Stat, Table, seed_stat

FORMATS = ("csv", "md", "tex")
CONFIDENCE = 0.95
MANIFEST = "report_manifest.json"

#: Display names of the per-run metrics.
METRIC_NAMES = {
    "ut": "UT",
    "hv": "HV",
    "ed": "ED",
    "cvar": "CVaR@0.1",
    "eum": "EUM",
    "cardinality": "Card.",
    "igd": "IGD",
    "mul": "MUL",
    "sparsity": "Sparsity",
    "nu": "norm. UT",
}
_AGGREGATES = ("iqm", "median", "mean")
_AGG_NAMES = {"iqm": "IQM", "median": "Median", "mean": "Mean"}


@dataclass(frozen=True, slots=True)
class ReportSummary:
    """What a build wrote."""

    out_dir: Path
    runs_found: int
    runs_included: int
    runs_excluded: int
    envs: tuple[str, ...]
    files: tuple[str, ...]
    notes: tuple[str, ...] = ()
    empty: bool = False


@dataclass(slots=True)
class _Output:
    """Writes files under ``out_dir`` atomically and remembers them (relative paths, in write order)."""

    out_dir: Path
    formats: tuple[str, ...]
    files: list[str] = field(default_factory=list)

    def text(self, rel: str, text: str) -> None:
        results.atomic_write_text(self.out_dir / rel, text)
        self.files.append(rel)

    def table(self, stem: str, csv_text: str | None, md: str, tex: str) -> None:
        if "csv" in self.formats and csv_text is not None:
            self.text(f"tables/{stem}.csv", csv_text)
        if "md" in self.formats:
            self.text(f"tables/{stem}.md", md)
        if "tex" in self.formats:
            self.text(f"tables/{stem}.tex", tex)


# ---------------------------------------------------------------------------- lookups


@dataclass(slots=True)
class _Metrics:
    """Per-run metric values and reasons, indexed once."""

    values: dict[tuple[str, str, str], dict[int, float]]
    reasons: dict[tuple[str, str, str], dict[int, str]]

    @classmethod
    def of(cls, frame: pd.DataFrame, keys: Sequence[str]) -> _Metrics:
        values: dict[tuple[str, str, str], dict[int, float]] = defaultdict(dict)
        reasons: dict[tuple[str, str, str], dict[int, str]] = defaultdict(dict)
        for row in frame.itertuples(index=False):
            key = tuple(getattr(row, k) for k in keys)
            values[key][int(row.seed)] = float(row.value)
            if row.reason:
                reasons[key][int(row.seed)] = str(row.reason)
        return cls(dict(values), dict(reasons))

    def stat(self, key: tuple[str, str, str], seeds: Sequence[int]) -> Stat:
        return seed_stat(self.values.get(key, {}), seeds)


def _exclusions(store: Store, env: EnvInfo, label: str) -> dict[int, str]:
    """Seed -> reason for every seed of ``env`` that ``label`` has no included run for."""
    out = {}
    for seed in env.seeds:
        run = store.run(env.name, label, seed)
        if run is None:
            out[seed] = "missing (no run folder for this seed)"
        elif not run.included:
            out[seed] = run.reason or run.status
    return out


def _exclusion_note(label: str, excluded: Mapping[int, str]) -> str:
    return f"{label}: " + "; ".join(f"s{s} {why}" for s, why in sorted(excluded.items()))


def _ed_base(env: EnvInfo) -> str | None:
    """The row of the ED base algorithm, when the env has exactly one."""
    bases = [label for label in env.labels if load.algo_of(label) == load.BASE_ALGO]
    return bases[0] if len(bases) == 1 else None


def _fmt_vec(vec: np.ndarray | None) -> str:
    if vec is None:
        return "none"
    return "(" + ", ".join(format(float(v), ".6g") for v in vec) + ")"


# ---------------------------------------------------------------------------- per-env metrics table


def _metric_keys(env: EnvInfo) -> list[str]:
    keys = ["ut", "hv", "ed", "cvar", "eum", "cardinality"]
    if env.known_front is not None:
        keys += ["igd", "mul"]
    return [*keys, "sparsity"]


#: Metrics whose display factor follows the data (UT-valued ones and HV start from the paper's factor).
_SCALED = ("ut", "hv", "cvar", "eum", "igd", "mul", "sparsity")


def _metric_scales(env: EnvInfo, run_m: _Metrics, keys: Sequence[str]) -> dict[str, int]:
    """Display power of ten per metric column, chosen from the column's cell means (:func:`choose_scale`)."""
    from morlbench.reports.tables import choose_scale

    # Utility-valued columns (and IGD, a distance in return units) start from the paper's UT factor.
    preferred = {"hv": env.hv_scale} | dict.fromkeys(("ut", "cvar", "eum", "mul", "igd"), env.ut_scale)
    out = {}
    for key in keys:
        if key not in _SCALED:
            continue
        means = [run_m.stat((env.name, label, key), env.seeds).mean for label in env.labels]
        out[key] = choose_scale(means, preferred.get(key, 0))
    return out


def _metric_columns(env: EnvInfo, keys: Sequence[str], scales: Mapping[str, int]) -> list[Column]:
    base = _ed_base(env)
    cols = [Column("Algorithm", align="l")]
    for key in keys:
        scale = scales.get(key, 0)
        if key == "ed":
            cols.append(Column(f"ED(·, {base})" if base else "ED (no base)"))
        elif key in ("hv", "sparsity"):
            cols.append(Column(METRIC_NAMES[key], scale=scale, mark="†" if env.ref_derived else ""))
        else:
            cols.append(Column(METRIC_NAMES[key], scale=scale))
    return cols


def _scale_notes(env: EnvInfo, scales: Mapping[str, int]) -> list[str]:
    from morlbench.reports.tables import times_ten

    paper = {"ut": env.ut_scale, "hv": env.hv_scale}
    parts = []
    for key, k in scales.items():
        if k == 0 and not paper.get(key):
            continue
        name = METRIC_NAMES[key]
        if key in paper and k == paper[key]:
            parts.append(f"{name} {times_ten(k)} (the paper's factor)")
        elif k and k == env.ut_scale and key in ("cvar", "eum", "mul", "igd"):
            parts.append(f"{name} {times_ten(k)} (as UT)")
        elif paper.get(key):
            shown = f"{name} {times_ten(k)}" if k else f"{name} unscaled"
            parts.append(f"{shown} (chosen from the data; the paper's tables use {times_ten(paper[key])})")
        else:
            parts.append(f"{name} {times_ten(k)} (chosen from the data)")
    if not parts:
        return []
    return ["Display factors: " + "; ".join(parts) + ". The CSV holds raw values."]


def _protocol_note(store: Store, env: EnvInfo, label: str) -> str:
    """What the evaluation of a non-full-protocol row was, from its runs' manifests ('' for full rows)."""
    protocol = load.protocol_of_label(label)
    if protocol == load.FULL:
        return ""
    shapes = set()
    for run in store.runs_of(env.name, label):
        ev = (run.manifest or {}).get("eval") or {}
        cap = ev.get("max_episode_steps")
        shape = f"{ev.get('prefs')} λ × {ev.get('episodes')} episode(s)"
        shapes.add(shape + (f", episodes capped at {cap} steps" if cap else ""))
    what = "; ".join(sorted(shapes)) or "unknown"
    return (
        f"{label}: {protocol} evaluation protocol ({what}), not the full protocol (500 λ × 5 episodes): "
        "its numbers are not comparable with full-protocol rows and never pooled with them."
    )


def _ed_stat(ed: _Metrics, env: EnvInfo, a: str, b: str) -> Stat:
    return ed.stat((env.name, a, b), env.seeds)


def _metric_notes(
    store: Store, env: EnvInfo, run_m: _Metrics, ed: _Metrics, keys: Sequence[str], scales: Mapping[str, int]
) -> list[str]:
    notes = [
        "Cells: mean ± std over seeds (ddof 1) of per-run values (each metric per evaluation episode, "
        "then averaged); (n/N; −sK): n of the env's N seeds included, seed K excluded (reasons below)."
    ]
    notes += _scale_notes(env, scales)
    mark = "† " if env.ref_derived else ""
    notes.append(f"{mark}HV reference point {_fmt_vec(env.ref)}: {env.ref_source}.")
    base = _ed_base(env)
    if base:
        notes.append(
            f"ED(·, {base}): seeds matched by seed value (a seed either side lacks is excluded); ties count "
            "for the row; the base's own cell is blank. Pairwise ED: ed_matrix."
        )
    elif any(load.algo_of(label) == load.BASE_ALGO for label in env.labels):
        notes.append(
            f"{load.BASE_ALGO} has several configurations on {env.name}, so there is no single ED base: the "
            "ED column is blank; see the pairwise ED matrix."
        )
    else:
        notes.append(
            f"No {load.BASE_ALGO} runs on {env.name}: the ED column is blank; see the pairwise ED matrix."
        )
    if env.known_front is not None:
        notes.append(f"IGD and MUL against the known front ({len(env.known_front)} points); lower is better.")
    notes.append("Sparsity is secondary (a one-point front scores 0) and never used to rank.")
    notes += [note for label in env.labels if (note := _protocol_note(store, env, label))]
    for label in env.labels:
        excluded = _exclusions(store, env, label)
        if excluded:
            notes.append("Excluded " + _exclusion_note(label, excluded))
        for key in keys:
            for seed, why in sorted(run_m.reasons.get((env.name, label, key), {}).items()):
                notes.append(f"{label} s{seed}: {METRIC_NAMES[key]} not computed ({why}).")
    notes.extend(env.notes)
    return notes


def metrics_table(store: Store, env: EnvInfo, run_m: _Metrics, ed: _Metrics) -> Table:
    """The paper-style per-env table."""
    keys = _metric_keys(env)
    scales = _metric_scales(env, run_m, keys)
    base = _ed_base(env)
    rows = []
    for label in env.labels:
        row: list[Any] = [label]
        for key in keys:
            if key == "ed":
                row.append(None if base is None or label == base else _ed_stat(ed, env, label, base))
            else:
                row.append(run_m.stat((env.name, label, key), env.seeds))
        rows.append(row)
    return Table(
        f"{env.name}: final evaluation",
        _metric_columns(env, keys, scales),
        rows,
        _metric_notes(store, env, run_m, ed, keys, scales),
        label=f"tab:morlbench-{env.name}",
    )


def _stat_record(env: str, label: str, metric: str, vs: str, stat: Stat) -> list[Any]:
    return [
        env,
        label,
        metric,
        vs,
        stat.mean,
        stat.std,
        stat.n,
        stat.total,
        ";".join(str(s) for s in stat.excluded),
    ]


def metrics_csv(store: Store, run_m: _Metrics, ed: _Metrics) -> str:
    from morlbench.reports.tables import write_csv

    records = []
    for env in store.envs.values():
        base = _ed_base(env)
        for label in env.labels:
            for key in [*_metric_keys(env), "nu"]:
                if key == "ed":
                    if base is not None and label != base:
                        records.append(
                            _stat_record(env.name, label, "ed", base, _ed_stat(ed, env, label, base))
                        )
                    continue
                if key == "nu" and env.normalisation is None:
                    continue
                stat = run_m.stat((env.name, label, key), env.seeds)
                records.append(_stat_record(env.name, label, key, "", stat))
    header = ["env", "algo", "metric", "vs", "mean", "std", "n", "N", "excluded_seeds"]
    return write_csv(header, records)


# ---------------------------------------------------------------------------- ED matrix


def ed_tables(store: Store, ed: _Metrics) -> tuple[list[Table], str]:
    from morlbench.reports.tables import write_csv

    tables, records = [], []
    for env in store.envs.values():
        cols = [Column("ED(row, col)", align="l")] + [Column(b) for b in env.labels]
        rows = []
        for a in env.labels:
            row: list[Any] = [a]
            for b in env.labels:
                if a == b:
                    row.append(None)
                    continue
                stat = _ed_stat(ed, env, a, b)
                row.append(stat)
                record = _stat_record(env.name, a, "ed", b, stat)
                records.append([env.name, a, b, *record[4:]])
            rows.append(row)
        notes = [
            "ED(A, B) = mean over episodes and λ of 1{λᵀG_A ≥ λᵀG_B} (ties count for A), seeds matched by "
            "seed value; (n/N): seeds where both runs are included. The diagonal is 1 by definition."
        ]
        for (a, b), why in sorted(_ed_reasons(ed, env).items()):
            notes.append(f"ED({a}, {b}): {why}")
        tables.append(
            Table(
                f"{env.name}: pairwise expected dominance",
                cols,
                rows,
                notes,
                label=f"tab:morlbench-ed-{env.name}",
            )
        )
    header = ["env", "algo_a", "algo_b", "mean", "std", "n", "N", "excluded_seeds"]
    return tables, write_csv(header, records)


def _ed_reasons(ed: _Metrics, env: EnvInfo) -> dict[tuple[str, str], str]:
    out = {}
    for (name, a, b), by_seed in ed.reasons.items():
        if name == env.name and by_seed:
            out[(a, b)] = "; ".join(f"s{s} {why}" for s, why in sorted(by_seed.items()))
    return out


# ---------------------------------------------------------------------------- aggregate and POI


@dataclass(slots=True)
class _Aggregate:
    tasks: list[str]
    labels: list[str]
    scores: dict[str, np.ndarray]
    runs: dict[str, list[int]]
    notes: list[str]
    protocol: str = load.FULL
    refused: str = ""
    estimates: dict[str, dict[str, tuple[float, float, float]]] | None = None
    poi: dict[tuple[str, str], tuple[float, float, float]] | None = None
    taus: np.ndarray | None = None
    profiles: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None

    @property
    def single_run(self) -> set[str]:
        """Labels with a single run on some task: their intervals miss that task's seed variation."""
        return {label for label in self.labels if min(self.runs[label]) == 1}


def _gap_warning(norm: Mapping[str, Any]) -> str:
    """A note when some preferences' topline − random gap is tiny (their normalised scores explode)."""
    try:
        gap = np.asarray(norm["high"], dtype=np.float64) - np.asarray(norm["low"], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        return "normalisation data unreadable (low / high)"
    if gap.size == 0 or not np.all(np.isfinite(gap)):
        return "normalisation data hold no or non-finite low / high values"
    median = float(np.median(np.abs(gap)))
    small = int(np.sum(gap < 1e-3 * median))
    if not small:
        return ""
    return (
        f"{small} of {gap.size} preferences have a topline − random gap below 0.1% of the median gap "
        f"(smallest {float(gap.min()):.3g}); their normalised scores can dominate means and CIs."
    )


def _aggregate_protocol(store: Store, run_m: _Metrics, notes: list[str]) -> str:
    """The one evaluation protocol the aggregate pools: full if any row has it, else smoke, else custom."""
    present = {
        load.protocol_of_label(label)
        for (_, label, metric), vals in run_m.values.items()
        if metric == "nu" and any(math.isfinite(v) for v in vals.values())
    }
    chosen = next((p for p in load.PROTOCOLS if p in present), load.FULL)
    others = sorted(present - {chosen})
    if others:
        notes.append(
            f"Rows of the {', '.join(others)} evaluation protocol are left out of the aggregate, the "
            f"probability of improvement and the profiles: only {chosen}-protocol runs are pooled and compared."
        )
    if chosen != load.FULL:
        notes.append(
            f"Every row of the aggregate used the {chosen} evaluation protocol, not the full protocol (500 λ × "
            "5 episodes): these numbers are not comparable with full-protocol results."
        )
    return chosen


def _score_dict(store: Store, run_m: _Metrics) -> _Aggregate:
    """Normalised-UT score matrices ``ndarray[seeds, tasks]`` (NaN = no included run) per label.

    Only rows of one evaluation protocol enter (:func:`_aggregate_protocol`); the tasks are the envs with
    normalisation data and an included run of that protocol.
    """
    notes: list[str] = []
    protocol = _aggregate_protocol(store, run_m, notes)

    def of_protocol(label: str) -> bool:
        return load.protocol_of_label(label) == protocol

    with_norm = [e for e in store.envs.values() if e.normalisation is not None]
    tasks = [
        e.name
        for e in with_norm
        if any(of_protocol(lb) and run_m.values.get((e.name, lb, "nu")) for lb in e.labels)
    ]
    left_out = [e.name for e in store.envs.values() if e.normalisation is None]
    if left_out:
        notes.append(
            "Left out of the aggregate (no normalisation data in env_data): " + ", ".join(left_out) + "."
        )
    other = [e.name for e in with_norm if e.name not in tasks]
    if other:
        notes.append(f"Left out of the aggregate (no included {protocol}-protocol run): {', '.join(other)}.")
    from morlbench.reports import toplines

    by_env = toplines.sources({t: store.envs[t].normalisation for t in tasks})
    for name in tasks:
        norm = store.envs[name].normalisation or {}
        warning = _gap_warning(norm)
        if warning:
            notes.append(f"{name}: {warning}")
        notes.append(
            f"{name}: score 0 = {norm.get('low_source', 'unstated')}; "
            f"score 100 = {norm.get('high_source', 'unstated')}. Topline source: {by_env[name]}."
        )
    mixed = toplines.mixed_message(by_env)
    if mixed and not store.allow_mixed:
        return _Aggregate([], [], {}, {}, notes, protocol, refused=mixed)
    if mixed:
        notes.append(f"Toplines of different sources pooled (--allow-mixed): {toplines.describe(by_env)}.")
    labels: list[str] = []
    scores: dict[str, np.ndarray] = {}
    runs: dict[str, list[int]] = {}
    if not tasks:
        return _Aggregate(tasks, labels, scores, runs, notes, protocol)
    all_labels = sorted({lb for e in store.envs.values() for lb in e.labels}, key=load.label_sort_key)
    for label in filter(of_protocol, all_labels):
        per_task = [
            {s: v for s, v in run_m.values.get((t, label, "nu"), {}).items() if math.isfinite(v)}
            for t in tasks
        ]
        missing = [t for t, vals in zip(tasks, per_task, strict=True) if not vals]
        if missing:
            notes.append(
                f"{label} left out of the aggregate: no included run with normalised UT on "
                f"{', '.join(missing)}."
            )
            continue
        seeds = sorted({s for vals in per_task for s in vals})
        matrix = np.full((len(seeds), len(tasks)), np.nan)
        for j, vals in enumerate(per_task):
            for s, v in vals.items():
                matrix[seeds.index(s), j] = v
        labels.append(label)
        scores[label] = matrix
        runs[label] = [len(vals) for vals in per_task]
    return _Aggregate(tasks, labels, scores, runs, notes, protocol)


def compute_aggregate(store: Store, run_m: _Metrics, *, reps: int, seed: int) -> _Aggregate:
    from morlbench import stats

    agg = _score_dict(store, run_m)
    if agg.labels:
        agg.estimates = stats.interval_estimates(
            agg.scores, seed=seed, reps=reps, metrics=_AGGREGATES, confidence=CONFIDENCE
        )
        agg.taus = profile_taus(agg.scores)
        agg.profiles = stats.performance_profile(
            agg.scores, agg.taus, seed=seed, reps=reps, confidence=CONFIDENCE
        )
    if len(agg.labels) >= 2:
        agg.poi = stats.probability_of_improvement(agg.scores, seed=seed, reps=reps, confidence=CONFIDENCE)
    return agg


def profile_taus(scores: Mapping[str, np.ndarray], n: int = 81) -> np.ndarray:
    """Thresholds of the performance profiles: ``n`` points from min(0, lowest score) to max(100, highest).

    Normalised UT puts ``random`` at 0 and the topline at 100, so the axis always spans that range and
    stretches to whole units to cover every stored score; rounded to 4 decimals so the CSV is stable.
    """
    finite = np.concatenate([v[np.isfinite(v)].ravel() for v in scores.values()] or [np.zeros(0)])
    low = min(0.0, float(finite.min())) if finite.size else 0.0
    high = max(100.0, float(finite.max())) if finite.size else 100.0
    return np.round(np.linspace(math.floor(low), math.ceil(high), n), 4)


def profile_csv(agg: _Aggregate) -> str | None:
    """Long CSV of the performance profiles: algo, tau, fraction of (run, task) scores > tau, CI."""
    if agg.profiles is None or agg.taus is None:
        return None
    lines = ["algo,tau,fraction,ci_low,ci_high"]
    for label in agg.labels:
        point, low, high = agg.profiles[label]
        for t, p, lo, hi in zip(agg.taus, point, low, high, strict=True):
            lines.append(f"{label},{t:.4f},{p:.4f},{lo:.4f},{hi:.4f}")
    return "\n".join(lines) + "\n"


def _aggregate_status(agg: _Aggregate) -> str | None:
    if agg.refused:
        return agg.refused
    if not agg.tasks:
        return (
            "No env in this store has normalisation data (env_data.normalisation in the manifests), so the "
            "normalised-UT aggregate and the probability of improvement are not computed."
        )
    if not agg.labels:
        return "No algorithm has an included run with normalised UT on every env with normalisation data."
    return None


def _single_run_note(agg: _Aggregate) -> list[str]:
    if not agg.single_run:
        return []
    return [
        f"{SINGLE_RUN} {', '.join(sorted(agg.single_run, key=load.label_sort_key))}: a single run on some task, "
        "so the bootstrap cannot see that task's seed-to-seed variation (with one run on every task the "
        "interval has zero width). Run more seeds before reading these intervals."
    ]


def _runs_text(runs: Sequence[int]) -> str:
    """``5`` when every task has 5 runs, else the per-task counts ``3+5+5``."""
    return str(runs[0]) if len(set(runs)) == 1 else "+".join(str(n) for n in runs)


def aggregate_tables(agg: _Aggregate, *, reps: int, seed: int) -> tuple[Table, str, Table, str]:
    from morlbench.reports.tables import write_csv

    common = [
        f"Stratified percentile bootstrap over runs within each task, {reps} replicates, seed {seed}, "
        f"{int(CONFIDENCE * 100)}% intervals; tasks: {', '.join(agg.tasks) or 'none'}."
    ]
    status = _aggregate_status(agg)
    cols = [
        Column("Algorithm", align="l"),
        *(Column(_AGG_NAMES[m]) for m in _AGGREGATES),
        Column("runs per task"),
    ]
    rows, records = [], []
    if agg.estimates is not None:
        for label in agg.labels:
            runs = "+".join(str(n) for n in agg.runs[label])
            flag = SINGLE_RUN if label in agg.single_run else ""
            ivs = [Interval(*agg.estimates[m][label], flag=flag) for m in _AGGREGATES]
            rows.append([label, *ivs, _runs_text(agg.runs[label])])
            single = sum(1 for n in agg.runs[label] if n == 1)
            for m, iv in zip(_AGGREGATES, ivs, strict=True):
                records.append([m, label, iv.point, iv.low, iv.high, runs, len(agg.tasks), single])
    notes = ([status] if status else []) + common + _single_run_note(agg) + agg.notes
    protocol = "" if agg.protocol == load.FULL else f", {agg.protocol} evaluation protocol"
    agg_table = Table(
        f"Normalised UT across envs (0 = random policy, 100 = topline){protocol}",
        cols,
        rows,
        notes,
        label="tab:morlbench-aggregate",
    )
    agg_csv = write_csv(
        ["metric", "algo", "point", "low", "high", "runs_per_task", "tasks", "single_run_tasks"], records
    )
    poi_cols = [Column("P(row > col)", align="l")] + [Column(b) for b in agg.labels]
    poi_rows, poi_records = [], []
    for x in agg.labels:
        row: list[Any] = [x]
        for y in agg.labels:
            flag = SINGLE_RUN if {x, y} & agg.single_run else ""
            value = None if agg.poi is None or x == y else Interval(*agg.poi[(x, y)], flag=flag)
            row.append(value)
            if value is not None:
                poi_records.append([x, y, value.point, value.low, value.high])
        poi_rows.append(row)
    poi_status = status or (None if agg.poi is not None else "Fewer than two algorithms in the aggregate.")
    poi_notes = (
        ([poi_status] if poi_status else [])
        + [
            "P(X > Y) on normalised UT: per task P(X > Y) + ½·P(X = Y) over all run pairs, averaged over "
            "tasks; independent stratified bootstrap of X's and Y's runs."
        ]
        + common
        + _single_run_note(agg)
    )
    poi_table = Table(
        f"Probability of improvement (normalised UT){protocol}",
        poi_cols,
        poi_rows,
        poi_notes,
        label="tab:morlbench-poi",
    )
    poi_csv = write_csv(["algo_x", "algo_y", "point", "low", "high"], poi_records)
    return agg_table, agg_csv, poi_table, poi_csv


# ---------------------------------------------------------------------------- runtime


def _mean_of(manifests: Sequence[dict[str, Any]], getter: Any) -> float | None:
    vals = []
    for m in manifests:
        try:
            v = getter(m)
        except (KeyError, TypeError, ZeroDivisionError):
            continue
        if v is not None and math.isfinite(float(v)):
            vals.append(float(v))
    return float(np.mean(vals)) if vals else None


#: Runtime columns: display name, CSV key, getter, whole numbers.
_RUNTIME = (
    ("env steps", "env_steps", lambda m: m["env_steps"], True),
    ("internal eval steps", "internal_eval_steps", lambda m: m["internal_eval_steps"], True),
    ("updates", "updates", lambda m: m["updates"], True),
    ("train s", "train_s", lambda m: m["timings"]["train_s"], False),
    ("s / 100k steps", "train_s_per_100k_steps", lambda m: m["timings"]["train_s_per_100k_steps"], False),
    ("env steps / s", "env_steps_per_s", lambda m: m["env_steps"] / m["timings"]["train_s"], False),
    ("eval s", "eval_s", lambda m: m["timings"]["eval_s"], False),
)


def _budget_text(manifests: Sequence[dict[str, Any]]) -> str:
    """The rows' budget names with their step counts: ``cpu (200000)``."""
    names = sorted({f"{m.get('budget')} ({m.get('total_steps')})" for m in manifests})
    return ", ".join(names)


def runtime_table(store: Store) -> tuple[Table, str]:
    from morlbench.reports.tables import write_csv

    cols = [
        Column("Env", align="l"),
        Column("Algorithm", align="l"),
        Column("seeds", align="l"),
        Column("budget", align="l"),
    ]
    cols += [Column(name, integer=integer) for name, _, _, integer in _RUNTIME] + [
        Column("host", align="l"),
        Column("device", align="l"),
    ]
    rows, records = [], []
    for env in store.envs.values():
        for label in env.labels:
            manifests = [r.manifest for r in store.runs_of(env.name, label) if r.included and r.manifest]
            means = [_mean_of(manifests, get) for _, _, get, _ in _RUNTIME]
            hosts = ", ".join(sorted({str(m.get("host")) for m in manifests}))
            devices = ", ".join(sorted({str(m.get("device")) for m in manifests}))
            budget = _budget_text(manifests)
            seeds = f"{len(manifests)}/{len(env.seeds)}"
            rows.append([env.name, label, seeds, budget or None, *means, hosts or None, devices or None])
            records.append([env.name, label, len(manifests), len(env.seeds), budget, *means, hosts, devices])
    notes = [
        "Means over the included runs of each row (complete runs only). Wall-clock is comparable only "
        "between runs on the same hardware; env steps / s = env steps / train s.",
        "budget: the budget name with its env steps; env steps count every step of every training env, the "
        "budget. Internal eval steps: env steps of the algorithm's own selection or evaluation rollouts, "
        "outside the budget (0 for algorithms that make none).",
    ]
    header = ["env", "algo", "n", "N", "budget", *(key for _, key, _, _ in _RUNTIME), "hosts", "devices"]
    return Table("Wall-clock and throughput", cols, rows, notes, label="tab:morlbench-runtime"), write_csv(
        header, records
    )


# ---------------------------------------------------------------------------- runs and envs


def runs_csv(store: Store, run_m: _Metrics) -> str:
    from morlbench.reports.tables import write_csv

    header = [
        "env",
        "algo",
        "label",
        "config_hash",
        "seed",
        "status",
        "included",
        "reason",
        "path",
        "budget",
        *load.RUN_METRICS,
    ]
    records = []
    attributed = {r.rel_path for r in store.runs}
    for run in [*store.runs, *store.unattributed]:
        budget = (run.manifest or {}).get("budget")
        label = run.label if run.rel_path in attributed else ""
        values = [
            run_m.values.get((run.env, run.label, k), {}).get(run.seed) if label else None
            for k in load.RUN_METRICS
        ]
        records.append(
            [
                run.env,
                run.algo,
                label,
                run.config_hash,
                run.seed,
                run.status,
                run.included and bool(label),
                run.reason,
                run.rel_path,
                budget,
                *values,
            ]
        )
    return write_csv(header, records)


def envs_csv(store: Store) -> str:
    from morlbench.reports.tables import write_csv

    header = [
        "env",
        "reward_dim",
        "ref_point",
        "ref_derived",
        "ref_source",
        "ut_scale",
        "hv_scale",
        "known_front_points",
        "normalisation",
        "seeds",
        "algos",
    ]
    records = []
    for env in store.envs.values():
        norm = env.normalisation
        records.append(
            [
                env.name,
                env.reward_dim,
                "" if env.ref is None else ";".join(format(float(v), ".10g") for v in env.ref),
                env.ref_derived,
                env.ref_source,
                env.ut_scale,
                env.hv_scale,
                "" if env.known_front is None else len(env.known_front),
                ""
                if norm is None
                else f"low: {norm.get('low_source', '')}; high: {norm.get('high_source', '')}",
                ";".join(str(s) for s in env.seeds),
                ";".join(env.labels),
            ]
        )
    return write_csv(header, records)


def _excluded_table(store: Store) -> Table:
    rows = [[r.env, r.label, r.seed, r.status, r.reason, r.rel_path] for r in store.excluded()]
    cols = [
        Column("Env", align="l"),
        Column("Algorithm", align="l"),
        Column("seed"),
        Column("status", align="l"),
        Column("reason", align="l"),
        Column("path", align="l"),
    ]
    return Table("Runs excluded from every aggregate", cols, rows)


# ---------------------------------------------------------------------------- plots


def _plots(
    store: Store, curves: pd.DataFrame, agg: _Aggregate | None, out: _Output
) -> tuple[list[str], dict[str, str]]:
    """Writes the figures; returns notes and ``{figure key: PNG path}`` (keys ``front:<env>``,
    ``curves:<env>``, ``aggregate``, ``profiles``, ``poi``)."""
    from morlbench import metrics
    from morlbench.reports import plots

    notes: list[str] = []
    figures: dict[str, str] = {}
    all_labels = sorted({lb for e in store.envs.values() for lb in e.labels}, key=load.label_sort_key)
    palette = plots.styles(all_labels)
    formats = plots.FORMATS

    def save(fig: Any, stem: str, key: str) -> None:
        for path in plots.save_figure(fig, out.out_dir / "plots" / stem, formats):
            rel = path.relative_to(out.out_dir).as_posix()
            out.files.append(rel)
            if rel.endswith(".png"):
                figures[key] = rel

    by_env: dict[str, dict[str, list[load.RunData]]] = defaultdict(lambda: defaultdict(list))
    for (name, label, _), run in store.data.items():
        by_env[name][label].append(run)
    for env in store.envs.values():
        runs = {lb: by_env[env.name][lb] for lb in env.labels if by_env[env.name].get(lb)}
        if env.reward_dim < 2 or not runs:
            notes.append(f"{env.name}: no front plot ({env.reward_dim} objective(s) or no included run).")
        else:
            points = {
                lb: np.concatenate([r.returns.reshape(-1, env.reward_dim) for r in rs])
                for lb, rs in runs.items()
            }
            # The front of all a row's returns is the front of its episodes' fronts (a point dominated in
            # its episode is dominated overall), which the metrics computed.
            fronts = {
                lb: metrics.non_dominated(np.concatenate([f for r in rs for f in r.episode_fronts()]))
                for lb, rs in runs.items()
            }
            save(
                plots.front_figure(env.name, env.objectives, points, fronts, palette, env.known_front),
                f"front_{env.name}",
                f"front:{env.name}",
            )
        env_curves = curves[curves["env"] == env.name]
        if env_curves.empty:
            notes.append(f"{env.name}: no learning-curve evaluations stored; no curve plot.")
        else:
            save(
                plots.curves_figure(env.name, env_curves, palette, {"ut": env.ut_scale, "hv": env.hv_scale}),
                f"curves_{env.name}",
                f"curves:{env.name}",
            )
    if agg is None:
        return notes, figures
    protocol = "" if agg.protocol == load.FULL else f" ({agg.protocol} evaluation protocol)"
    flagged = agg.single_run
    if agg.estimates is not None:
        title = (
            f"Normalised UT across {len(agg.tasks)} env(s){protocol}: point estimates and "
            f"{int(CONFIDENCE * 100)}% stratified-bootstrap intervals"
        )
        save(plots.interval_figure(agg.estimates, palette, flagged=flagged, title=title), "aggregate", "aggregate")
    if agg.profiles is not None and agg.taus is not None:
        save(plots.profile_figure(agg.taus, agg.profiles, palette, flagged=flagged), "profiles", "profiles")
    if agg.poi is not None:
        title = f"Probability of improvement P(X > Y), normalised UT{protocol}"
        save(plots.poi_figure(agg.poi, agg.labels, flagged=flagged, title=title), "poi", "poi")
    return notes, figures


# ---------------------------------------------------------------------------- build


def _check_args(reps: int, seed: int, formats: Sequence[str]) -> tuple[str, ...]:
    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 1:
        raise ValueError(f"reps must be a positive integer; got {reps!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
    fmts = tuple(f for f in FORMATS if f in set(formats))
    unknown = sorted(set(formats) - set(FORMATS))
    if unknown or not fmts:
        raise ValueError(
            f"formats must be a non-empty subset of {', '.join(FORMATS)}; got {', '.join(formats)}"
        )
    return fmts


def _summary_lines(store: Store, *, reps: int, seed: int) -> list[str]:
    by_status: dict[str, int] = defaultdict(int)
    for r in store.runs:
        by_status[r.status] += 1
    counts = ", ".join(f"{n} {s}" for s, n in sorted(by_status.items()))
    root = f"Results root: `{store.root}`" + (f"; budget filter `{store.budget}`" if store.budget else "")
    lines = [
        root + ".",
        "",
        f"Runs: {len(store.runs) + len(store.unattributed)} found ({counts or 'none'}); "
        f"{store.n_included} included in the tables.",
    ]
    if store.filtered_out:
        lines.append(f"{store.filtered_out} runs of other budgets were skipped (--budget {store.budget}).")
    unfinished = sum(1 for r in store.excluded() if r.status not in (load.INCLUDED, "corrupt"))
    if unfinished:
        lines.append(
            f"{unfinished} runs are not complete (running, interrupted, failed or diverged): listed as excluded, "
            "in no table cell."
        )
    protocols: dict[str, int] = defaultdict(int)
    for r in store.runs:
        if r.included and r.manifest is not None:
            protocols[load.protocol_of(r.manifest)] += 1
    if set(protocols) - {load.FULL}:
        counts = ", ".join(f"{n} {p}" for p, n in sorted(protocols.items()))
        lines.append(
            f"Evaluation protocols of the included runs: {counts}. Rows of a non-full protocol are labelled "
            "`algo [smoke]` / `algo [custom]` and never pooled with full-protocol rows."
        )
    if store.unattributed:
        lines.append(f"{len(store.unattributed)} runs could not be attributed to a row (see below).")
    if store.allow_mixed:
        lines.append(
            "Mixed configurations allowed: each (config hash, budget, Λ hash, evaluation protocol) of an "
            "algorithm is its own row, labelled algo@hash."
        )
    lines += [
        "",
        f"Bootstrap: {reps} replicates, seed {seed}. Algorithms sorted by name, `random` last; envs "
        "sorted by name.",
        "",
    ]
    return lines


def _clean_stale(out_dir: Path, keep: set[str]) -> None:
    path = out_dir / MANIFEST
    try:
        previous = json.loads(path.read_text()).get("files", [])
    except (OSError, ValueError, AttributeError):
        return
    root = out_dir.resolve()
    for rel in previous:
        if not isinstance(rel, str) or rel in keep:
            continue
        target = (out_dir / rel).resolve()
        if root in target.parents and target.is_file():
            target.unlink()


def _write_manifest(
    out: _Output, store: Store, *, reps: int, seed: int, formats: tuple[str, ...], plots: bool
) -> None:
    from morlbench import __version__

    manifest = {
        "morlbench": __version__,
        "created_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "results_root": str(store.root),
        "reps": reps,
        "bootstrap_seed": seed,
        "bootstrap": "stratified percentile bootstrap over runs within each env (morlbench.stats, vectorised)",
        "confidence": CONFIDENCE,
        "budget": store.budget,
        "allow_mixed": store.allow_mixed,
        "formats": list(formats),
        "plots": plots,
        "runs": {
            "found": len(store.runs) + len(store.unattributed) + store.filtered_out,
            "filtered_out_by_budget": store.filtered_out,
            "included": sorted(r.rel_path for r in store.runs if r.included),
            "excluded": [
                {"path": r.rel_path, "status": r.status, "reason": r.reason} for r in store.excluded()
            ],
        },
        "reference_points": {
            e.name: {
                "ref": None if e.ref is None else e.ref.tolist(),
                "derived": e.ref_derived,
                "source": e.ref_source,
            }
            for e in store.envs.values()
        },
        "files": [*out.files, "README.md"],
    }
    results.atomic_write_json(out.out_dir / MANIFEST, manifest)


def build_report(
    results_root: str | Path,
    out_dir: str | Path,
    *,
    reps: int = 50000,
    seed: int = 0,
    budget: str | None = None,
    allow_mixed: bool = False,
    formats: Sequence[str] = FORMATS,
    plots: bool = True,
) -> ReportSummary:
    """Builds the report of the store at ``results_root`` into ``out_dir``.

    Args:
        results_root: The results store.
        out_dir: Output folder (created; files of a previous build are replaced).
        reps: Bootstrap replicates of the aggregate intervals and the POI (50,000 for reported numbers).
        seed: Bootstrap seed.
        budget: Only runs whose manifest budget is this name.
        allow_mixed: Report each configuration of an (env, algo) as its own row instead of refusing.
        formats: Subset of ``("csv", "md", "tex")``; ``README.md`` and the manifest are always written.
        plots: Write the figures.

    Returns:
        A :class:`ReportSummary`.

    Raises:
        load.MixedRunsError: Mixed configurations without ``allow_mixed``.
        results.StoreError: ``results_root`` is not a directory.
        ValueError: Bad ``reps``, ``seed`` or ``formats``.
    """
    fmts = _check_args(reps, seed, formats)
    store = load.load_store(results_root, budget=budget, allow_mixed=allow_mixed)
    out = _Output(Path(out_dir), fmts)
    out.out_dir.mkdir(parents=True, exist_ok=True)
    intro = _summary_lines(store, reps=reps, seed=seed)
    notes = list(store.notes)
    if not store.data:
        body = [
            "No complete runs were found"
            + (f" for budget `{budget}`" if budget else "")
            + f" under `{store.root}`; there is nothing to report.",
            "",
        ]
        from morlbench.reports.tables import markdown_document

        tables = [_excluded_table(store)] if store.runs or store.unattributed else []
        if "csv" in fmts:
            out.text("tables/runs.csv", runs_csv(store, _Metrics({}, {})))
        readme = markdown_document("morlbench report", tables, intro + body)
        sections = _html_sections(store, _Tables([], [], excluded=tables[0] if tables else None), {}, notes)
        return _finish(
            out, store, readme, notes, sections, intro + body, reps=reps, seed=seed, plots=plots, empty=True
        )
    metric_frame = load.run_metric_frame(store)
    run_m = _Metrics.of(metric_frame, ("env", "label", "metric"))
    ed = _Metrics.of(load.ed_frame(store), ("env", "a", "b"))
    agg = compute_aggregate(store, run_m, reps=reps, seed=seed)
    tabs = _write_tables(out, store, run_m, ed, agg, reps=reps, seed=seed)
    figures: dict[str, str] = {}
    if plots:
        plot_notes, figures = _plots(store, load.curve_frame(store), agg, out)
        notes += plot_notes
    ctx = ExtraContext(out=out, store=store, metric_frame=metric_frame, reps=reps, seed=seed, plots=plots)
    extras = _extra_sections(ctx)
    for extra in extras:
        notes += extra.notes
    from morlbench.reports.tables import markdown_document

    readme = markdown_document("morlbench report", [*tabs.readme(), *(t for e in extras for t in e.tables)], intro)
    sections = _html_sections(store, tabs, figures, notes, extra=extras)
    return _finish(out, store, readme, notes, sections, intro, reps=reps, seed=seed, plots=plots, empty=False)


# ---------------------------------------------------------------------------- extra sections

#: Modules of ``morlbench.reports`` that add sections when the store holds their runs, in page order.
#: Each has ``sections(ctx: ExtraContext) -> list[ExtraSection]`` and returns ``[]`` when the store
#: holds nothing of its kind; it writes its files through ``ctx.out`` (``out.table(stem, csv, md, tex)``,
#: ``out.text(rel, text)``; figures under ``plots/`` when ``ctx.plots``, their paths added to
#: ``out.files``).
EXTRA_MODULES: tuple[str, ...] = ("fidelity", "paper", "zdist", "transfer")


@dataclass(frozen=True, slots=True)
class ExtraContext:
    """What an extra-section module gets: the output, the loaded store and the per-run metric frame
    (columns env, label, seed, metric, value, reason), the bootstrap settings, whether to plot."""

    out: Any
    store: Store
    metric_frame: pd.DataFrame
    reps: int
    seed: int
    plots: bool


@dataclass(frozen=True, slots=True)
class ExtraSection:
    """One extra section: its title, tables, figures (``(caption, relative PNG path)``), paragraphs and
    the notes it adds to the report's notes."""

    title: str
    tables: tuple[Table, ...] = ()
    figures: tuple[tuple[str, str], ...] = ()
    text: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()


def _extra_sections(ctx: ExtraContext) -> list[ExtraSection]:
    import importlib

    out: list[ExtraSection] = []
    for name in EXTRA_MODULES:
        module = importlib.import_module(f"morlbench.reports.{name}")
        out += module.sections(ctx)
    return out


@dataclass(slots=True)
class _Tables:
    """The display tables of a build, by kind (per-env lists in env order)."""

    per_env: list[Table]
    ed: list[Table]
    aggregate: Table | None = None
    poi: Table | None = None
    runtime: Table | None = None
    excluded: Table | None = None

    def readme(self) -> list[Table]:
        """Every table, in README order."""
        rest = [self.aggregate, self.poi, self.runtime, self.excluded]
        return [*self.per_env, *self.ed, *(t for t in rest if t is not None and (t is not self.excluded or t.rows))]


def _write_tables(
    out: _Output, store: Store, run_m: _Metrics, ed: _Metrics, agg: _Aggregate, *, reps: int, seed: int
) -> _Tables:
    from morlbench.reports.tables import latex_document, markdown_document

    per_env = [metrics_table(store, env, run_m, ed) for env in store.envs.values()]
    ed_tabs, ed_csv = ed_tables(store, ed)
    agg_tab, agg_csv, poi_tab, poi_csv = aggregate_tables(agg, reps=reps, seed=seed)
    run_tab, run_csv = runtime_table(store)
    groups = [
        ("metrics", "Final evaluation per env", per_env, metrics_csv(store, run_m, ed)),
        ("ed_matrix", "Pairwise expected dominance", ed_tabs, ed_csv),
        ("aggregate", "Aggregate normalised UT", [agg_tab], agg_csv),
        ("poi", "Probability of improvement", [poi_tab], poi_csv),
        ("runtime", "Wall-clock and throughput", [run_tab], run_csv),
    ]
    for stem, title, tabs, csv_text in groups:
        out.table(stem, csv_text, markdown_document(title, tabs), latex_document(tabs))
    if "csv" in out.formats:
        out.text("tables/runs.csv", runs_csv(store, run_m))
        out.text("tables/envs.csv", envs_csv(store))
        profile = profile_csv(agg)
        if profile is not None:
            out.text("tables/profiles.csv", profile)
    return _Tables(per_env, ed_tabs, agg_tab, poi_tab, run_tab, _excluded_table(store))


def _html_sections(
    store: Store,
    tabs: _Tables,
    figures: Mapping[str, str],
    notes: Sequence[str],
    extra: Sequence[ExtraSection] = (),
) -> list[Any]:
    """The page sections of ``index.html``: per env its tables and figures, then the aggregate, the POI, the
    runtime, the ``extra`` sections (fidelity, the paper's protocols), the excluded runs and the notes."""
    from morlbench.reports.html import Section, slug

    sections = []
    for k, env in enumerate(store.envs.values()):
        figs = [
            (caption, figures[key])
            for caption, key in (
                (f"{env.name}: final-evaluation returns and fronts", f"front:{env.name}"),
                (f"{env.name}: learning curves", f"curves:{env.name}"),
            )
            if key in figures
        ]
        env_tables = [tabs.per_env[k], *([tabs.ed[k]] if k < len(tabs.ed) else [])]
        sections.append(Section(f"env-{slug(env.name)}", f"{env.name}", env_tables, figs))
    if tabs.aggregate is not None:
        figs = [(c, figures[key]) for c, key in (("Aggregate interval estimates", "aggregate"),
                                                   ("Performance profiles", "profiles")) if key in figures]
        sections.append(Section("aggregate", "Aggregate normalised UT", [tabs.aggregate], figs))
    if tabs.poi is not None:
        figs = [("Probability-of-improvement matrix", figures["poi"])] if "poi" in figures else []
        sections.append(Section("poi", "Probability of improvement", [tabs.poi], figs))
    if tabs.runtime is not None:
        sections.append(Section("runtime", "Wall-clock and throughput", [tabs.runtime]))
    sections += [Section(slug(e.title), e.title, list(e.tables), list(e.figures), list(e.text)) for e in extra]
    if tabs.excluded is not None and tabs.excluded.rows:
        sections.append(Section("excluded", "Excluded runs", [tabs.excluded]))
    if notes:
        sections.append(Section("notes", "Notes", text=list(notes)))
    return sections


def _finish(
    out: _Output,
    store: Store,
    readme: str,
    notes: list[str],
    sections: Sequence[Any],
    intro: Sequence[str],
    *,
    reps: int,
    seed: int,
    plots: bool,
    empty: bool,
) -> ReportSummary:
    from morlbench.reports import html

    listed = [*out.files, html.INDEX, "README.md", MANIFEST]
    results.atomic_write_text(out.out_dir / html.INDEX, html.page("morlbench report", intro, sections, listed))
    out.files.append(html.INDEX)
    if notes:
        readme += "\n## Notes\n\n" + "".join(f"- {n}\n" for n in notes)
    readme += "\n## Files\n\n" + "".join(f"- `{f}`\n" for f in [*out.files, MANIFEST])
    results.atomic_write_text(out.out_dir / "README.md", readme)
    _clean_stale(out.out_dir, {*out.files, "README.md", MANIFEST})
    _write_manifest(out, store, reps=reps, seed=seed, formats=out.formats, plots=plots)
    excluded = len(store.excluded())
    return ReportSummary(
        out_dir=out.out_dir,
        runs_found=len(store.runs) + len(store.unattributed),
        runs_included=store.n_included,
        runs_excluded=excluded,
        envs=tuple(store.envs),
        files=(*out.files, "README.md", MANIFEST),
        notes=tuple(notes),
        empty=empty,
    )
