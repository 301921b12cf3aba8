"""Sweeps: spec parsing and expansion, dry runs, the local / debug / submitit backends, grid
status, ``validate``, bad input, and a sweep whose parent is SIGKILL-ed half way."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import textwrap
import threading
from importlib import util
from pathlib import Path

import pandas as pd
import pytest

from _runs import (
    invoke,
    live_group_members,
    manifest,
    request,
    returns,
    spawn,
    sweep_file,
    wait_for,
)
from morlbench import executors, registry, results, runner
from morlbench import sweep as sweeps
from morlbench.core.config import parse_literal

HAVE_REPORTS = util.find_spec("morlbench.reports.build") is not None

_TINY_RUN = """
[run]
eval_prefs = 4
eval_episodes = 1
checkpoint_every = 40
"""


def _parse(text: str) -> sweeps.Sweep:
    return sweeps.parse_sweep(textwrap.dedent(text), name="t", source="t.toml")


# ---------------------------------------------------------------------------- spec parsing


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('algos = ["random"]\nenvs = ["dst"]\nseed = [0]\n', "unknown key 'seed'; did you mean 'seeds'?"),
        ('algos = "all-discrte"\nenvs = ["dst"]\n', "did you mean 'all-discrete'?"),
        ('algos = ["random"]\n', "envs is required"),
        ('envs = ["dst"]\n', "no runs"),
        ('algos = ["random"]\nenvs = ["dst"]\nseeds = [0, 0]\n', "repeated seeds"),
        ('algos = ["random"]\nenvs = ["dst"]\nseeds = -2\n', "must be positive"),
        ('algos = ["random"]\nenvs = ["dst"]\nbudget = 0\n', "must be positive"),
        ('algos = ["random"]\nenvs = ["dst"]\nbudget = true\n', "expected smoke | cpu | paper"),
        ('algos = ["random"]\nenvs = ["dst"]\n[run]\neval_prefz = 3\n', "did you mean 'eval_prefs'?"),
        ('algos = ["random"]\nenvs = ["dst"]\n[run]\neval_prefs = "3"\n', "expected int"),
        ('algos = ["random"]\nenvs = ["dst"]\n[set]\nlog_every = 3\n', "set.log_every: expected a table"),
        ('envs = ["dst"]\n[[variant]]\nlabel = "x"\n', "variant 1: algo is required"),
        ('envs = ["dst"]\n[[variant]]\nalgo = "random"\nsets = {a = 1}\n', "did you mean 'set'?"),
        ('name = "../x"\nalgos = ["random"]\nenvs = ["dst"]\n', "invalid sweep name"),
        ('algos = ["random"\n', "not valid TOML"),
    ],
)
def test_bad_specs_are_rejected_with_a_clear_message(text, needle):
    with pytest.raises(sweeps.SweepError) as err:
        _parse(text)
    assert needle in str(err.value)


def test_all_selections_follow_the_registry_and_skip_other_action_kinds(monkeypatch, tmp_path):
    kinds = {"both": {"discrete", "continuous"}, "disc": {"discrete"}, "cont": {"continuous"}}
    monkeypatch.setattr(registry, "ALGORITHMS", dict.fromkeys(kinds, "x:y"))
    monkeypatch.setattr(sweeps, "_action_kinds", lambda name: frozenset(kinds[name]))
    base = 'envs = ["dst", "hopper3d"]\nseeds = 2\nbudget = 100\n'
    entries, notes = _parse(f'algos = "all"\n{base}').expand_with_notes(tmp_path)
    pairs = [(e.request.algo, e.request.env, e.request.seed) for e in entries]
    assert pairs == [("both", "dst", 0), ("disc", "dst", 0), ("both", "hopper3d", 0), ("cont", "hopper3d", 0),
                     ("both", "dst", 1), ("disc", "dst", 1), ("both", "hopper3d", 1), ("cont", "hopper3d", 1)]
    assert notes == ["skipped cont on dst: cont has no discrete actions",
                     "skipped disc on hopper3d: disc has no continuous actions"]
    disc = _parse(f'algos = "all-discrete"\n{base}').expand(tmp_path)
    assert sorted({e.request.algo for e in disc}) == ["both", "disc"]
    cont = _parse(f'algos = "all-continuous"\nexclude = ["both"]\n{base}').expand(tmp_path)
    assert {(e.request.algo, e.request.env) for e in cont} == {("cont", "hopper3d")}
    # A new algorithm joins the named sweeps without edits.
    kinds["newcomer"] = {"discrete"}
    monkeypatch.setitem(registry.ALGORITHMS, "newcomer", "x:y")
    assert "newcomer" in {e.request.algo for e in _parse(f'algos = "all"\n{base}').expand(tmp_path)}
    # Explicit names are kept even on an env of another kind: planning reports that as an error.
    explicit = _parse(f'algos = ["cont"]\n{base}').expand(tmp_path)
    assert {e.request.env for e in explicit} == {"dst", "hopper3d"}


def test_named_sweeps_parse_and_are_listed():
    names = sweeps.sweep_names()
    assert {"smoke", "discrete", "paper-continuous", "ablations"} <= set(names)
    specs = {s.name: s for s in sweeps.named_sweeps()}
    assert specs["smoke"].algos == "all" and specs["smoke"].envs == ("dst", "hopper3d")
    assert specs["smoke"].seeds == (0,) and specs["smoke"].budget == "smoke"
    assert specs["discrete"].algos == "all-discrete" and specs["discrete"].seeds == tuple(range(5))
    assert specs["paper-continuous"].envs == ("halfcheetah2d", "walker2d", "hopper3d", "ant3d", "humanoid2d",
                                              "humanoid5d")
    rows = json.loads(invoke(["list", "sweeps", "--json"]).stdout)
    assert {r["sweep"] for r in rows} >= set(names)
    smoke = next(r for r in rows if r["sweep"] == "smoke")
    registered = registry.names()
    assert 0 < smoke["runs"] <= 2 * len(registered)


def test_the_ablation_sweep_parses_without_morl_fb_and_fails_only_when_planned(monkeypatch, tmp_path):
    monkeypatch.setattr(registry, "ALGORITHMS", {"random": "morlbench.algorithms.random:RandomPolicy"})
    spec = sweeps.load_sweep("ablations")
    labels = [v.label for v in spec.variants]
    assert {"no-pg-explore", "pseudo-q-loss", "no-measure-loss", "no-q-loss", "q_loss_coef=0.25", "z_dim=50",
            "z_dim=300"} <= set(labels)
    sets = {v.label: dict(v.overrides) for v in spec.variants}
    assert sets["no-pg-explore"] == {"z_sampling": "gaussian"} and sets["no-measure-loss"] == {"measure_loss": False}
    assert sets["no-q-loss"] == {"q_loss": "none"} and sets["q_loss_coef=2"] == {"q_loss_coef": 2.0}
    envs = {v.label: v.envs for v in spec.variants}
    assert envs["z_dim=150"] == ("hopper3d",) and envs["no-q-loss"] is None and spec.envs == ("ant3d",)
    assert len(spec.expand(tmp_path)) == 13 * 5
    plan = sweeps.plan_sweep(spec, tmp_path)
    assert plan.errors and all("unknown algorithm 'morl-fb'" in e for e in plan.errors)
    res = invoke([f"--results={tmp_path}", "sweep", "ablations", "--dry-run"])
    assert res.exit_code == 2 and "unknown algorithm 'morl-fb'" in res.stderr


def test_variants_per_algo_sets_and_shared_folders(tmp_path):
    spec = _parse("""
        algos = ["random"]
        envs = ["dst"]
        seeds = [0]
        budget = 200
        [set.random]
        log_every = 100
        [[variant]]
        algo = "random"
        label = "same-as-base"
        set = { log_every = 100 }
        [[variant]]
        algo = "random"
        set = { log_every = 50 }
        seeds = [3]
        envs = ["fruit-tree"]
    """)
    entries = spec.expand(tmp_path)
    assert [(e.label, e.request.env, e.request.seed, dict(e.request.overrides)) for e in entries] == [
        ("random", "dst", 0, {"log_every": 100}),
        ("same-as-base", "dst", 0, {"log_every": 100}),
        ("random log_every=50", "fruit-tree", 3, {"log_every": 50}),
    ]
    plan = sweeps.plan_sweep(spec, tmp_path)
    assert not plan.errors
    assert [r.spec.label for r in plan.runs] == ["random+same-as-base", "random log_every=50"]
    assert len({r.spec.run_dir.parts[-2] for r in plan.runs}) == 2


@pytest.mark.parametrize("value", [0, -3, 2**40, 0.25, 1e-5, -2.5e10, float("inf"), True, False, "gaussian",
                                   "with \"quotes\" and \\ and é", [1, 2], [0.5, "a"], []])
def test_toml_literals_round_trip_through_set_parsing(value):
    assert parse_literal(executors.toml_literal(value)) == value


def test_the_child_command_plans_the_same_run_folder(tmp_path, monkeypatch):
    captured = []

    def fake_execute(p):
        captured.append(p)
        return runner.RunOutcome("complete", p.run_dir, 0)

    monkeypatch.setattr(runner, "execute", fake_execute)
    req = request(tmp_path, seed=7, env="hopper3d", overrides={"log_every": 50}, eval_every=100, curve_prefs=2,
                  ref_point=(-1.5, -2.0, -3.0), eval_width=8, threads=1)
    planned = runner.plan(req)
    spec = executors.RunSpec(req, planned.run_dir, "x")
    res = invoke(spec.argv())
    assert res.exit_code == 0, res.output
    assert captured[0].run_dir == planned.run_dir and captured[0].config_hash == planned.config_hash
    assert captured[0].request.ref_point == (-1.5, -2.0, -3.0)
    assert json.loads(res.stdout)["run_dir"] == str(planned.run_dir)


# ---------------------------------------------------------------------------- dry run and states


def test_dry_run_says_what_would_run_resume_or_skip(tmp_path, monkeypatch):
    path = sweep_file(tmp_path, 'algos = ["random"]\nenvs = ["dst"]\nseeds = 6\nbudget = 400\n' + _TINY_RUN)
    root = tmp_path / "runs"

    def actions():
        res = invoke([f"--results={root}", "sweep", str(path), "--dry-run", "--json"])
        assert res.exit_code == 0, res.output
        return [(r["action"], r["note"].split(" ")[0]) for r in json.loads(res.stdout)]

    assert actions() == [("run", "")] * 6
    dirs = [runner.plan(request(root, seed=s)).run_dir for s in range(6)]
    for seed in (0, 1, 2, 3, 4):
        runner.run_one(request(root, seed=seed))
    m = manifest(dirs[1])
    results.write_manifest(dirs[1], {**m, "status": "interrupted"})
    results.write_manifest(dirs[2], {**m, "status": "running"})  # its process is gone
    results.write_manifest(dirs[3], {**m, "status": "diverged", "diverged_at": 80})
    (dirs[4] / results.MANIFEST).write_text("{ not json")
    assert actions() == [("skip", "complete"), ("resume", "interrupted"), ("resume", "stale"),
                         ("skip", "diverged"), ("rerun", "unreadable"), ("run", "")]
    with runner._run_lock(dirs[2]) as held:  # a live process holds seed 2
        assert held
        assert actions()[2] == ("skip", "running")
    res = invoke([f"--results={root}", "sweep", str(path), "--dry-run"])
    assert "6 runs: 1 rerun, 2 resume, 1 run, 2 skip" in res.stderr


# ---------------------------------------------------------------------------- backends


_SMALL = 'algos = ["random"]\nenvs = ["dst", "fruit-tree"]\nseeds = [0]\nbudget = 200\n' + _TINY_RUN


def test_debug_backend_runs_in_process_then_skips(tmp_path):
    path = sweep_file(tmp_path, _SMALL)
    root = tmp_path / "runs"
    args = [f"--results={root}", "sweep", str(path), "--backend=debug", "--json"]
    first = invoke(args)
    assert first.exit_code == 0, first.output
    summary = json.loads(first.stdout)
    assert summary["executed"] == 2 and summary["complete"] == 2
    assert all(r["status"] == "complete" and r["exit_code"] == 0 for r in summary["results"])
    second = json.loads(invoke(args).stdout)
    assert second["executed"] == 0 and second["skipped"] == 2 and second["complete"] == 2
    record = json.loads((root / "_sweeps" / "mini.json").read_text())
    assert record["backend"] == "debug" and {r["status"] for r in record["runs"]} == {"skipped"}


def test_slurm_backend_through_submitit_debug_cluster(tmp_path):
    path = sweep_file(tmp_path, _SMALL)
    root = tmp_path / "runs"
    res = invoke([f"--results={root}", "sweep", str(path), "--backend=slurm", "--slurm-cluster=debug", "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["executed"] == 2 and summary["complete"] == 2
    assert list((root / "_slurm" / "mini").rglob("*")), "submitit wrote its job folder"
    for row in summary["results"]:
        assert manifest(Path(row["run_dir"]))["status"] == "complete"


def test_slurm_parameters_make_a_job_array_with_the_usr2_signal(tmp_path, monkeypatch):
    """The real Slurm executor, up to the sbatch script (a fake ``srun`` stands in for Slurm)."""
    bindir = tmp_path / "bin"
    bindir.mkdir()
    (bindir / "srun").write_text("#!/bin/sh\nexit 0\n")
    (bindir / "srun").chmod(0o755)
    monkeypatch.setenv("PATH", f"{bindir}{os.pathsep}{os.environ['PATH']}")
    backend = executors.make_backend("slurm", jobs=8, threads=2, slurm={
        "folder": tmp_path / "sub", "partition": "gpu", "time_min": 120, "mem_gb": 16, "gpus_per_node": 1})
    ex = backend.make_executor()
    assert ex._executor.max_num_timeout == 3
    ex._executor.parameters["map_count"] = 20
    script = ex._executor._make_submission_file_text("CMD", "uid")
    for line in ("--array=0-19%8", "--partition=gpu", "--time=120", "--signal=USR2@90", "--cpus-per-task=2",
                 "--gpus-per-node=1", "--mem=16GB"):
        assert f"#SBATCH {line}" in script, line


def _ppid(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


def _submitit_case(tmp_path, monkeypatch, **backend_opts):
    root = tmp_path / "runs"
    req = request(root)
    planned = runner.plan(req)
    spec = executors.RunSpec(req, planned.run_dir, "random")
    monkeypatch.setenv("MORLBENCH_FAULT", "hang@200")  # the first attempt waits at step 200 for the signal
    monkeypatch.setenv("MORLBENCH_FAULT_READY", str(tmp_path / "hanging"))
    backend = executors.SlurmBackend(folder=tmp_path / "submitit", cluster="local", **backend_opts)
    (handle,) = backend.submit_all([spec])
    return planned.run_dir, handle


def _check_requeued(tmp_path, monkeypatch, run_dir, handle, case):
    result = handle.wait(timeout=300)
    assert result is not None and result.status == "complete", result
    log = handle.job.stdout()
    assert "Caught signal SIGUSR2" in log and f"this job is {case}" in log
    assert "forwarding SIGUSR2" in log and "Requeued job" in log
    m = manifest(run_dir)
    assert m["status"] == "complete" and m["resumes"] == [200]
    assert (run_dir / "stderr.log").read_text().count("=== ") == 2  # one log header per attempt
    monkeypatch.delenv("MORLBENCH_FAULT")
    monkeypatch.delenv("MORLBENCH_FAULT_READY")
    ref = runner.run_one(request(tmp_path / "ref"))
    pd.testing.assert_frame_equal(returns(run_dir), returns(ref.run_dir))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_submitit_local_executor_preemption_checkpoints_requeues_and_resumes(tmp_path, monkeypatch):
    """The Slurm code path without Slurm: SIGUSR2 to the submitit job process (what Slurm sends
    on preemption or before the time limit) -> submitit calls :meth:`SweepJob.checkpoint`, which
    forwards it to the ``morlbench run`` child; the child checkpoints and exits, submitit
    requeues the job, and the requeued job resumes the run to the same returns."""
    run_dir, handle = _submitit_case(tmp_path, monkeypatch, time_min=20, signal_delay_s=60)
    hanging = tmp_path / "hanging"
    wait_for(lambda: hanging.is_dir() and any(hanging.iterdir()) and (run_dir / ".lock").exists(), 120,
             "the run to wait at step 200")
    child = int((run_dir / ".lock").read_text().split()[1])
    os.kill(_ppid(child), signal.SIGUSR2)  # the job process: submitit's handler runs there
    _check_requeued(tmp_path, monkeypatch, run_dir, handle, "preempted")


@pytest.mark.slow
def test_submitit_local_executor_timeout_checkpoints_requeues_and_resumes(tmp_path, monkeypatch):
    """As above, with the USR2 from ``LocalExecutor``'s own time limit (``timeout_min``,
    ``signal_delay_s``), as ``submitit/local/test_local.py::test_requeuing`` does."""
    run_dir, handle = _submitit_case(tmp_path, monkeypatch, time_min=40 / 60, signal_delay_s=25,
                                     max_num_timeout=3)
    _check_requeued(tmp_path, monkeypatch, run_dir, handle, "timed-out")
    assert "remaining timeouts" in handle.job.stdout()


_FAKE_CHILD = textwrap.dedent("""
    import json, os, signal, sys, time
    seed = int(next(a for a in sys.argv if a.startswith("--seed=")).split("=")[1])
    run_dir = sys.argv[-1]
    if seed == 0:
        caps = [os.environ[v] for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "MORLBENCH_THREADS")]
        print("some output")
        print(json.dumps({"status": "complete", "run_dir": run_dir, "exit_code": 0, "message": ",".join(caps)}))
    elif seed == 1:
        time.sleep(60)
    elif seed == 2:
        print("Traceback (most recent call last):", file=sys.stderr)
        print("MemoryError: out of memory", file=sys.stderr, flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    elif seed == 3:
        sys.exit(3)
""")


def test_local_backend_records_every_exit_code_and_signal(tmp_path, monkeypatch):
    """Fake children (a plain ``python -c``): thread caps, a timeout, a SIGKILL, a bare exit."""
    monkeypatch.setattr(executors.process, "child_command",
                        lambda argv: [sys.executable, "-c", _FAKE_CHILD, *argv])
    monkeypatch.setattr(executors.RunSpec, "argv", lambda self: [f"--seed={self.request.seed}", str(self.run_dir)])
    specs = [executors.RunSpec(request(tmp_path, seed=s), tmp_path / f"run{s}", f"r{s}") for s in range(4)]
    run_dir2 = specs[2].run_dir
    run_dir2.mkdir()
    results.write_manifest(run_dir2, {"status": "running", "env_steps": 40})
    backend = executors.LocalBackend(2, threads=3, timeout_s=2.0, grace_s=5.0)
    out, signum = executors.run_all(backend, specs)
    assert signum is None
    by_label = {r.label: r for r in out}
    assert by_label["r0"].status == "complete" and by_label["r0"].message == "3,3,3"
    assert by_label["r1"].status == "timeout" and by_label["r1"].signal == "SIGTERM"
    assert by_label["r2"].status == "failed" and by_label["r2"].signal == "SIGKILL"
    assert "MemoryError: out of memory" in by_label["r2"].message
    m = results.read_manifest(run_dir2)  # the parent recorded the death in the manifest
    assert m["status"] == "failed" and m["signal"] == "SIGKILL" and "killed by SIGKILL" in m["error"]
    assert by_label["r3"].status == "failed" and by_label["r3"].exit_code == 3
    for spec in specs:
        assert (spec.run_dir / "stdout.log").exists() and (spec.run_dir / "stderr.log").exists()
    assert "some output" in (specs[0].run_dir / "stdout.log").read_text()


def test_local_backend_stop_forwards_the_signal_and_cancels_pending_runs(tmp_path, monkeypatch):
    monkeypatch.setattr(executors.process, "child_command",
                        lambda argv: [sys.executable, "-c", "import time; time.sleep(60)", *argv])
    specs = [executors.RunSpec(request(tmp_path, seed=s), tmp_path / f"run{s}", f"r{s}") for s in range(3)]
    backend = executors.LocalBackend(1)
    handles = backend.submit_all(specs)
    wait_for(handles[0].running, 30, "the first child")
    threading.Timer(0.2, backend.stop, args=(signal.SIGTERM,)).start()
    out = [h.wait(timeout=60) for h in handles]
    backend.shutdown()
    assert out[0].status == "interrupted" and out[0].signal == "SIGTERM"
    assert [r.status for r in out[1:]] == ["cancelled", "cancelled"]


def test_status_view_plain_lines_and_eta():
    import io

    stream = io.StringIO()
    view = executors.StatusView(4, 2, stream=stream, interval_s=3600)
    done = executors.RunResult("dst/random/h/seed-0", Path("x"), "complete", 0, wall_s=10.0)
    failed = executors.RunResult("dst/random/h/seed-1", Path("y"), "failed", 1, wall_s=2.0, message="boom")
    view.update(2, [done])
    assert view.eta_s() == pytest.approx(20.0)  # 3 runs left, 2 at a time, 10 s each
    view.update(1, [failed])
    view.close()
    text = stream.getvalue()
    assert "[1/4] complete" in text and "[2/4] failed" in text and "(boom)" in text
    assert "2/4 done, 1 running, 1 failed" in text


# ---------------------------------------------------------------------------- grid status, validate


def test_store_grid_shows_every_status(tmp_path, monkeypatch):
    root = tmp_path / "runs"
    for seed in (0, 1, 2, 3, 4):
        runner.run_one(request(root, seed=seed))
    runner.run_one(request(root, seed=0, overrides={"log_every": 50}))
    monkeypatch.setenv("MORLBENCH_FAULT", "nan@200:seed=5")
    runner.run_one(request(root, seed=5))
    monkeypatch.delenv("MORLBENCH_FAULT")
    dirs = {s: runner.plan(request(root, seed=s)).run_dir for s in range(7)}
    m = manifest(dirs[1])
    results.write_manifest(dirs[1], {**m, "status": "failed", "exit_code": 1, "error": "RuntimeError: x"})
    results.write_manifest(dirs[2], {**m, "status": "interrupted", "signal": "SIGTERM", "interrupted_at": 120})
    results.write_manifest(dirs[3], {**m, "status": "running"})
    (dirs[4] / results.RETURNS).write_bytes(b"garbage")
    dirs[6].mkdir(parents=True)
    rows = json.loads(invoke([f"--results={root}", "list", "runs", "--json"]).stdout)
    base = {r["seed"]: (r["status"], r["note"]) for r in rows if r["config"] == dirs[0].parts[-2]}
    assert base[0][0] == "complete"
    assert base[1] == ("failed", "exit 1: RuntimeError: x")
    assert base[2] == ("interrupted", "SIGTERM at step 120; re-run to resume")
    assert base[3][0] == "running" and base[3][1].startswith("stale")
    assert base[4][0] == "corrupt"
    assert base[5][0] == "diverged" and base[5][1].startswith("at step 200")
    assert base[6][0] == "missing"
    other = [r for r in rows if r["config"] != dirs[0].parts[-2]]
    assert {r["seed"]: r["status"] for r in other} == {0: "complete", **dict.fromkeys(range(1, 7), "missing")}
    with runner._run_lock(dirs[3]):
        grid = sweeps.store_grid(root)
        assert next(r for r in grid if r[2] == dirs[0].parts[-2] and r[3] == 3)[6] == "live"


def test_validate_reports_problems_and_passes_a_clean_store(tmp_path, monkeypatch):
    from morlbench import configs

    monkeypatch.setattr(registry, "ALGORITHMS", {"random": "morlbench.algorithms.random:RandomPolicy"})
    path = sweep_file(tmp_path, 'algos = ["random"]\nenvs = ["dst"]\nseeds = 2\nbudget = 400\n' + _TINY_RUN)
    root = tmp_path / "runs"
    assert invoke([f"--results={root}", "sweep", str(path), "--backend=debug"]).exit_code == 0
    clean = invoke([f"--results={root}", "validate", str(path), "--json"])
    assert clean.exit_code == 0, clean.output
    assert json.loads(clean.stdout)["problems"] == []
    dirs = [runner.plan(request(root, seed=s)).run_dir for s in range(2)]
    m = manifest(dirs[0])
    results.atomic_write_json(dirs[0] / results.MANIFEST, {**m, "schema_version": 0})
    (dirs[1] / results.MANIFEST).write_text("{")
    runner.plan(request(root, seed=9)).run_dir.mkdir(parents=True)
    real = configs.presets_table
    monkeypatch.setattr(configs, "presets_table",
                        lambda algo: {"smoke": {"log_evry": 1}} if algo == "random" else real(algo))
    res = invoke([f"--results={root}", "validate", str(path), "--json"])
    assert res.exit_code == 1
    problems = [p["problem"] for p in json.loads(res.stdout)["problems"]]
    text = "\n".join(problems)
    assert "unknown key 'log_evry'" in text and "did you mean 'log_every'" in text
    assert "schema version 0" in text and "unreadable manifest" in text
    assert "run folder without a manifest" in text and "not complete" in text
    assert invoke([f"--results={root}", "validate"]).exit_code == 1


@pytest.mark.skipif(registry.reference_available(), reason="checks the message shown without the reference extra")
def test_validate_lists_ref_runs_without_the_extra_as_notes_naming_the_install(tmp_path):
    res = invoke([f"--results={tmp_path / 'none'}", "validate", "fidelity", "--json"])  # no store: the file only
    assert res.exit_code == 0, res.output
    notes = [n["note"] for n in json.loads(res.stdout)["notes"] if "ref-" in n["note"]]
    assert len(notes) >= 7 and all('pip install -e ".[reference]"' in n for n in notes)
    shown = invoke([f"--results={tmp_path / 'none'}", "-v", "validate", "fidelity"])
    assert '".[reference]"' in shown.output  # not swallowed as rich markup


# ---------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("smok", "unknown sweep 'smok'; did you mean 'smoke'?"),
        ("missing.toml", "no sweep file 'missing.toml'"),
        ("FILE:algos = ['random']\nenvs = ['dts']\nbudget = 200\n", "did you mean 'dst'?"),
        ("FILE:algos = ['randm']\nenvs = ['dst']\nbudget = 200\n", "did you mean 'random'?"),
        ("FILE:algos = ['random']\nenvs = ['dst']\nbudget = 'lots'\n", "invalid budget"),
        ("FILE:algos = ['random']\nenvs = ['dst']\nbugdet = 200\n", "did you mean 'budget'?"),
        ("FILE:algos = ['random']\nenvs = ['dst']\n[set.random]\nlog_every = -1\n", "must be positive"),
    ],
)
def test_bad_sweep_input_exits_2_and_runs_nothing(tmp_path, spec, needle):
    if spec.startswith("FILE:"):
        spec = str(sweep_file(tmp_path, spec[5:], name="bad"))
    root = tmp_path / "runs"
    res = invoke([f"--results={root}", "sweep", spec, "--backend=debug"])
    assert res.exit_code == 2, res.output
    assert needle in res.stderr
    assert not root.exists() or not any(root.iterdir())


def test_explicit_incompatible_pair_is_an_error(tmp_path, monkeypatch):
    class Continuous:
        action_kinds = frozenset({"continuous"})

    monkeypatch.setitem(registry.ALGORITHMS, "cont-only", "x:y")
    real = registry.load
    monkeypatch.setattr(registry, "load", lambda name: Continuous if name == "cont-only" else real(name))
    path = sweep_file(tmp_path, "algos = ['cont-only']\nenvs = ['dst']\nbudget = 200\n")
    res = invoke([f"--results={tmp_path / 'runs'}", "sweep", str(path)])
    assert res.exit_code == 2 and "supports continuous actions; dst has discrete actions" in res.stderr


# ---------------------------------------------------------------------------- a killed sweep


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG and /proc")
def test_a_sweep_whose_parent_is_sigkilled_resumes_exactly_the_missing_runs(tmp_path):
    """``kill -9`` of ``morlbench sweep`` after 2 of 4 runs: the orphaned children get SIGTERM
    (PDEATHSIG), checkpoint and stop; the same command again executes exactly the 2 missing
    runs, and the store (and report) equals an uninterrupted sweep's."""
    path = sweep_file(tmp_path, 'algos = ["random"]\nenvs = ["dst"]\nseeds = 4\nbudget = 400\n' + _TINY_RUN)
    root, ref_root = tmp_path / "runs", tmp_path / "ref"
    dirs = [runner.plan(request(root, seed=s)).run_dir for s in range(4)]
    parent = spawn([f"--results={root}", "sweep", str(path), "--jobs=2"],
                   env={"MORLBENCH_FAULT": "hang@200:seed=2|3", "MORLBENCH_FAULT_READY": str(tmp_path / "hanging")},
                   start_new_session=True)
    try:
        def halfway() -> bool:
            done = all(d.exists() and (d / results.MANIFEST).exists() and runner.is_complete(d) for d in dirs[:2])
            hanging = tmp_path / "hanging"
            return done and hanging.is_dir() and len(list(hanging.iterdir())) == 2

        wait_for(halfway, 180, "2 complete runs and 2 runs waiting at step 200")
        os.kill(parent.pid, signal.SIGKILL)
        parent.communicate(timeout=30)
        wait_for(lambda: not live_group_members(parent.pid), 60, "the orphaned children to stop")
    finally:
        with contextlib.suppress(ProcessLookupError):  # only if the test failed half way
            os.killpg(parent.pid, signal.SIGKILL)
    for d in dirs[2:]:
        m = manifest(d)
        assert m["status"] == "interrupted" and m["signal"] == "SIGTERM" and m["interrupted_at"] == 200
    res = invoke([f"--results={root}", "sweep", str(path), "--jobs=2", "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["executed"] == 2 and summary["skipped"] == 2
    assert sorted(r["key"] for r in summary["results"]) == sorted("/".join(d.parts[-4:]) for d in dirs[2:])
    assert {(r["action"], r["status"]) for r in summary["results"]} == {("resume", "complete")}
    assert invoke([f"--results={ref_root}", "sweep", str(path), "--backend=debug"]).exit_code == 0
    for d in dirs:
        pd.testing.assert_frame_equal(returns(d), returns(ref_root / Path(*d.parts[-4:])))
    if HAVE_REPORTS:
        outs = []
        for r in (root, ref_root):
            out = tmp_path / f"report-{r.name}"
            assert invoke([f"--results={r}", "report", f"--out={out}", "--reps=100", "--no-plots"]).exit_code == 0
            outs.append(out)
        tables = sorted(p.name for p in (outs[0] / "tables").iterdir())
        assert "metrics.csv" in tables and "runs.csv" in tables
        for name in tables:
            if name.startswith("runtime"):  # wall-clock seconds (runtime.*, runtime_paper.*): what a re-run changes
                continue
            assert (outs[0] / "tables" / name).read_bytes() == (outs[1] / "tables" / name).read_bytes(), name
