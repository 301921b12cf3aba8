"""CLI usage errors of the store-reading commands, sweeps and ``--set``: exit 2, one line on stderr,
no traceback, nothing written; global options accepted after the command."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from morlbench import results
from morlbench.cli import app, common

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, list(args))


def one_line_usage_error(res, needle: str) -> None:
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("morlbench: error:") and needle in lines[0], lines[0]
    assert "Traceback" not in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)


def tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.fixture
def cwd(tmp_path, monkeypatch):
    """An empty working directory, so a default ``./runs`` written by mistake would show."""
    folder = tmp_path / "cwd"
    folder.mkdir()
    monkeypatch.chdir(folder)
    monkeypatch.delenv("MORLBENCH_RESULTS", raising=False)
    return folder


def test_list_runs_on_a_file_root(tmp_path, cwd):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for args in (["--results", str(blocker), "list", "runs"], ["list", "runs", "--results", str(blocker)],
                 ["validate", "--results", str(blocker)]):
        one_line_usage_error(invoke(*args), "is not a directory")
    assert blocker.read_text() == "x" and tree(cwd) == []


@pytest.mark.parametrize("command", [["list", "runs"], ["list", "runs", "--json"], ["report", "--reps", "10"]])
def test_store_commands_on_a_missing_root_create_nothing(tmp_path, cwd, command):
    missing = tmp_path / "nope"
    one_line_usage_error(invoke("--results", str(missing), *command), "does not exist")
    assert not missing.exists() and tree(cwd) == []
    one_line_usage_error(invoke(*command), "does not exist")  # the default ./runs is not created either
    assert tree(cwd) == []


def test_report_on_a_read_only_root_writes_nothing(tmp_path, cwd, monkeypatch):
    root = tmp_path / "store"
    root.mkdir()
    real_access = os.access

    def read_only(path, mode, *args, **kwargs):  # what a read-only mount answers, even to root
        if mode & os.W_OK and Path(path).resolve().is_relative_to(root.resolve()):
            return False
        return real_access(path, mode, *args, **kwargs)

    monkeypatch.setattr(common.os, "access", read_only)
    one_line_usage_error(invoke("--results", str(root), "report", "--reps", "10"), "is not writable")
    assert tree(root) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a mode-555 folder anyway")
def test_report_on_a_chmod_read_only_root(tmp_path, cwd):
    root = tmp_path / "store"
    root.mkdir()
    root.chmod(0o555)
    try:
        one_line_usage_error(invoke("--results", str(root), "report", "--reps", "10"), "is not writable")
        assert tree(root) == []
    finally:
        root.chmod(0o755)


def test_report_write_failure_is_one_line(tmp_path, cwd, monkeypatch):
    """A folder that refuses writes after the checks (EROFS from the first write) still gives one line."""
    root = tmp_path / "store"
    root.mkdir()

    def refuse(path, data):
        raise OSError(errno.EROFS, "Read-only file system", str(path))

    monkeypatch.setattr(results, "atomic_write_bytes", refuse)
    res = invoke("--results", str(root), "report", "--reps", "10", "--out", str(tmp_path / "out"))
    assert res.exit_code == 2, res.output
    last = res.stderr.strip().splitlines()[-1]  # after the "report of …" progress line
    assert last.startswith("morlbench: error: cannot write the report to") and last.endswith("Read-only file system")
    assert "Traceback" not in res.output


SWEEP = """
algos = ["random"]
envs = ["dst"]
budget = 20
[set.random]
log_every = 5
[set.{name}]
log_every = 5
"""


@pytest.mark.parametrize(("name", "needle"), [
    ("randon", "[set.randon] names no algorithm of this sweep; did you mean 'random'?"),
    ("capql", "[set.capql] names no algorithm of this sweep (its algorithms: random)"),
])
def test_sweep_set_table_for_an_algorithm_the_sweep_does_not_run(tmp_path, cwd, name, needle):
    spec = tmp_path / "s.toml"
    spec.write_text(SWEEP.format(name=name))
    root = tmp_path / "store"
    for extra in ([], ["--dry-run"]):
        one_line_usage_error(invoke("--results", str(root), "sweep", str(spec), *extra), needle)
    assert not root.exists() and tree(cwd) == []


def test_sweep_set_tables_of_variants_and_all_selections_are_accepted(tmp_path):
    from morlbench import sweep

    ok = sweep.parse_sweep('algos = "all-discrete"\nenvs = ["dst"]\n[set.envelope]\nlog_every = 5\n'
                           '[[variant]]\nalgo = "capql"\nenvs = ["hopper3d"]\n[set.capql]\nlog_every = 5\n',
                           name="ok", source="ok.toml")
    assert len(ok.expand(tmp_path)) >= 2
    excluded = sweep.parse_sweep('algos = "all"\nexclude = ["fb"]\nenvs = ["dst"]\n[set.fb]\nz_dim = 8\n',
                                 name="x", source="x.toml")
    with pytest.raises(sweep.SweepError, match=r"\[set.fb\] names no algorithm"):
        excluded.expand(tmp_path)


@pytest.mark.parametrize(("key", "meant"), [
    ("learning_rate", "lr"), ("Z_DIM", "z_dim"), ("z-dim", "z_dim"), ("hidden", "hidden_dim"),
    ("log_evry", "log_every"), ("batchsize", "batch_size"),
])
def test_set_typos_suggest_the_closest_key(tmp_path, cwd, key, meant):
    root = tmp_path / "store"
    res = invoke("--results", str(root), "run", "--algo", "fb", "--env", "dst", "--budget", "smoke",
                 "--set", f"{key}=1")
    one_line_usage_error(res, f"unknown key {key!r} for fb; did you mean {meant!r}?")
    assert not root.exists()


def test_closest_key_rules():
    keys = ["lr", "z_dim", "hidden_dim", "log_every", "target_std", "target_clip", "batch_size"]
    assert common is not None
    from morlbench.core.config import closest_key

    assert closest_key("learning_rate", keys) == "lr"
    assert closest_key("LOG_EVERY", keys) == "log_every"
    assert closest_key("zdim", keys) == "z_dim"
    assert closest_key("target_sdt", keys) == "target_std"
    assert closest_key("seed", keys) is None


@pytest.mark.parametrize("argv", [
    ["list", "runs", "--json", "--results", "{root}"],
    ["list", "runs", "--json", "--results={root}"],
    ["-q", "list", "runs", "--results", "{root}", "--json"],
    ["--results", "elsewhere", "list", "runs", "--json", "--results", "{root}"],  # the later one wins
])
def test_results_before_or_after_the_command(tmp_path, cwd, argv):
    root = tmp_path / "store"
    run = root / "dst" / "random" / "abcdef0123" / "seed-0"
    run.mkdir(parents=True)
    results.write_manifest(run, {"status": "interrupted", "env_steps": 10, "total_steps": 20,
                                 "signal": "SIGINT", "interrupted_at": 10})
    res = invoke(*[a.format(root=root) for a in argv])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert [(r["env"], r["algo"], r["status"]) for r in rows] == [("dst", "random", "interrupted")]


def test_results_after_run_stores_there(tmp_path, cwd):
    root = tmp_path / "store"
    res = invoke("run", "--algo", "random", "--env", "dst", "--budget", "20", "--eval-prefs", "2",
                 "--eval-episodes", "1", "--eval-every", "0", "--results", str(root), "-q")
    assert res.exit_code == 0, res.output
    assert Path(res.stdout.strip()).resolve().is_relative_to(root.resolve())
    assert tree(cwd) == [] and res.stderr == ""


def test_hoist_global_options():
    hoist = common.hoist_global_options
    assert hoist(["list", "runs", "--results", "r"]) == ["--results", "r", "list", "runs"]
    assert hoist(["--results", "a", "report", "--results=b", "-q"]) == ["--results", "a", "--results=b", "-q",
                                                                        "report"]
    assert hoist(["run", "--algo", "random", "--", "--results", "x"]) == ["run", "--algo", "random", "--",
                                                                          "--results", "x"]
    assert hoist(["--version"]) == ["--version"]
    assert hoist([]) == []
    assert hoist(["list", "--results"]) == ["--results", "list"]  # Click then says it needs a value


def test_no_command_defines_a_global_option_name():
    import typer

    group = typer.main.get_command(app)
    names = set(common.GLOBAL_VALUE_OPTIONS) | set(common.GLOBAL_FLAGS)
    for name, command in group.commands.items():
        for param in command.params:
            clash = names & set(getattr(param, "opts", []) + getattr(param, "secondary_opts", []))
            assert not clash, f"`morlbench {name}` defines {clash}, which the top level moves before the command"
