"""Harness cost of the batched evaluation against plain single-env stepping, for equal work.

Measures the 500 λ × 5 episode evaluation of a uniform random policy on halfcheetah2d through
``morlbench.evaluation.evaluate`` and, side by side, plain stepping of one env for the same
number of env steps (reset at episode end). Both sides do the same work besides stepping: the
same action source, drawn the same way. The harness's batched policy draws one ``(live envs,
action dim)`` block per vector step; the raw loop draws one ``(width, action dim)`` block every
``width`` steps and takes one row per step. (Drawing one action per raw step costs more than the
harness's block draws and made the ratio understate the harness's overhead: 0.88 reported, about
1.15-1.19 with equal actions.) Repeats are interleaved (A, B, A, B, …); the median of each is
reported with the ratio, in wall time and in CPU time of this process (``time.process_time``:
on shared cores the wall time depends on the other load, the CPU time much less). Issue target:
harness time ≤ 1.5 × raw stepping time.

    python benchmarks/eval_overhead.py                  # full protocol (2.5M env steps per repeat)
    python benchmarks/eval_overhead.py --prefs 50 --repeats 3
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np

from morlbench import envs
from morlbench.evaluation import evaluate


def raw_stepping(spec: envs.EnvSpec, steps: int, width: int, seed: int = 0) -> tuple[float, float]:
    """Wall and CPU seconds of ``steps`` random-action steps in one env, resetting at episode end.

    Actions come in blocks of ``width`` rows, one draw per ``width`` steps, like the harness's
    batched policy draws one block per vector step.
    """
    env = envs.make(spec)
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    wall, cpu = time.perf_counter(), time.process_time()
    env.reset(seed=0)
    episode = 0
    block = np.empty((0, len(low)), dtype=np.float32)
    row = 0
    for _ in range(steps):
        if row == len(block):
            block = rng.uniform(low, high, size=(width, len(low))).astype(np.float32)
            row = 0
        _, _, terminated, truncated, _ = env.step(block[row])
        row += 1
        if terminated or truncated:
            episode += 1
            env.reset(seed=episode)
    return time.perf_counter() - wall, time.process_time() - cpu


def harness(spec: envs.EnvSpec, prefs: np.ndarray, episodes: int, width: int,
            seed: int = 0) -> tuple[float, float, int]:
    """Wall and CPU seconds and env steps of one batched evaluation of the uniform random policy."""
    rng = np.random.default_rng(seed)
    env = envs.make(spec)
    low, high = env.action_space.low, env.action_space.high

    def act(obs: np.ndarray, lam: np.ndarray) -> np.ndarray:
        return rng.uniform(low, high, size=(len(obs), len(low))).astype(np.float32)

    wall, cpu = time.perf_counter(), time.process_time()
    res = evaluate(act, lambda: envs.make(spec), prefs, episodes, gamma=spec.gamma,
                   max_episode_steps=spec.max_episode_steps, width=width)
    return time.perf_counter() - wall, time.process_time() - cpu, res.env_steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="halfcheetah2d")
    ap.add_argument("--prefs", type=int, default=500)
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--width", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    spec = envs.resolve(args.env)
    if spec.action_kind != "continuous":
        ap.error(f"{spec.name} has discrete actions; this benchmark draws continuous uniform actions")
    prefs = envs.eval_prefs(spec)[: args.prefs]
    width = min(args.width, len(prefs) * args.episodes)
    h_wall, h_cpu, r_wall, r_cpu = [], [], [], []
    steps = 0
    load0 = os.getloadavg()[0]
    for rep in range(args.repeats):
        w, c, steps = harness(spec, prefs, args.episodes, width, seed=rep)
        h_wall.append(w)
        h_cpu.append(c)
        w, c = raw_stepping(spec, steps, width, seed=rep)
        r_wall.append(w)
        r_cpu.append(c)
        print(f"repeat {rep}: harness {h_wall[-1]:.2f} s wall / {h_cpu[-1]:.2f} s CPU, "
              f"raw {r_wall[-1]:.2f} s wall / {r_cpu[-1]:.2f} s CPU, "
              f"ratio {h_wall[-1] / r_wall[-1]:.3f} wall / {h_cpu[-1] / r_cpu[-1]:.3f} CPU", flush=True)
    print(f"\n{spec.name}: {len(prefs)} λ × {args.episodes} episodes = {steps} env steps, width {width}, "
          f"{args.repeats} interleaved repeats, {platform.processor() or platform.machine()}, "
          f"load average {load0:.2f} -> {os.getloadavg()[0]:.2f}")
    for clock, hs, rs in (("wall", h_wall, r_wall), ("CPU", h_cpu, r_cpu)):
        h, r = statistics.median(hs), statistics.median(rs)
        ratios = [a / b for a, b in zip(hs, rs, strict=True)]
        print(f"  {clock:<4} harness median {h:8.2f} s {steps / h:10.0f} steps/s; raw median {r:8.2f} s "
              f"{steps / r:10.0f} steps/s; ratio of medians {h / r:.3f}, median ratio {statistics.median(ratios):.3f}")
    print("  target: harness ≤ 1.5 × raw")


if __name__ == "__main__":
    main()
