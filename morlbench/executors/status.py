"""The live status line of a running sweep."""

from __future__ import annotations

import heapq
import sys
import time
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from morlbench.executors.base import RunResult


class StatusView:
    """Live sweep status on stderr: done / running / failed, and an ETA re-estimated as runs progress.

    The ETA schedules what is left on the pool's slots: each running run takes the time its
    own manifest estimates (the runner records its progress there every few seconds), and each
    queued run the mean duration of the finished ones (or, before any finished, of the running
    ones' elapsed plus estimated time). A rich ``Live`` line on a terminal; otherwise one plain
    line per finished run and a heartbeat every ``interval_s`` seconds.
    """

    #: Seconds between two reads of the running runs' manifests.
    READ_S = 2.0

    def __init__(self, total: int, parallelism: int, *, enabled: bool = True, interval_s: float = 60.0,
                 stream: Any = None) -> None:
        self.total = total
        self.parallelism = max(1, parallelism)
        self.enabled = enabled
        self.interval_s = interval_s
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.monotonic()
        self.last_line = 0.0
        self.walls: list[float] = []
        self.counts = {"done": 0, "running": 0, "failed": 0}
        self.seen: dict[Path, float] = {}  # run folder -> when this view first saw it running
        self.left: dict[Path, tuple[float | None, float]] = {}  # run folder -> (seconds left, fraction done)
        self._read = 0.0
        self.live = None
        if enabled and getattr(self.stream, "isatty", lambda: False)():
            from rich.console import Console
            from rich.live import Live

            self.live = Live(self.text(), console=Console(file=self.stream), transient=True,
                             refresh_per_second=2)
            self.live.start()

    def _read_live(self, live: Sequence[Path], now: float) -> None:
        """Refresh :attr:`left` from the manifests of the running runs."""
        for run_dir in live:
            self.seen.setdefault(run_dir, now)
        if now - self._read < self.READ_S:
            return
        self._read = now
        self.left = {}
        for run_dir in live:
            self.left[run_dir] = _progress_left(run_dir)

    def mean_wall(self, now: float | None = None) -> float | None:
        """Mean duration of a run: of the finished ones, else of the running ones as estimated."""
        if self.walls:
            return sum(self.walls) / len(self.walls)
        now = time.monotonic() if now is None else now
        guesses = [now - self.seen[d] + left for d, (left, _) in self.left.items()
                   if left is not None and d in self.seen]
        return sum(guesses) / len(guesses) if guesses else None

    def eta_s(self) -> float | None:
        remaining = self.total - self.counts["done"]
        if remaining <= 0:
            return None
        mean = self.mean_wall()
        running = max(self.counts["running"], len(self.left))
        slots = []
        for left, fraction in self.left.values():
            if left is None:
                if mean is None:
                    return None
                left = mean * (1.0 - fraction)
            slots.append(left)
        while len(slots) < min(running, remaining):
            if mean is None:
                return None
            slots.append(mean)  # a running run of unknown progress: a whole run, to be safe
        queued = remaining - len(slots)
        if queued > 0 and mean is None:
            return None
        slots += [0.0] * max(0, min(self.parallelism, remaining) - len(slots))
        heapq.heapify(slots)
        for _ in range(queued):
            heapq.heappush(slots, heapq.heappop(slots) + (mean or 0.0))
        return max(slots) if slots else None

    def text(self) -> str:
        c = self.counts
        eta = self.eta_s()
        eta_text = "" if eta is None else f", ETA {_duration(eta)}"
        return (f"sweep: {c['done']}/{self.total} done, {c['running']} running, {c['failed']} failed, "
                f"{_duration(time.monotonic() - self.t0)} elapsed{eta_text}")

    def update(self, running: int, finished: Sequence[RunResult] = (), live: Sequence[Path] = ()) -> None:
        """``running`` runs execute now (in the folders ``live``); ``finished`` just ended."""
        now = time.monotonic()
        self.counts["running"] = running
        for res in finished:
            self.counts["done"] += 1
            if not res.ok:
                self.counts["failed"] += 1
            if res.status in ("complete", "diverged") and res.wall_s > 0:
                self.walls.append(res.wall_s)
            self.seen.pop(res.run_dir, None)
            self.left.pop(res.run_dir, None)
        if live:
            self._read_live(live, now)
        if not self.enabled:
            return
        if self.live is not None:
            self.live.update(self.text())
            return
        for res in finished:
            note = f" ({res.message})" if res.message and not res.ok else ""
            print(f"[{self.counts['done']}/{self.total}] {res.status:<11} {res.key} "
                  f"{_duration(res.wall_s)}{note}", file=self.stream, flush=True)
        if finished or now - self.last_line >= self.interval_s:
            self.last_line = now
            print(self.text(), file=self.stream, flush=True)

    def close(self) -> None:
        if self.live is not None:
            self.live.stop()
            self.live = None


def _progress_left(run_dir: Path) -> tuple[float | None, float]:
    """``(seconds left or None, fraction of steps done)`` from a running run's manifest."""
    try:
        from morlbench import results

        progress = results.read_manifest(run_dir).get("progress") or {}
    except Exception:  # not written yet, or being replaced: no estimate this time
        return None, 0.0
    total = progress.get("total") or 0
    fraction = min(1.0, float(progress.get("step") or 0) / total) if total else 0.0
    eta = progress.get("eta_s")
    if eta is None:
        return None, fraction
    try:
        at = datetime.fromisoformat(str(progress["at"]))
        age = (datetime.now(timezone.utc) - at).total_seconds()
    except (KeyError, ValueError, TypeError):
        age = 0.0
    return max(0.0, float(eta) - max(0.0, age)), fraction


def _duration(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.1f}s"
    minutes, sec = divmod(round(seconds), 60)
    if minutes < 60:
        return f"{minutes}m{sec:02d}s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m"
