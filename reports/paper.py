"""The report's paper sections: the MORL-FB paper's tables laid out as the paper lays them out, with the
paper's own numbers as a reference column.

Built from the store alone (manifests and return tables); a section exists only when the store holds its
runs. Rows are the store's row labels (:mod:`morlbench.reports.load`). Which table a row belongs to is read
from its runs' stored config (the switch a named sweep sets), so a run made by hand with the same
``--set`` lands in the same table:

- **main tables** (``tab:continuous``, ``tab:discrete``): rows with none of the switches below, on the envs
  of the paper's table; UT / HV / ED(·, MORL-FB) at the paper's display factors, ours as mean ± std over
  seeds beside the paper's printed value (Deep Sea Treasure and Fruit Tree add the known front's optimum
  beside the paper's "Optimal" column);
- **constrained preferences** (``tab:continuous_constraint``): ``train_prefs = "constrained"`` (morl-fb,
  pd-morl) or ``pref_sampler = "constrained"`` (q-pensieve); ED against the constrained MORL-FB row, and
  the UT of the same algorithm trained on uniform preferences where the store has it;
- **Tchebycheff** (``tab:stch``): morl-fb rows with ``scalarization = "tchebycheff"`` beside the linear rows;
- **stochastic rewards** (``fig:MORLFB_noise``): morl-fb rows by ``reward_noise_std`` σ (σ = 0: the linear,
  uniform default), with a plot of UT and HV against σ; the paper prints no numbers for this figure;
- **backward input** (``fig:state_action``): morl-fb rows with B(s′) and B(s, a); no printed numbers either;
- **ablations** (``tab:ablation_z_lambda_reward``, ``tab:ablation_loss``, ``tab:Q_coeff``,
  ``tab:ablation_z_dim``, ``tab:MORL_ablation_bar``): morl-fb rows matched to a paper entry by their sweep
  label (``sweeps/ablations.toml``: ``q_loss_coef=0.5``, ``z_dim=150``…) or, without one, by the switch
  their config sets (``z_sampling = "gaussian"``, ``q_loss = "pseudo"`` / ``"none"``, ``measure_loss =
  false``); a row matching several entries (a default-valued variant shares the default's run) gets a line
  per entry;
- **CVaR@0.1** (``tab:cvar``) and **wall-clock per 100k env steps** (``tab:time_comparison``) of the main
  rows, per env, beside the paper's numbers (CVaR for HalfCheetah2d and Walker2d; the paper's times are one
  number per algorithm on its own hardware, so they compare only in order of magnitude).

The paper's numbers live in ``reports/data/paper_tables.json`` (transcribed from the paper's LaTeX, each
under its table label, in the displayed units); the CSV files hold raw values, the paper's multiplied by
its display factor. Rows of a non-full evaluation protocol (``[smoke]``) are never comparable with the
paper's numbers; the section notes say so.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from typing import Any

import numpy as np

from morlbench.reports import load
from morlbench.reports.load import Store
from morlbench.reports.tables import Column, Stat, Table, seed_stat, write_csv

DATA_FILE = "paper_tables.json"
CONTINUOUS, DISCRETE, CONSTRAINED, STCH = "tab:continuous", "tab:discrete", "tab:continuous_constraint", "tab:stch"
ABLATION_TABLES = ("tab:ablation_z_lambda_reward", "tab:ablation_loss", "tab:Q_coeff", "tab:ablation_z_dim",
                   "tab:MORL_ablation_bar")
#: The config switch of each morl-fb ablation, as the paper names the entry.
_ABLATION_SWITCHES = (("z_sampling", "gaussian", "no-pg-explore"), ("q_loss", "pseudo", "pseudo-q-loss"),
                      ("q_loss", "none", "no-q-loss"), ("measure_loss", False, "no-measure-loss"))
_PROTOCOL_NOTE = ("Rows of a non-full evaluation protocol ([smoke], [custom]) or another budget than the paper's "
                  "(3M env steps MuJoCo, 1M discrete) are not comparable with the paper's numbers.")


@cache
def paper_data() -> dict[str, Any]:
    """The transcribed tables (``reports/data/paper_tables.json``)."""
    return json.loads(resources.files("morlbench.reports").joinpath("data", DATA_FILE).read_text("utf-8"))


def paper_table(label: str) -> dict[str, Any]:
    return paper_data()["tables"][label]


def paper_name(algo: str) -> str:
    return paper_data()["algo_names"].get(algo, algo)


# ---------------------------------------------------------------------------- rows


@dataclass(frozen=True, slots=True)
class Row:
    """One report row (env, store label) with what the paper sections need from its included runs."""

    env: str
    label: str
    algo: str
    config: Mapping[str, Any]
    tags: frozenset[str]
    seeds: tuple[int, ...]
    switches: Mapping[str, Any] = field(default_factory=dict)

    @property
    def main(self) -> bool:
        """No switch of a special protocol: a row of the main tables."""
        return not self.switches


def switches(algo: str, cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The special-protocol switches a stored config sets (empty for the main tables)."""
    out: dict[str, Any] = {}
    if cfg.get("train_prefs") == "constrained" or (algo == "q-pensieve" and cfg.get("pref_sampler") == "constrained"):
        out["constrained"] = True
    if cfg.get("scalarization", "linear") != "linear":
        out["scalarization"] = cfg["scalarization"]
    if float(cfg.get("reward_noise_std") or 0.0) > 0.0:
        out["reward_noise_std"] = float(cfg["reward_noise_std"])
    if cfg.get("backward_input", "s") != "s":
        out["backward_input"] = cfg["backward_input"]
    if algo == load.BASE_ALGO:
        for key, value, name in _ABLATION_SWITCHES:
            if key in cfg and cfg[key] == value:
                out["ablation"] = name
    return out


def rows(store: Store) -> list[Row]:
    """Every row with an included run, in env then label order."""
    out = []
    for env in store.envs.values():
        for label in env.labels:
            runs = [r for r in store.runs_of(env.name, label) if r.included and r.manifest]
            if not runs:
                continue
            cfg = runs[0].manifest.get("config") or {}
            tags: set[str] = set()
            for run in runs:
                if run.manifest.get("label"):
                    tags.update(str(run.manifest["label"]).split("+"))
            algo = load.algo_of(label)
            out.append(Row(env.name, label, algo, cfg, frozenset(tags), env.seeds, switches(algo, cfg)))
    return out


class _Values:
    """Per-run metric values of the store (``ctx.metric_frame``), and ED of row pairs computed on demand."""

    def __init__(self, store: Store, frame: Any) -> None:
        self.store = store
        self.values: dict[tuple[str, str, str], dict[int, float]] = {}
        for rec in frame.itertuples(index=False):
            self.values.setdefault((rec.env, rec.label, rec.metric), {})[int(rec.seed)] = float(rec.value)

    def stat(self, row: Row, metric: str) -> Stat:
        return seed_stat(self.values.get((row.env, row.label, metric), {}), row.seeds)

    def ed(self, row: Row, base: Row) -> Stat:
        """ED(row, base) per matched seed (ties count for the row), as the main report computes it."""
        from morlbench import metrics
        from morlbench.metrics.indicators import dominance_fraction

        per_seed = {}
        for seed in row.seeds:
            a = self.store.data.get((row.env, row.label, seed))
            b = self.store.data.get((base.env, base.label, seed))
            if a is None or b is None or a.returns.shape != b.returns.shape or not np.array_equal(a.prefs, b.prefs):
                continue
            per_seed[seed] = float(dominance_fraction(metrics.scalarise(a.returns, a.prefs),
                                                      metrics.scalarise(b.returns, b.prefs)))
        return seed_stat(per_seed, row.seeds)


def _printed(cell: Sequence[float] | None) -> str | None:
    """A paper cell as printed: ``7.69 ± 0.08`` (or one number)."""
    if not cell:
        return None
    return f"{cell[0]:.2f}" if len(cell) == 1 else f"{cell[0]:.2f} ± {cell[1]:.2f}"


def _raw(cell: Sequence[float] | None, scale: int) -> tuple[float | None, float | None]:
    if not cell:
        return None, None
    return cell[0] * 10.0**scale, (cell[1] * 10.0**scale if len(cell) > 1 else None)


def _order(algos: Sequence[str]) -> Any:
    """Sort key: the paper's column order first, then the store's label order."""
    position = {a: i for i, a in enumerate(algos)}
    return lambda r: (position.get(r.algo, len(position)), load.label_sort_key(r.label))


def _table_out(out: Any, stem: str, title: str, tables: Sequence[Table], header: Sequence[str],
               records: list[list[Any]]) -> None:
    from morlbench.reports.tables import latex_document, markdown_document

    out.table(stem, write_csv(header, records), markdown_document(title, tables), latex_document(tables))


def _stat_cols(records: list[Any], stat: Stat) -> list[Any]:
    return [*records, stat.mean, stat.std, stat.n, stat.total]


# ---------------------------------------------------------------------------- main tables and constrained


def _ut_hv_ed_table(
    title: str, label: str, env: str, rows_: Sequence[Row], ref: Mapping[str, Any], values: _Values,
    base: Row | None, paper_key: Any, extra: Sequence[tuple[str, Any]] = (),
) -> tuple[Table, list[list[Any]]]:
    """UT / HV / ED with the paper's factors and a paper column each; ``paper_key(row)`` names its paper cell."""
    scale = ref["scale"]
    cells = ref["cells"]
    base_name = base.label if base is not None else "morl-fb"
    cols = [Column("Row", align="l"), Column("paper column", align="l"),
            Column("UT", scale=scale["ut"]), Column("UT paper", scale=scale["ut"]),
            Column("HV", scale=scale["hv"]), Column("HV paper", scale=scale["hv"]),
            Column(f"ED(·, {base_name})"), Column("ED paper")]
    cols += [Column(name, scale=scale["ut"]) for name, _ in extra]
    body, records = [], []
    for row in rows_:
        key = paper_key(row)
        paper = cells.get(key, {}) if key else {}
        ed = None if base is None or row.label == base.label else values.ed(row, base)
        ut, hv = values.stat(row, "ut"), values.stat(row, "hv")
        line: list[Any] = [row.label, paper_name(key) if paper else "–", ut, _printed(paper.get("ut")), hv,
                           _printed(paper.get("hv")), ed, _printed(paper.get("ed"))]
        line += [fn(row) for _, fn in extra]
        body.append(line)
        triples = (("ut", ut, scale["ut"]), ("hv", hv, scale["hv"]), ("ed", ed, 0))
        for metric, stat, k in triples:
            cell = paper.get(metric)
            pm, ps = _raw(cell, k)
            st = stat or Stat(None, None, 0, len(row.seeds))
            records.append([*_stat_cols([label, env, row.label, key or "", metric], st), pm, ps])
    notes = ["Ours: mean ± std over seeds of the final evaluation (n/N seeds included); paper: the value printed in "
             f"{label}, at the same display factor. ED(·, {base_name}) is ED(row, MORL-FB) on matched seeds, as the "
             "paper's ED rows.", _PROTOCOL_NOTE]
    return Table(title, cols, body, notes, label=f"tab:morlbench-paper-{label.split(':', 1)[1]}-{env}"), records


_HEADER = ["paper_table", "env", "row", "paper_entry", "metric", "mean", "std", "n", "N", "paper_mean", "paper_std"]


def _unique(candidates: Sequence[Row]) -> Row | None:
    return candidates[0] if len(candidates) == 1 else None


def main_tables(store: Store, all_rows: Sequence[Row], values: _Values, label: str) -> tuple[list[Table], list]:
    ref = paper_table(label)
    tables, records = [], []
    algos = list(next(iter(ref["envs"].values()))["cells"])
    for env, env_ref in ref["envs"].items():
        env_rows = sorted([r for r in all_rows if r.env == env and r.main], key=_order(algos))
        if not env_rows:
            continue
        base = _unique([r for r in env_rows if r.algo == load.BASE_ALGO])
        table, recs = _ut_hv_ed_table(f"{env}: {label} (the paper's main table)", label, env, env_rows, env_ref,
                                      values, base, lambda r, ref_=env_ref: r.algo if r.algo in ref_["cells"] else None)
        present = {r.algo for r in env_rows}
        for algo in algos:
            paper = env_ref["cells"].get(algo)
            if algo not in present and paper and algo != "optimal":
                table.rows.append([f"({paper_name(algo)}: no runs)", paper_name(algo), None, _printed(paper.get("ut")),
                                   None, _printed(paper.get("hv")), None, _printed(paper.get("ed"))])
        if "optimal" in env_ref:
            opt = _optimum(store, env)
            table.rows.append(["optimum (known front)", "Optimal", opt[0], _printed([env_ref["optimal"]["ut"]]),
                               opt[1], _printed([env_ref["optimal"]["hv"]]), None, None])
            table.notes.append("optimum (known front): UT = mean over the evaluation λ of max_f λᵀf over the env's "
                               "known Pareto front, HV = the front's hypervolume at the env's reference point; the "
                               "paper's Optimal column is its 500-λ estimate.")
        if base is None:
            table.notes.append(f"No single main {load.BASE_ALGO} row on {env}: the ED column is blank.")
        tables.append(table)
        records += recs
    return tables, records


def _optimum(store: Store, env: str) -> tuple[float | None, float | None]:
    from morlbench import metrics

    info = store.envs[env]
    front = info.known_front
    run = next((d for (e, _, _), d in store.data.items() if e == env), None)
    if front is None or run is None:
        return None, None
    ut = float(np.mean(np.max(run.prefs @ front.T, axis=1)))
    hv = None if info.ref is None else float(metrics.hypervolume(front.reshape(-1, 1, front.shape[1]), info.ref))
    return ut, hv


def constrained_tables(all_rows: Sequence[Row], values: _Values) -> tuple[list[Table], list]:
    ref = paper_table(CONSTRAINED)
    tables, records = [], []
    algos = ["pd-morl", "q-pensieve", "morl-fb"]
    for env in sorted({r.env for r in all_rows if r.switches.get("constrained")}):
        env_rows = sorted([r for r in all_rows if r.env == env and r.switches == {"constrained": True}],
                          key=_order(algos))
        if not env_rows:
            continue
        env_ref = ref["envs"].get(env, {"scale": paper_table(CONTINUOUS)["envs"].get(env, {}).get(
            "scale", {"ut": 0, "hv": 0}), "cells": {}})
        base = _unique([r for r in env_rows if r.algo == load.BASE_ALGO])
        uniform = {r.algo: r for r in all_rows if r.env == env and r.main}

        def unconstrained(row: Row, uniform: Mapping[str, Row] = uniform) -> Stat | None:
            other = uniform.get(row.algo)
            return None if other is None else values.stat(other, "ut")

        table, recs = _ut_hv_ed_table(
            f"{env}: {CONSTRAINED} (training on the basis vectors and the uniform preference)", CONSTRAINED, env,
            env_rows, env_ref, values, base, lambda r, ref_=env_ref: r.algo if r.algo in ref_["cells"] else None,
            extra=(("UT, uniform training", unconstrained),))
        table.notes.append("UT, uniform training: the same algorithm's main row on this env (trained on all of the "
                           "simplex), where the store has one; the paper compares with its main table.")
        tables.append(table)
        records += recs
    return tables, records


# ---------------------------------------------------------------------------- morl-fb variants


def _variant_table(title: str, label: str, all_rows: Sequence[Row], values: _Values, keep: Any, describe: Any,
                   paper_key: Any, what: str) -> tuple[list[Table], list]:
    """One table of morl-fb rows selected by ``keep``: Env, Row, ``what``, UT / HV (paper where printed)."""
    chosen = [r for r in all_rows if r.algo == load.BASE_ALGO and keep(r)]
    if not chosen:
        return [], []
    body, records = [], []
    ref_tables = [label] if isinstance(label, str) else list(label)
    for row in sorted(chosen, key=lambda r: (r.env, describe(r), load.label_sort_key(r.label))):
        entries = paper_key(row) or [(None, None)]
        for table_label, key in entries:
            env_ref = paper_table(table_label)["envs"].get(row.env) if table_label else None
            paper = (env_ref or {}).get("cells", {}).get(key, {}) if key else {}
            scale = (env_ref or {}).get("scale") or _scale_of(row.env)
            ut, hv = values.stat(row, "ut"), values.stat(row, "hv")
            body.append([row.env, row.label, describe(row), table_label if paper else "–",
                         ut, _scaled_text(paper.get("ut"), scale["ut"]),
                         hv, _scaled_text(paper.get("hv"), scale["hv"])])
            for metric, st, k in (("ut", ut, scale["ut"]), ("hv", hv, scale["hv"])):
                records.append(_stat_cols([table_label or "", row.env, row.label, key or describe(row), metric], st)
                               + list(_raw(paper.get(metric), k)))
    cols = [Column("Env", align="l"), Column("Row", align="l"), Column(what, align="l"),
            Column("paper table", align="l"), Column("UT"), Column("UT paper"), Column("HV"), Column("HV paper")]
    notes = ["Ours: mean ± std over seeds, raw values; paper: its printed value with its display factor, e.g. "
             "7.69 ×10³ (tables: " + ", ".join(ref_tables) + ").", _PROTOCOL_NOTE]
    return [Table(title, cols, body, notes, label=f"tab:morlbench-paper-{ref_tables[0].split(':', 1)[1]}")], records


def _scale_of(env: str) -> dict[str, int]:
    for label in (CONTINUOUS, DISCRETE):
        envs = paper_table(label)["envs"]
        if env in envs:
            return dict(envs[env]["scale"])
    return {"ut": 0, "hv": 0}


def _scaled_text(cell: Sequence[float] | None, scale: int) -> str | None:
    text = _printed(cell)
    if text is None or not scale:
        return text
    from morlbench.reports.tables import times_ten

    return f"{text} {times_ten(scale)}"


def _only(row: Row, *keys: str) -> bool:
    return set(row.switches) <= set(keys)


def tchebycheff_tables(all_rows: Sequence[Row], values: _Values) -> tuple[list[Table], list]:
    envs = {r.env for r in all_rows if r.algo == load.BASE_ALGO and "scalarization" in r.switches}
    if not envs:
        return [], []

    def describe(r: Row) -> str:
        if "scalarization" not in r.switches:
            return "linear"
        ref = r.config.get("tch_ref") or []
        return f"smooth Tchebycheff μ={r.config.get('tch_mu')}, r_ref={list(ref) or 'zeros'}"

    return _variant_table(
        "Smooth Tchebycheff vs linear scalarisation (tab:stch)", STCH, all_rows, values,
        lambda r: r.env in envs and _only(r, "scalarization"), describe,
        lambda r: [(STCH, "tchebycheff" if "scalarization" in r.switches else "linear")], "scalarisation")


def noise_rows(all_rows: Sequence[Row]) -> list[Row]:
    envs = {r.env for r in all_rows if r.algo == load.BASE_ALGO and "reward_noise_std" in r.switches}
    return [r for r in all_rows if r.algo == load.BASE_ALGO and r.env in envs and _only(r, "reward_noise_std")]


def sigma(row: Row) -> float:
    return float(row.switches.get("reward_noise_std", 0.0))


def noise_tables(all_rows: Sequence[Row], values: _Values) -> tuple[list[Table], list]:
    chosen = {id(r) for r in noise_rows(all_rows)}
    tables, records = _variant_table(
        "MORL-FB under stochastic rewards (fig:MORLFB_noise)", "fig:MORLFB_noise", all_rows, values,
        lambda r: id(r) in chosen, lambda r: f"σ={sigma(r):g}", lambda r: [], "reward noise")
    for t in tables:
        t.notes.append("σ: the std of the N(0, σ²) noise added to every stored reward (reward_noise_std); evaluation "
                       "returns are noise-free. The paper's figure prints no numbers (no reference column).")
    return tables, records


def backward_tables(all_rows: Sequence[Row], values: _Values) -> tuple[list[Table], list]:
    envs = {r.env for r in all_rows if r.algo == load.BASE_ALGO and "backward_input" in r.switches}
    tables, records = _variant_table(
        "MORL-FB with B(s′) vs B(s, a) (fig:state_action)", "fig:state_action", all_rows, values,
        lambda r: r.env in envs and _only(r, "backward_input"),
        lambda r: "B(s, a)" if r.switches.get("backward_input") == "sa" else "B(s′)", lambda r: [], "backward input")
    for t in tables:
        t.notes.append("The paper's figure prints no numbers (no reference column).")
    return tables, records


def ablation_entries(row: Row) -> list[tuple[str, str]]:
    """The paper entries ``(table label, entry)`` a morl-fb row stands for: by its sweep label, else its switch."""
    out = []
    names = set(row.tags)
    if "ablation" in row.switches:
        names.add(row.switches["ablation"])
    for label in ABLATION_TABLES:
        cells = paper_table(label)["envs"].get(row.env, {}).get("cells", {})
        out += [(label, name) for name in sorted(names) if name in cells]
    return out


def ablation_tables(all_rows: Sequence[Row], values: _Values) -> tuple[list[Table], list]:
    return _variant_table(
        "MORL-FB ablations (tab:ablation_z_lambda_reward, tab:ablation_loss, tab:Q_coeff, tab:ablation_z_dim, "
        "tab:MORL_ablation_bar)", ABLATION_TABLES, all_rows, values,
        lambda r: _only(r, "ablation") and bool(ablation_entries(r)),
        lambda r: r.switches.get("ablation") or "+".join(sorted(r.tags)) or r.label, ablation_entries, "variant")


# ---------------------------------------------------------------------------- CVaR and wall-clock


def cvar_table(all_rows: Sequence[Row], values: _Values) -> tuple[list[Table], list]:
    ref = paper_table("tab:cvar")["envs"]
    main = [r for r in all_rows if r.main]
    envs = sorted({r.env for r in main})
    if not main:
        return [], []
    algos = list(next(iter(ref.values()))["cells"])
    keys = sorted({r.label for r in main}, key=lambda lb: (_order(algos)(_fake(lb))))
    cols = [Column("Algorithm", align="l")]
    for env in envs:
        cols.append(Column(env))
        if env in ref:
            cols.append(Column(f"{env} paper"))
    body, records = [], []
    by = {(r.env, r.label): r for r in main}
    for key in keys:
        line: list[Any] = [key]
        for env in envs:
            row = by.get((env, key))
            st = values.stat(row, "cvar") if row else None
            line.append(st)
            paper = ref.get(env, {}).get("cells", {}).get(load.algo_of(key), {}).get("cvar")
            if env in ref:
                line.append(_printed(paper))
            if row:
                records.append(_stat_cols(["tab:cvar", env, key, load.algo_of(key), "cvar"], st) + list(_raw(paper, 0)))
        body.append(line)
    notes = ["CVaR@0.1: per evaluation episode the mean of the 10% lowest λᵀG over the evaluation λ, then averaged "
             "over episodes; mean ± std over seeds, raw values. The paper reports one number per cell (HalfCheetah2d "
             "and Walker2d).", _PROTOCOL_NOTE]
    return [Table("CVaR@0.1 (tab:cvar)", cols, body, notes, label="tab:morlbench-paper-cvar")], records


def _fake(label: str) -> Row:
    return Row("", label, load.algo_of(label), {}, frozenset(), ())


def time_table(store: Store, all_rows: Sequence[Row]) -> tuple[list[Table], list]:
    ref = paper_table("tab:time_comparison")
    main = [r for r in all_rows if r.main]
    if not main:
        return [], []
    envs = sorted({r.env for r in main})
    algos = list(ref["seconds"])
    keys = sorted({r.label for r in main}, key=lambda lb: (_order(algos)(_fake(lb))))
    cols = [Column("Algorithm", align="l"), Column("paper (s)", integer=True)]
    cols += [Column(f"{env} (s)", integer=True) for env in envs] + [Column("devices", align="l")]
    by = {(r.env, r.label): r for r in main}
    body, records = [], []
    for key in keys:
        paper = ref["seconds"].get(load.algo_of(key))
        line: list[Any] = [key, None if paper is None else float(paper)]
        devices: set[str] = set()
        for env in envs:
            row = by.get((env, key))
            secs = []
            for run in store.runs_of(env, key) if row else []:
                t = ((run.manifest or {}).get("timings") or {}).get("train_s_per_100k_steps")
                if run.included and t is not None and math.isfinite(float(t)):
                    secs.append(float(t))
                    devices.add(f"{run.manifest.get('device')} on {run.manifest.get('host')}")
            mean = float(np.mean(secs)) if secs else None
            line.append(mean)
            if row:
                records.append([key, env, mean, len(secs), paper])
        body.append([*line, ", ".join(sorted(devices)) or None])
    notes = [f"Training wall-clock seconds per 100k env steps (train_s_per_100k_steps, evaluations excluded), mean "
             f"over included runs. Paper: 100K steps on {ref['hardware']}; comparable only on the same hardware."]
    table = Table("Wall-clock per 100k env steps (tab:time_comparison)", cols, body, notes,
                  label="tab:morlbench-paper-time")
    return [table], records


# ---------------------------------------------------------------------------- the noise plot


def noise_figure(all_rows: Sequence[Row], values: _Values) -> Any:
    """UT and HV against σ, one line per env, mean ± std over seeds (the paper's fig:MORLFB_noise)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    chosen = noise_rows(all_rows)
    envs = sorted({r.env for r in chosen})
    fig = Figure(figsize=(4.0 * 2, 3.0 * len(envs)), layout="constrained")
    axes = fig.subplots(len(envs), 2, squeeze=False)
    for i, env in enumerate(envs):
        env_rows = sorted([r for r in chosen if r.env == env], key=sigma)
        for ax, metric, name in zip(axes[i], ("ut", "hv"), ("UT", "HV"), strict=True):
            xs, means, stds = [], [], []
            for row in env_rows:
                st = values.stat(row, metric)
                if st.mean is not None:
                    xs.append(sigma(row))
                    means.append(st.mean)
                    stds.append(st.std or 0.0)
            x, m, s = np.asarray(xs), np.asarray(means), np.asarray(stds)
            ax.errorbar(x, m, yerr=s, marker="o", capsize=3, color="tab:blue")
            ax.set_xlabel("reward noise σ")
            ax.set_ylabel(name)
            ax.set_title(f"{env}: final {name} (mean ± std over seeds)", fontsize=9)
            ax.grid(alpha=0.3)
    fig.suptitle("MORL-FB under stochastic rewards N(0, σ²)", fontsize=10)
    return fig


# ---------------------------------------------------------------------------- sections

_SECTIONS = (
    ("paper_continuous", "Paper: continuous main table (tab:continuous)"),
    ("paper_discrete", "Paper: discrete main table (tab:discrete)"),
    ("paper_constrained", "Paper: constrained training preferences (tab:continuous_constraint)"),
    ("paper_tchebycheff", "Paper: smooth Tchebycheff scalarisation (tab:stch)"),
    ("paper_noise", "Paper: stochastic rewards (fig:MORLFB_noise)"),
    ("paper_backward", "Paper: backward input B(s′) vs B(s, a) (fig:state_action)"),
    ("paper_ablations", "Paper: MORL-FB ablations"),
    ("paper_cvar", "Paper: CVaR@0.1 (tab:cvar)"),
    ("runtime_paper", "Paper: wall-clock per 100k env steps (tab:time_comparison)"),
)


def build(store: Store, frame: Any, values: _Values | None = None,
          all_rows: Sequence[Row] | None = None) -> dict[str, tuple[list[Table], list]]:
    """``{stem: (tables, csv records)}`` of every paper section the store has runs for (empty ones left out)."""
    values = values or _Values(store, frame)
    all_rows = rows(store) if all_rows is None else all_rows
    parts = {
        "paper_continuous": main_tables(store, all_rows, values, CONTINUOUS),
        "paper_discrete": main_tables(store, all_rows, values, DISCRETE),
        "paper_constrained": constrained_tables(all_rows, values),
        "paper_tchebycheff": tchebycheff_tables(all_rows, values),
        "paper_noise": noise_tables(all_rows, values),
        "paper_backward": backward_tables(all_rows, values),
        "paper_ablations": ablation_tables(all_rows, values),
        "paper_cvar": cvar_table(all_rows, values),
        "runtime_paper": time_table(store, all_rows),
    }
    return {k: v for k, v in parts.items() if v[0]}


def sections(ctx: Any) -> list[Any]:
    """The report's paper sections (``reports.build.EXTRA_MODULES``); none when the store has no row for them."""
    from morlbench.reports.build import ExtraSection

    values, all_rows = _Values(ctx.store, ctx.metric_frame), rows(ctx.store)
    built = build(ctx.store, ctx.metric_frame, values, all_rows)
    out = []
    for stem, title in _SECTIONS:
        if stem not in built:
            continue
        tables, records = built[stem]
        header = ["algo", "env", "train_s_per_100k_steps", "runs", "paper_s"] if stem == "runtime_paper" else _HEADER
        _table_out(ctx.out, stem, title, tables, header, records)
        figures = []
        if stem == "paper_noise" and ctx.plots:
            figures = _save_noise(ctx, all_rows, values)
        out.append(ExtraSection(title, tuple(tables), tuple(figures)))
    return out


def _save_noise(ctx: Any, all_rows: Sequence[Row], values: _Values) -> list[tuple[str, str]]:
    from morlbench.reports import plots

    figures = []
    for path in plots.save_figure(noise_figure(all_rows, values), ctx.out.out_dir / "plots" / "paper_noise"):
        rel = path.relative_to(ctx.out.out_dir).as_posix()
        ctx.out.files.append(rel)
        if rel.endswith(".png"):
            figures.append(("MORL-FB: final UT and HV against the reward-noise σ", rel))
    return figures


__all__ = ["ABLATION_TABLES", "Row", "build", "paper_data", "paper_table", "rows", "sections", "switches"]
