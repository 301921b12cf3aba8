"""Planning a run: the smoke budget's own evaluation protocol, and requests refused before anything
is written (bad seed, budget beyond the store, a device the machine lacks); budgets like 1e6 and 3M.
Also: sweep children import the installed morlbench, whatever folder they start in."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from _runs import invoke, manifest, request, run_args, spawn
from morlbench import envs, executors, results, runner
from morlbench.envs.specs import FULL_PROTOCOL


def _plan(tmp_path, **kw):
    opts = {"eval_prefs": None, "eval_episodes": None, **kw}
    return runner.plan(request(tmp_path, **opts))


# ---------------------------------------------------------------------------- the smoke protocol


def test_the_smoke_budget_has_its_own_reduced_protocol_in_the_hash(tmp_path):
    smoke = _plan(tmp_path, env="hopper3d", budget="smoke")
    assert (smoke.protocol.name, len(smoke.prefs), smoke.protocol.episodes, smoke.protocol.max_episode_steps) == (
        "smoke", 20, 2, 200)
    full = _plan(tmp_path, env="hopper3d", budget="smoke", eval_protocol="full")
    assert (full.protocol.name, len(full.prefs), full.protocol.episodes, full.protocol.max_episode_steps) == (
        "full", 500, 5, None)
    assert smoke.config_hash != full.config_hash
    custom = _plan(tmp_path, env="hopper3d", budget="smoke", eval_prefs=50)
    assert custom.protocol.name == "custom" and len(custom.prefs) == 50 and custom.protocol.max_episode_steps == 200
    assert _plan(tmp_path, env="dst", budget="smoke").protocol.max_episode_steps is None  # short episodes anyway
    paper = _plan(tmp_path, env="hopper3d", budget="paper", algo="random")
    assert paper.protocol == FULL_PROTOCOL
    # Full-protocol and custom runs keep the folders they had before protocols had names.
    assert paper.config_hash == "8628286128" and paper.run_dir.parts[-2] == "8628286128"
    assert _plan(tmp_path, budget=400).config_hash == "2c11073f26"
    assert runner.plan(request(tmp_path)).config_hash == "de0893b3dd"  # 4 λ × 1 episode
    assert _plan(tmp_path, env="hopper3d", budget="paper", eval_protocol="smoke").protocol.name == "smoke"
    with pytest.raises(runner.UsageError, match="invalid eval protocol"):
        _plan(tmp_path, env="dst", eval_protocol="quick")


def test_a_smoke_run_on_mujoco_takes_seconds_and_records_its_protocol(tmp_path):
    t0 = time.process_time()
    out = runner.run_one(request(tmp_path, env="hopper3d", budget="smoke", eval_prefs=None, eval_episodes=None,
                                 checkpoint_every=None))
    cpu = time.process_time() - t0
    assert out.status == "complete", out
    m = manifest(out.run_dir)
    assert m["eval"]["protocol"] == "smoke" and m["eval"]["prefs"] == 20 and m["eval"]["episodes"] == 2
    assert m["eval"]["max_episode_steps"] == 200
    frame = results.load_returns(out.run_dir)
    final = frame[frame["phase"] == "final"]
    assert len(final) == 40 and frame["length"].max() <= 200
    assert cpu < 30, f"{cpu:.1f} s of CPU"


def test_the_full_protocol_is_one_option_away_and_travels_to_a_sweep_child():
    req = request("runs", env="hopper3d", budget="smoke", eval_prefs=None, eval_episodes=None, eval_protocol="full")
    argv = executors.run_argv(req)
    assert "--eval-protocol=full" in argv and not any(a.startswith("--eval-prefs") for a in argv)


# ---------------------------------------------------------------------------- refused before anything is written


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--seed=-1"], "invalid seed -1"),
        (["--budget=99999999999999999999"], "beyond what the store can represent"),
        (["--budget=2.5"], "not a whole number"),
        (["--eval-protocol=quick"], "invalid eval protocol"),
        (["--device=gpu"], "invalid device 'gpu'"),
    ],
)
def test_bad_requests_exit_2_with_one_line_and_write_nothing(tmp_path, args, needle):
    root = tmp_path / "runs"
    res = invoke([f"--results={root}", "run", "--algo=random", "--env=dst", "--budget=400", *args])
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("morlbench: error: ") and needle in lines[0], res.stderr
    assert not root.exists()


def test_cuda_on_a_machine_without_it_is_refused_before_anything_is_written(tmp_path):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    root = tmp_path / "runs"
    for algo in ("random", "morl-fb"):
        res = invoke([f"--results={root}", "run", f"--algo={algo}", "--env=dst", "--budget=400", "--device=cuda"])
        assert res.exit_code == 2, res.output
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and "device 'cuda' is not available" in lines[0]
    assert not root.exists()


@pytest.mark.parametrize(("budget", "steps"), [("1e6", 10**6), ("3M", 3 * 10**6), ("200k", 200_000),
                                               ("2.5e5", 250_000), ("1_000", 1000), (400, 400)])
def test_budgets_read_like_numbers_people_write(tmp_path, budget, steps):
    planned = _plan(tmp_path, budget=budget)
    assert planned.total_steps == steps and planned.budget_name == str(steps)
    assert planned.run_dir == _plan(tmp_path, budget=steps).run_dir  # one run, however it is written


def test_a_sweep_accepts_a_3M_budget(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text('algos = ["random"]\nenvs = ["dst"]\nbudget = "3M"\n')
    res = invoke([f"--results={tmp_path / 'runs'}", "sweep", str(path), "--dry-run", "--json"])
    assert res.exit_code == 0, res.output


# ---------------------------------------------------------------------------- sweep children


def test_a_child_started_in_the_folder_holding_a_clone_imports_the_installed_morlbench(tmp_path):
    """``git clone`` leaves ``./morlbench`` (the repository) in the folder a user starts a sweep
    from; a ``python -c`` child would import that folder's ``morlbench`` package first."""
    shadow = tmp_path / "morlbench"
    shadow.mkdir()
    (shadow / "__init__.py").write_text('raise ImportError("imported the folder, not the installed morlbench")\n')
    assert executors.child_command(["x"])[1:4] == ["-P", "-m", "morlbench.executors.child"]
    root = tmp_path / "runs"
    proc = spawn(run_args(root), cwd=tmp_path)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err.decode()
    assert manifest(runner.plan(request(root)).run_dir)["status"] == "complete"


def test_executors_never_import_the_cli():
    code = ("import sys, morlbench.executors, morlbench.sweep; "
            "print(','.join(m for m in sys.modules if m.startswith('morlbench.cli') or m == 'submitit'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == ""


def test_every_named_env_has_a_smoke_protocol():
    for spec in envs.SPECS:
        proto = spec.budget("smoke").protocol
        assert proto.name == "smoke" and proto.prefs <= 20 and proto.episodes <= 2
        if spec.action_kind == "continuous":
            assert proto.max_episode_steps is not None and proto.max_episode_steps <= 200
