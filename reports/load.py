"""Store -> tidy per-run frames: which runs count, their final-evaluation metrics, ED pairs and curves.

A run counts only when its manifest says ``complete`` and its return table holds a full, finite final
evaluation; every other run (failed, diverged, interrupted, running, corrupt) is kept as a :class:`RunInfo`
with the reason, so the tables can list it instead of dropping it silently (docs/metrics.md).

Rows of a report are *labels*: the algorithm name, or ``algo@<config-hash>`` when runs of one (env, algo)
with different config hashes, budgets, Λ hashes or evaluation protocols are reported side by side
(``allow_mixed``); without ``allow_mixed`` such stores are refused (:class:`MixedRunsError`). Only complete
runs define a row's configuration: a run that is not complete (running, interrupted, failed, diverged)
joins the row of its configuration, or a row of its own when its (env, algo) has no complete run, and is
otherwise listed as unattributed; it never makes a store "mixed" and never creates an env (an env with
no included run is no task of the aggregate). Runs of a non-full evaluation protocol (``eval.protocol``
``smoke`` or ``custom`` in the manifest) carry it in their label, ``capql [smoke]``, so they are never
pooled with full-protocol runs. Label order: alphabetical, with the ``random`` baseline last.

Every metric of a run is computed once here (:func:`run_metric_frame`) and only aggregated afterwards.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from morlbench import metrics, results

#: The only status that enters an aggregate.
INCLUDED = "complete"
#: Per-run metrics of the final evaluation, in table order (``ed`` is pairwise: :func:`ed_frame`).
RUN_METRICS = ("ut", "hv", "cvar", "eum", "cardinality", "igd", "mul", "sparsity", "nu")
#: ED base algorithm (the paper's ED(ALG, MORL-FB)).
BASE_ALGO = "morl-fb"
#: Sorted after every other algorithm (a floor, not a contender).
LAST_ALGO = "random"
_REASON_CHARS = 160


class MixedRunsError(ValueError):
    """Runs of one (env, algo) differ in config hash, budget or Λ hash and pooling them was not allowed."""


#: Evaluation protocols a manifest's ``eval.protocol`` names; ``full`` is the benchmark's 500 λ × 5 episodes.
PROTOCOLS = ("full", "smoke", "custom")
FULL = "full"


def algo_of(label: str) -> str:
    """The algorithm of a row label (``capql@ab12 [smoke]`` -> ``capql``)."""
    return label.split(" [", 1)[0].split("@", 1)[0]


def protocol_of_label(label: str) -> str:
    """The evaluation protocol of a row label (``capql [smoke]`` -> ``smoke``; no suffix: ``full``)."""
    if label.endswith("]") and " [" in label:
        return label.rsplit(" [", 1)[1][:-1]
    return FULL


def protocol_of(manifest: dict[str, Any]) -> str:
    """A run's evaluation protocol: ``eval.protocol``; for manifests without it (runs stored before the key
    existed) ``full`` when the run evaluated 500 λ × 5 episodes, else ``custom``."""
    ev = manifest.get("eval") or {}
    given = ev.get("protocol")
    if given is not None:
        return str(given) if str(given) in PROTOCOLS else "custom"
    return FULL if ev.get("prefs") == 500 and ev.get("episodes") == 5 else "custom"


def protocol_label(label: str, protocol: str) -> str:
    """``label`` with a non-full protocol appended: ``capql [smoke]``."""
    return label if protocol == FULL else f"{label} [{protocol}]"


def label_sort_key(label: str) -> tuple[bool, str, str]:
    """Alphabetical by algorithm, ``random`` last, then by the full label."""
    base = algo_of(label)
    return (base == LAST_ALGO, base, label)


def short_reason(text: object) -> str:
    """One line of at most 160 characters."""
    line = " ".join(str(text).split())
    return line if len(line) <= _REASON_CHARS else line[: _REASON_CHARS - 1] + "…"


@dataclass(frozen=True, slots=True)
class RunInfo:
    """One run folder as the report sees it.

    ``status`` is the manifest status, or ``corrupt`` when the manifest or the return table cannot be
    used; ``reason`` says why a run is excluded (empty for included runs).
    """

    env: str
    algo: str
    label: str
    config_hash: str
    seed: int
    status: str
    reason: str
    rel_path: str
    manifest: dict[str, Any] | None = field(default=None, compare=False, repr=False)

    @property
    def included(self) -> bool:
        return self.status == INCLUDED


@dataclass(slots=True)
class RunData:
    """The final evaluation of an included run, and its learning-curve evaluations.

    ``prefs: ndarray[n, d]``, ``returns: ndarray[n, E, d]`` (undiscounted), ``pref_ids: ndarray[n]`` (rows of
    the env's Λ); ``curves`` holds ``(step, prefs[m, d], returns[m, E', d])`` in step order.
    """

    info: RunInfo
    prefs: np.ndarray
    returns: np.ndarray
    pref_ids: np.ndarray
    curves: list[tuple[int, np.ndarray, np.ndarray]]
    fronts: list[np.ndarray] | None = field(default=None, repr=False)

    def episode_fronts(self) -> list[np.ndarray]:
        """The non-dominated final returns of each episode (computed once; the front plots pool them)."""
        if self.fronts is None:
            self.fronts = [metrics.non_dominated(self.returns[:, i, :]) for i in range(self.returns.shape[1])]
        return self.fronts


@dataclass(slots=True)
class EnvInfo:
    """Per-env data taken from the manifests (reports never import the env specs)."""

    name: str
    reward_dim: int
    objectives: tuple[str, ...]
    ref: np.ndarray | None
    ref_source: str
    ref_derived: bool
    known_front: np.ndarray | None
    hv_scale: int
    ut_scale: int
    normalisation: dict[str, Any] | None
    seeds: tuple[int, ...]
    labels: tuple[str, ...]
    notes: list[str] = field(default_factory=list)


@dataclass(slots=True)
class Store:
    """What a report is built from."""

    root: Path
    runs: list[RunInfo]
    data: dict[tuple[str, str, int], RunData]
    envs: dict[str, EnvInfo]
    unattributed: list[RunInfo]
    filtered_out: int
    budget: str | None
    allow_mixed: bool
    notes: list[str] = field(default_factory=list)
    _index: dict[tuple[str, str, int], RunInfo] = field(default_factory=dict, repr=False)

    def runs_of(self, env: str, label: str) -> list[RunInfo]:
        return [r for r in self.runs if r.env == env and r.label == label]

    def run(self, env: str, label: str, seed: int) -> RunInfo | None:
        """The run of a row and seed, if the store has one."""
        if len(self._index) != len(self.runs):
            self._index = {(r.env, r.label, r.seed): r for r in self.runs}
        return self._index.get((env, label, seed))

    @property
    def n_included(self) -> int:
        return len(self.data)

    def excluded(self) -> list[RunInfo]:
        """Runs in no aggregate: the non-included runs of every row, then the unattributed runs."""
        return [r for r in self.runs if not r.included] + list(self.unattributed)


# ---------------------------------------------------------------------------- labels and mixing


GroupKey = tuple[str, str, str, str]


def _group_key(record: results.RunRecord) -> GroupKey:
    manifest = record.manifest or {}
    eval_info = manifest.get("eval") or {}
    return (
        record.config_hash,
        str(manifest.get("budget")),
        str(eval_info.get("prefs_hash")),
        protocol_of(manifest),
    )


def _is_complete(record: results.RunRecord) -> bool:
    return record.manifest is not None and str(record.manifest.get("status")) == INCLUDED


def _key_labels(algo: str, keys: list[GroupKey], given: dict[GroupKey, str] | None = None) -> dict[GroupKey, str]:
    """``algo@hash``, extended by ``:budget`` and ``:Λhash`` only where needed to tell keys apart, and by
    `` [protocol]`` for a non-full evaluation protocol.

    When every key carries a distinct label from its manifests (``morlbench run --label``, a sweep
    variant), rows are ``algo@label`` instead. A single key is just ``algo`` (with its protocol).
    """
    given = given or {}
    names = [given.get(k) for k in keys]
    if len(keys) == 1:
        return {keys[0]: protocol_label(algo, keys[0][3])}
    if all(names) and len(set(names)) == len(names):
        return {k: protocol_label(f"{algo}@{name}", k[3]) for k, name in zip(keys, names, strict=True)}
    out = {}
    for key in keys:
        same = [other for other in keys if other[3] == key[3]]  # the protocol suffix tells the others apart
        parts = [key[0]]
        if sum(1 for other in same if other[0] == key[0]) > 1:
            parts.append(key[1])
            if sum(1 for other in same if other[:2] == key[:2]) > 1:
                parts.append(key[2][:8])
        out[key] = protocol_label(f"{algo}@" + ":".join(parts), key[3])
    return out


def _describe_mix(env: str, algo: str, keys: list[GroupKey]) -> str:
    fields = []
    for i, name in enumerate(("config hashes", "budgets", "Λ hashes", "evaluation protocols")):
        values = sorted({k[i] for k in keys})
        if len(values) > 1:
            fields.append(f"{name} {', '.join(values)}")
    return f"{env}/{algo}: " + "; ".join(fields)


def assign_labels(
    records: Iterable[results.RunRecord], *, allow_mixed: bool
) -> tuple[list[tuple[results.RunRecord, str]], list[tuple[results.RunRecord, str]]]:
    """The row label of every record, and the records that belong to no row (with why).

    Only complete runs define the rows (configurations) of an (env, algo). A run that is not complete joins
    the row of its configuration; when its (env, algo) has no complete run it forms the row ``algo`` (with
    its protocol); otherwise it is unattributed. A record without a readable manifest joins the row of its
    path's config hash; it forms its own row when its (env, algo) has no complete run (or, with
    ``allow_mixed``, when no row has its hash), and is otherwise unattributed. Unattributed runs are listed
    in the excluded runs, in no cell.

    Raises:
        MixedRunsError: If the complete runs of an (env, algo) mix config hashes, budgets, Λ hashes or
            evaluation protocols and not ``allow_mixed``.
    """
    by_pair: dict[tuple[str, str], list[results.RunRecord]] = defaultdict(list)
    for record in records:
        by_pair[(record.env, record.algo)].append(record)
    labelled: list[tuple[results.RunRecord, str]] = []
    unattributed: list[tuple[results.RunRecord, str]] = []
    mixed: list[str] = []
    for (env, algo), recs in sorted(by_pair.items()):
        keys = sorted({_group_key(r) for r in recs if _is_complete(r)})
        if len(keys) > 1 and not allow_mixed:
            mixed.append(_describe_mix(env, algo, keys))
            continue
        given = {_group_key(r): str(r.manifest["label"]) for r in recs if _is_complete(r) and r.manifest.get("label")}
        names = _key_labels(algo, keys, given) if keys else {}
        for record in recs:
            if record.manifest is not None:
                key = _group_key(record)
                if key in names:
                    labelled.append((record, names[key]))
                elif not keys:
                    labelled.append((record, protocol_label(algo, key[3])))
                else:
                    unattributed.append((record, "no complete run has its configuration"))
                continue
            matches = sorted({names[k] for k in keys if k[0] == record.config_hash})
            if len(matches) == 1:
                labelled.append((record, matches[0]))
            elif not keys:
                labelled.append((record, algo))
            elif allow_mixed and not matches:
                labelled.append((record, f"{algo}@{record.config_hash}"))
            else:
                unattributed.append((record, "its config hash matches no row"))
    if mixed:
        raise MixedRunsError(
            "complete runs that must not be pooled (different configs, budgets, preference sets or evaluation "
            "protocols): "
            + " | ".join(mixed)
            + ". Pass --allow-mixed to report each configuration as its own row (algo@hash), "
            "or --budget NAME to keep one budget."
        )
    return labelled, unattributed


# ---------------------------------------------------------------------------- runs


def status_reason(manifest: dict[str, Any]) -> str:
    """Why a non-complete run is excluded, from its manifest."""
    status = str(manifest.get("status"))
    error = manifest.get("error")
    if status == "failed":
        text = str(error) if error else f"exit code {manifest.get('exit_code')}"
        return short_reason(f"failed: {text}")
    if status == "diverged":
        text = f"diverged at step {manifest.get('diverged_at')}"
        return short_reason(f"{text}: {error}" if error else text)
    steps, total = manifest.get("env_steps"), manifest.get("total_steps")
    progress = f" at env step {steps} of {total}" if steps is not None and total is not None else ""
    return short_reason(f"{status}{progress}")


Evaluation = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(slots=True)
class _Table:
    """The columns of a return table the report reads, as numpy arrays (one conversion per run)."""

    phase: np.ndarray
    step: np.ndarray
    pref_id: np.ndarray
    episode: np.ndarray
    lam: np.ndarray
    g: np.ndarray

    @classmethod
    def of(cls, frame: pd.DataFrame) -> _Table:
        d = results.reward_dim_of(frame)
        return cls(
            frame["phase"].to_numpy(),
            frame["step"].to_numpy(dtype=np.int64),
            frame["pref_id"].to_numpy(dtype=np.int64),
            frame["episode"].to_numpy(dtype=np.int64),
            frame[[f"lambda_{k + 1}" for k in range(d)]].to_numpy(dtype=np.float64),
            frame[[f"G_{k + 1}" for k in range(d)]].to_numpy(dtype=np.float64),
        )


def _evaluations(table: _Table, phase: str) -> dict[int, Evaluation | None]:
    """Every ``phase`` evaluation of a return table, by step: ``(prefs[n, d], returns[n, E, d], pref_ids[n])``.

    The arrays :func:`morlbench.results.phase_arrays` gives for each step (rows sorted by λ then episode,
    the preferences from the first episode's rows), from one sort of the table's numpy columns instead of
    one filtered frame per step; a step whose rows are not a full (λ × episode) grid maps to None.
    """
    rows = np.flatnonzero(table.phase == phase)
    steps, pref_id, episode = table.step[rows], table.pref_id[rows], table.episode[rows]
    order = np.lexsort((episode, pref_id, steps))
    rows, steps, pref_id, episode = rows[order], steps[order], pref_id[order], episode[order]
    d = table.g.shape[1]
    out: dict[int, Evaluation | None] = {}
    bounds = np.flatnonzero(np.diff(steps)) + 1
    for start, stop in zip([0, *bounds], [*bounds, len(steps)], strict=True):
        if start == stop:
            continue
        ids, eps = np.unique(pref_id[start:stop]), np.unique(episode[start:stop])
        if stop - start != len(ids) * len(eps):
            out[int(steps[start])] = None
            continue
        first = rows[start + np.flatnonzero(episode[start:stop] == eps[0])]
        g = table.g[rows[start:stop]].reshape(len(ids), len(eps), d)
        out[int(steps[start])] = (table.lam[first], g, ids)
    return out


def _curves(table: _Table) -> tuple[list[tuple[int, np.ndarray, np.ndarray]], str]:
    out: list[tuple[int, np.ndarray, np.ndarray]] = []
    bad: list[int] = []
    for step, evaluation in sorted(_evaluations(table, "curve").items()):
        if evaluation is not None and np.all(np.isfinite(evaluation[1])):
            out.append((step, evaluation[0], evaluation[1]))
        else:
            bad.append(step)
    note = f"curve evaluations skipped (incomplete or non-finite) at steps {bad}" if bad else ""
    return out, note


def _final(table: _Table) -> Evaluation:
    """The last final evaluation (as :func:`morlbench.results.final_arrays`)."""
    finals = _evaluations(table, "final")
    if not finals:
        raise results.StoreError("no final evaluation rows")
    step = max(finals)
    evaluation = finals[step]
    if evaluation is None:
        raise results.StoreError(f"final evaluation at step {step} is not a full (λ × episode) grid")
    return evaluation


def _load_run(record: results.RunRecord, info: RunInfo) -> tuple[RunInfo, RunData | None, str]:
    """The run's final status and data; corrupt tables become status ``corrupt`` (never an exception)."""
    if record.manifest is None:
        reason = short_reason(
            f"corrupt manifest: {str(record.error).replace(str(record.path), info.rel_path)}"
        )
        return _with(info, "corrupt", reason), None, ""
    status = str(record.manifest["status"])
    if status != INCLUDED:
        return _with(info, status, status_reason(record.manifest)), None, ""
    try:
        table = _Table.of(results.load_returns(record.path))
        prefs, g, ids = _final(table)
    except results.StoreError as err:
        reason = short_reason(f"corrupt returns: {str(err).replace(str(record.path), info.rel_path)}")
        return _with(info, "corrupt", reason), None, ""
    if not (np.all(np.isfinite(g)) and np.all(np.isfinite(prefs))):
        return _with(info, "corrupt", "corrupt returns: non-finite final returns"), None, ""
    declared = record.manifest.get("reward_dim")
    if declared is not None and int(declared) != g.shape[2]:
        reason = f"corrupt returns: {g.shape[2]} objectives, manifest says {declared}"
        return _with(info, "corrupt", reason), None, ""
    curves, note = _curves(table)
    return info, RunData(info, prefs, g, ids, curves), note


def _with(info: RunInfo, status: str, reason: str) -> RunInfo:
    return RunInfo(
        info.env,
        info.algo,
        info.label,
        info.config_hash,
        info.seed,
        status,
        reason,
        info.rel_path,
        info.manifest,
    )


def _unattributed(info: RunInfo, why: str) -> RunInfo:
    detail = info.reason or info.status
    return _with(info, info.status, short_reason(f"not attributed to a row: {why} ({detail})"))


def _info(record: results.RunRecord, label: str, root: Path) -> RunInfo:
    rel = record.path.relative_to(root).as_posix() if record.path.is_relative_to(root) else str(record.path)
    status = "corrupt" if record.manifest is None else str(record.manifest["status"])
    return RunInfo(
        record.env, record.algo, label, record.config_hash, record.seed, status, "", rel, record.manifest
    )


# ---------------------------------------------------------------------------- envs


def derive_ref(points: np.ndarray) -> np.ndarray:
    """Reference point below every point: per objective ``min − 1%·range − 1e-9·max(1, |min|)``.

    Args:
        points: ``ndarray[m, d]``, all stored final returns of one env.
    """
    low, high = points.min(axis=0), points.max(axis=0)
    return low - 0.01 * (high - low) - 1e-9 * np.maximum(1.0, np.abs(low))


def _env_info(name: str, runs: list[RunInfo], data: list[RunData]) -> EnvInfo:
    manifests = [r.manifest for r in runs if r.included and r.manifest is not None]
    manifests += [r.manifest for r in runs if not r.included and r.manifest is not None]
    first: dict[str, Any] = manifests[0] if manifests else {}
    env_data = first.get("env_data") or {}
    notes = []
    signature = [first.get("ref_point"), first.get("env_data")]
    if any([m.get("ref_point"), m.get("env_data")] != signature for m in manifests):
        src = next(r.rel_path for r in runs if r.manifest is first)
        notes.append(f"runs of {name} disagree on the reference point or env data; used those of {src}")
    dim = int(first.get("reward_dim") or (data[0].returns.shape[2] if data else 0))
    ref, derived = first.get("ref_point"), False
    source = str(first.get("ref_point_source") or "manifest")
    if ref is not None:
        ref = np.asarray(ref, dtype=np.float64)
    elif data:
        ref = derive_ref(np.concatenate([d.returns.reshape(-1, d.returns.shape[2]) for d in data]))
        derived = True
        source = "derived from the stored final returns of all included runs (min − 1% of range − 1e-9)"
    front = env_data.get("known_front")
    labels = sorted({r.label for r in runs}, key=label_sort_key)
    return EnvInfo(
        name=name,
        reward_dim=dim,
        objectives=tuple(first.get("objectives") or (f"objective {k + 1}" for k in range(dim))),
        ref=ref,
        ref_source=source,
        ref_derived=derived,
        known_front=None if front is None else np.asarray(front, dtype=np.float64).reshape(-1, dim),
        hv_scale=int(env_data.get("hv_scale") or 0),
        ut_scale=int(env_data.get("ut_scale") or 0),
        normalisation=env_data.get("normalisation"),
        seeds=tuple(sorted({r.seed for r in runs})),
        labels=tuple(labels),
        notes=notes,
    )


# ---------------------------------------------------------------------------- the store


def load_store(root: str | Path, *, budget: str | None = None, allow_mixed: bool = False) -> Store:
    """Reads every run folder under ``root``.

    Args:
        root: Results root.
        budget: Keep only runs whose manifest budget is this name (runs without a readable manifest stay).
        allow_mixed: Report each (config hash, budget, Λ hash, protocol) of an (env, algo) as its own row.

    Raises:
        MixedRunsError: See :func:`assign_labels`.
        results.StoreError: If ``root`` exists but is not a directory.
    """
    root = Path(root)
    kept, filtered = [], 0
    for record in results.iter_runs(root):
        if (
            budget is not None
            and record.manifest is not None
            and str(record.manifest.get("budget")) != budget
        ):
            filtered += 1
            continue
        kept.append(record)
    labelled, loose = assign_labels(kept, allow_mixed=allow_mixed)
    # A complete run goes first, so it keeps its row and seed when another run claims the same.
    labelled.sort(
        key=lambda item: (
            item[0].env,
            label_sort_key(item[1]),
            item[0].seed,
            not _is_complete(item[0]),
            str(item[0].path),
        )
    )
    runs: list[RunInfo] = []
    data: dict[tuple[str, str, int], RunData] = {}
    unattributed = [_unattributed(_load_run(r, _info(r, r.algo, root))[0], why) for r, why in loose]
    notes: list[str] = []
    seen: set[tuple[str, str, int]] = set()
    for record, label in labelled:
        info, run_data, note = _load_run(record, _info(record, label, root))
        key = (info.env, info.label, info.seed)
        if key in seen:
            unattributed.append(_unattributed(info, "another run has the same row and seed"))
            continue
        seen.add(key)
        runs.append(info)
        if run_data is not None:
            data[key] = run_data
        if note:
            notes.append(f"{info.rel_path}: {note}")
    envs = {}
    # An env is reported (and is a task of the aggregate) only when it has an included run; runs of other
    # envs are listed with the excluded runs.
    for name in sorted({e for e, _, _ in data}):
        env_runs = [r for r in runs if r.env == name]
        env_data = [d for (e, _, _), d in data.items() if e == name]
        envs[name] = _env_info(name, env_runs, env_data)
    return Store(root, runs, data, envs, unattributed, filtered, budget, allow_mixed, notes)


# ---------------------------------------------------------------------------- per-run frames


def _safe(fn: Callable[[], float]) -> tuple[float, str]:
    try:
        value = float(fn())
    except (ValueError, IndexError, KeyError, TypeError) as err:
        return math.nan, short_reason(f"{type(err).__name__}: {err}")
    if not math.isfinite(value):
        return math.nan, "non-finite value"
    return value, ""


def _normalised(run: RunData, norm: dict[str, Any]) -> float:
    low = np.asarray(norm["low"], dtype=np.float64)
    high = np.asarray(norm["high"], dtype=np.float64)
    if run.pref_ids.max() >= min(low.size, high.size):
        raise ValueError(
            f"normalisation data cover {min(low.size, high.size)} preferences; "
            f"the run evaluated pref_id {int(run.pref_ids.max())}"
        )
    return metrics.normalised_utility(run.returns, run.prefs, low[run.pref_ids], high[run.pref_ids])


def run_metrics(run: RunData, env: EnvInfo) -> dict[str, tuple[float, str]]:
    """``{metric: (value, reason)}`` of one run's final evaluation; NaN with a reason where not computable.

    IGD and MUL appear only for envs with a known front, normalised UT (``nu``) only for envs with
    normalisation data.
    """
    g, lam = run.returns, run.prefs
    ref = env.ref
    run.episode_fronts()  # the metrics below find these fronts in morlbench.metrics' cache
    out = {
        "ut": _safe(lambda: metrics.utility(g, lam)),
        "hv": (math.nan, "no reference point") if ref is None else _safe(lambda: metrics.hypervolume(g, ref)),
        "cvar": _safe(lambda: metrics.cvar(g, lam, alpha=0.1)),
        "eum": _safe(lambda: metrics.eum(g, lam)),
        "cardinality": _safe(lambda: metrics.cardinality(g)),
    }
    if env.known_front is not None:
        front = env.known_front
        out["igd"] = _safe(lambda: metrics.igd(g, front))
        out["mul"] = _safe(lambda: metrics.mul(g, lam, front))
    out["sparsity"] = (
        (math.nan, "no reference point") if ref is None else _safe(lambda: metrics.sparsity(g, ref))
    )
    if env.normalisation is not None:
        norm = env.normalisation
        out["nu"] = _safe(lambda: _normalised(run, norm))
    return out


def run_metric_frame(store: Store) -> pd.DataFrame:
    """Tidy per-run metrics: columns env, label, seed, metric, value, reason (one row per run × metric)."""
    rows = []
    for (env, label, seed), run in store.data.items():
        for metric, (value, reason) in run_metrics(run, store.envs[env]).items():
            rows.append((env, label, seed, metric, value, reason))
    return pd.DataFrame(rows, columns=["env", "label", "seed", "metric", "value", "reason"])


def ed_frame(store: Store) -> pd.DataFrame:
    """ED(A, B) per matched seed: columns env, a, b, seed, value, reason.

    A row exists for every seed where both runs are included; ``value`` is NaN (with a reason) when their
    preference sets or episode counts differ.
    """
    from morlbench.metrics.indicators import dominance_fraction

    utilities: dict[tuple[str, str, int], tuple[np.ndarray | None, str]] = {}

    def scalarised(key: tuple[str, str, int], run: RunData) -> tuple[np.ndarray | None, str]:
        # Each run is scalarised once for all its pairs (ED = dominance_fraction of the two scalarisations).
        if key not in utilities:
            try:
                utilities[key] = (metrics.scalarise(run.returns, run.prefs), "")
            except (ValueError, IndexError, KeyError, TypeError) as err:
                utilities[key] = (None, short_reason(f"{type(err).__name__}: {err}"))
        return utilities[key]

    rows = []
    for name, env in store.envs.items():
        for a in env.labels:
            for b in env.labels:
                if a == b:
                    continue
                for seed in env.seeds:
                    ra, rb = store.data.get((name, a, seed)), store.data.get((name, b, seed))
                    if ra is None or rb is None:
                        continue
                    if ra.returns.shape != rb.returns.shape or not np.array_equal(ra.prefs, rb.prefs):
                        rows.append((name, a, b, seed, math.nan, "different preference sets or episodes"))
                        continue
                    (ua, why_a), (ub, why_b) = scalarised((name, a, seed), ra), scalarised((name, b, seed), rb)
                    if ua is None or ub is None:
                        rows.append((name, a, b, seed, math.nan, why_a or why_b))
                        continue
                    value, reason = _safe(partial(dominance_fraction, ua, ub))
                    rows.append((name, a, b, seed, value, reason))
    return pd.DataFrame(rows, columns=["env", "a", "b", "seed", "value", "reason"])


def curve_frame(store: Store) -> pd.DataFrame:
    """Learning curves: columns env, label, seed, step, ut, hv (HV NaN without a reference point)."""
    rows = []
    for (name, label, seed), run in store.data.items():
        ref = store.envs[name].ref
        for step, prefs, g in run.curves:
            ut, _ = _safe(partial(metrics.utility, g, prefs))
            hv = math.nan if ref is None else _safe(partial(metrics.hypervolume, g, ref))[0]
            rows.append((name, label, seed, step, ut, hv))
    return pd.DataFrame(rows, columns=["env", "label", "seed", "step", "ut", "hv"])
