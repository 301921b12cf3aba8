"""Throughput of the first baselines (CAPQL, Envelope) under a preset, split into acting, updating, evaluating.

For each (algo, env) pair: build the algorithm with the preset's config on a counted env, train
``--steps`` env steps (after a short warm-up past ``learning_starts``), and time separately the
gradient updates (the algorithm's ``update``), the env steps (``step`` / ``reset``) and the rest
of the loop (behaviour actions, preference draws, buffer writes). Then time one
learning-curve-sized evaluation of the env's ``cpu`` budget through
``morlbench.evaluation.evaluate``. Wall and CPU (process) time are both reported: on shared
cores the wall time depends on the other load, the CPU time does not. The last columns
extrapolate a whole run at the env's ``cpu`` budget: training steps, the curve evaluations
and the final 500 λ × 5 episode evaluation (at full-length episodes for MuJoCo envs, at the
measured episode length otherwise).

    MORLBENCH_THREADS=1 python benchmarks/baseline_throughput.py              # capql/hopper3d, envelope/dst
    python benchmarks/baseline_throughput.py --pairs capql:halfcheetah2d envelope:fruit-tree --steps 5000
    python benchmarks/baseline_throughput.py --pairs capql:hopper3d q-pensieve:hopper3d --steps 3000 \
        --set snapshot_after=0 snapshot_every=25   # Q-Pensieve with its snapshot FIFO already full
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time
from collections.abc import Callable
from typing import Any

import torch

from morlbench import configs, envs, registry
from morlbench.core import config as cfgmod
from morlbench.core.seeding import SeedBundle
from morlbench.envs.handle import Handle, StepCounter
from morlbench.evaluation import evaluate


class Clock:
    """Accumulated wall and CPU seconds of the calls of one wrapped function."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.wall = 0.0
        self.cpu = 0.0
        self.calls = 0

    def wrap(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            w, c = time.perf_counter(), time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.wall += time.perf_counter() - w
                self.cpu += time.process_time() - c
                self.calls += 1

        return timed


def measure(algo_name: str, env_name: str, preset: str, steps: int, seed: int,
            overrides: dict[str, Any] | None = None) -> dict[str, float]:
    spec = envs.resolve(env_name)
    cls = registry.load(algo_name)
    keys = {f.name for f in dataclasses.fields(cls.Config)}
    mine = {k: v for k, v in (overrides or {}).items() if k in keys}  # each pair takes the keys it has
    cfg = configs.resolve(cls, algo_name, spec.name, preset, mine)
    counter = StepCounter(allowance=10**12)
    handle = Handle(envs.env_info(spec), lambda: envs.make(spec), counter)
    torch.manual_seed(seed)
    algo = cls(cfg, handle, seeds=SeedBundle(seed), device="cpu")
    update, env_clock = Clock(), Clock()
    algo.update = update.wrap(algo.update)
    algo.env.step = env_clock.wrap(algo.env.step)
    algo.env.reset = env_clock.wrap(algo.env.reset)

    warm = cfg.learning_starts + 100
    for _ in algo.train(warm):
        pass
    update.reset()
    env_clock.reset()
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in algo.train(warm + steps):
        pass
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0

    budget = spec.budget("cpu")
    prefs = envs.eval_prefs(spec)
    n_curve = budget.curve_prefs * budget.curve_episodes
    ew, ec = time.perf_counter(), time.process_time()
    res = evaluate(algo.act, lambda: envs.make(spec), prefs[: budget.curve_prefs], budget.curve_episodes,
                   gamma=spec.gamma, max_episode_steps=spec.max_episode_steps, width=min(500, n_curve))
    eval_wall, eval_cpu = time.perf_counter() - ew, time.process_time() - ec
    per_eval_step = eval_cpu / max(res.env_steps, 1)
    mean_len = float(res.lengths.mean())
    final_len = spec.max_episode_steps if spec.action_kind == "continuous" else mean_len
    n_curves = len(range(0, budget.steps, budget.eval_every)) if budget.eval_every else 0
    run_cpu = (
        cpu / steps * budget.steps
        + n_curves * n_curve * final_len * per_eval_step
        + 500 * 5 * final_len * per_eval_step
    )
    return {
        "steps": steps,
        "updates": update.calls,
        "wall_s": wall,
        "cpu_s": cpu,
        "steps_per_s_wall": steps / wall,
        "steps_per_s_cpu": steps / cpu,
        "update_cpu_ms": 1e3 * update.cpu / max(update.calls, 1),
        "update_share": update.cpu / cpu,
        "env_share": env_clock.cpu / cpu,
        "act_share": 1.0 - (update.cpu + env_clock.cpu) / cpu,
        "curve_eval_episodes": float(n_curve),
        "curve_eval_steps": float(res.env_steps),
        "curve_eval_wall_s": eval_wall,
        "curve_eval_cpu_s": eval_cpu,
        "eval_us_per_step": 1e6 * per_eval_step,
        "run_cpu_min": run_cpu / 60.0,
        "final_eval_cpu_min": 500 * 5 * final_len * per_eval_step / 60.0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", nargs="+", default=["capql:hopper3d", "envelope:dst"],
                    help="algo:env pairs")
    ap.add_argument("--preset", default="cpu", choices=configs.PRESETS)
    ap.add_argument("--steps", type=int, default=10_000, help="timed env steps after the warm-up")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="config overrides, applied to every pair whose config has the key")
    args = ap.parse_args()
    overrides = cfgmod.parse_assignments(args.set)
    threads = int(os.environ.get("MORLBENCH_THREADS", "1"))
    torch.set_num_threads(threads)
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
          f"{threads} thread(s), load average {os.getloadavg()[0]:.2f}, preset {args.preset}", file=sys.stderr)
    cols = ("wall_s", "cpu_s", "steps_per_s_wall", "steps_per_s_cpu", "update_cpu_ms", "update_share", "env_share",
            "act_share", "curve_eval_steps", "curve_eval_wall_s", "curve_eval_cpu_s", "eval_us_per_step",
            "final_eval_cpu_min", "run_cpu_min")
    print("pair\t" + "\t".join(cols))
    for pair in args.pairs:
        algo_name, _, env_name = pair.partition(":")
        row = measure(algo_name, env_name, args.preset, args.steps, args.seed, overrides)
        print(pair + "\t" + "\t".join(f"{row[c]:.3g}" for c in cols), flush=True)
    print(f"# load average at the end {os.getloadavg()[0]:.2f}; run_cpu_min extrapolates a cpu-budget run "
          "(training + curve evaluations + final evaluation) from CPU time", file=sys.stderr)


if __name__ == "__main__":
    main()
