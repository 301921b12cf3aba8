"""Q-Pensieve's actor step, batched (stacked critic weights) vs the official loop, side by side.

The actor step evaluates (1 + snapshots)·set_size twin critics at the sampled actions and
back-propagates the max over them to the actor. For each preset (``cpu``, ``paper``) this builds
the algorithm with the preset's config on the env (default walker2d), fills the snapshot FIFO,
and times, for ``actor_eval = "batched"`` and ``"loop"``, (a) the actor step alone (loss forward
and backward through ``QPensieve.actor_loss``, the algorithm's own code) and (b) one whole
learning step (``QPensieve.update``: critic and actor losses, backward, three Adam steps). Wall
and CPU (process) time per call; the CPU time does not depend on the other load of shared cores.
Both modes see the same networks, batch and preferences (the loss difference is printed); their
calls are interleaved over rounds and the median round is reported, so a change in the load of
shared cores affects both alike.

    MORLBENCH_THREADS=1 python benchmarks/q_pensieve_actor.py
    python benchmarks/q_pensieve_actor.py --env hopper3d --presets paper --rounds 9
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable

import torch

from morlbench import configs, envs, registry
from morlbench.core.buffers import Transitions
from morlbench.core.seeding import SeedBundle
from morlbench.envs.handle import Handle, StepCounter


def _build(env_name: str, preset: str, mode: str, seed: int):
    spec = envs.resolve(env_name)
    cls = registry.load("q-pensieve")
    cfg = configs.resolve(cls, "q-pensieve", spec.name, preset, {"actor_eval": mode})
    handle = Handle(envs.env_info(spec), lambda: envs.make(spec), StepCounter(allowance=10**12))
    torch.manual_seed(seed)
    algo = cls(cfg, handle, seeds=SeedBundle(seed), device="cpu")
    # Distinct snapshots: perturb the critic between pushes, as training would.
    gen = torch.Generator().manual_seed(seed)
    for _ in range(cfg.snapshot_capacity):
        with torch.no_grad():
            for p in algo.critic.parameters():
                p.add_(0.01 * torch.randn(p.shape, generator=gen))
        algo.take_snapshot()
    info = handle.info
    n = cfg.batch_size
    batch = Transitions(
        torch.randn(n, info.obs_dim, generator=gen),
        torch.rand(n, info.action_dim, generator=gen) * 2 - 1,
        torch.randn(n, info.reward_dim, generator=gen),
        torch.randn(n, info.obs_dim, generator=gen),
        torch.zeros(n),
    )
    return algo, cfg, batch


def _time(fn: Callable[[], object], reps: int) -> tuple[float, float]:
    w, c = time.perf_counter(), time.process_time()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - w) / reps, (time.process_time() - c) / reps


def measure(env_name: str, preset: str, reps: int, rounds: int, seed: int) -> list[dict[str, float | str]]:
    """Per-call times of both modes, interleaved over ``rounds`` rounds (median per mode)."""
    modes = ("batched", "loop")
    built = {mode: _build(env_name, preset, mode, seed) for mode in modes}
    calls: dict[str, dict[str, Callable[[], object]]] = {}
    losses = {}
    for mode, (algo, cfg, batch) in built.items():
        prefset = torch.as_tensor(algo._draw_prefs(SeedBundle(seed).numpy("bench"), cfg.pref_set_size))
        state = algo.update_gen.get_state()
        losses[mode] = float(algo.actor_loss(batch.obs, prefset[0], prefset, 0.2)[0].detach())
        algo.update_gen.set_state(state)

        def actor_step(algo=algo, obs=batch.obs, prefset=prefset) -> None:
            algo.actor_opt.zero_grad(set_to_none=True)
            algo.actor_loss(obs, prefset[0], prefset, 0.2)[0].backward()

        calls[mode] = {"actor": actor_step, "update": lambda algo=algo, batch=batch: algo.update(batch)}
        for fn in calls[mode].values():  # warm-up
            _time(fn, 3)
    times: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for _ in range(rounds):
        for mode in modes:
            for what, fn in calls[mode].items():
                times.setdefault((mode, what), []).append(_time(fn, reps))
    rows = []
    for mode in modes:
        algo, cfg, _ = built[mode]
        row: dict[str, float | str] = {
            "preset": preset, "mode": mode, "hidden": "x".join(map(str, cfg.hidden)), "batch": cfg.batch_size,
            "critic_evals": (1 + len(algo.snapshots)) * cfg.pref_set_size,
            "loss_diff": abs(losses["batched"] - losses["loop"]),
        }
        for what in ("actor", "update"):
            walls, cpus = zip(*times[(mode, what)], strict=True)
            row[f"{what}_wall_ms"] = 1e3 * statistics.median(walls)
            row[f"{what}_cpu_ms"] = 1e3 * statistics.median(cpus)
        rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="walker2d")
    ap.add_argument("--presets", nargs="+", default=["cpu", "paper"], choices=configs.PRESETS)
    ap.add_argument("--reps", type=int, default=10, help="timed calls per round")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (the median is reported)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    threads = int(os.environ.get("MORLBENCH_THREADS", "1"))
    torch.set_num_threads(threads)
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
          f"{threads} thread(s), load average {os.getloadavg()[0]:.2f}, env {args.env}", file=sys.stderr)
    cols = ("preset", "mode", "hidden", "batch", "critic_evals", "actor_wall_ms", "actor_cpu_ms",
            "update_wall_ms", "update_cpu_ms", "loss_diff")
    print("\t".join(cols))
    for preset in args.presets:
        rows = measure(args.env, preset, args.reps, args.rounds, args.seed)
        for row in rows:
            print("\t".join(f"{row[c]:.3g}" if isinstance(row[c], float) else str(row[c]) for c in cols), flush=True)
        speedup = rows[1]["actor_cpu_ms"] / rows[0]["actor_cpu_ms"]
        print(f"# {preset}: batched actor step {speedup:.2f}x faster than the loop (CPU time)", file=sys.stderr)
    print(f"# load average at the end {os.getloadavg()[0]:.2f}", file=sys.stderr)


if __name__ == "__main__":
    main()
