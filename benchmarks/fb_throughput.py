"""Throughput of the MORL-FB continuous update (``algorithms/morl_fb.py``) on synthetic data.

Times the real update of a ``MORLFB`` built on hopper3d's dimensions (obs 11, action 3, d = 3) with
its buffers filled by synthetic transitions, split into its three phases: PG-Explore inference
(B on the inference sample), the F/B step (targets, losses, backward, Adam) and the actor step
(every ``policy_delay``-th update). Each phase's matmul FLOPs are counted analytically (forward
and backward Linear layers and the N×N products; element-wise work is not counted) and the
achieved GFLOP/s is set beside a plain ``torch.mm`` of comparable size on the same device.
Wall time and CPU time of this process (``time.process_time``, all its threads) are both
reported: on shared cores the wall time depends on the other load; CPU time above wall time
means several threads were busy. GFLOP/s figures are per wall second.

    python benchmarks/fb_throughput.py                 # paper and cpu sizes, CPU
    python benchmarks/fb_throughput.py --device cuda --sizes paper
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
import torch

from morlbench import configs, envs, registry
from morlbench.core.seeding import SeedBundle
from morlbench.envs.handle import Handle, StepCounter


@dataclass(frozen=True)
class Sizes:
    batch: int
    z_dim: int
    hidden: int
    feature: int
    inference: int


def flops(s: Sizes, obs: int, act: int) -> dict[str, float]:
    """Matmul FLOPs (2 × multiply-adds) of the three phases of one update."""
    n, ns, dz, h, f = s.batch, s.inference, s.z_dim, s.hidden, s.feature

    def lin(rows: int, d_in: int, d_out: int) -> int:
        return rows * d_in * d_out

    b_fwd = lin(n, obs, h) + lin(n, h, h) + lin(n, h, dz)
    b_bwd = b_fwd + lin(n, h, h) + lin(n, h, dz)  # weight grads everywhere, input grads past layer 1
    # z is one row shared by the batch: the z-columns of a first layer cost one row.
    f_fwd = (lin(n, obs + act, h) + lin(n, h, f) + lin(n, obs, h) + lin(1, dz, h) + lin(n, h, f)
             + 2 * (lin(n, 2 * f, h) + lin(n, h, dz)))
    f_bwd = f_fwd + lin(n, h, f) * 2 + 2 * (lin(n, 2 * f, h) + lin(n, h, dz))
    a_fwd = (lin(n, obs, h) + lin(n, h, f) + lin(n, obs, h) + lin(1, dz, h) + lin(n, h, f) + lin(n, 2 * f, h)
             + lin(n, h, act))
    a_bwd = a_fwd + lin(n, h, f) * 2 + lin(n, 2 * f, h) + lin(n, h, act)
    mm = n * n * dz
    inference = lin(ns, obs, h) + lin(ns, h, h) + lin(ns, h, dz) + ns * dz
    fb_step = (a_fwd + f_fwd + b_fwd + 2 * mm  # targets
               + f_fwd + b_fwd + 2 * mm + mm  # online forward, M, orthonormality
               + f_bwd + b_bwd + 4 * mm + 2 * mm)  # backward
    # actor: actor forward + F forward, then input grads through F's action path and actor backward
    f_action_path = lin(n, act, h) + lin(n, h, f) + 2 * (lin(n, 2 * f, h) + lin(n, h, dz))
    actor = a_fwd + f_fwd + f_action_path + a_bwd
    return {"inference": 2.0 * inference, "fb_step": 2.0 * fb_step, "actor": 2.0 * actor}


def build(sizes: Sizes, device: str, fill: int = 20_000):
    spec = envs.resolve("hopper3d")
    info = envs.env_info(spec)
    cls = registry.load("morl-fb")
    cfg = configs.resolve(cls, "morl-fb", "hopper3d", "paper", {
        "batch_size": sizes.batch, "z_dim": sizes.z_dim, "hidden_dim": sizes.hidden,
        "feature_dim": sizes.feature, "inference_size": sizes.inference, "buffer_size": fill})
    torch.manual_seed(0)
    algo = cls(cfg, Handle(info, lambda: envs.make(spec), StepCounter(allowance=0)), seeds=SeedBundle(0),
               device=device)
    rng = np.random.default_rng(0)
    d = info.reward_dim
    obs = rng.standard_normal((fill, info.obs_dim)).astype(np.float32)
    nxt = rng.standard_normal((fill, info.obs_dim)).astype(np.float32)
    act = rng.uniform(-1, 1, (fill, info.action_dim)).astype(np.float32)
    rew = rng.standard_normal((fill, d)).astype(np.float32)
    prefs = rng.dirichlet(np.ones(d), fill).astype(np.float32)
    for buf in (algo.memory, algo.z_memory):
        buf.add(obs, act, rew, nxt, np.zeros(fill, dtype=np.float32), prefs)
    return algo, info


def sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def instrument(algo, device: str) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Wrap the three phase methods of ``algo`` with wall-clock and CPU timers."""
    times: dict[str, list[float]] = defaultdict(list)
    cpu_times: dict[str, list[float]] = defaultdict(list)
    for label, name in (("inference", "_train_z"), ("fb_step", "_continuous_fb_step"), ("actor", "_actor_step")):
        fn = getattr(algo, name)

        def timed(*args, _fn=fn, _label=label, **kw):
            sync(device)
            t0, c0 = time.perf_counter(), time.process_time()
            out = _fn(*args, **kw)
            sync(device)
            times[_label].append(time.perf_counter() - t0)
            cpu_times[_label].append(time.process_time() - c0)
            return out

        setattr(algo, name, timed)
    return times, cpu_times


def mm_gflops(m: int, k: int, n: int, device: str, reps: int) -> float:
    a = torch.randn(m, k, device=device)
    b = torch.randn(k, n, device=device)
    for _ in range(3):
        a @ b
    sync(device)
    t0 = time.perf_counter()
    for _ in range(reps):
        a @ b
    sync(device)
    return 2.0 * m * k * n * reps / (time.perf_counter() - t0) / 1e9


def run(name: str, sizes: Sizes, device: str, updates: int) -> None:
    algo, info = build(sizes, device)
    fl = flops(sizes, info.obs_dim, info.action_dim)
    for _ in range(2):
        algo.update()
    times, cpu_times = instrument(algo, device)
    sync(device)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(updates):
        algo.update()
    sync(device)
    total = time.perf_counter() - t0
    total_cpu = time.process_time() - c0
    reps = 5 if sizes.hidden >= 1024 and device == "cpu" else 20
    mm_ref = mm_gflops(sizes.batch, sizes.hidden, sizes.hidden, device, reps)
    print(f"\n{name}: batch {sizes.batch}, z_dim {sizes.z_dim}, hidden {sizes.hidden}, feature {sizes.feature}, "
          f"inference {sizes.inference}; device {device}, threads {torch.get_num_threads()}; {updates} updates")
    print(f"  torch.mm ({sizes.batch}×{sizes.hidden})·({sizes.hidden}×{sizes.hidden}): {mm_ref:8.1f} GFLOP/s")
    print(f"  {'phase':<10} {'calls':>5} {'ms/call':>9} {'CPU ms':>9} {'GFLOP/call':>11} {'GFLOP/s':>9} {'vs mm':>7}")
    work = 0.0
    for label in ("inference", "fb_step", "actor"):
        ts = times[label]
        if not ts:
            continue
        per = float(np.mean(ts))
        per_cpu = float(np.mean(cpu_times[label]))
        work += fl[label] * len(ts)
        rate = fl[label] / per / 1e9
        print(f"  {label:<10} {len(ts):>5} {per * 1e3:>9.2f} {per_cpu * 1e3:>9.2f} {fl[label] / 1e9:>11.3f} "
              f"{rate:>9.1f} {rate / mm_ref:>7.0%}")
    other = total - sum(sum(v) for v in times.values())
    other_cpu = total_cpu - sum(sum(v) for v in cpu_times.values())
    rate = work / total / 1e9
    print(f"  {'other':<10} {'':>5} {other / updates * 1e3:>9.2f} {other_cpu / updates * 1e3:>9.2f}   "
          "(batch sampling, soft updates, λ draws)")
    print(f"  update: {updates / total:7.2f} updates/s, {total / updates * 1e3:8.1f} ms/update wall, "
          f"{total_cpu / updates * 1e3:8.1f} ms/update CPU ({total_cpu / total:.2f} CPUs busy), "
          f"{rate:7.1f} GFLOP/s = {rate / mm_ref:.0%} of torch.mm")


PAPER = Sizes(batch=1024, z_dim=300, hidden=1024, feature=512, inference=5120)


def cpu_sizes() -> Sizes:
    cfg = configs.resolve(registry.load("morl-fb"), "morl-fb", "hopper3d", "cpu", {})
    return Sizes(cfg.batch_size, cfg.z_dim, cfg.hidden_dim, cfg.feature_dim, cfg.inference_size)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--sizes", choices=["paper", "cpu", "both"], default="both")
    parser.add_argument("--updates", type=int, default=0, help="updates to time (default: 20 paper, 100 cpu)")
    parser.add_argument("--threads", type=int, default=0, help="torch threads (default: torch's)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.sizes in ("paper", "both"):
        run("paper", PAPER, args.device, args.updates or (20 if args.device == "cpu" else 100))
    if args.sizes in ("cpu", "both"):
        run("cpu preset (hopper3d)", cpu_sizes(), args.device, args.updates or 100)


if __name__ == "__main__":
    main()
