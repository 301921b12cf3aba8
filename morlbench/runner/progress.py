"""Where a run is and how long it has left: the phase, the step, and a time estimate.

:class:`Estimator` predicts the time left from what this process has measured: seconds per
training step *after* the warm-up (the warm-up's random steps are far cheaper than the
updates that follow), the learning-curve evaluations still due at the mean duration of the
ones measured, the checkpoints still due, and the final evaluation from the measured
evaluation speed and the latest mean episode length. It gives no estimate until it has
seen post-warm-up training, rather than a wrong one.

:class:`RunProgress` draws that on stderr when it is a terminal: a transient bar naming the
phase (evaluation, warm-up, training, checkpoint, final evaluation), refreshed four times a
second by rich's own thread, so it moves even while one update takes seconds.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Callable
from typing import Any

#: Post-warm-up training the estimate needs first: steps and seconds.
MIN_STEPS, MIN_SECONDS = 20, 2.0


class Estimator:
    """Time left of a run, from the rates measured in this process.

    Args:
        total: the run's training env steps.
        start: the step this process started at.
        warmup: env steps of the algorithm's warm-up (no updates).
        curve_left: ``curve_left(step)``: learning-curve evaluations still due after ``step``.
        checkpoints_left: ``checkpoints_left(step)``: checkpoints still due after ``step``.
        final_pairs: (λ, episode) pairs of the final evaluation(s) still to run.
        horizon: the longest evaluation episode (the episode length guessed before any was seen).
    """

    def __init__(self, *, total: int, start: int, warmup: int, curve_left: Callable[[int], int],
                 checkpoints_left: Callable[[int], int], final_pairs: int, horizon: int) -> None:
        self.total = total
        self.step = start
        self.warmup = warmup
        self.curve_left = curve_left
        self.checkpoints_left = checkpoints_left
        self.final_pairs = final_pairs
        self.horizon = horizon
        self.train_s = 0.0  # post-warm-up training seconds measured
        self.train_steps = 0  # and their steps
        self._mark: tuple[float, int] | None = None
        self.curve_walls: list[float] = []
        self.ckpt_walls: list[float] = []
        self.eval_s_per_step: float | None = None
        self.episode_len: float | None = None

    def training(self, step: int, now: float) -> None:
        """A training step count at time ``now`` (call it often while training runs)."""
        if self._mark is not None:
            t0, s0 = self._mark
            if s0 >= self.warmup and step > s0:
                self.train_s += now - t0
                self.train_steps += step - s0
        self._mark = (now, step)
        self.step = step

    def pause(self) -> None:
        """Training stops for a while (an evaluation, a checkpoint): that time is not training."""
        self._mark = None

    def evaluated(self, phase: str, wall_s: float, env_steps: int, pairs: int) -> None:
        if env_steps > 0:
            self.eval_s_per_step = wall_s / env_steps
        if pairs > 0 and phase == "curve":
            self.episode_len = env_steps / pairs
        if phase == "curve":
            self.curve_walls.append(wall_s)
        elif phase in ("final", "grid"):
            self.final_pairs = max(0, self.final_pairs - pairs)

    def checkpointed(self, wall_s: float) -> None:
        self.ckpt_walls.append(wall_s)

    def warming_up(self) -> bool:
        return self.step < self.warmup

    def eta_s(self) -> float | None:
        """Seconds left, or ``None`` before enough post-warm-up training was measured."""
        left = self.total - self.step
        if left > 0 and (self.train_steps < MIN_STEPS or self.train_s < MIN_SECONDS):
            return None
        eta = left * (self.train_s / self.train_steps) if left > 0 else 0.0
        curves = self.curve_left(self.step)
        if curves and self.curve_walls:
            eta += curves * sum(self.curve_walls) / len(self.curve_walls)
        ckpts = self.checkpoints_left(self.step)
        if ckpts and self.ckpt_walls:
            eta += ckpts * sum(self.ckpt_walls) / len(self.ckpt_walls)
        if self.final_pairs and self.eval_s_per_step is not None:
            eta += self.final_pairs * (self.episode_len or self.horizon) * self.eval_s_per_step
        return eta


def duration(seconds: float) -> str:
    """``42s``, ``3m05s``, ``2h07m``, ``3d04h``."""
    seconds = max(0.0, float(seconds))
    if seconds < 60:
        return f"{seconds:.0f}s"
    minutes, sec = divmod(round(seconds), 60)
    if minutes < 60:
        return f"{minutes}m{sec:02d}s"
    hours, minutes = divmod(minutes, 60)
    if hours < 48:
        return f"{hours}h{minutes:02d}m"
    days, hours = divmod(hours, 24)
    return f"{days}d{hours:02d}h"


class RunProgress:
    """The phase, step and estimate of a run; a bar on stderr when it is a terminal.

    Args:
        enabled: draw the bar (only if stderr is a terminal as well).
        label: what runs (``capql on hopper3d seed 0``).
        estimator: the run's :class:`Estimator`.
    """

    def __init__(self, enabled: bool, label: str, estimator: Estimator) -> None:
        self.est = estimator
        self.phase_name = "warm-up" if estimator.warming_up() else "training"
        self.detail = ""
        self.bar: Any = None
        self._shown = 0.0
        if not (enabled and sys.stderr.isatty()):
            return
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self.bar = Progress(
            TextColumn("{task.description}"), TextColumn("[bold]{task.fields[phase]}"), BarColumn(),
            MofNCompleteColumn(), TextColumn("steps"), TimeElapsedColumn(), TextColumn("{task.fields[eta]}"),
            console=Console(stderr=True), transient=True, refresh_per_second=4,
        )
        self.task = self.bar.add_task(label, total=estimator.total, completed=estimator.step,
                                      phase=self.phase_name, eta=self.eta_text())
        self.bar.start()

    def eta_text(self) -> str:
        eta = self.est.eta_s()
        if eta is not None:
            return f"ETA {duration(eta)}"
        return "ETA after the warm-up" if self.est.warming_up() else "ETA: measuring"

    def phase(self, name: str, detail: str = "") -> None:
        """Enter phase ``name`` (``evaluation``, ``warm-up``, ``training``, ``checkpoint``…)."""
        if name not in ("training", "warm-up"):
            self.est.pause()
        self.phase_name, self.detail = name, detail
        self._draw(force=True)

    def step(self, step: int, now: float | None = None) -> None:
        """Training reached ``step``."""
        now = time.monotonic() if now is None else now
        self.est.training(step, now)
        name = "warm-up" if self.est.warming_up() else "training"
        if name != self.phase_name:
            self.phase_name, self.detail = name, ""
        self._draw()

    def eval_progress(self, done: int, total: int) -> None:
        self.detail = f"{done}/{total} episodes"
        self._draw()

    def text(self) -> str:
        """The phase, with its detail (``final evaluation 40/100 episodes``)."""
        return f"{self.phase_name} {self.detail}".strip()

    def _draw(self, force: bool = False) -> None:
        if self.bar is None:
            return
        now = time.monotonic()
        if not force and now - self._shown < 0.2:
            return
        self._shown = now
        self.bar.update(self.task, completed=self.est.step, phase=self.text(), eta=self.eta_text(), refresh=force)

    def notify(self, text: str) -> None:
        """Print one line above the bar (or on stderr)."""
        if self.bar is not None:
            self.bar.console.print(text, markup=False, highlight=False)
        else:
            with contextlib.suppress(OSError):
                os.write(2, (text + "\n").encode("utf-8", "replace"))

    def close(self) -> None:
        if self.bar is not None:
            with contextlib.suppress(Exception):  # a terminal gone (SIGHUP) must not fail the run
                self.bar.stop()
            self.bar = None

    def abort(self) -> None:
        """Leave the terminal usable without touching the bar's thread (an immediate exit)."""
        if self.bar is not None:
            with contextlib.suppress(OSError):
                os.write(2, b"\x1b[?25h\n")  # show the cursor again
