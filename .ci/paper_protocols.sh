#!/usr/bin/env bash
# CI job for the paper's special protocols at the smoke budget (one seed, smoke envs): the SAC experts
# for hopper3d, zero-shot transfer hopper2d -> hopper3d / hopper4d, constrained training preferences,
# smooth Tchebycheff scalarisation and stochastic rewards, each a named sweep run end to end through the
# CLI; then one report built from that store alone must hold each protocol's section.
set -euo pipefail
cd "$(dirname "$0")/.."
store=$(mktemp -d)
trap 'rm -rf "$store"' EXIT
mb() { morlbench --results "$store" "$@"; }
t0=$SECONDS
mb sweep experts --budget smoke --envs hopper3d --seeds 1 --jobs 2
mb sweep transfer --budget smoke --seeds 1 --jobs 2
mb sweep constrained-prefs --budget smoke --envs hopper3d --seeds 1 --jobs 2
mb sweep tchebycheff --budget smoke --seeds 1 --jobs 2
mb sweep stochastic-rewards --budget smoke --envs hopper3d --seeds 1 --jobs 2
echo "== sweeps: $((SECONDS - t0)) s"
mb report --allow-mixed --reps 500
page="$store/_reports/default/index.html"
for title in "Zero-shot transfer" "Paper: constrained training preferences" \
             "Paper: smooth Tchebycheff scalarisation" "Paper: stochastic rewards"; do
    grep -qF "$title" "$page" || { echo "ci: the report has no section '$title'" >&2; exit 1; }
done
ls "$store/_reports/default/tables" | grep -E "paper_|transfer" || true
echo "== paper protocols: $((SECONDS - t0)) s"
