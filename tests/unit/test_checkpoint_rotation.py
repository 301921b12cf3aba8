"""Checkpoint rotation keeps the newest *loadable* checkpoints; a corrupt file is moved aside."""

from __future__ import annotations

import numpy as np
import pytest

from morlbench.checkpoint import CheckpointDir, CheckpointError


def _tree(step: int) -> dict:
    return {"step": step, "w": np.full(64, float(step))}


def _truncate(path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def test_a_truncated_checkpoint_never_counts_towards_the_newest_two(tmp_path):
    ckpts = CheckpointDir(tmp_path, keep=2)
    ckpts.save(100, _tree(100))
    ckpts.save(200, _tree(200))
    _truncate(ckpts.file(200))  # a disk error after the write
    ckpts.save(300, _tree(300))
    assert ckpts.steps() == [100, 300]  # the good 100 stays; the broken 200 does not count
    assert (tmp_path / "ckpt_000000000200.pt.corrupt").exists()
    ckpts.save(400, _tree(400))
    assert ckpts.steps() == [300, 400]
    step, tree, problems = ckpts.load_latest()
    assert step == 400 and tree["w"][0] == 400.0 and problems == []


def test_loading_moves_an_unloadable_newest_file_aside_and_reports_it(tmp_path):
    ckpts = CheckpointDir(tmp_path, keep=2)
    ckpts.save(100, _tree(100))
    ckpts.save(200, _tree(200))
    ckpts.file(200).write_bytes(b"PK\x03\x04 not a checkpoint")
    step, tree, problems = ckpts.load_latest()
    assert step == 100 and tree["w"][0] == 100.0
    assert len(problems) == 1 and problems[0].startswith("ckpt_000000000200.pt: ")
    assert "moved aside as ckpt_000000000200.pt.corrupt" in problems[0]
    assert ckpts.steps() == [100]
    ckpts.save(300, _tree(300))
    ckpts.save(400, _tree(400))  # rotation: 300 and 400; the corrupt one is left alone for inspection
    assert ckpts.steps() == [300, 400] and (tmp_path / "ckpt_000000000200.pt.corrupt").exists()


def test_with_no_loadable_file_nothing_moves_and_loading_fails(tmp_path):
    ckpts = CheckpointDir(tmp_path, keep=2)
    for step in (100, 200):
        ckpts.save(step, _tree(step))
    for step in (100, 200):
        ckpts.file(step).write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="no loadable checkpoint"):
        ckpts.load_latest()
    assert ckpts.steps() == [100, 200] and not list(tmp_path.glob("*.corrupt"))


def test_a_reader_that_must_not_touch_the_run_leaves_corrupt_files_in_place(tmp_path):
    ckpts = CheckpointDir(tmp_path, keep=2)
    ckpts.save(100, _tree(100))
    ckpts.save(200, _tree(200))
    _truncate(ckpts.file(200))
    step, _, problems = ckpts.load_latest(quarantine=False)
    assert step == 100 and problems and ckpts.steps() == [100, 200]
