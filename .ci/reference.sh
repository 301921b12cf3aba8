#!/usr/bin/env bash
# CI job for the reference implementations (docs/fidelity.md): build a virtual environment of its own
# with the `reference` extra (morl-baselines 1.3.0), run the ref-* smoke runs (envelope, capql, pcn, pgmorl, gpi-ls, gpi-pd, morld), then
# the tests that apply to ref-* (exact budget, action shapes, same seed twice -> identical returns,
# resume restarts from step 0). The project's main environment never gets morl-baselines.
#
# Usage: .ci/reference.sh [VENV_DIR]   (default: a fresh temporary folder, removed at the end)
# A few minutes on 2 cores, most of it the pip install.
set -euo pipefail
cd "$(dirname "$0")/.."

export MORLBENCH_THREADS=1 OMP_NUM_THREADS=1 PYTHONHASHSEED=0 WANDB_MODE=disabled

scratch=$(mktemp -d)
venv=${1:-$scratch/venv}
trap 'rm -rf "$scratch"' EXIT
t0=$SECONDS

echo "== reference venv: $venv"
[[ -x $venv/bin/python ]] || python3 -m venv "$venv"
# torch first, pinned: a bare torch resolved by the extra's dependencies pulls a CUDA build.
"$venv/bin/pip" install -q torch==2.13.0
"$venv/bin/pip" install -q -e ".[test,reference]"
"$venv/bin/python" -c "import morl_baselines, morlbench.registry as r; assert r.reference_available()"
echo "== install: $((SECONDS - t0)) s"

for run in "ref-envelope dst" "ref-capql hopper3d" "ref-pcn dst" "ref-pgmorl halfcheetah2d" "ref-gpi-ls dst" \
    "ref-gpi-pd dst" "ref-morld hopper3d"; do
    set -- $run
    t=$SECONDS
    "$venv/bin/morlbench" --results "$scratch/runs" run --algo "$1" --env "$2" --budget smoke --threads 1
    "$venv/bin/python" - "$scratch/runs" "$1" "$2" <<'PY'
import json, sys
from pathlib import Path
root, algo, env = sys.argv[1:]
(manifest,) = Path(root).glob(f"{env}/{algo}/*/seed-0/manifest.json")
m = json.loads(manifest.read_text())
assert m["status"] == "complete" and m["env_steps"] == m["total_steps"], m
print(f"{algo} on {env}: complete, {m['env_steps']} env steps, morl-baselines {m['versions'].get('morl-baselines')}")
PY
    echo "== $1 on $2 (smoke): $((SECONDS - t)) s"
done

t=$SECONDS
"$venv/bin/python" -m pytest -q -p no:cacheprovider tests/test_reference.py "tests/contract/test_contract.py::test_names_line_up"
echo "== ref-* tests: $((SECONDS - t)) s"
echo "== reference job: $((SECONDS - t0)) s"
