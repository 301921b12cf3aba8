"""Sweep specs: a TOML grid of runs -> planned runs with deterministic run folders.

A sweep file (``sweeps/*.toml``, parsed with :mod:`tomllib` only, never executed)::

    name = "smoke"                       # optional; the file name without .toml
    description = "…"                    # one line for `morlbench list sweeps`
    paper = "tab:discrete"               # optional: the paper table / figure it reproduces
    algos = "all"                        # "all" | "all-discrete" | "all-continuous" | ["capql", …]
    exclude = ["pgmorl"]                 # optional, with an "all…" selection
    envs = ["dst", "hopper3d"]           # short names, aliases or MO-Gymnasium ids
    seeds = [0, 1, 2]                    # or an integer n: seeds 0..n-1
    budget = "smoke"                     # smoke | cpu | paper | a number of env steps
    preset = "smoke"                     # optional config preset (default: the budget's name)

    [run]                                # optional `morlbench run` options for every run
    eval_prefs = 100                     # eval_prefs eval_episodes eval_every curve_prefs
    eval_episodes = 2                    # curve_episodes checkpoint_every eval_width device
                                         # ref_point eval_protocol (full | smoke)
                                         # track_prefs = [[0.7, 0.3]] (λ tracked at every curve step)
    [set.capql]                          # `--set` overrides of one algorithm, every run of it;
    batch_size = 256                     # it must be one of the sweep's algorithms

    [[variant]]                          # extra runs of one algorithm with other --set values
    algo = "morl-fb"
    label = "no-pg-explore"              # shown in dry runs and summaries (default: algo + sets)
    set = { z_sampling = "gaussian" }
    envs = ["ant3d"]                     # optional; default: the top-level envs
    seeds = [0, 1, 2]                    # optional; default: the top-level seeds
    budget = "paper"                     # optional; default: the top-level budget

The grid is ``seeds × envs × algos`` (seed-major, so a half-finished sweep holds the first
seeds of every cell) followed by each variant's ``seeds × envs``. ``"all"`` selections read the
registry when the sweep expands, so new algorithms join named sweeps without edits; an
(algorithm, env) pair of another action kind is skipped with a note (for explicit names it is
an error). Algorithm names are checked against the registry only when the runs are planned,
so a sweep naming a not-yet-registered algorithm still parses and lists. Two entries that
resolve to one config (a variant setting a default value) share one run folder.

:meth:`Sweep.with_overrides` (``morlbench sweep NAME --budget/--envs/--seeds``) replaces the budget,
the envs or the seeds of the top level *and of every variant*, so a named sweep runs at another
budget, on other envs or with fewer seeds without editing its file; a variant's ``preset`` stays.
"""

from __future__ import annotations

import difflib
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from morlbench import results
from morlbench.executors import RunResult, RunSpec

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ALL_SELECTIONS: dict[str, str | None] = {
    "all": None, "all-discrete": "discrete", "all-continuous": "continuous",
}
_TOP_KEYS = ("name", "description", "paper", "algos", "exclude", "envs", "seeds", "budget", "preset", "run",
             "set", "variant")
_VARIANT_KEYS = ("algo", "label", "set", "envs", "seeds", "budget", "preset")
_RUN_KEYS: dict[str, type] = {
    "eval_prefs": int, "eval_episodes": int, "eval_every": int, "curve_prefs": int, "curve_episodes": int,
    "checkpoint_every": int, "eval_width": int, "device": str, "ref_point": list, "eval_protocol": str,
    "track_prefs": tuple,  # a list of preferences, each a list of numbers
    "transfer_to": str,  # zero-shot transfer targets after the final evaluation, e.g. "hopper3d,hopper4d"
}
#: Where the sweep command records what each sweep did, inside the results root (``iter_runs``
#: skips folders starting with ``_``).
RECORDS = "_sweeps"


class SweepError(ValueError):
    """A sweep name, file or spec that cannot be used (exit code 2)."""


@dataclass(frozen=True)
class Variant:
    """Extra runs of one algorithm with their own ``--set`` values (``[[variant]]``)."""

    algo: str
    label: str
    overrides: Mapping[str, Any]
    envs: tuple[str, ...] | None = None
    seeds: tuple[int, ...] | None = None
    budget: str | int | None = None
    preset: str | None = None


@dataclass(frozen=True)
class Entry:
    """One run of an expanded sweep: the request and its label."""

    request: Any
    label: str


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file (see the module docstring for the schema)."""

    name: str
    source: str
    description: str = ""
    paper: str = ""
    algos: str | tuple[str, ...] = ()
    exclude: tuple[str, ...] = ()
    envs: tuple[str, ...] = ()
    seeds: tuple[int, ...] = (0,)
    budget: str | int = "paper"
    preset: str | None = None
    run: Mapping[str, Any] = field(default_factory=dict)
    sets: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    variants: tuple[Variant, ...] = ()
    overrides: Mapping[str, Any] = field(default_factory=dict)
    """What :meth:`with_overrides` replaced (``budget`` / ``envs`` / ``seeds``), for dry runs and records."""

    def with_overrides(self, *, budget: str | int | None = None, envs: Sequence[str] | None = None,
                       seeds: Sequence[int] | None = None) -> Sweep:
        """This sweep with its budget, envs or seeds replaced everywhere (top level and every variant).

        ``envs`` replaces the top-level envs; a variant that names its own envs (the ``experts`` sweep's
        per-env weight grids) keeps those of them that ``envs`` lists and is dropped when none is left,
        so that ``--envs hopper3d`` restricts such a sweep instead of running hopper3d's variants
        everywhere.

        Raises:
            SweepError: an empty or malformed value (values are checked as in a sweep file).
        """
        import dataclasses

        changes: dict[str, Any] = {}
        var_changes: dict[str, Any] = {}
        done: dict[str, Any] = dict(self.overrides)
        if budget is not None:
            changes["budget"] = var_changes["budget"] = _budget(budget, "--budget")
            done["budget"] = changes["budget"]
        if envs is not None:
            changes["envs"] = var_changes["envs"] = _str_list(list(envs), "--envs")
            done["envs"] = list(changes["envs"])
        if seeds is not None:
            changes["seeds"] = var_changes["seeds"] = _seeds(list(seeds), "--seeds")
            done["seeds"] = list(changes["seeds"])
        if not changes:
            return self
        variants = []
        for v in self.variants:
            own = dict(var_changes)
            if envs is not None and v.envs is not None:
                wanted = {_env_name(e) for e in changes["envs"]}
                kept = tuple(e for e in v.envs if _env_name(e) in wanted)
                if not kept:
                    continue
                own["envs"] = kept
            variants.append(dataclasses.replace(v, **own))
        variants = tuple(variants)
        return dataclasses.replace(self, variants=variants, overrides=done, **changes)

    def selected_algos(self) -> tuple[list[str], bool]:
        """The top-level algorithms and whether they came from an ``"all…"`` selection."""
        if isinstance(self.algos, str):
            from morlbench import registry

            kind = ALL_SELECTIONS[self.algos]
            names = [n for n in registry.names() if n not in self.exclude]
            if kind is not None:
                names = [n for n in names if kind in _action_kinds(n)]
            return names, True
        return [a for a in self.algos if a not in self.exclude], False

    def algorithms(self) -> list[str]:
        """Every algorithm the sweep runs: its selection (after ``exclude``) and its variants'."""
        return list(dict.fromkeys([*self.selected_algos()[0], *(v.algo for v in self.variants)]))

    def check_sets(self) -> None:
        """Every ``[set.<name>]`` table names an algorithm the sweep runs (a typo is not ignored).

        Raises:
            SweepError: a table for an algorithm that is not selected, excluded, or misspelt.
        """
        algos = self.algorithms()
        for name in self.sets:
            if name not in algos:
                listed = ", ".join(algos) or "none"
                raise SweepError(f"{self.source}: [set.{name}] names no algorithm of this sweep"
                                 f"{_closest(name, algos)} (its algorithms: {listed})")

    def expand_with_notes(self, results_root: str | Path = Path("runs")) -> tuple[list[Entry], list[str]]:
        """Every run of the sweep, and a note per skipped (algorithm, env) pair.

        Raises:
            SweepError: a ``[set.<name>]`` table names no algorithm of the sweep.
        """
        from morlbench.runner import RunRequest

        self.check_sets()
        root = Path(results_root)
        run_opts = _run_options(self.run)
        entries: list[Entry] = []
        notes: list[str] = []
        algos, from_all = self.selected_algos()
        skipped: set[tuple[str, str]] = set()

        def add(algo: str, env: str, seed: int, label: str, overrides: Mapping[str, Any],
                budget: str | int, preset: str | None, check_kind: bool) -> None:
            if check_kind and not _compatible(algo, env):
                if (algo, env) not in skipped:
                    skipped.add((algo, env))
                    notes.append(f"skipped {algo} on {env}: {algo} has no {_env_kind(env)} actions")
                return
            entries.append(Entry(RunRequest(
                algo=algo, env=env, seed=seed, budget=budget, preset=preset, overrides=dict(overrides),
                results=root, progress=False, label=None if label == algo else label, **run_opts,
            ), label))

        # Envs given on the command line (--envs) skip the pairs of another action kind with a note, as
        # an "all…" selection does: a sweep restricted to dst runs what applies there.
        envs_given = "envs" in self.overrides
        for seed in self.seeds:
            for env in self.envs:
                for algo in algos:
                    add(algo, env, seed, algo, self.sets.get(algo, {}), self.budget, self.preset,
                        from_all or envs_given)
        for var in self.variants:
            overrides = {**self.sets.get(var.algo, {}), **var.overrides}
            for seed in var.seeds if var.seeds is not None else self.seeds:
                for env in var.envs if var.envs is not None else self.envs:
                    add(var.algo, env, seed, var.label, overrides,
                        self.budget if var.budget is None else var.budget,
                        var.preset if var.preset is not None else self.preset, envs_given)
        return entries, notes

    def expand(self, results_root: str | Path = Path("runs")) -> list[Entry]:
        """Every run of the sweep (skipped pairs left out)."""
        return self.expand_with_notes(results_root)[0]


def _action_kinds(algo: str) -> frozenset[str]:
    from morlbench import registry

    return frozenset(registry.load(algo).action_kinds)


def _env_kind(env: str) -> str:
    from morlbench.envs.specs import lookup

    spec = lookup(env)
    if spec is None:
        from morlbench import envs

        spec = envs.resolve(env)
    return spec.action_kind


def _compatible(algo: str, env: str) -> bool:
    try:
        return _env_kind(env) in _action_kinds(algo)
    except Exception:  # unknown env or algorithm: planning reports it
        return True


def _run_options(opts: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(opts)
    if "ref_point" in out:
        out["ref_point"] = tuple(float(x) for x in out["ref_point"])
    if "track_prefs" in out:
        out["track_prefs"] = tuple(tuple(float(x) for x in p) for p in out["track_prefs"])
    return out


# ---------------------------------------------------------------------------- parsing


def _closest(word: str, options: Sequence[str]) -> str:
    hit = difflib.get_close_matches(word, list(options), n=1, cutoff=0.5)
    return f"; did you mean {hit[0]!r}?" if hit else ""


def _check_keys(table: Mapping[str, Any], allowed: Sequence[str], where: str) -> None:
    for key in table:
        if key not in allowed:
            valid = ", ".join(allowed)
            raise SweepError(f"{where}: unknown key {key!r}{_closest(key, allowed)} (valid: {valid})")


def _str_list(value: Any, where: str) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
        raise SweepError(f"{where}: expected a non-empty list of names, got {value!r}")
    for v in value:
        if ".." in v or v.startswith(("/", "\\")):
            raise SweepError(f"{where}: invalid name {v!r}")
    return tuple(value)


def _seeds(value: Any, where: str) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        if value <= 0:
            raise SweepError(f"{where}: the number of seeds must be positive, got {value}")
        return tuple(range(value))
    if (not isinstance(value, list) or not value
            or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in value)):
        raise SweepError(f"{where}: expected a list of non-negative integers or a count, got {value!r}")
    if len(set(value)) != len(value):
        raise SweepError(f"{where}: repeated seeds in {value!r}")
    return tuple(value)


def _budget(value: Any, where: str) -> str | int:
    if isinstance(value, bool) or not isinstance(value, (str, int)):
        raise SweepError(f"{where}: expected smoke | cpu | paper or a number of env steps, got {value!r}")
    if isinstance(value, int) and value <= 0:
        raise SweepError(f"{where}: the number of env steps must be positive, got {value}")
    return value


def _overrides(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise SweepError(f"{where}: expected a table of key = value, got {value!r}")
    for key, v in value.items():
        if isinstance(v, dict):
            raise SweepError(f"{where}.{key}: a --set value cannot be a table")
    return dict(value)


def _run_table(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise SweepError(f"{where}: expected a table")
    _check_keys(value, list(_RUN_KEYS), where)
    for key, v in value.items():
        tp = _RUN_KEYS[key]
        ok = isinstance(v, tp) and not isinstance(v, bool)
        if tp is list:
            ok = isinstance(v, list) and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in v
            )
        if tp is tuple:
            ok = isinstance(v, list) and all(
                isinstance(p, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in p)
                for p in v
            )
            if not ok:
                raise SweepError(f"{where}.{key}: expected a list of preferences like [[0.7, 0.3]], got {v!r}")
        if not ok:
            raise SweepError(f"{where}.{key}: expected {tp.__name__}, got {v!r}")
    return dict(value)


def parse_sweep(text: str, *, name: str, source: str) -> Sweep:
    """Parse and check the TOML text of a sweep (no registry or env lookups)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SweepError(f"{source}: not valid TOML: {err}") from None
    _check_keys(data, _TOP_KEYS, source)
    sweep_name = data.get("name", name)
    if not isinstance(sweep_name, str):
        raise SweepError(f"{source}: name must be a string")
    try:
        results.check_name(sweep_name, "sweep name")
    except ValueError as err:
        raise SweepError(f"{source}: {err}") from None
    description = data.get("description", "")
    if not isinstance(description, str):
        raise SweepError(f"{source}: description must be a string")
    paper = data.get("paper", "")
    if not isinstance(paper, str):
        raise SweepError(f"{source}: paper must be a string (the paper table or figure it reproduces)")
    algos: str | tuple[str, ...] = ()
    if "algos" in data:
        raw = data["algos"]
        if isinstance(raw, str) and raw.startswith("all"):
            if raw not in ALL_SELECTIONS:
                raise SweepError(f"{source}: algos = {raw!r}{_closest(raw, list(ALL_SELECTIONS))} "
                                 f"(valid selections: {', '.join(ALL_SELECTIONS)}, or a list of names)")
            algos = raw
        else:
            algos = _str_list(raw, f"{source}: algos")
    exclude = _str_list(data["exclude"], f"{source}: exclude") if "exclude" in data else ()
    variants = _variants(data.get("variant", []), source)
    if not algos and not variants:
        raise SweepError(f"{source}: no runs: give algos or at least one [[variant]]")
    if "envs" not in data and (algos or any(v.envs is None for v in variants)):
        raise SweepError(f"{source}: envs is required")
    envs = _str_list(data["envs"], f"{source}: envs") if "envs" in data else ()
    sets = data.get("set", {})
    if not isinstance(sets, dict):
        raise SweepError(f"{source}: [set] must hold one table per algorithm, e.g. [set.capql]")
    sets = {algo: _overrides(table, f"{source}: set.{algo}") for algo, table in sets.items()}
    preset = data.get("preset")
    if preset is not None and not isinstance(preset, str):
        raise SweepError(f"{source}: preset must be a string")
    return Sweep(
        name=sweep_name,
        source=source,
        description=description,
        paper=paper,
        algos=algos,
        exclude=exclude,
        envs=envs,
        seeds=_seeds(data.get("seeds", [0]), f"{source}: seeds"),
        budget=_budget(data.get("budget", "paper"), f"{source}: budget"),
        preset=preset,
        run=_run_table(data.get("run", {}), f"{source}: run"),
        sets=sets,
        variants=variants,
    )


def _variants(raw: Any, source: str) -> tuple[Variant, ...]:
    if not isinstance(raw, list):
        raise SweepError(f"{source}: variants are an array of tables: [[variant]]")
    out = []
    for i, table in enumerate(raw):
        where = f"{source}: variant {i + 1}"
        if not isinstance(table, dict):
            raise SweepError(f"{where}: expected a table")
        _check_keys(table, _VARIANT_KEYS, where)
        algo = table.get("algo")
        if not isinstance(algo, str) or not algo:
            raise SweepError(f"{where}: algo is required")
        overrides = _overrides(table.get("set", {}), f"{where}: set")
        label = table.get("label") or algo + "".join(f" {k}={v}" for k, v in overrides.items())
        if not isinstance(label, str):
            raise SweepError(f"{where}: label must be a string")
        preset = table.get("preset")
        if preset is not None and not isinstance(preset, str):
            raise SweepError(f"{where}: preset must be a string")
        out.append(Variant(
            algo=algo,
            label=label,
            overrides=overrides,
            envs=_str_list(table["envs"], f"{where}: envs") if "envs" in table else None,
            seeds=_seeds(table["seeds"], f"{where}: seeds") if "seeds" in table else None,
            budget=_budget(table["budget"], f"{where}: budget") if "budget" in table else None,
            preset=preset,
        ))
    return tuple(out)


def _package_files() -> dict[str, Any]:
    folder = resources.files("morlbench.sweeps")
    return {f.name[:-5]: f for f in folder.iterdir() if f.name.endswith(".toml") and f.is_file()}


def sweep_names() -> list[str]:
    """Names of the sweeps shipped with morlbench."""
    return sorted(_package_files())


def named_sweeps() -> list[Sweep]:
    """The sweeps shipped with morlbench, by name."""
    files = _package_files()
    return [parse_sweep(files[n].read_text(), name=n, source=f"sweeps/{n}.toml") for n in sorted(files)]


def load_sweep(name_or_path: str | Path) -> Sweep:
    """A named sweep (``smoke``) or a sweep file (``my.toml``).

    Raises:
        SweepError: unknown name (with the closest one), missing file, or a bad spec.
    """
    text = str(name_or_path)
    path = Path(text)
    if text.endswith(".toml") or "/" in text or path.is_file():
        if not path.is_file():
            raise SweepError(f"no sweep file {text!r}")
        try:
            content = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise SweepError(f"{text}: cannot read ({err})") from None
        return parse_sweep(content, name=path.stem, source=text)
    files = _package_files()
    if text not in files:
        raise SweepError(f"unknown sweep {text!r}{_closest(text, list(files))} "
                         f"(named sweeps: {', '.join(sorted(files))}; or give a path to a .toml file)")
    return parse_sweep(files[text].read_text(), name=text, source=f"sweeps/{text}.toml")


# ---------------------------------------------------------------------------- planning


@dataclass(frozen=True)
class PlannedRun:
    """A run of a sweep plan: its spec (with the expected action) and a note."""

    spec: RunSpec
    note: str = ""

    @property
    def action(self) -> str:
        return self.spec.action


@dataclass
class SweepPlan:
    """An expanded, planned sweep: what would run, resume or be skipped."""

    sweep: Sweep
    root: Path
    runs: list[PlannedRun]
    notes: list[str]
    errors: list[str]

    def to_execute(self) -> list[RunSpec]:
        return [r.spec for r in self.runs if r.action != "skip"]

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for r in self.runs:
            out[r.action] = out.get(r.action, 0) + 1
        return out


def run_state(run_dir: Path) -> tuple[str, str]:
    """``(action, note)`` for a planned run folder: ``run`` | ``resume`` | ``rerun`` | ``skip``.

    Complete runs (whose returns load) and diverged runs are skipped; interrupted, failed and
    stale ``running`` runs resume from their newest checkpoint; a run whose manifest or returns
    are unreadable runs again; a run another live process holds is skipped.
    """
    from morlbench import runner

    ckpts = _checkpoint_steps(run_dir)
    since = f" from step {ckpts[-1]}" if ckpts else " (no checkpoint: from step 0)"
    manifest_path = run_dir / results.MANIFEST
    if not manifest_path.exists():
        return ("resume", f"no manifest{since}") if ckpts else ("run", "")
    if runner.run_lock_held(run_dir):
        return "skip", "running in another live process"
    try:
        manifest = results.read_manifest(run_dir)
    except results.StoreError as err:
        return "rerun", str(err).split(": ", 1)[-1]
    status = manifest["status"]
    if status == "complete":
        if runner.is_complete(run_dir):
            return "skip", "complete"
        return "rerun", "complete but its returns do not load"
    if status == "diverged":
        return "skip", f"diverged at step {manifest.get('diverged_at')} (delete the folder to run it again)"
    if status == "running":
        return "resume", f"stale running status (no live process){since}"
    return "resume", f"{status}{since}"


def _missing_transfers(run_dir: Path, targets: Sequence[str]) -> list[str]:
    """The zero-shot transfer targets of a complete run with no stored evaluation (the run then resumes:
    a complete run given ``--transfer-to`` only evaluates the missing targets)."""
    if not targets:
        return []
    from morlbench import reeval

    names = targets.split(",") if isinstance(targets, str) else list(targets)
    return [t for t in names if t and reeval.read_transfer(reeval.transfer_dir(run_dir, t)) is None]


def _env_name(name: str) -> str:
    """The short name of an env (aliases resolved); the name itself when it does not resolve."""
    from morlbench import envs

    try:
        return envs.resolve(name).name
    except Exception:  # an unknown name is reported where the runs are planned
        return name


def _checkpoint_steps(run_dir: Path) -> list[int]:
    folder = run_dir / results.CHECKPOINTS
    if not folder.is_dir():
        return []
    steps = []
    for f in folder.iterdir():
        if f.name.startswith("ckpt_") and f.name.endswith(".pt"):
            try:
                steps.append(int(f.name[5:-3]))
            except ValueError:
                continue
    return sorted(steps)


def plan_sweep(sweep: Sweep, results_root: str | Path) -> SweepPlan:
    """Expand ``sweep`` and plan every run (validation before any compute).

    Planning errors (unknown algorithm, env or ``--set`` key, bad values) are collected, one
    line each, in :attr:`SweepPlan.errors`; nothing is written.
    """
    from morlbench import runner

    root = Path(results_root).resolve()
    entries, notes = sweep.expand_with_notes(root)
    errors: list[str] = []
    by_dir: dict[Path, tuple[Any, list[str]]] = {}
    for entry in entries:
        req = entry.request
        try:
            planned = runner.plan(req)
        except runner.UsageError as err:
            line = f"{entry.label} on {req.env}: {err}"
            if line not in errors:
                errors.append(line)
            continue
        if planned.run_dir in by_dir:
            labels = by_dir[planned.run_dir][1]
            if entry.label not in labels:
                labels.append(entry.label)
            continue
        by_dir[planned.run_dir] = (req, [entry.label])
    runs = []
    for run_dir, (req, labels) in by_dir.items():
        action, note = run_state(run_dir)
        if action == "skip" and note == "complete":
            missing = _missing_transfers(run_dir, getattr(req, "transfer_to", ()) or ())
            if missing:
                action, note = "resume", f"complete; transfer evaluation on {', '.join(missing)} not stored"
        runs.append(PlannedRun(RunSpec(req, run_dir, "+".join(labels), action), note))
    return SweepPlan(sweep, root, runs, notes, errors)


def write_record(plan: SweepPlan, outcome: Sequence[RunResult], *, backend: str, command: Sequence[str],
                 started_at: str, finished_at: str, signal_name: str | None = None) -> Path:
    """Record what a sweep did in ``<root>/_sweeps/<name>.json`` (atomic)."""
    from morlbench import runner

    by_key = {r.key: r for r in outcome}
    rows = []
    for run in plan.runs:
        res = by_key.get(run.spec.key)
        row = {"key": run.spec.key, "label": run.spec.label, "action": run.action, "note": run.note}
        row.update(res.to_json() if res is not None else {"status": "skipped"})
        rows.append(row)
    record = {
        "sweep": plan.sweep.name,
        "source": plan.sweep.source,
        "overrides": dict(plan.sweep.overrides),
        "backend": backend,
        "command": list(command),
        "git": runner._git_info(),
        "started_at": started_at,
        "finished_at": finished_at,
        "signal": signal_name,
        "runs": rows,
    }
    path = plan.root / RECORDS / f"{plan.sweep.name}.json"
    results.atomic_write_json(path, record)
    return path


# ---------------------------------------------------------------------------- the store as a grid


def _describe(rec: results.RunRecord) -> tuple[str, str, str]:
    """``(status, steps, note)`` of one stored run."""
    m = rec.manifest
    if m is None:
        return "corrupt", "", (rec.error or "").split(": ", 1)[-1]
    status = str(m["status"])
    steps = f"{m.get('env_steps', '?')}/{m.get('total_steps', '?')}"
    if status == "complete":
        try:
            results.load_returns(rec.path)
        except results.StoreError as err:
            return "corrupt", steps, str(err).split(": ", 1)[-1]
        train_s = (m.get("timings") or {}).get("train_s")
        return status, steps, "" if train_s is None else f"train {train_s:.1f} s"
    if status == "failed":
        code = m.get("exit_code")
        sig = m.get("signal")
        how = f"{sig}" if sig else f"exit {code}" if code is not None else ""
        return status, steps, f"{how}: {m.get('error', '')}".strip(": ")[:120]
    if status == "diverged":
        return status, steps, f"at step {m.get('diverged_at')}: {m.get('error', '')}"[:120]
    if status == "interrupted":
        note = f"{m.get('signal', '')} at step {m.get('interrupted_at')}; re-run to resume"
        return status, steps, note.strip()
    from morlbench import runner

    if runner.run_lock_held(rec.path):
        return status, steps, runner.live_note(m)
    return status, steps, "stale: no live process; re-run to resume"


def store_grid(root: str | Path) -> list[list[Any]]:
    """Grid status of the store: rows ``[env, algo, config, seed, status, steps, note]``.

    Statuses: complete, failed, diverged, interrupted, running, corrupt (unreadable manifest or
    returns) and missing — a seed that other cells of the same env have (or a run folder
    without a manifest).
    """
    root = Path(root)
    rows: list[list[Any]] = []
    cells: dict[tuple[str, str, str], set[int]] = {}
    env_seeds: dict[str, set[int]] = {}
    for rec in results.iter_runs(root):
        status, steps, note = _describe(rec)
        rows.append([rec.env, rec.algo, rec.config_hash, rec.seed, status, steps, note])
        cells.setdefault((rec.env, rec.algo, rec.config_hash), set()).add(rec.seed)
        env_seeds.setdefault(rec.env, set()).add(rec.seed)
    if root.is_dir():
        for folder in sorted(root.glob("*/*/*/seed-*")):
            env, algo, chash = folder.parts[-4:-1]
            if env.startswith(("_", ".")) or (folder / results.MANIFEST).exists():
                continue
            try:
                seed = int(folder.name.removeprefix("seed-"))
            except ValueError:
                continue
            rows.append([env, algo, chash, seed, "missing", "", "folder without a manifest (never started?)"])
            cells.setdefault((env, algo, chash), set()).add(seed)
            env_seeds.setdefault(env, set()).add(seed)
    for (env, algo, chash), seeds in cells.items():
        for seed in sorted(env_seeds.get(env, set()) - seeds):
            rows.append([env, algo, chash, seed, "missing", "",
                         "no run folder (other cells of this env have it)"])
    rows.sort(key=lambda r: (r[0], r[1], r[2], r[3]))
    return rows


__all__ = [
    "ALL_SELECTIONS",
    "Entry",
    "PlannedRun",
    "Sweep",
    "SweepError",
    "SweepPlan",
    "Variant",
    "load_sweep",
    "named_sweeps",
    "parse_sweep",
    "plan_sweep",
    "run_state",
    "store_grid",
    "sweep_names",
    "write_record",
]
