"""``morlbench list``: tab-separated rows in a pipe; on an 80-column terminal no identifier wraps."""

from __future__ import annotations

import io
import json

import pytest
from typer.testing import CliRunner

from morlbench import results
from morlbench.cli import app, tables
from morlbench.cli import list as listcmd
from morlbench.cli.tables import Col

runner = CliRunner()


def _grid_rows():
    long_note = ("exit 1: RuntimeError: a long failure message /tmp/some/where/deep/returns.parquet: corrupt or "
                 "truncated (ArrowInvalid: Parquet magic bytes not found)")
    return [
        ["halfcheetah2d", "envelope", "0123456789", 12, "interrupted", "1500000/3000000", "SIGTERM at step 1500000"],
        ["humanoid5d", "morl-fb", "abcdef0123", 3, "failed", "10/3000000", long_note],
        ["fruit-tree", "fb", "fedcba9876", 0, "complete", "200000/200000", "train 1234.5 s"],
    ]


def _render(cols, rows, width=80):
    buf = io.StringIO()
    hidden = tables.render(cols, rows, title="a title that is long enough to wrap at eighty columns " * 2,
                           width=width, file=buf, color=False)
    return buf.getvalue().splitlines(), hidden


def _assert_identifiers_whole(cols, rows, lines, hidden):
    for row in rows:
        for col, value in zip(cols, row, strict=True):
            if col.ident and col.name not in hidden:
                assert any(str(value) in line.split() for line in lines), (col.name, value)


@pytest.mark.parametrize("source", ["envs", "algos", "runs", "runs+progress"])
def test_80_column_terminal_never_wraps_identifiers(source):
    if source == "envs":
        rows, cols, _ = listcmd._envs()
    elif source == "algos":
        rows, cols, _ = listcmd._algos()
    else:
        rows, cols = _grid_rows(), listcmd.RUN_COLUMNS
        if source == "runs+progress":  # a column added later (a live run's progress) fits the same rules
            cols = (*cols, Col("progress", drop=2))
            rows = [[*r, f"{i * 40}% · ETA 1:02:03"] for i, r in enumerate(rows)]
    lines, hidden = _render(cols, rows)
    assert max(len(line) for line in lines) <= 80
    _assert_identifiers_whole(cols, rows, lines, hidden)
    assert all(c.drop > 0 for c in cols if c.name in hidden)
    if source == "envs":  # every env name, its aliases and its objectives stay whole words
        text = " ".join(lines)
        for row in rows:
            for alias in filter(None, row[1].split(", ")):
                assert alias in text.replace(",", " ").split() or "aliases" in hidden
            for objective in row[4].split(", "):
                assert objective in text.replace(",", " ").split() or "objectives" in hidden


def test_layout_drops_the_least_important_columns_first_and_never_cuts():
    cols = (Col("id", ident=True), Col("a", drop=1), Col("b", drop=2), Col("c"))
    rows = [["x" * 30, "aaaa " * 10, "bbbbbbbbbbbbbbbbbbbb", "cccc cccc"]]
    shown, widths = tables.layout(cols, rows, 60)
    assert shown == [0, 1, 3] and widths[0] == 30 and widths[2] is None
    assert widths[1] >= 4 and widths[3] >= 4
    assert sum(w for w in widths if w) + tables.GAP * 2 <= 60
    shown, widths = tables.layout(cols, rows, 20)  # not even the id fits: kept whole, the rest dropped
    assert shown == [0, 3] and widths[0] == 30
    lines, _ = _render(cols, rows, width=20)
    assert any("x" * 30 in line for line in lines)


def test_tsv_in_a_pipe_and_rich_on_a_terminal(monkeypatch):
    cols, rows = listcmd.RUN_COLUMNS, _grid_rows()
    pipe = io.StringIO()
    tables.emit(cols, rows, title="t", file=pipe)
    lines = pipe.getvalue().splitlines()
    assert lines[0].split("\t") == [c.name for c in cols]
    assert [line.split("\t") for line in lines[1:]] == [[str(v) for v in r] for r in rows]

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr("shutil.get_terminal_size", lambda fallback=(80, 24): __import__("os").terminal_size((80, 24)))
    term = Terminal()
    tables.emit(cols, rows, title="t", file=term)
    out = term.getvalue()
    assert "\t" not in out and "─" in out


def test_list_envs_piped_is_grep_friendly():
    res = runner.invoke(app, ["list", "envs"])
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    header = lines[0].split("\t")
    assert header[0] == "env" and "objectives" in header
    by_env = {line.split("\t")[0]: line.split("\t") for line in lines[1:]}
    assert {"dst", "fruit-tree", "walker2d", "humanoid5d"} <= set(by_env)
    assert all(len(fields) == len(header) for fields in by_env.values())
    assert next(line for line in lines if "fruit-tree" in line).startswith("fruit-tree\t")  # grep-able
    assert by_env["walker2d"][header.index("budgets")] == "2k/200k/3M"
    json_rows = json.loads(runner.invoke(app, ["list", "envs", "--json"]).stdout)
    assert [r["env"] for r in json_rows] == [line.split("\t")[0] for line in lines[1:]]


def test_list_algos_and_runs_piped(tmp_path):
    res = runner.invoke(app, ["list", "algos"])
    lines = res.stdout.splitlines()
    assert lines[0] == "algo\tactions\tdescription"
    assert any(line.startswith("morl-fb\tdiscrete, continuous\t") for line in lines)
    run = tmp_path / "dst" / "random" / "abcdef0123" / "seed-2"
    run.mkdir(parents=True)
    results.write_manifest(run, {"status": "running", "env_steps": 0, "total_steps": 2000})
    res = runner.invoke(app, ["--results", str(tmp_path), "list", "runs"])
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    assert lines[0].split("\t") == [c.name for c in listcmd.RUN_COLUMNS]
    assert lines[1].split("\t")[:6] == ["dst", "random", "abcdef0123", "2", "running", "0/2000"]


def test_short_steps():
    assert [tables.short_steps(n) for n in (2000, 200_000, 1_000_000, 1_500_000, 1234, 999)] == [
        "2k", "200k", "1M", "1.5M", "1,234", "999"]
    assert tables.short_counts("1500000/3000000") == "1.5M/3M" and tables.short_counts("?/2000") == "?/2k"
