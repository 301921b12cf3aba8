"""``CheckpointDir.save`` under fault injection: a failed rename or a SIGKILL in the middle of the write
never leaves a partial file under a checkpoint's name, and the previous checkpoint stays loadable."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from morlbench.checkpoint import CheckpointDir


def _tree(step: int) -> dict:
    return {"step": step, "weights": np.arange(20_000, dtype=np.float32) * step, "name": f"at-{step}"}


def _assert_loads(tree: dict, step: int) -> None:
    assert tree["step"] == step and tree["name"] == f"at-{step}"
    np.testing.assert_array_equal(tree["weights"], _tree(step)["weights"])


def test_failed_replace_keeps_the_previous_checkpoints(tmp_path, monkeypatch):
    ckpts = CheckpointDir(tmp_path, keep=2)
    ckpts.save(100, _tree(100))
    ckpts.save(200, _tree(200))

    def boom(*args, **kwargs):
        raise OSError("disk full")

    with monkeypatch.context() as m:
        m.setattr(os, "replace", boom)
        m.setattr(os, "rename", boom)
        with pytest.raises(OSError, match="disk full"):
            ckpts.save(300, _tree(300))
    assert ckpts.steps() == [100, 200], "a failed save neither appears nor rotates older checkpoints away"
    step, tree, problems = ckpts.load_latest()
    assert (step, problems) == (200, [])
    _assert_loads(tree, 200)
    assert not ckpts.file(300).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [ckpts.file(100).name, ckpts.file(200).name]


# The child saves step 100, then dies by SIGKILL once half of step 200's bytes are written: every
# Python-level file write (``open``, ``os.fdopen``, ``Path.write_bytes``) goes through io.open.
_KILLED_WRITER = textwrap.dedent("""
    import builtins, io, os, signal, sys
    import numpy as np
    from morlbench.checkpoint import CheckpointDir

    def tree(step):
        return {"step": step, "weights": np.arange(20_000, dtype=np.float32) * step, "name": f"at-{step}"}

    ckpts = CheckpointDir(sys.argv[1], keep=2)
    ckpts.save(100, tree(100))
    real_open = io.open

    class DiesMidWrite:
        def __init__(self, fh):
            self.fh = fh
        def __enter__(self):
            return self
        def __exit__(self, *exc):
            self.fh.close()
        def __getattr__(self, name):
            return getattr(self.fh, name)
        def write(self, data):
            self.fh.write(bytes(data)[: len(data) // 2])
            self.fh.flush()
            os.kill(os.getpid(), signal.SIGKILL)

    def dying_open(file, mode="r", *args, **kwargs):
        fh = real_open(file, mode, *args, **kwargs)
        return DiesMidWrite(fh) if "w" in mode else fh

    io.open = builtins.open = dying_open
    ckpts.save(200, tree(200))
    print("the write was not intercepted")
""")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SIGKILL")
def test_sigkill_mid_write_leaves_the_previous_checkpoint_loadable(tmp_path):
    proc = subprocess.run([sys.executable, "-c", _KILLED_WRITER, str(tmp_path)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == -signal.SIGKILL, (proc.returncode, proc.stdout, proc.stderr)
    ckpts = CheckpointDir(tmp_path, keep=2)
    assert ckpts.steps() == [100], "no partial file under a checkpoint's name"
    step, tree, problems = ckpts.load_latest()
    assert (step, problems) == (100, [])
    _assert_loads(tree, 100)
    # What the kill left behind (a temporary) is not a checkpoint, and the next save works.
    ckpts.save(200, _tree(200))
    step, tree, problems = ckpts.load_latest()
    assert (step, problems) == (200, [])
    _assert_loads(tree, 200)


def test_save_rotates_to_the_newest_keep(tmp_path):
    ckpts = CheckpointDir(tmp_path, keep=3)
    for step in (10, 20, 30, 40, 50):
        ckpts.save(step, _tree(step))
    assert ckpts.steps() == [30, 40, 50]
    step, tree, problems = ckpts.load_latest()
    assert (step, problems) == (50, [])
    _assert_loads(tree, 50)
