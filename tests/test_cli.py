"""The CLI through Typer's CliRunner: exit codes, streams, and the run/eval round trip."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from typer.testing import CliRunner

from morlbench import __version__
from morlbench.cli import app

runner = CliRunner()


def invoke(*args, root=None):
    argv = (["--results", str(root)] if root is not None else []) + list(args)
    return runner.invoke(app, argv)


def test_version_and_help():
    assert invoke("--version").stdout.strip() == f"morlbench {__version__}"
    res = invoke("run", "--help")
    assert res.exit_code == 0 and "--budget" in res.stdout


def test_list_envs_and_algos_as_json():
    envs = json.loads(invoke("list", "envs", "--json").stdout)
    names = {row["env"] for row in envs}
    assert {"dst", "fruit-tree", "halfcheetah2d", "walker2d", "hopper2d", "hopper3d", "hopper4d", "ant3d",
            "humanoid2d", "humanoid5d"} <= names
    walker = next(r for r in envs if r["env"] == "walker2d")
    assert walker["obs/act/d"] == "17/6/2" and walker["HV ref"] == "(0.0, -8000.0)"
    assert walker["budgets"] == "2k/200k/3M"
    algos = json.loads(invoke("list", "algos", "--json").stdout)
    assert "random" in {a["algo"] for a in algos}


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["run", "--algo", "randon", "--env", "dst"], "did you mean 'random'"),
        (["run", "--algo", "random", "--env", "dts"], "did you mean 'dst'"),
        (["run", "--algo", "random", "--env", "dst", "--budget", "0"], "must be positive"),
        (["run", "--algo", "random", "--env", "dst", "--budget", "-5"], "must be positive"),
        (["run", "--algo", "random", "--env", "dst", "--budget", "lots"], "invalid budget"),
        (["run", "--algo", "random", "--env", "dst", "--set", "log_evry=5"], "did you mean 'log_every'"),
        (["run", "--algo", "random", "--env", "dst", "--set", "log_every"], "malformed --set"),
        (["run", "--algo", "random", "--env", "dst", "--set", "log_every=-1"], "log_every must be positive"),
        (["run", "--algo", "random", "--env", "dst", "--ref-point", "a,b"], "invalid --ref-point"),
        (["run", "--algo", "random", "--env", "dst", "--eval-prefs", "501"], "at most 500"),
    ],
)
def test_usage_errors_exit_2_before_any_compute(args, needle, tmp_path):
    res = invoke(*args, root=tmp_path)
    assert res.exit_code == 2, res.output
    assert needle in res.stderr
    assert not any(tmp_path.iterdir()), "nothing may be written for a usage error"


def test_env_alias_runs_under_the_canonical_name(tmp_path):
    """``--env walker`` is an alias, not a usage error: the run is stored as walker2d."""
    res = invoke("run", "--algo", "random", "--env", "walker", "--budget", "20", "--eval-prefs", "2",
                 "--eval-episodes", "1", "--eval-every", "0", root=tmp_path)
    assert res.exit_code == 0, res.output
    run_dir = tmp_path.joinpath(res.stdout.strip()).resolve()
    assert run_dir.relative_to(tmp_path.resolve()).parts[:2] == ("walker2d", "random")
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert (manifest["status"], manifest["env"], manifest["env_steps"]) == ("complete", "walker2d", 20)
    assert len(pd.read_parquet(run_dir / "returns.parquet").query("phase == 'final'")) == 2


def test_set_help_lists_documented_keys():
    res = invoke("run", "--algo", "random", "--env", "dst", "--set", "help")
    assert res.exit_code == 0
    rows = [line.split("\t") for line in res.stdout.splitlines()]  # tab-separated: stdout is not a terminal
    assert rows[0] == ["key", "type", "default", "description"]
    log_every = next(r for r in rows if r[0] == "log_every")
    assert log_every[1] == "int" and "Env steps between two yielded diagnostics" in log_every[3]


def test_run_skip_and_eval_round_trip(tmp_path):
    args = ["run", "--algo", "random", "--env", "dst", "--budget", "300", "--eval-prefs", "20",
            "--eval-episodes", "2", "--eval-every", "100"]
    res = invoke(*args, root=tmp_path)
    assert res.exit_code == 0, res.output
    run_dir = res.stdout.strip()
    manifest = json.loads((tmp_path.joinpath(run_dir).resolve() / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["env_steps"] == 300
    frame = pd.read_parquet(f"{run_dir}/returns.parquet")
    assert sorted(frame[frame.phase == "curve"].step.unique()) == [0, 100, 200]
    assert len(frame[frame.phase == "final"]) == 40
    again = invoke(*args, root=tmp_path)
    assert again.exit_code == 0 and "nothing to do" in again.stderr
    ev = invoke("eval", run_dir, "--prefs", "20", "--episodes", "2", root=tmp_path)
    assert ev.exit_code == 0, ev.output
    stored = pd.read_parquet(ev.stdout.strip())
    final = frame[frame.phase == "final"].reset_index(drop=True)
    # the stored final evaluation is reproduced exactly from the final checkpoint
    pd.testing.assert_frame_equal(stored[final.columns], final)
    bad = invoke("eval", str(tmp_path / "nope"), root=tmp_path)
    assert bad.exit_code == 2


def test_unreadable_results_root(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    res = invoke("run", "--algo", "random", "--env", "dst", "--budget", "smoke", root=blocker)
    assert res.exit_code == 2
    assert "is not a directory" in res.stderr and "Traceback" not in res.output
    assert blocker.read_text() == "x"
