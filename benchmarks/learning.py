"""Learning check: train an algorithm on an env for several seeds and print its final metrics.

Runs ``morlbench run`` once per seed (``--jobs`` at a time, one torch thread each), then reads
the stored final evaluations and prints UT, HV, EUM, CVaR per seed with mean ± std, the wall
and CPU time per run (the CPU time of the ``morlbench run`` child, user + system, from its
resource usage) and, where the paper reports the same cell, the paper's figure beside it.

    python benchmarks/learning.py --algo morl-fb --env dst --budget cpu --seeds 0 1 2 --jobs 2
    python benchmarks/learning.py --algo morl-fb --env dst --budget 1000000 --preset cpu --seeds 1
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from morlbench import metrics, results

def paper_cell(algo: str, env: str) -> tuple[float, float] | None:
    """The paper's (UT, HV) of ``algo`` on ``env`` in raw units, from the report's transcription of its
    main tables (tab:discrete, tab:continuous; ``reports/data/paper_tables.json``), or None."""
    from morlbench.reports import paper

    tables = paper.paper_data()["tables"]
    for label in ("tab:discrete", "tab:continuous"):
        cell_env = tables[label]["envs"].get(env)
        if cell_env and algo in cell_env["cells"]:
            cell, scale = cell_env["cells"][algo], cell_env["scale"]
            return cell["ut"][0] * 10 ** scale["ut"], cell["hv"][0] * 10 ** scale["hv"]
    return None


def _run_child(cmd: list[str], env: dict[str, str]) -> tuple[int, float, float, str, str]:
    """Run ``cmd``; its exit code, wall seconds, CPU seconds (user + system), stdout and stderr."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, stdin=subprocess.DEVNULL, env=env)
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own resource usage
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        return (proc.returncode, wall, usage.ru_utime + usage.ru_stime, out.read().decode(errors="replace"),
                err.read().decode(errors="replace"))


def run_seed(args: argparse.Namespace, seed: int) -> tuple[int, float, float, str]:
    cmd = ["morlbench", "-q", "--results", args.results, "run", "--algo", args.algo, "--env", args.env,
           "--seed", str(seed), "--budget", args.budget]
    if args.preset:
        cmd += ["--preset", args.preset]
    if args.eval_every is not None:
        cmd += ["--eval-every", str(args.eval_every)]
    for item in args.set:
        cmd += ["--set", item]
    env = {**os.environ, "MORLBENCH_THREADS": str(args.threads), "OMP_NUM_THREADS": str(args.threads)}
    code, wall, cpu, stdout, stderr = _run_child(cmd, env)
    if code != 0:
        print(stderr[-2000:], file=sys.stderr)
    return code, wall, cpu, stdout.strip().splitlines()[-1] if stdout.strip() else ""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", required=True)
    ap.add_argument("--env", required=True)
    ap.add_argument("--budget", default="cpu", help="smoke | cpu | paper or a number of env steps")
    ap.add_argument("--preset", default=None, help="config preset (default: the budget's name)")
    ap.add_argument("--eval-every", type=int, default=None, help="env steps between curve evaluations")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--results", default="runs-learning")
    args = ap.parse_args()
    with ThreadPoolExecutor(args.jobs) as pool:
        outcomes = list(pool.map(lambda s: run_seed(args, s), args.seeds))
    rows = []
    for seed, (code, wall, cpu, folder) in zip(args.seeds, outcomes, strict=True):
        if code != 0 or not folder:
            print(f"seed {seed}: failed (exit {code})")
            continue
        manifest = results.read_manifest(folder)
        prefs, g, _ = results.final_arrays(results.load_returns(folder))
        ref = manifest.get("ref_point")
        row = {
            "seed": seed,
            "UT": metrics.utility(g, prefs),
            "HV": metrics.hypervolume(g, np.asarray(ref)) if ref else float("nan"),
            "EUM": metrics.eum(g, prefs),
            "CVaR": metrics.cvar(g, prefs),
            "wall_s": wall,
            "cpu_s": cpu,
            "train_s": manifest["timings"]["train_s"],
            "eval_s": manifest["timings"]["eval_s"],
        }
        rows.append(row)
        print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in row.items()}))
    if not rows:
        sys.exit(1)
    print(f"\n{args.algo} on {args.env}, budget {args.budget}, seeds {args.seeds}, "
          f"{args.jobs} job(s) × {args.threads} thread(s)")
    for key in ("UT", "HV", "EUM", "CVaR", "wall_s", "cpu_s"):
        vals = np.array([r[key] for r in rows])
        sd = vals.std(ddof=1) if len(vals) > 1 else float("nan")
        print(f"  {key:6s} {vals.mean():12.4f} ± {sd:.4f}   per seed: {', '.join(f'{v:.4g}' for v in vals)}")
    cell = paper_cell(args.algo, args.env)
    if cell is not None:
        print(f"  paper  UT {cell[0]:.4g}, HV {cell[1]:.4g} (its budget: 1M steps discrete, 3M MuJoCo)")
    Path(args.results).mkdir(exist_ok=True)


if __name__ == "__main__":
    main()
