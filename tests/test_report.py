"""``morlbench report`` on small synthetic stores (no training): table contents, exclusions, determinism, CLI.

The fixture env ``toy`` has two preferences, λ = (1, 0) and (0, 1), two episodes with identical returns and
reference point (−1, −1), so every number below can be checked by hand:

- ``morl-fb`` seed s (0..4) returns (a, 0) for λ = (1, 0) and (0, a) for λ = (0, 1), a = 2 + s:
  UT = EUM = CVaR = a, HV = 2a + 1, cardinality 2, normalised UT 10a (low 0, high 10), IGD = MUL = 10 − a
  against the known front {(10, 0), (0, 10)}.
- ``capql`` seeds 0–2 return (4, 0) and (0, 1): UT = EUM = 2.5, CVaR = 1, HV = 5 + 2 − 1 = 6,
  normalised UT 25,
  IGD = (6 + 9) / 2 = 7.5, MUL = 9; seed 3 failed, seed 4 diverged.
- ED(capql, morl-fb) = ½ on seeds 0–2 (λ = (1, 0): 4 ≥ a for a ≤ 4; λ = (0, 1): 1 < a);
  ED(morl-fb, capql) = ½, ½, 1.
- POI on normalised UT: capql's 25 beats one of morl-fb's {20, 30, 40, 50, 60}: P = 0.2.

``toy3`` (three objectives, no reference point, no normalisation data) tests the derived reference point,
the pairwise-projection front plot, an interrupted and a running seed, and a missing seed.
"""

from __future__ import annotations

import csv
import io
import itertools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from morlbench import results
from morlbench.cli import app
from morlbench.reports import tables
from morlbench.reports.build import build_report
from morlbench.reports.load import MixedRunsError, derive_ref

REPS = 200
PREFS2 = np.array([[1.0, 0.0], [0.0, 1.0]])
NORM = {"low": [0.0, 0.0], "high": [10.0, 10.0], "low_source": "random policy", "high_source": "test topline"}
FRONT = [[10.0, 0.0], [0.0, 10.0]]


def write_run(
    root,
    env,
    algo,
    seed,
    g,
    prefs,
    *,
    status="complete",
    chash="h1",
    budget="smoke",
    ref=(-1.0, -1.0),
    norm=None,
    front=None,
    curve=True,
    protocol="full",
    max_steps=None,
    scales=None,
    **extra,
):
    """A run folder with a manifest (the runner's fields) and, for complete runs, a return table.

    ``protocol`` is the manifest's ``eval.protocol`` (None: a manifest written before the key existed),
    ``max_steps`` its ``eval.max_episode_steps``; ``scales`` updates ``env_data`` (``ut_scale``, ``hv_scale``).
    """
    run = results.run_dir(root, env, algo, chash, seed)
    run.mkdir(parents=True, exist_ok=True)
    n, episodes, d = g.shape
    manifest = {
        "status": status,
        "algo": algo,
        "env": env,
        "seed": seed,
        "config_hash": chash,
        "budget": budget,
        "preset": budget,
        "total_steps": 1000,
        "reward_dim": d,
        "objectives": [f"o{k}" for k in range(d)],
        "ref_point": None if ref is None else list(ref),
        "ref_point_source": "test fixture",
        "env_data": {"known_front": front, "hv_scale": 0, "ut_scale": 0, "normalisation": norm} | (scales or {}),
        "timings": {
            "train_s": 2.0 + seed,
            "eval_s": 0.5,
            "eval_env_steps": 100,
            "train_s_per_100k_steps": 200.0,
        },
        "env_steps": 1000,
        "updates": 10,
        "internal_eval_steps": 0,
        "eval": {"prefs": n, "episodes": episodes, "prefs_hash": "p1"}
        | ({} if protocol is None else {"protocol": protocol})
        | ({} if max_steps is None else {"max_episode_steps": max_steps}),
        "host": "box",
        "device": "cpu",
        **extra,
    }
    results.write_manifest(run, manifest)
    if status == "complete":
        ids, lengths = np.arange(n), np.ones((n, episodes))
        frames = [
            results.returns_frame(step, "curve", prefs, ids, g * step / 1000, g, lengths)
            for step in ((0, 500) if curve else ())
        ]
        frames.append(results.returns_frame(1000, "final", prefs, ids, g, g, lengths))
        results.atomic_write_parquet(run / results.RETURNS, pd.concat(frames, ignore_index=True))
    return run


def two_objective(a: float, b: float) -> np.ndarray:
    """(a, 0) for λ = (1, 0) and (0, b) for λ = (0, 1), two identical episodes: ``ndarray[2, 2, 2]``."""
    return np.array([[[a, 0.0]] * 2, [[0.0, b]] * 2])


def toy_store(root: Path) -> Path:
    for s in range(5):
        write_run(root, "toy", "morl-fb", s, two_objective(2.0 + s, 2.0 + s), PREFS2, norm=NORM, front=FRONT)
    for s in range(3):
        write_run(root, "toy", "capql", s, two_objective(4.0, 1.0), PREFS2, norm=NORM, front=FRONT)
    write_run(
        root,
        "toy",
        "capql",
        3,
        two_objective(4.0, 1.0),
        PREFS2,
        status="failed",
        norm=NORM,
        front=FRONT,
        error="RuntimeError: boom",
        exit_code=1,
    )
    write_run(
        root,
        "toy",
        "capql",
        4,
        two_objective(4.0, 1.0),
        PREFS2,
        status="diverged",
        norm=NORM,
        front=FRONT,
        diverged_at=500,
        error="non-finite loss",
    )
    rng = np.random.default_rng(0)
    for algo in ("random", "morl-fb"):
        write_run(root, "toy3", algo, 0, rng.uniform(0.0, 10.0, size=(3, 2, 3)), np.eye(3), ref=None)
    g3 = np.ones((3, 2, 3))
    write_run(root, "toy3", "capql", 0, g3, np.eye(3), status="interrupted", ref=None, env_steps=400)
    write_run(root, "toy3", "capql", 1, g3, np.eye(3), status="running", ref=None, env_steps=200)
    return root


def read_csv(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(path.read_text())))


def cell(rows, **match) -> dict[str, str]:
    found = [r for r in rows if all(r[k] == v for k, v in match.items())]
    assert len(found) == 1, (match, found)
    return found[0]


@pytest.fixture(scope="module")
def toy_report(tmp_path_factory):
    root = toy_store(tmp_path_factory.mktemp("store"))
    out = tmp_path_factory.mktemp("report")
    summary = build_report(root, out, reps=REPS, seed=0, plots=False)
    return root, out, summary


# ---------------------------------------------------------------------------- table contents


def test_metrics_csv_hand_checked(toy_report):
    _, out, summary = toy_report
    assert summary.runs_included == 10 and summary.envs == ("toy", "toy3") and not summary.empty
    rows = read_csv(out / "tables" / "metrics.csv")
    expected = {
        ("capql", "ut"): 2.5,
        ("capql", "hv"): 6.0,
        ("capql", "cvar"): 1.0,
        ("capql", "eum"): 2.5,
        ("capql", "cardinality"): 2.0,
        ("capql", "igd"): 7.5,
        ("capql", "mul"): 9.0,
        ("capql", "nu"): 25.0,
        ("morl-fb", "ut"): 4.0,
        ("morl-fb", "hv"): 9.0,
        ("morl-fb", "cvar"): 4.0,
        ("morl-fb", "eum"): 4.0,
        ("morl-fb", "igd"): 6.0,
        ("morl-fb", "mul"): 6.0,
        ("morl-fb", "nu"): 40.0,
    }
    for (algo, metric), value in expected.items():
        row = cell(rows, env="toy", algo=algo, metric=metric)
        assert float(row["mean"]) == pytest.approx(value), (algo, metric)
    ut = cell(rows, env="toy", algo="morl-fb", metric="ut")
    assert float(ut["std"]) == pytest.approx(np.std([2, 3, 4, 5, 6], ddof=1))
    assert (ut["n"], ut["N"], ut["excluded_seeds"]) == ("5", "5", "")
    capql = cell(rows, env="toy", algo="capql", metric="ut")
    assert (capql["n"], capql["N"], capql["excluded_seeds"], capql["std"]) == ("3", "5", "3;4", "0")
    ed = cell(rows, env="toy", algo="capql", metric="ed")
    assert ed["vs"] == "morl-fb" and float(ed["mean"]) == 0.5 and ed["n"] == "3"
    assert not [r for r in rows if r["algo"] == "morl-fb" and r["metric"] == "ed"]  # the base has no ED cell
    # toy3 has no known front and no normalisation data: no IGD / MUL / normalised UT rows.
    assert not [r for r in rows if r["env"] == "toy3" and r["metric"] in ("igd", "mul", "nu")]


def test_markdown_cells_list_excluded_seeds_and_reasons(toy_report):
    _, out, _ = toy_report
    md = (out / "tables" / "metrics.md").read_text()
    assert (
        "| capql | 2.50 ± 0.00 (3/5; −s3, −s4) | 6.00 ± 0.00 (3/5; −s3, −s4) | 0.50 ± 0.00 (3/5; −s3, −s4) |"
        in md
    )
    assert "| morl-fb | 4.00 ± 1.58 (5/5) | 9.00 ± 3.16 (5/5) | – |" in md
    assert "capql: s3 failed: RuntimeError: boom; s4 diverged at step 500: non-finite loss" in md
    # toy3: seed union {0, 1}; capql interrupted / running, the others miss seed 1; one seed shows no ±.
    assert "| capql | – (0/2; −s0, −s1) |" in md
    assert "| morl-fb | 3.23 (1/2; −s1) |" in md
    assert "s0 interrupted at env step 400 of 1000; s1 running at env step 200 of 1000" in md
    assert "morl-fb: s1 missing (no run folder for this seed)" in md
    assert "| Algorithm | UT | HV | ED(·, morl-fb) | CVaR@0.1 | EUM | Card. | IGD | MUL | Sparsity |" in md


def test_derived_reference_point_is_marked(toy_report):
    root, out, _ = toy_report
    md = (out / "tables" / "metrics.md").read_text()
    assert "| Algorithm | UT | HV† | ED(·, morl-fb) | CVaR@0.1 | EUM | Card. | Sparsity† |" in md
    assert "† HV reference point (" in md and "derived from the stored final returns" in md
    envs = {r["env"]: r for r in read_csv(out / "tables" / "envs.csv")}
    assert envs["toy"]["ref_derived"] == "false" and envs["toy"]["ref_point"] == "-1;-1"
    assert envs["toy3"]["ref_derived"] == "true"
    points = np.concatenate(
        [
            results.final_arrays(results.load_returns(p))[1].reshape(-1, 3)
            for p in sorted(root.glob("toy3/*/h1/seed-0"))
            if (p / results.RETURNS).exists()
        ]
    )
    ref = [float(v) for v in envs["toy3"]["ref_point"].split(";")]
    assert ref == pytest.approx(derive_ref(points), rel=1e-9)
    assert np.all(points > np.asarray(ref))


def test_ed_matrix(toy_report):
    _, out, _ = toy_report
    rows = read_csv(out / "tables" / "ed_matrix.csv")
    fb = cell(rows, env="toy", algo_a="morl-fb", algo_b="capql")
    assert float(fb["mean"]) == pytest.approx(2 / 3) and float(fb["std"]) == pytest.approx(
        np.std([0.5, 0.5, 1], ddof=1)
    )
    assert (fb["n"], fb["N"], fb["excluded_seeds"]) == ("3", "5", "3;4")
    md = (out / "tables" / "ed_matrix.md").read_text()
    assert "| morl-fb | 0.67 ± 0.29 (3/5; −s3, −s4) | – |" in md


def test_aggregate_and_poi(toy_report):
    _, out, _ = toy_report
    agg = read_csv(out / "tables" / "aggregate.csv")
    for metric in ("iqm", "median", "mean"):
        assert float(cell(agg, metric=metric, algo="morl-fb")["point"]) == pytest.approx(40.0)
        capql = cell(agg, metric=metric, algo="capql")
        assert float(capql["point"]) == float(capql["low"]) == float(capql["high"]) == 25.0
    assert cell(agg, metric="mean", algo="capql")["runs_per_task"] == "3"
    md = (out / "tables" / "aggregate.md").read_text()
    assert "Left out of the aggregate (no normalisation data in env_data): toy3." in md
    assert "toy: score 0 = random policy; score 100 = test topline." in md
    assert f"{REPS} replicates, seed 0" in md
    poi = read_csv(out / "tables" / "poi.csv")
    assert float(cell(poi, algo_x="capql", algo_y="morl-fb")["point"]) == pytest.approx(0.2)
    assert float(cell(poi, algo_x="morl-fb", algo_y="capql")["point"]) == pytest.approx(0.8)


def test_runtime_and_runs_tables(toy_report):
    _, out, _ = toy_report
    rt = read_csv(out / "tables" / "runtime.csv")
    capql = cell(rt, env="toy", algo="capql")
    assert (capql["n"], capql["N"]) == ("3", "5")
    assert float(capql["train_s"]) == pytest.approx(3.0)  # seeds 0-2: 2, 3, 4 s
    assert float(capql["env_steps_per_s"]) == pytest.approx(np.mean([1000 / 2, 1000 / 3, 1000 / 4]))
    assert capql["hosts"] == "box" and capql["devices"] == "cpu"
    runs = read_csv(out / "tables" / "runs.csv")
    assert len(runs) == 14
    assert cell(runs, env="toy", algo="capql", seed="3")["status"] == "failed"
    assert cell(runs, env="toy", algo="capql", seed="4")["included"] == "false"
    readme = (out / "README.md").read_text()
    assert (
        "Runs: 14 found (10 complete, 1 diverged, 1 failed, 1 interrupted, 1 running); 10 included" in readme
    )
    tex = (out / "tables" / "metrics.tex").read_text()
    assert r"\toprule" in tex and r"\midrule" in tex and r"\bottomrule" in tex
    assert r"2.50 $\pm$ 0.00 (3/5; $-$s3, $-$s4)" in tex and r"ed\_matrix" in tex


# ---------------------------------------------------------------------------- robustness


def test_empty_store(tmp_path):
    summary = build_report(tmp_path / "nothing", tmp_path / "out", reps=REPS, plots=False)
    assert summary.empty and summary.runs_found == 0
    assert "No complete runs were found" in (tmp_path / "out" / "README.md").read_text()
    # The CLI refuses a results root that does not exist (and creates nothing); an empty one is reported.
    res = CliRunner().invoke(app, ["--results", str(tmp_path / "missing"), "report", "--reps", "10"])
    assert res.exit_code == 2 and "does not exist" in res.stderr and not (tmp_path / "missing").exists()
    (tmp_path / "empty").mkdir()
    res = CliRunner().invoke(app, ["--results", str(tmp_path / "empty"), "report", "--reps", "10"])
    assert res.exit_code == 0, res.output
    assert res.stdout.strip() == str(tmp_path / "empty" / "_reports" / "default")
    assert "no complete runs" in res.stderr


def test_corrupt_returns_and_manifest_are_listed(tmp_path):
    root = tmp_path / "store"
    for s in range(3):
        write_run(root, "toy", "morl-fb", s, two_objective(2.0 + s, 2.0 + s), PREFS2)
    bad = results.run_dir(root, "toy", "morl-fb", "h1", 1) / results.RETURNS
    bad.write_bytes(b"PAR1 not really a parquet file")
    broken = results.run_dir(root, "toy", "morl-fb", "h1", 2) / results.MANIFEST
    broken.write_text("{ truncated")
    summary = build_report(root, tmp_path / "out", reps=REPS, plots=False)
    assert (summary.runs_included, summary.runs_excluded) == (1, 2)
    runs = read_csv(tmp_path / "out" / "tables" / "runs.csv")
    assert cell(runs, seed="1")["status"] == "corrupt"
    assert cell(runs, seed="1")["reason"].startswith("corrupt returns: toy/morl-fb/h1/seed-1/returns.parquet")
    assert cell(runs, seed="2")["reason"].startswith("corrupt manifest")
    md = (tmp_path / "out" / "tables" / "metrics.md").read_text()
    assert "| morl-fb | 2.00 (1/3; −s1, −s2) |" in md


def test_mixed_configs_refused_unless_allowed(tmp_path):
    root = toy_store(tmp_path / "store")
    write_run(root, "toy", "capql", 0, two_objective(5.0, 5.0), PREFS2, chash="h2", budget="cpu", norm=NORM)
    with pytest.raises(MixedRunsError, match="toy/capql: config hashes h1, h2; budgets cpu, smoke"):
        build_report(root, tmp_path / "out", reps=REPS, plots=False)
    res = CliRunner().invoke(app, ["--results", str(root), "report", "--reps", "10", "--no-plots"])
    assert res.exit_code == 2 and "--allow-mixed" in res.stderr and res.stdout == ""
    build_report(root, tmp_path / "mixed", reps=REPS, plots=False, allow_mixed=True)
    rows = read_csv(tmp_path / "mixed" / "tables" / "metrics.csv")
    assert float(cell(rows, env="toy", algo="capql@h2", metric="ut")["mean"]) == 5.0
    assert cell(rows, env="toy", algo="capql@h1", metric="ut")["n"] == "3"
    summary = build_report(root, tmp_path / "smoke", reps=REPS, plots=False, budget="smoke")
    assert summary.runs_found == 14
    assert "capql@" not in (tmp_path / "smoke" / "tables" / "metrics.csv").read_text()


def test_two_builds_are_byte_identical_with_plots(tmp_path):
    root = toy_store(tmp_path / "store")
    np.random.seed(1)
    first = build_report(root, tmp_path / "a", reps=REPS, seed=3)
    np.random.rand(17)  # advance the global stream between builds
    second = build_report(root, tmp_path / "b", reps=REPS, seed=3)
    assert first.files == second.files
    stems = [f for f in first.files if f != "report_manifest.json"]
    assert {
        "plots/front_toy.png",
        "plots/front_toy3.pdf",
        "plots/curves_toy.png",
        "plots/aggregate.pdf",
        "plots/poi.png",
        "plots/profiles.pdf",
        "tables/profiles.csv",
        "tables/metrics.tex",
        "tables/poi.md",
        "index.html",
    } <= set(stems)
    for rel in stems:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel


def test_cli_report_paths_formats_and_stale_files(tmp_path):
    root = toy_store(tmp_path / "store")
    out = tmp_path / "out"
    runner = CliRunner()
    res = runner.invoke(
        app,
        [
            "--results",
            str(root),
            "report",
            "--out",
            str(out),
            "--reps",
            "50",
            "--seed",
            "2",
            "--format",
            "csv,md",
            "--no-plots",
        ],
    )
    assert res.exit_code == 0, res.output
    assert res.stdout == f"{out}\n"
    assert (out / "tables" / "metrics.md").exists() and not (out / "tables" / "metrics.tex").exists()
    (out / "keep.txt").write_text("not ours")
    res = runner.invoke(
        app,
        [
            "--results",
            str(root),
            "report",
            "--out",
            str(out),
            "--reps",
            "50",
            "--format",
            "tex",
            "--no-plots",
        ],
    )
    assert res.exit_code == 0, res.output
    assert (out / "tables" / "metrics.tex").exists() and not (out / "tables" / "metrics.md").exists()
    assert (out / "keep.txt").exists()
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("")
    res = runner.invoke(app, ["--results", str(not_a_dir), "report", "--out", str(out)])
    assert res.exit_code == 2 and "not a directory" in res.stderr
    for args in (["--format", "xlsx"], ["--reps", "0"], ["--seed", "-1"]):
        res = runner.invoke(app, ["--results", str(root), "report", "--out", str(out), *args])
        assert res.exit_code == 2, (args, res.output)


def test_cell_formatting():
    assert tables.render_stat(tables.Stat(2.3612, 0.0101, 4, 5, (3,))) == "2.36 ± 0.01 (4/5; −s3)"
    assert tables.render_stat(tables.Stat(1.24e8, 2e5, 5, 5), scale=8) == "1.24 ± 0.00 (5/5)"
    assert tables.render_stat(tables.Stat(7.0, None, 1, 1)) == "7.00 (1/1)"
    assert tables.fmt_num(994300.0) == "9.94e+05" and tables.fmt_num(-0.001) == "-1.00e-03"
    assert tables.tex_escape("a_b & 5% ± c") == r"a\_b \& 5\% $\pm$ c"
    stat = tables.seed_stat({0: 1.0, 1: float("nan"), 2: 3.0}, [0, 1, 2, 3])
    assert (stat.mean, stat.n, stat.total, stat.excluded) == (2.0, 2, 4, (1, 3))


def test_reports_never_import_torch():
    code = "import morlbench.reports.build, morlbench.reports.plots, sys; assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_variant_labels_name_the_rows(tmp_path):
    root = tmp_path / "store"
    write_run(root, "toy", "morl-fb", 0, two_objective(4.0, 4.0), PREFS2, chash="ha", label="default")
    write_run(root, "toy", "morl-fb", 0, two_objective(2.0, 2.0), PREFS2, chash="hb", label="no-pg-explore")
    build_report(root, tmp_path / "out", reps=REPS, plots=False, allow_mixed=True)
    rows = read_csv(tmp_path / "out" / "tables" / "metrics.csv")
    assert float(cell(rows, env="toy", algo="morl-fb@no-pg-explore", metric="ut")["mean"]) == 2.0
    assert float(cell(rows, env="toy", algo="morl-fb@default", metric="ut")["mean"]) == 4.0


def test_performance_profiles_are_the_fraction_of_scores_above_tau(tmp_path):
    root = toy_store(tmp_path / "store")
    build_report(root, tmp_path / "out", reps=REPS, seed=3, plots=False)
    rows = read_csv(tmp_path / "out" / "tables" / "profiles.csv")
    agg = read_csv(tmp_path / "out" / "tables" / "aggregate.csv")
    algos = sorted({r["algo"] for r in rows})
    assert algos and algos == sorted({r["algo"] for r in agg})
    for algo in algos:
        mine = [r for r in rows if r["algo"] == algo]
        taus = [float(r["tau"]) for r in mine]
        fracs = [float(r["fraction"]) for r in mine]
        assert taus == sorted(taus) and taus[0] <= 0.0 and taus[-1] >= 100.0
        assert all(a >= b for a, b in itertools.pairwise(fracs))  # a survival function never rises
        assert fracs[-1] == 0.0  # the top threshold is at or above every score
        for r in mine:
            assert float(r["ci_low"]) <= float(r["fraction"]) + 1e-9 <= float(r["ci_high"]) + 2e-9


# ---------------------------------------------------------------------------- unfinished runs (issue 16 item 10)


def _eight_complete(root: Path) -> Path:
    """8 complete smoke runs: morl-fb and capql × envs toy, toyb × seeds 0, 1 (normalised UT 10a)."""
    for env in ("toy", "toyb"):
        for s in range(2):
            write_run(root, env, "morl-fb", s, two_objective(2.0 + s, 2.0 + s), PREFS2, norm=NORM)
            write_run(root, env, "capql", s, two_objective(4.0, 1.0), PREFS2, norm=NORM)
    return root


def test_a_running_run_of_another_config_never_makes_the_store_mixed(tmp_path):
    root = _eight_complete(tmp_path / "store")
    # The observed store: one run still running under another budget (so another config hash).
    write_run(root, "toy", "capql", 0, two_objective(9.0, 9.0), PREFS2, status="running", chash="h9",
              budget="cpu", norm=NORM, env_steps=300)
    summary = build_report(root, tmp_path / "out", reps=REPS, plots=False)  # before: MixedRunsError
    assert (summary.runs_included, summary.runs_excluded) == (8, 1)
    runs = read_csv(tmp_path / "out" / "tables" / "runs.csv")
    running = cell(runs, status="running")
    assert running["included"] == "false" and running["label"] == ""
    assert "running at env step 300 of 1000" in running["reason"]
    assert "no complete run has its configuration" in running["reason"]
    readme = (tmp_path / "out" / "README.md").read_text()
    assert "### Runs excluded from every aggregate" in readme and "toy/capql/h9/seed-0" in readme
    assert "1 runs are not complete" in readme
    rows = read_csv(tmp_path / "out" / "tables" / "metrics.csv")
    assert cell(rows, env="toy", algo="capql", metric="ut")["n"] == "2"  # the row is the complete config
    # With --allow-mixed the unfinished config makes no row of its own either.
    build_report(root, tmp_path / "mixed", reps=REPS, plots=False, allow_mixed=True)
    assert "@" not in (tmp_path / "mixed" / "tables" / "metrics.csv").read_text()


def test_a_running_run_on_a_new_env_creates_no_task(tmp_path):
    root = _eight_complete(tmp_path / "store")
    write_run(root, "walker2d", "capql", 0, two_objective(1.0, 1.0), PREFS2, status="running", norm=NORM,
              env_steps=200)
    summary = build_report(root, tmp_path / "out", reps=REPS, plots=False, budget="smoke")
    assert summary.envs == ("toy", "toyb") and summary.runs_excluded == 1
    agg = read_csv(tmp_path / "out" / "tables" / "aggregate.csv")
    # Before the fix walker2d became a task no algorithm had: both rows were left out, the tables empty.
    assert {r["algo"] for r in agg} == {"capql", "morl-fb"} and {r["tasks"] for r in agg} == {"2"}
    assert float(cell(agg, metric="mean", algo="capql")["point"]) == pytest.approx(25.0)
    poi = read_csv(tmp_path / "out" / "tables" / "poi.csv")
    assert float(cell(poi, algo_x="morl-fb", algo_y="capql")["point"]) == pytest.approx(0.5)
    runs = read_csv(tmp_path / "out" / "tables" / "runs.csv")
    assert "running at env step 200 of 1000" in cell(runs, env="walker2d")["reason"]
    md = (tmp_path / "out" / "tables" / "metrics.md").read_text()
    assert "walker2d" not in md  # no table for an env without an included run


# ---------------------------------------------------------------------------- evaluation protocols


def test_protocol_of_manifests_and_legacy_runs():
    from morlbench.reports.load import protocol_of, protocol_of_label

    assert protocol_of({"eval": {"prefs": 500, "episodes": 5}}) == "full"
    assert protocol_of({"eval": {"prefs": 50, "episodes": 5}}) == "custom"
    assert protocol_of({"eval": {"prefs": 500, "episodes": 5, "protocol": "smoke"}}) == "smoke"
    assert protocol_of({}) == "custom"
    assert protocol_of_label("capql@h1 [smoke]") == "smoke" and protocol_of_label("capql@h1") == "full"


def test_non_full_protocol_rows_are_labelled_and_never_pooled(tmp_path):
    root = tmp_path / "store"
    for s in range(3):
        write_run(root, "toy", "morl-fb", s, two_objective(2.0 + s, 2.0 + s), PREFS2, norm=NORM)
        write_run(root, "toy", "capql", s, two_objective(4.0, 1.0), PREFS2, norm=NORM)
        write_run(root, "toyb", "morl-fb", s, two_objective(9.0, 9.0), PREFS2, norm=NORM, protocol="smoke",
                  max_steps=20)
        write_run(root, "toyb", "capql", s, two_objective(1.0, 1.0), PREFS2, norm=NORM, protocol=None)
    build_report(root, tmp_path / "out", reps=REPS, plots=False)
    rows = read_csv(tmp_path / "out" / "tables" / "metrics.csv")
    assert {r["algo"] for r in rows if r["env"] == "toyb"} == {"capql [custom]", "morl-fb [smoke]"}
    assert {r["algo"] for r in rows if r["env"] == "toy"} == {"capql", "morl-fb"}
    agg = read_csv(tmp_path / "out" / "tables" / "aggregate.csv")
    assert {r["algo"] for r in agg} == {"capql", "morl-fb"} and {r["tasks"] for r in agg} == {"1"}
    md = (tmp_path / "out" / "tables" / "aggregate.md").read_text()
    assert "Rows of the custom, smoke evaluation protocol are left out of the aggregate" in md
    assert "Left out of the aggregate (no included full-protocol run): toyb." in md
    metrics_md = (tmp_path / "out" / "tables" / "metrics.md").read_text()
    assert "morl-fb [smoke]: smoke evaluation protocol (2 λ × 2 episode(s), episodes capped at 20 steps)" in metrics_md
    assert "capql [custom]: custom evaluation protocol" in metrics_md
    assert "Evaluation protocols of the included runs: 3 custom, 6 full, 3 smoke." in (
        tmp_path / "out" / "README.md"
    ).read_text()


def test_a_smoke_only_store_aggregates_its_smoke_rows(tmp_path):
    root = tmp_path / "store"
    for s in range(2):
        write_run(root, "toy", "morl-fb", s, two_objective(2.0 + s, 2.0 + s), PREFS2, norm=NORM, protocol="smoke")
        write_run(root, "toy", "capql", s, two_objective(4.0, 1.0), PREFS2, norm=NORM, protocol="smoke")
    build_report(root, tmp_path / "out", reps=REPS, plots=False)
    agg = read_csv(tmp_path / "out" / "tables" / "aggregate.csv")
    assert {r["algo"] for r in agg} == {"capql [smoke]", "morl-fb [smoke]"}
    md = (tmp_path / "out" / "tables" / "aggregate.md").read_text()
    assert "### Normalised UT across envs (0 = random policy, 100 = topline), smoke evaluation protocol" in md
    assert "not comparable with full-protocol results" in md
    ed = (tmp_path / "out" / "tables" / "metrics.md").read_text()
    assert "ED(·, morl-fb [smoke])" in ed  # the ED base is found through the protocol suffix


def test_protocols_of_one_config_are_mixed(tmp_path):
    root = tmp_path / "store"
    write_run(root, "toy", "capql", 0, two_objective(4.0, 1.0), PREFS2)
    write_run(root, "toy", "capql", 1, two_objective(4.0, 1.0), PREFS2, protocol="smoke")
    with pytest.raises(MixedRunsError, match="evaluation protocols full, smoke"):
        build_report(root, tmp_path / "out", reps=REPS, plots=False)
    build_report(root, tmp_path / "out", reps=REPS, plots=False, allow_mixed=True)
    rows = read_csv(tmp_path / "out" / "tables" / "metrics.csv")
    assert {r["algo"] for r in rows} == {"capql@h1", "capql@h1 [smoke]"}


# ---------------------------------------------------------------------------- display factors and formats


def test_display_factors_follow_the_data(tmp_path):
    root = tmp_path / "store"
    for s in range(2):
        # UT = 4 + s under a paper factor of 10³ (a smoke run: the paper's factor would print 0.00);
        # HV = 2·(4 + s)·3e4 − (4 + s)² ≈ 2.7e5 with no paper factor.
        g = np.array([[[4.0 + s, 3.0e4]] * 2, [[3.0e4, 4.0 + s]] * 2])
        write_run(root, "toy", "capql", s, g, PREFS2, ref=(0.0, 0.0), scales={"ut_scale": 3, "hv_scale": 0})
    build_report(root, tmp_path / "out", reps=REPS, plots=False)
    md = (tmp_path / "out" / "tables" / "metrics.md").read_text()
    hv = [2 * (4 + s) * 3e4 - (4 + s) ** 2 for s in range(2)]
    assert "| Algorithm | UT | HV (×10⁵) |" in md
    assert f"| capql | 4.50 ± 0.71 (2/2) | {np.mean(hv) / 1e5:.2f} ± {np.std(hv, ddof=1) / 1e5:.2f} (2/2) |" in md
    assert "Display factors: UT unscaled (chosen from the data; the paper's tables use ×10³); HV ×10⁵ (chosen" in md
    tex = (tmp_path / "out" / "tables" / "metrics.tex").read_text()
    assert r"HV ($\times 10^{5}$)" in tex and r"the paper's tables use $\times 10^{3}$)" in tex
    assert "textasciicircum" not in tex
    runtime = (tmp_path / "out" / "tables" / "runtime.md").read_text()
    assert "| seeds | budget | env steps | internal eval steps | updates |" in runtime
    assert "| toy | capql | 2/2 | smoke (1000) | 1000 | 0 | 10 | 2.50 |" in runtime


def test_single_run_intervals_are_flagged(tmp_path):
    root = tmp_path / "store"
    write_run(root, "toy", "morl-fb", 0, two_objective(2.0, 2.0), PREFS2, norm=NORM)
    write_run(root, "toy", "capql", 0, two_objective(4.0, 1.0), PREFS2, norm=NORM)
    write_run(root, "toy", "capql", 1, two_objective(4.0, 2.0), PREFS2, norm=NORM)
    build_report(root, tmp_path / "out", reps=REPS, plots=False)
    md = (tmp_path / "out" / "tables" / "aggregate.md").read_text()
    assert "| morl-fb | 20.00 [20.00, 20.00]‡ |" in md
    assert "| capql | 25.00 [25.00, 30.00] |" in md or "| capql | 27.50 [25.00, 30.00] |" in md
    assert "‡ morl-fb: a single run on some task" in md
    agg = read_csv(tmp_path / "out" / "tables" / "aggregate.csv")
    assert cell(agg, metric="mean", algo="morl-fb")["single_run_tasks"] == "1"


def test_real_runs_of_two_protocols_are_labelled_from_their_manifests(tmp_path):
    # Two tiny real random runs on DST: the smoke protocol and a custom one (4 λ × 1 episode); the report
    # reads eval.protocol from the runner's own manifests.
    from _runs import request

    from morlbench import runner

    root = tmp_path / "runs"
    assert runner.run_one(request(root, eval_protocol="smoke", eval_prefs=None, eval_episodes=None)).status == (
        "complete"
    )
    assert runner.run_one(request(root, seed=1)).status == "complete"
    build_report(root, tmp_path / "out", reps=REPS, plots=False, allow_mixed=True)
    labels = {r["algo"] for r in read_csv(tmp_path / "out" / "tables" / "metrics.csv")}
    assert len(labels) == 2 and any(lb.endswith(" [smoke]") for lb in labels)
    assert any(lb.endswith(" [custom]") for lb in labels)
    md = (tmp_path / "out" / "tables" / "metrics.md").read_text()
    assert "smoke evaluation protocol (" in md and "custom evaluation protocol (4 λ × 1 episode(s)" in md


def test_runs_that_disagree_on_env_data_are_noted(tmp_path):
    root = tmp_path / "store"
    write_run(root, "toy", "capql", 0, two_objective(4.0, 1.0), PREFS2)
    write_run(root, "toy", "capql", 1, two_objective(4.0, 1.0), PREFS2, ref=(-2.0, -1.0))
    build_report(root, tmp_path / "out", reps=REPS, plots=False)
    md = (tmp_path / "out" / "tables" / "metrics.md").read_text()
    assert "runs of toy disagree on the reference point or env data; used those of toy/capql/h1/seed-0" in md
    write_run(root, "toy", "capql", 1, two_objective(4.0, 1.0), PREFS2)  # now they agree
    build_report(root, tmp_path / "out", reps=REPS, plots=False)
    assert "disagree" not in (tmp_path / "out" / "tables" / "metrics.md").read_text()
