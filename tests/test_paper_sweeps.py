"""The paper's named sweeps and their report sections: every named sweep parses and lists its grid, the
``--budget/--envs/--seeds`` overrides, the constrained-preference switches of pd-morl and q-pensieve, the
transcribed paper numbers, and sweeps run end to end whose ``paper`` report sections are read back."""

from __future__ import annotations

import json
import textwrap
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from _runs import invoke, sweep_file
from morlbench import sweep as sweeps
from morlbench.core import weights
from morlbench.reports import paper

NEW_SWEEPS = ("paper-discrete", "constrained-prefs", "tchebycheff", "stochastic-rewards", "backward-input")


def _dry(tmp_path: Path, *args: str) -> tuple[int, list[dict], str]:
    res = invoke([f"--results={tmp_path / 'runs'}", "sweep", *args, "--dry-run", "--json"])
    rows = json.loads(res.stdout) if res.exit_code == 0 else []
    return res.exit_code, rows, res.stderr if hasattr(res, "stderr") else res.output


# ---------------------------------------------------------------------------- named sweeps


@pytest.mark.parametrize("name", sweeps.sweep_names())
def test_every_named_sweep_parses_and_dry_run_lists_its_grid(tmp_path, name):
    from morlbench import registry

    sweep = sweeps.load_sweep(name)
    if set(sweep.algorithms()) & set(registry.REFERENCE) and not registry.reference_available():
        pytest.skip("needs the reference extra")
    entries = sweep.expand(tmp_path)
    code, rows, _ = _dry(tmp_path, name)
    assert code == 0
    assert rows and len(rows) <= len(entries)  # runs of one config share a folder
    assert {r["action"] for r in rows} == {"run"}
    assert {r["key"].split("/")[0] for r in rows} == {e.request.env for e in entries}
    if name != "fidelity":
        assert sweep.paper, f"sweeps/{name}.toml has no paper key"


def test_new_sweeps_grids():
    grid = {n: sweeps.load_sweep(n) for n in NEW_SWEEPS}
    disc = grid["paper-discrete"]
    assert disc.budget == "paper" and disc.seeds == (0, 1, 2, 3, 4) and disc.envs == ("dst", "fruit-tree")
    assert set(disc.algos) == {"pd-morl", "envelope", "pcn", "morld", "sfols", "morl-fb"}
    con = {v.label: (v.algo, dict(v.overrides)) for v in grid["constrained-prefs"].variants}
    assert con == {"morl-fb constrained": ("morl-fb", {"train_prefs": "constrained"}),
                   "pd-morl constrained": ("pd-morl", {"train_prefs": "constrained"}),
                   "q-pensieve constrained": ("q-pensieve", {"pref_sampler": "constrained"})}
    assert grid["constrained-prefs"].envs == ("hopper3d", "ant3d", "humanoid2d")
    tch = {v.label: dict(v.overrides) for v in grid["tchebycheff"].variants}
    assert tch == {"linear": {}, "tchebycheff": {"scalarization": "tchebycheff", "tch_mu": 0.1, "tch_ref": [2.0, 0.0]}}
    assert grid["tchebycheff"].envs == ("halfcheetah2d",)
    sig = sorted(float(v.overrides.get("reward_noise_std", 0.0)) for v in grid["stochastic-rewards"].variants)
    assert sig == [0.0, 0.1, 0.5, 1.0]
    back = {v.label: dict(v.overrides) for v in grid["backward-input"].variants}
    assert back == {"B(s)": {"backward_input": "s"}, "B(s,a)": {"backward_input": "sa"}}


def test_list_sweeps_shows_the_paper_column():
    res = invoke(["list", "sweeps", "--json"])
    assert res.exit_code == 0
    rows = {r["sweep"]: r for r in json.loads(res.stdout)}
    assert set(NEW_SWEEPS) <= set(rows)
    assert rows["tchebycheff"]["paper"] == "tab:stch"
    assert rows["paper-discrete"]["paper"].startswith("tab:discrete")
    assert rows["fidelity"]["paper"] == "—"


def test_paper_key_must_be_a_string():
    with pytest.raises(sweeps.SweepError, match="paper must be a string"):
        sweeps.parse_sweep('paper = 3\nalgos = ["random"]\nenvs = ["dst"]\n', name="t", source="t.toml")


# ---------------------------------------------------------------------------- overrides


def test_overrides_replace_budget_envs_and_seeds_of_every_variant(tmp_path):
    code, rows, _ = _dry(tmp_path, "tchebycheff", "--budget", "cpu", "--envs", "dst", "--seeds", "1")
    assert code == 0
    assert [r["budget"] for r in rows] == ["cpu", "cpu"]
    assert {r["key"].split("/")[0] for r in rows} == {"dst"}
    assert {r["key"].split("/")[3] for r in rows} == {"seed-0"}
    assert sorted(r["label"] for r in rows) == ["linear", "tchebycheff"]
    code, rows, _ = _dry(tmp_path, "tchebycheff", "--seeds", "0,3", "--budget", "50k")
    assert sorted({r["key"].split("/")[3] for r in rows}) == ["seed-0", "seed-3"] and {r["budget"] for r in rows} == {
        50000}
    code, rows, _ = _dry(tmp_path, "tchebycheff", "--seeds", "2-4")
    assert sorted({r["key"].split("/")[3] for r in rows}) == ["seed-2", "seed-3", "seed-4"]
    # the budget changes the run's identity (its folder); the paper budget is the file's
    _, at_paper, _ = _dry(tmp_path, "tchebycheff", "--envs", "dst", "--seeds", "1")
    _, at_cpu, _ = _dry(tmp_path, "tchebycheff", "--envs", "dst", "--seeds", "1", "--budget", "cpu")
    assert {r["budget"] for r in at_paper} == {"paper"}
    assert {r["key"] for r in at_paper}.isdisjoint(r["key"] for r in at_cpu)


def test_overridden_envs_restrict_variants_that_name_their_own_envs(tmp_path):
    # experts: one variant per (env, λ) of a per-env grid; --envs hopper3d keeps hopper3d's 4 (d = 3)
    code, rows, _ = _dry(tmp_path, "experts", "--budget", "smoke", "--envs", "hopper3d", "--seeds", "1")
    assert code == 0 and len(rows) == 4 and {r["key"].split("/")[0] for r in rows} == {"hopper3d"}
    _, rows, _ = _dry(tmp_path, "experts", "--envs", "hopper3d,halfcheetah2d", "--seeds", "1")
    assert len(rows) == 4 + 6
    res = invoke([f"--results={tmp_path}", "sweep", "experts", "--envs", "dst", "--dry-run"])
    assert res.exit_code == 2 and "no runs left" in res.output


def test_overridden_envs_skip_pairs_of_another_action_kind(tmp_path):
    res = invoke([f"--results={tmp_path}", "sweep", "constrained-prefs", "--envs", "dst", "--seeds", "1",
                  "--dry-run"])
    assert res.exit_code == 0
    assert "skipped q-pensieve on dst: q-pensieve has no discrete actions" in res.output
    assert "overridden: envs dst; seeds 0" in res.output
    _, rows, _ = _dry(tmp_path, "constrained-prefs", "--envs", "dst", "--seeds", "1")
    assert sorted(r["label"] for r in rows) == ["morl-fb constrained", "pd-morl constrained"]


def test_sweep_with_overrides_keeps_the_file_sweep_unchanged():
    base = sweeps.load_sweep("ablations")
    small = base.with_overrides(budget="smoke", envs=["dst"], seeds=[0])
    assert small.overrides == {"budget": "smoke", "envs": ["dst"], "seeds": [0]}
    assert all(v.envs == ("dst",) and v.seeds == (0,) and v.budget == "smoke" for v in small.variants)
    # the z_dim variants name their own env (hopper3d): --envs dst drops them instead of moving them
    assert len(small.variants) == len([v for v in base.variants if v.envs is None]) < len(base.variants)
    both = base.with_overrides(envs=["dst", "hopper"])
    assert [v.envs for v in both.variants if v.label.startswith("z_dim")] == [("hopper3d",)] * 4
    assert base.budget == "paper" and base.overrides == {} and base.variants[-1].envs == ("hopper3d",)
    assert base.with_overrides() is base


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--budget", "cpuu"], "unknown budget 'cpuu'; did you mean 'cpu'?"),
        (["--budget", "0"], "must be positive"),
        (["--budget", "1.5k5"], "--budget"),
        (["--envs", "dts"], "unknown env 'dts'; did you mean 'dst'?"),
        (["--envs", ","], "--envs: give at least one env"),
        (["--envs", "dst,dst"], "repeated env"),
        (["--seeds", "0,0"], "repeated seeds"),
        (["--seeds", "0"], "must be positive"),
        (["--seeds", "4-2"], "empty range"),
        (["--seeds", "a"], "expected a count N"),
    ],
)
def test_bad_overrides_are_usage_errors(tmp_path, args, needle):
    res = invoke([f"--results={tmp_path}", "sweep", "tchebycheff", *args, "--dry-run"])
    assert res.exit_code == 2
    assert needle in res.output
    assert not (tmp_path / "dst").exists()


def test_override_leaving_no_run_is_a_usage_error(tmp_path):
    path = sweep_file(tmp_path, 'algos = ["q-pensieve"]\nenvs = ["hopper3d"]\n')
    res = invoke([f"--results={tmp_path}", "sweep", str(path), "--envs", "dst", "--dry-run"])
    assert res.exit_code == 2
    assert "no runs left (overridden: envs dst)" in res.output


# ---------------------------------------------------------------------------- constrained switches


def _build(algo: str, env: str, overrides: dict):
    import torch

    from conftest import make_handle
    from morlbench import configs, registry
    from morlbench.core.seeding import SeedBundle

    cls = registry.load(algo)
    cfg = configs.resolve(cls, algo, env, "smoke", overrides)
    torch.manual_seed(0)
    return cls(cfg, make_handle(env), seeds=SeedBundle(0), device="cpu")


def _in_set(prefs: np.ndarray, d: int) -> bool:
    allowed = weights.constrained_set(d)
    return all(np.any(np.all(np.isclose(p, allowed, atol=1e-6), axis=1)) for p in np.asarray(prefs).reshape(-1, d))


def test_pd_morl_constrained_draws_behaviour_and_her_prefs_from_the_small_set():
    agent = _build("pd-morl", "dst", {"train_prefs": "constrained", "random_steps": 8, "n_envs": 2})
    behaviour = np.stack([agent._episode_pref(i % 2) for i in range(40)])
    assert _in_set(behaviour, 2)
    assert {tuple(np.round(p, 6)) for p in behaviour} == {(1.0, 0.0), (0.0, 1.0), (0.5, 0.5)}
    list(agent.train(60))
    stored = agent.buffer.pref[: len(agent.buffer)]
    assert len(stored) > 60  # HER copies were stored after the random phase
    assert _in_set(stored, 2)
    plain = _build("pd-morl", "dst", {"random_steps": 8, "n_envs": 2})
    assert not _in_set(np.stack([plain._episode_pref(0) for _ in range(20)]), 2)


def test_q_pensieve_constrained_draws_from_the_small_set():
    agent = _build("q-pensieve", "mo-mountaincarcontinuous-v0", {"pref_sampler": "constrained"})
    drawn = agent._draw_prefs(np.random.default_rng(0), 200)
    assert _in_set(drawn, 2) and len({tuple(p) for p in drawn}) == 3
    omega, prefset = agent.update_prefs()
    assert _in_set(prefset.numpy(), 2) and _in_set(omega.numpy(), 2)


# ---------------------------------------------------------------------------- transcribed numbers


def test_paper_numbers_are_packaged_and_match_the_paper():
    assert resources.files("morlbench.reports").joinpath("data", paper.DATA_FILE).is_file()
    cont = paper.paper_table("tab:continuous")["envs"]
    assert cont["hopper3d"]["cells"]["q-pensieve"] == {"ut": [1.82, 0.02], "hv": [1.25, 0.01], "ed": [0.35, 0.01]}
    assert cont["humanoid2d"]["scale"] == {"ut": 2, "hv": 7}
    assert cont["humanoid5d"]["cells"]["pcn"]["ut"] == [-0.10, 0.01]
    assert "ed" not in cont["ant3d"]["cells"]["morl-fb"] and cont["ant3d"]["cells"]["morl-fb"]["ut"] == [3.43, 0.22]
    assert len(cont) == 6 and all(len(e["cells"]) == 11 for e in cont.values())
    disc = paper.paper_table("tab:discrete")["envs"]
    assert disc["fruit-tree"]["optimal"] == {"ut": 5.08, "hv": 1.25} and disc["dst"]["scale"]["hv"] == 2
    assert disc["dst"]["cells"]["pcn"]["hv"] == [8.71, 1.49]
    con = paper.paper_table("tab:continuous_constraint")["envs"]
    assert con["ant3d"]["cells"]["q-pensieve"] == {"ut": [0.49, 0.02], "hv": [0.51, 0.0], "ed": [0.26, 0.04]}
    assert paper.paper_table("tab:stch")["envs"]["halfcheetah2d"]["cells"]["tchebycheff"]["ut"] == [6.33, 0.02]
    assert paper.paper_table("tab:cvar")["envs"]["walker2d"]["cells"]["morl-fb"] == {"cvar": [2304.02]}
    assert paper.paper_table("tab:time_comparison")["seconds"]["q-pensieve"] == 12960
    assert paper.paper_table("tab:ablation_z_dim")["envs"]["hopper3d"]["cells"]["z_dim=150"]["ut"] == [2.36, 0.01]
    abl = paper.paper_table("tab:MORL_ablation_bar")["envs"]["humanoid2d"]["cells"]
    assert abl["no-q-loss"] == {"ut": [-1.43, 0.14], "hv": [0.96, 0.0]}


def test_switches_classify_stored_configs():
    assert paper.switches("morl-fb", {"train_prefs": "uniform", "scalarization": "linear",
                                      "reward_noise_std": 0.0, "backward_input": "s", "q_loss": "reward",
                                      "measure_loss": True, "z_sampling": "preference-guided"}) == {}
    assert paper.switches("q-pensieve", {"pref_sampler": "constrained"}) == {"constrained": True}
    assert paper.switches("q-pensieve", {"pref_sampler": "dirichlet"}) == {}
    assert paper.switches("morl-fb", {"reward_noise_std": 0.5}) == {"reward_noise_std": 0.5}
    assert paper.switches("morl-fb", {"q_loss": "none"}) == {"ablation": "no-q-loss"}
    assert paper.switches("fb", {"q_loss": "none", "measure_loss": False}) == {}  # ablations are morl-fb's
    assert paper.switches("morl-fb", {"measure_loss": False, "backward_input": "sa"}) == {
        "ablation": "no-measure-loss", "backward_input": "sa"}


# ---------------------------------------------------------------------------- end to end


def _section_tables(report: Path, stem: str) -> str:
    return (report / "tables" / f"{stem}.md").read_text()


def _csv(report: Path, stem: str) -> pd.DataFrame:
    return pd.read_csv(report / "tables" / f"{stem}.csv")


_FAST = textwrap.dedent("""
    envs = ["dst"]
    seeds = [0, 1]
    budget = 300
    [run]
    eval_prefs = 4
    eval_episodes = 1
    [[variant]]
    algo = "morl-fb"
    label = "linear"
    [[variant]]
    algo = "morl-fb"
    label = "tchebycheff"
    set = { scalarization = "tchebycheff", tch_mu = 0.1, tch_ref = [2.0, 0.0] }
    [[variant]]
    algo = "morl-fb"
    label = "sigma=0.5"
    set = { reward_noise_std = 0.5 }
    [[variant]]
    algo = "morl-fb"
    label = "morl-fb constrained"
    set = { train_prefs = "constrained" }
    [[variant]]
    algo = "pd-morl"
    label = "pd-morl constrained"
    set = { train_prefs = "constrained" }
""")


@pytest.mark.slow
def test_tiny_store_builds_paper_sections_with_reference_columns(tmp_path):
    """Five tiny runs (300 steps, 4 λ × 1 episode) and a report: about 30 s on 2 shared cores."""
    from morlbench import metrics
    from morlbench.reports.build import build_report

    root = tmp_path / "runs"
    path = sweep_file(tmp_path, _FAST)
    res = invoke([f"--results={root}", "--quiet", "sweep", str(path), "--backend=debug", "--seeds", "1"])
    assert res.exit_code == 0, res.output
    out = tmp_path / "report"
    summary = build_report(root, out, reps=100, allow_mixed=True)
    files = set(summary.files)
    for stem in ("paper_discrete", "paper_constrained", "paper_tchebycheff", "paper_noise", "paper_cvar",
                 "runtime_paper"):
        assert {f"tables/{stem}.{x}" for x in ("csv", "md", "tex")} <= files, stem
    assert not any("paper_continuous" in f or "paper_backward" in f or "paper_ablations" in f for f in files)
    assert "plots/paper_noise.png" in files
    # main discrete table: the linear morl-fb row, the paper's columns, the known-front optimum
    disc = _section_tables(out, "paper_discrete")
    assert "| morl-fb@linear [custom] | MORL-FB |" in disc and "| 6.43 ± 0.10 |" in disc
    assert "| (Envelope: no runs) | Envelope | – | 6.53 ± 0.00 | – | 9.91 ± 0.00 | – | 0.77 ± 0.00 |" in disc
    assert "| optimum (known front) | Optimal |" in disc and "| 6.89 |" in disc
    frame = _csv(out, "paper_discrete")
    hv = frame[(frame["row"] == "morl-fb@linear [custom]") & (frame["metric"] == "hv")].iloc[0]
    assert hv["paper_mean"] == pytest.approx(992.0) and hv["n"] == 1
    # our UT is the stored final evaluation's UT
    from morlbench import results

    run_dir = next(p for p in (root / "dst" / "morl-fb").glob("*/seed-0")
                   if results.read_manifest(p).get("label") == "linear")
    prefs, g = results.final_arrays(results.load_returns(run_dir))[:2]
    ut = frame[(frame["row"] == "morl-fb@linear [custom]") & (frame["metric"] == "ut")].iloc[0]["mean"]
    assert ut == pytest.approx(metrics.utility(g, prefs))
    # constrained: both constrained rows, ED against the constrained morl-fb row, uniform-training UT
    con = _section_tables(out, "paper_constrained")
    assert "morl-fb@morl-fb constrained [custom]" in con and "pd-morl [custom]" in con
    assert "ED(·, morl-fb@morl-fb constrained [custom])" in con
    assert "morl-fb@linear" not in con.split("|:---")[1]  # no unconstrained row in the body
    # tchebycheff and noise: rows by switch, the σ of each row
    tch = _section_tables(out, "paper_tchebycheff")
    assert "| dst | morl-fb@tchebycheff [custom] | smooth Tchebycheff μ=0.1, r_ref=[2.0, 0.0] |" in tch
    assert "| dst | morl-fb@linear [custom] | linear |" in tch
    noise = _section_tables(out, "paper_noise")
    assert "| σ=0 |" in noise and "| σ=0.5 |" in noise and "tchebycheff" not in noise
    page = (out / "index.html").read_text()
    assert "Paper: stochastic rewards (fig:MORLFB_noise)" in page and "plots/paper_noise.png" in page


@pytest.mark.slow
def test_named_sweeps_at_smoke_budget_on_one_smoke_env_and_their_report(tmp_path):
    """The constrained, tchebycheff and stochastic sweeps at the smoke budget on dst, one seed (debug backend),
    then the report's paper sections from the store alone. About 80 s on 2 shared cores."""
    from morlbench.reports.build import build_report

    root = tmp_path / "runs"
    for name in ("constrained-prefs", "tchebycheff", "stochastic-rewards"):
        res = invoke([f"--results={root}", "--quiet", "sweep", name, "--budget", "smoke", "--envs", "dst",
                      "--seeds", "1", "--backend=debug"])
        assert res.exit_code == 0, res.output
    out = tmp_path / "report"
    build_report(root, out, reps=100, allow_mixed=True)
    con = _csv(out, "paper_constrained")
    assert set(con["row"]) == {"morl-fb@morl-fb constrained [smoke]", "pd-morl [smoke]"}
    assert set(con[con["metric"] == "ut"]["n"]) == {1}
    tch = _section_tables(out, "paper_tchebycheff")
    assert "morl-fb@tchebycheff [smoke]" in tch and "| linear |" in tch
    noise = _csv(out, "paper_noise")
    assert sorted(noise[noise["metric"] == "ut"]["paper_entry"]) == ["σ=0", "σ=0.1", "σ=0.5", "σ=1"]
    disc = _section_tables(out, "paper_discrete")
    assert "| 6.43 ± 0.10 |" in disc and "(PD-MORL: no runs)" in disc
