"""CI: sweeps on the real single-node Slurm cluster of ``.ci/slurm_up.sh``, stopped and resumed.

Two sweeps run at once with ``morlbench sweep FILE --backend slurm``:

- ``slurm-preempt.toml``: once its run has written a checkpoint mid-training, ``scontrol requeue``
  preempts the job (Slurm sends SIGTERM to every process of the job, requeues it, and starts it
  again); the requeued job resumes the run from its checkpoint;
- ``slurm-timeout.toml`` with ``--slurm-time 2``: the job's USR2 (``--signal=USR2@60``) comes at
  slurmctld's first time-limit check at least 30 s after the job's start (checks come once a
  minute here: 30-90 s after the start); ``MORLBENCH_FAULT=hang@1000`` holds the first attempt at
  step 1000 until it does, so the run is mid-training when its time runs out; submitit
  checkpoints, requeues, and the next attempt resumes it. Once an attempt has resumed at or past
  that step, the check lifts the job's limit to 10 minutes (``scontrol update``), so the rest of
  the run does not depend on how loaded the machine is (on a loaded machine an attempt can run out
  of time before it reaches the hang step; ``--slurm-timeouts 5`` allows for that).

Then both files run uninterrupted on the local backend, and each Slurm run's ``returns.parquet``
must equal the local run's (same rows after sorting, ``DataFrame.equals``). Also checked: both
sweeps exit 0 with their run complete, each job restarted (``scontrol show job``: ``Restarts``), each
run's manifest records its resume step, and the sweeps' stderr holds no warning about the missing
accounting (``sacct``). Prints the wall time of each part. Exit 1 with the reason on any failure.

    python .ci/slurm_check.py [--root DIR] [--partition ci]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

HERE = Path(__file__).resolve().parent
PREEMPT = HERE / "slurm-preempt.toml"
TIMEOUT = HERE / "slurm-timeout.toml"
HANG_STEP = 1000
#: Words in a sweep's stderr that mean the missing accounting leaked through as warnings.
NOISE = ("sacct", "accounting storage", "bypassing", "warning")
T0 = time.monotonic()


class CheckError(Exception):
    pass


def log(text: str) -> None:
    print(f"[slurm_check {time.monotonic() - T0:6.1f}s] {text}", flush=True)


def morlbench() -> str:
    here = Path(sys.executable).parent / "morlbench"
    return str(here) if here.exists() else (shutil.which("morlbench") or "morlbench")


class Sweep:
    """One ``morlbench sweep`` child with its stdout/stderr in files."""

    def __init__(self, name: str, root: Path, file: Path, args: list[str], env: dict[str, str] | None = None):
        self.name, self.root, self.file = name, root, file
        self.out, self.err = root / f"{name}.stdout", root / f"{name}.stderr"
        cmd = [morlbench(), f"--results={root}", "sweep", str(file), "--json", *args]
        root.mkdir(parents=True, exist_ok=True)
        with open(self.out, "wb") as out, open(self.err, "wb") as err:
            self.proc = subprocess.Popen(cmd, stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                                         env={**os.environ, **(env or {})})
        self.t0 = time.monotonic()
        self.wall: float | None = None

    def poll(self) -> int | None:
        code = self.proc.poll()
        if code is not None and self.wall is None:
            self.wall = time.monotonic() - self.t0
        return code

    def summary(self) -> dict:
        text = self.out.read_text()
        start = text.find("\n{") + 1 if not text.startswith("{") else 0
        try:
            return json.loads(text[start:])
        except ValueError as err:
            tail = self.err.read_text()[-3000:]
            raise CheckError(f"{self.name}: no JSON summary on stdout ({err}); stderr:\n{tail}") from None

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()


def run_dir_of(root: Path, file: Path) -> Path | None:
    """The folder of the one run of sweep ``file`` under ``root``, once the run has created it."""
    spec = tomllib.loads(file.read_text())
    (algo,), (env,), (seed,) = spec["algos"], spec["envs"], spec["seeds"]
    found = sorted(root.glob(f"{env}/{algo}/*/seed-{seed}"))
    return found[0] if len(found) == 1 else None


def checkpoint_steps(run_dir: Path) -> list[int]:
    return sorted(int(m.group(1)) for p in (run_dir / "checkpoints").glob("ckpt_*.pt")
                  if (m := re.fullmatch(r"ckpt_(\d+)\.pt", p.name)))


def job_ids(root: Path, sweep_name: str) -> list[str]:
    folder = root / "_slurm" / sweep_name
    return sorted(p.name for p in folder.iterdir() if p.is_dir() and re.fullmatch(r"\d+(_\d+)?", p.name)) \
        if folder.is_dir() else []


def resumed_past_hang(root: Path) -> bool:
    """True once an attempt of the timeout run has resumed at or past the hang step."""
    run_dir = run_dir_of(root, TIMEOUT)
    if run_dir is None:
        return False
    try:
        resumes = json.loads((run_dir / "manifest.json").read_text()).get("resumes") or []
    except (OSError, ValueError):  # not written yet, or being replaced
        return False
    return any(step >= HANG_STEP for step in resumes)


def job_field(job_id: str, name: str) -> str:
    out = subprocess.run(["scontrol", "show", "job", "-o", job_id], capture_output=True, text=True).stdout
    m = re.search(rf"\b{name}=(\S+)", out)
    return m.group(1) if m else ""


def wait_until(predicate, timeout_s: float, what: str, sweeps: list[Sweep]) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        for sw in sweeps:
            if sw.poll() is not None:
                raise CheckError(f"{sw.name} exited ({sw.proc.returncode}) while waiting for {what}; stderr:\n"
                                 + sw.err.read_text()[-3000:])
        if time.monotonic() > deadline:
            raise CheckError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(0.2)


def returns_table(run_dir: Path) -> pd.DataFrame:
    df = pd.read_parquet(run_dir / "returns.parquet")
    keys = [c for c in ("phase", "step", "pref_id", "episode") if c in df.columns]
    return df.sort_values(keys, kind="stable").reset_index(drop=True)


def check_sweep(sw: Sweep, run_dir: Path, case: str) -> None:
    summary = sw.summary()
    if sw.proc.returncode != 0 or summary.get("complete") != summary.get("runs") or summary.get("runs") != 1:
        raise CheckError(f"{sw.name}: exit {sw.proc.returncode}, summary {json.dumps(summary)[:800]}\nstderr:\n"
                         + sw.err.read_text()[-3000:])
    manifest = json.loads((run_dir / "manifest.json").read_text())
    resumes = manifest.get("resumes") or []
    if manifest.get("status") != "complete" or not resumes or not all(0 < s < manifest["total_steps"] for s in resumes):
        raise CheckError(f"{sw.name}: the run did not resume mid-training: status {manifest.get('status')}, "
                         f"resumes {resumes}")
    noise = [ln for ln in sw.err.read_text().splitlines() if any(w in ln.lower() for w in NOISE)]
    if noise:
        raise CheckError(f"{sw.name}: {len(noise)} warning line(s) on the sweep's stderr, e.g.:\n  "
                         + "\n  ".join(noise[:5]))
    log(f"{sw.name}: complete in {sw.wall:.0f} s, {case}, resumed at step(s) {resumes}, "
        f"{len(sw.err.read_text().splitlines())} stderr line(s), none about accounting")


def wait_for_sweeps(sweeps: list[Sweep], slurm_root: Path, timeout_s: float = 420) -> None:
    """Wait until both sweeps exit; lift the timeout job's limit once it resumed past the hang."""
    deadline = time.monotonic() + timeout_s
    extended = False
    while any(sw.poll() is None for sw in sweeps):
        if time.monotonic() > deadline:
            raise CheckError(f"the sweeps did not finish within {timeout_s:.0f} s; squeue:\n"
                             + subprocess.run(["squeue"], capture_output=True, text=True).stdout)
        if not extended and resumed_past_hang(slurm_root):
            # The time limit has done its part: the run stopped at the hang step and resumes past
            # it. The rest of the run gets room, however slow this machine is today.
            (job,) = job_ids(slurm_root, "slurm-timeout")
            subprocess.run(["scontrol", "update", f"JobId={job}", "TimeLimit=10"], check=True)
            extended = True
            log(f"slurm-timeout: resumed past step {HANG_STEP} after its time limit; job {job}: TimeLimit=10")
        time.sleep(0.5)


def check_requeued(slurm_root: Path) -> dict[str, str]:
    """``Restarts`` of both jobs (each must have been requeued) and submitit's timeout line."""
    restarts = {}
    for name in ("slurm-preempt", "slurm-timeout"):
        (job,) = job_ids(slurm_root, name)
        count = restarts[name] = job_field(job, "Restarts")
        if not count.isdigit() or int(count) < 1:
            raise CheckError(f"{name}: scontrol shows Restarts={count or '?'} for job {job}; it was never requeued")
    job_log = "\n".join(p.read_text() for p in (slurm_root / "_slurm" / "slurm-timeout").rglob("*_log.out"))
    if "this job is timed-out" not in job_log:
        raise CheckError("slurm-timeout: submitit never saw the time-limit USR2 (no 'this job is timed-out')")
    return restarts


def start_local(local_root: Path) -> list[Sweep]:
    """The same runs, uninterrupted, on the local backend."""
    return [Sweep("local-preempt", local_root, PREEMPT, ["--backend=local", "--jobs=1"]),
            Sweep("local-timeout", local_root, TIMEOUT, ["--backend=local", "--jobs=1"])]


def run_slurm(slurm_root: Path, local_root: Path, partition: str | None) -> tuple[list[Sweep], tuple[Path, Path]]:
    """Both sweeps on Slurm, the preemption, and the checks of what Slurm did. The local reference
    runs start once the preemption is sent (the Slurm jobs mostly wait from then on: requeue
    delays, the hang); returns them and the two Slurm run folders."""
    part = [f"--slurm-partition={partition}"] if partition else []
    budget = int(tomllib.loads(PREEMPT.read_text())["budget"])
    sweeps = [
        Sweep("slurm-preempt", slurm_root, PREEMPT, ["--backend=slurm", "--slurm-time=10", *part]),
        Sweep("slurm-timeout", slurm_root, TIMEOUT,
              ["--backend=slurm", "--slurm-time=2", "--slurm-timeouts=5", *part],
              env={"MORLBENCH_FAULT": f"hang@{HANG_STEP}"}),
    ]
    local: list[Sweep] = []
    try:
        log("submitted both sweeps; waiting for the preempt run's first mid-training checkpoint")
        wait_until(lambda: (d := run_dir_of(slurm_root, PREEMPT)) is not None
                   and any(0 < s < budget for s in checkpoint_steps(d)) and job_ids(slurm_root, "slurm-preempt"),
                   180, "a checkpoint of the preempt run", sweeps)
        preempt_dir = run_dir_of(slurm_root, PREEMPT)
        (job,) = job_ids(slurm_root, "slurm-preempt")
        log(f"scontrol requeue {job} (checkpoints at steps {checkpoint_steps(preempt_dir)})")
        subprocess.run(["scontrol", "requeue", job], check=True)
        local = start_local(local_root)
        log("started the same runs uninterrupted on the local backend")
        wait_for_sweeps([*sweeps, *local], slurm_root)
        timeout_dir = run_dir_of(slurm_root, TIMEOUT)
        if preempt_dir is None or timeout_dir is None:
            raise CheckError(f"a run folder is missing under {slurm_root}")
        restarts = check_requeued(slurm_root)
        check_sweep(sweeps[0], preempt_dir, f"preempted by scontrol requeue (Restarts={restarts['slurm-preempt']})")
        check_sweep(sweeps[1], timeout_dir, f"timed out (Restarts={restarts['slurm-timeout']})")
        return local, (preempt_dir, timeout_dir)
    finally:
        for sw in [*sweeps, *local]:
            sw.stop()
        for name in ("slurm-preempt", "slurm-timeout"):
            for j in job_ids(slurm_root, name):
                subprocess.run(["scancel", j], capture_output=True)


def compare_with_local(slurm_root: Path, local_root: Path, local: list[Sweep], run_dirs: tuple[Path, ...]) -> None:
    """The uninterrupted local runs completed, and their returns equal the Slurm runs'."""
    for sw in local:
        summary = sw.summary()
        if sw.proc.returncode != 0 or summary.get("complete") != 1:
            raise CheckError(f"{sw.name}: exit {sw.proc.returncode}; stderr:\n{sw.err.read_text()[-3000:]}")
    for run_dir in run_dirs:
        key = run_dir.relative_to(slurm_root)
        got, want = returns_table(run_dir), returns_table(local_root / key)
        if not got.equals(want):
            diff = "shapes differ" if got.shape != want.shape else f"{int((got != want).any(axis=1).sum())} rows differ"
            raise CheckError(f"{key}: returns differ from the uninterrupted run ({diff})")
        log(f"{key}: {len(got)} return rows identical to the uninterrupted local run")


def run(root: Path, partition: str | None) -> None:
    slurm_root, local_root = root / "slurm", root / "local"
    local, run_dirs = run_slurm(slurm_root, local_root, partition)
    compare_with_local(slurm_root, local_root, local, run_dirs)
    walls = ", ".join(f"{sw.name} {sw.wall:.0f} s" for sw in local)
    log(f"ok in {time.monotonic() - T0:.0f} s (local references: {walls})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=None, help="results root (default: a new temporary folder)")
    ap.add_argument("--partition", default=None, help="Slurm partition (default: the cluster's default)")
    args = ap.parse_args()
    if subprocess.run(["sinfo", "-h"], capture_output=True).returncode != 0:
        sys.exit("slurm_check: sinfo fails: no Slurm cluster here (run .ci/slurm_up.sh first)")
    root = args.root or Path(tempfile.mkdtemp(prefix="morlbench-slurm-"))
    log(f"results under {root}")
    try:
        run(root, args.partition)
    except (CheckError, subprocess.CalledProcessError) as err:
        print(f"slurm_check: FAILED: {err}", file=sys.stderr)
        print(f"slurm_check: logs under {root} (sweep stdout/stderr, run folders, _slurm/ job logs)", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
