"""Planted-bug check: each row plants one wrong change in a scratch copy and runs the tests it names.

Every row must be *caught* (at least one named test fails). The script prints, per mutation, the
tests that caught it, and exits non-zero when a mutation survives, when a row's original text does
not occur exactly once in its file (so rows cannot silently rot when the code moves), or when a named
test already fails without any mutation.

The repository itself is never modified: the working tree (tracked and untracked-but-not-ignored files,
as ``git ls-files`` lists them) is copied to a temporary directory once, each row edits its file there,
runs pytest there, and restores the file. The editable install maps ``morlbench.algorithms`` →
``algorithms/`` etc. from the real checkout, so the scratch runs get a ``sitecustomize`` that drops that
finder and maps the same package names to the scratch copy; a preflight checks that every mapped
package imports from the scratch copy (child processes inherit it through ``PYTHONPATH``).

Each pytest run is a fork of this script after it has imported the heavy third-party modules (torch,
MuJoCo, pandas, …) once; the project's own modules are never imported here, so every run imports the
mutated code afresh. ``--no-fork`` starts a fresh interpreter per run instead (slower by the import
time of torch & co. per row).

Usage::

    python benchmarks/mutations.py              # every row, in sequence
    python benchmarks/mutations.py --only capql-target-max-over-twins envelope-no-terminal-mask
    python benchmarks/mutations.py --list       # the rows, without running anything
    python benchmarks/mutations.py --check      # only check that every original text occurs once

Adding a row: append a :class:`Mutation` to :data:`MUTATIONS` (or to its section). ``original`` must
occur exactly once in ``file``; include enough surrounding text to make it unique. ``tests`` are pytest
node ids or test files (keep them few and fast: the whole list should run in ≤ 10 minutes on 2 cores).
Not part of the test suite.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: Seconds one row's pytest run may take before it is stopped (and counted as caught, "timeout").
ROW_TIMEOUT_S = 240


@dataclass(frozen=True)
class Mutation:
    """One planted change.

    Attributes:
        id: short unique name, printed in the report.
        file: path relative to the repository root.
        original: exact text to replace; must occur exactly once in ``file``.
        replacement: the wrong text planted instead.
        tests: pytest node ids or test files that must catch it.
        what: one line saying what the planted change breaks.
    """

    id: str
    file: str
    original: str
    replacement: str
    tests: tuple[str, ...]
    what: str = ""


# --------------------------------------------------------------------------------------------- rows

_CONTRACT_BUDGET = "tests/contract/test_contract.py::test_train_act_and_budget"
_CAPQL_HAND = "tests/unit/test_capql_envelope.py::test_capql_update_matches_a_hand_computed_target_and_losses"
_ENVELOPE_HAND = ("tests/unit/test_capql_envelope.py::test_envelope_learn_matches_the_envelope_target_by_hand",
                  "tests/unit/test_capql_envelope.py::test_envelope_update_vector_loss_only_without_homotopy")
_SWITCHES = "tests/unit/test_ablation_switches.py"
_MORL_FB_LOSSES = (f"{_SWITCHES}::test_morl_fb_losses_by_hand", f"{_SWITCHES}::test_bootstrapped_losses_by_hand")
_FB_LOSSES = (f"{_SWITCHES}::test_fb_losses_by_hand", f"{_SWITCHES}::test_bootstrapped_losses_by_hand")

MUTATIONS: list[Mutation] = [
    # ---- the five planted changes the first mutation check found (each left every fast test green)
    Mutation(
        "budget-off-by-one", "envs/handle.py",
        "if c.steps >= c.allowance:", "if c.steps > c.allowance:",
        ("tests/unit/test_handle_budget.py", f"{_CONTRACT_BUDGET}[random-dst]"),
        "the step counter lets one extra step through",
    ),
    Mutation(
        "checkpoint-not-atomic", "morlbench/checkpoint.py",
        "    atomic_write_bytes(path, dumps(tree))", "    Path(path).write_bytes(dumps(tree))",
        ("tests/unit/test_checkpoint_atomic.py",),
        "checkpoints written straight to their final name, not temp file + replace",
    ),
    Mutation(
        "capql-target-max-over-twins", "algorithms/capql.py",
        'next_q = twin_reduce(self.critic_target(next_obs, next_action, pref), "elementwise")',
        "next_q = self.critic_target(next_obs, next_action, pref).max(dim=0).values",
        (_CAPQL_HAND,),
        "CAPQL's target takes the max over the twin critics at the call site",
    ),
    Mutation(
        "eval-reset-seed-shifted", "morlbench/evaluation.py",
        "pool[slot].reset(seed=int(seeds[pair % episodes]))", "pool[slot].reset(seed=int(seeds[pair % episodes]) + 1)",
        ("tests/unit/test_evaluation.py",),
        "the evaluator resets episode i with seed i + 1",
    ),
    Mutation(
        "morl-fb-gaussian-ignored-in-updates", "algorithms/morl_fb.py",
        'if self.cfg.z_sampling == "gaussian":', "if False:",
        (f"{_SWITCHES}::test_morl_fb_gaussian_z_per_gradient_step_and_per_episode",),
        "MORL-FB ignores z_sampling = gaussian for the z of a gradient step",
    ),
    Mutation(
        "morl-fb-gaussian-ignored-in-episodes", "algorithms/morl_fb.py",
        'if self.steps < self.cfg.start_steps or self.cfg.z_sampling == "gaussian":',
        "if self.steps < self.cfg.start_steps:",
        (f"{_SWITCHES}::test_morl_fb_gaussian_z_per_gradient_step_and_per_episode",),
        "MORL-FB ignores z_sampling = gaussian for the z of an episode",
    ),
    Mutation(
        "morl-fb-measure-loss-always-on", "algorithms/morl_fb.py",
        "total = loss_o + loss_m if cfg.measure_loss else loss_o", "total = loss_o + loss_m",
        (f"{_SWITCHES}::test_morl_fb_losses_by_hand",
         f"{_SWITCHES}::test_morl_fb_without_measure_loss_f_learns_only_from_the_q_loss"),
        "MORL-FB ignores measure_loss = false",
    ),
    # ---- budget
    Mutation(
        "budget-internal-env-counted", "envs/handle.py",
        "        self.internal = internal", "        self.internal = False",
        ("tests/unit/test_handle_budget.py",),
        "selection rollouts (internal envs) are counted in and refused by the training budget",
    ),
    Mutation(
        "budget-capql-overshoots", "algorithms/capql.py",
        "while self.steps < until_env_step:", "while self.steps <= until_env_step:",
        (f"{_CONTRACT_BUDGET}[capql-mo-mountaincarcontinuous-v0]",),
        "CAPQL's train() takes one step past until_env_step",
    ),
    # ---- evaluation
    Mutation(
        "eval-discount-shifted", "morlbench/evaluation.py",
        "discounts = gamma ** np.arange(horizon, dtype=np.float64)",
        "discounts = gamma ** np.arange(1, horizon + 1, dtype=np.float64)",
        ("tests/unit/test_evaluation.py",),
        "the first reward is discounted by γ instead of γ⁰",
    ),
    Mutation(
        "eval-pref-pairing", "morlbench/evaluation.py",
        "slot_pref[slot] = pref_rows[pair // episodes]", "slot_pref[slot] = pref_rows[pair % n_prefs]",
        ("tests/unit/test_evaluation.py",),
        "pair p is rolled out with the wrong λ (p mod n_prefs instead of p // episodes)",
    ),
    # ---- metrics
    Mutation(
        "metrics-eum-min", "morlbench/metrics/indicators.py",
        "dot_last(lam, candidates[None, :, :]).max(axis=1)", "dot_last(lam, candidates[None, :, :]).min(axis=1)",
        ("tests/unit/test_metrics.py",),
        "EUM takes the worst point of the set per λ instead of the best",
    ),
    Mutation(
        "metrics-cvar-floor", "morlbench/metrics/indicators.py",
        "max(1, math.ceil(round(alpha * n_prefs, 9)))", "max(1, math.floor(round(alpha * n_prefs, 9)))",
        ("tests/unit/test_metrics.py",),
        "CVaR averages ⌊α·n⌋ instead of ⌈α·n⌉ worst preferences",
    ),
    Mutation(
        "metrics-ed-ties-for-b", "morlbench/metrics/indicators.py",
        "(ua >= ub).astype(np.float64)", "(ua > ub).astype(np.float64)",
        ("tests/unit/test_metrics.py",),
        "expected dominance counts ties against A",
    ),
    Mutation(
        "metrics-pareto-2d-ties", "morlbench/metrics/pareto.py",
        "np.append(pts[:-1, 1] > later_best[1:], True)", "np.append(pts[:-1, 1] >= later_best[1:], True)",
        ("tests/unit/test_metrics.py",),
        "the 2-D Pareto filter drops a point whose second objective only ties a later point's",
    ),
    # ---- store
    Mutation(
        "store-temp-left-behind", "morlbench/results.py",
        "            os.unlink(tmp)", "            pass",
        ("tests/unit/test_checkpoint_atomic.py::test_failed_replace_keeps_the_previous_checkpoints",
         "tests/test_promises.py::test_p1_failed_replace_or_write_keeps_the_old_file"),
        "a failed atomic write leaves its temporary file behind",
    ),
    Mutation(
        "store-episode-order", "morlbench/results.py",
        '"episode": np.tile(np.arange(episodes, dtype=np.int32), n)',
        '"episode": np.repeat(np.arange(episodes, dtype=np.int32), n)',
        ("tests/unit/test_store_roundtrip.py",),
        "return rows are labelled with the wrong episode index",
    ),
    Mutation(
        "store-first-step-read", "morlbench/results.py",
        'step = int(rows["step"].max())', 'step = int(rows["step"].min())',
        ("tests/unit/test_store_roundtrip.py",),
        "reading a phase without a step gives its first evaluation instead of its last",
    ),
    # ---- capql
    Mutation(
        "capql-actor-on-target-critic", "algorithms/capql.py",
        'q_pi = twin_reduce(self.critic(obs, pi_action, pref), "elementwise")',
        'q_pi = twin_reduce(self.critic_target(obs, pi_action, pref), "elementwise")',
        (_CAPQL_HAND,),
        "the actor maximises the target critic instead of the online critic",
    ),
    Mutation(
        "capql-polyak-inverted", "algorithms/capql.py",
        "soft_update_(self.critic_target, self.critic, cfg.tau)",
        "soft_update_(self.critic_target, self.critic, 1.0 - cfg.tau)",
        (_CAPQL_HAND,),
        "the target critics move by 1 − τ instead of τ",
    ),
    Mutation(
        "capql-no-terminal-mask", "morlbench/core/sac.py",
        "return reward + gamma * (1.0 - terminated.reshape(-1, 1)) * soft", "return reward + gamma * soft",
        (_CAPQL_HAND,),
        "the soft target bootstraps through terminal states",
    ),
    # ---- envelope
    Mutation(
        "envelope-online-target-swapped", "algorithms/envelope.py",
        "envelope_target(q2_online.repeat(tile), q2_target.repeat(tile), pref, candidates)",
        "envelope_target(q2_target.repeat(tile), q2_online.repeat(tile), pref, candidates)",
        _ENVELOPE_HAND,
        "(a*, w*) chosen by the target net and read from the online net",
    ),
    Mutation(
        "envelope-pairing", "algorithms/envelope.py",
        "pref = candidates.repeat_interleave(b, dim=0)", "pref = candidates.repeat(b, 1)",
        _ENVELOPE_HAND,
        "repeated minibatch rows paired with the wrong candidate preference",
    ),
    Mutation(
        "envelope-per-fixed-offset", "algorithms/envelope.py",
        'offset = self.buffer.max_priority if cfg.per_offset == "running-max" else cfg.per_min_priority',
        "offset = cfg.per_min_priority",
        _ENVELOPE_HAND[:1],
        "the default running-max PER offset is ignored",
    ),
    Mutation(
        "envelope-no-terminal-mask", "morlbench/core/dqn.py",
        "return reward + gamma * (1.0 - terminated.reshape(-1, 1)) * bootstrap", "return reward + gamma * bootstrap",
        _ENVELOPE_HAND,
        "the envelope target bootstraps through terminal states",
    ),
    # ---- morl-fb
    Mutation(
        "morl-fb-q-target-behaviour-lambda", "algorithms/morl_fb.py",
        "reward = self.scal(batch.reward, prefs)", "reward = self.scal(batch.reward, batch.pref)",
        (f"{_SWITCHES}::test_morl_fb_losses_by_hand",),
        "continuous Q target scalarised with the stored behaviour λ instead of the step's λ′",
    ),
    Mutation(
        "morl-fb-no-done-mask", "algorithms/morl_fb.py",
        "discount = cfg.gamma * (1.0 - batch.terminated)", "discount = cfg.gamma * torch.ones_like(batch.terminated)",
        _MORL_FB_LOSSES,
        "measure and Q targets bootstrap through terminal states",
    ),
    Mutation(
        "morl-fb-backward-input-next-state", "algorithms/morl_fb.py",
        "return torch.cat([t.obs.reshape(len(t.obs), -1), a], dim=-1)",
        "return torch.cat([t.next_obs.reshape(len(t.next_obs), -1), a], dim=-1)",
        (f"{_SWITCHES}::test_morl_fb_backward_input", f"{_SWITCHES}::test_morl_fb_losses_by_hand"),
        "backward_input = sa feeds B(s′, a) instead of B(s, a)",
    ),
    Mutation(
        "morl-fb-bf16-ignored", "algorithms/morl_fb.py",
        "return self._infer(prefs, idx, bf16=self.cfg.pg_explore_bf16)", "return self._infer(prefs, idx)",
        (f"{_SWITCHES}::test_morl_fb_pg_explore_bf16_changes_training_z_only",),
        "pg_explore_bf16 has no effect",
    ),
    Mutation(
        "morl-fb-cosine-weighting-ignored", "algorithms/morl_fb.py",
        "cosine = self.cfg.eval_cosine_weighting and self._relabel is None",
        "cosine = self._relabel is None",
        (f"{_SWITCHES}::test_morl_fb_eval_cosine_weighting_draws_the_inference_sample",),
        "eval_cosine_weighting = false still draws the test-time sample by cosine weight",
    ),
    Mutation(
        "morl-fb-reward-noise-ignored", "algorithms/morl_fb.py",
        "if self.cfg.reward_noise_std > 0:", "if False:",
        (f"{_SWITCHES}::test_morl_fb_reward_noise_is_in_the_stored_rewards_only",),
        "reward_noise_std adds no noise",
    ),
    Mutation(
        "morl-fb-constrained-prefs-ignored", "algorithms/morl_fb.py",
        'self.pref_set = constrained_set(d) if cfg.train_prefs == "constrained" else None', "self.pref_set = None",
        (f"{_SWITCHES}::test_morl_fb_train_prefs",),
        "train_prefs = constrained still draws Dirichlet preferences",
    ),
    # ---- fb
    Mutation(
        "fb-mix-inverted", "algorithms/fb.py",
        "device=self.device) < self.cfg.mix_ratio", "device=self.device) > self.cfg.mix_ratio",
        (f"{_SWITCHES}::test_fb_batch_z_mixes_gaussian_and_backward_rows",),
        "mix_ratio gives the fraction of Gaussian rows instead of B rows",
    ),
    Mutation(
        "fb-ortho-coef-ignored", "algorithms/fb.py",
        "total = loss_m + cfg.ortho_coef * loss_o", "total = loss_m + loss_o",
        _FB_LOSSES[:1],
        "ortho_coef has no effect on the loss",
    ),
    Mutation(
        "fb-target-online-backward", "algorithms/fb.py",
        "target_m = twin_min(target_f @ self.backward_target(next_obs).T)",
        "target_m = twin_min(target_f @ self.backward_net(next_obs).T)",
        _FB_LOSSES[1:],
        "the successor-measure target uses the online B instead of B̄",
    ),
    Mutation(
        "fb-rollout-z-never-resampled", "algorithms/fb.py",
        "elif self.steps % cfg.update_z_every == 0:", "elif False:",
        (f"{_SWITCHES}::test_fb_rollout_z_is_resampled_at_resets_and_every_update_z_every_steps",),
        "update_z_every has no effect: a rollout keeps one z per episode",
    ),
    # ---- runner and checkpoints
    Mutation(
        "rotation-counts-corrupt-files", "morlbench/checkpoint.py",
        "            if old != step and not _sound(self.file(old)):\n"
        "                self.quarantine(old)\n                continue\n",
        "",
        ("tests/unit/test_checkpoint_rotation.py",),
        "rotation counts a truncated checkpoint among the newest and deletes a good one",
    ),
    Mutation(
        "sighup-not-a-stop-signal", "morlbench/runner/signals.py",
        'for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGUSR2")', 'for name in ("SIGINT", "SIGTERM", "SIGUSR2")',
        ("tests/test_signals.py::test_a_stop_signal_in_training_checkpoints_and_exits_within_seconds",),
        "a closed terminal (SIGHUP) kills the run instead of checkpointing it",
    ),
    # ---- zero-shot transfer and z recording
    Mutation(
        "relabel-height-from-angle", "envs/relabel.py",
        '"height": Term("height", obs=0,', '"height": Term("height", obs=1,',
        ("tests/test_transfer.py::test_relabelling_equals_the_target_envs_reward",
         "tests/test_transfer.py::test_relabelling_by_hand_on_one_transition"),
        "the height objective read from the torso angle (the official release's transfer bug)",
    ),
    Mutation(
        "morl-fb-transfer-z-not-relabelled", "algorithms/morl_fb.py",
        "return self._infer(pref[None], idx, relabel=True)[0]", "return self._infer(pref[None], idx, relabel=False)[0]",
        ("tests/test_transfer.py::test_test_time_z_uses_relabelled_rewards",),
        "test-time z of a transferred morl-fb run is inferred from the source rewards",
    ),
    Mutation(
        "fb-transfer-z-not-relabelled", "algorithms/fb.py",
        "if self._relabel is not None:", "if False:",
        ("tests/test_transfer.py::test_test_time_z_uses_relabelled_rewards",),
        "test-time z of a transferred fb run is inferred from the source rewards",
    ),
    Mutation(
        "zrecord-reservoir-slot", "morlbench/core/zrecord.py",
        "keep = rev[first]", "keep = keep[first]",
        ("tests/test_zdist.py::test_reservoir_fills_then_replaces_the_drawn_slot_with_the_last_row_winning",),
        "the z reservoir keeps the first of several rows drawn for one slot",
    ),
    # ---- shared cores of the baselines
    Mutation(
        "twin-scalarised-argmax", "morlbench/core/sac.py",
        'k = torch.einsum("knd,nd->kn", q, pref).argmin(dim=0)',
        'k = torch.einsum("knd,nd->kn", q, pref).argmax(dim=0)',
        ("tests/unit/test_td3.py",),
        "the TD3 / Q-Pensieve twin selection keeps the twin with the larger scalarised value",
    ),
    Mutation(
        "ppo-gae-no-done-mask", "morlbench/core/ppo.py",
        "live = (1.0 - dones[t]).unsqueeze(-1)", "live = torch.ones_like(dones[t]).unsqueeze(-1)",
        ("tests/unit/test_pgmorl.py",),
        "GAE bootstraps across episode ends",
    ),
    Mutation(
        "dynamics-elites-worst", "morlbench/core/dynamics.py",
        'np.argsort(losses, kind="stable")[: self.num_elites]', 'np.argsort(-losses, kind="stable")[: self.num_elites]',
        ("tests/unit/test_gpi_ls_pd.py",),
        "the ensemble's elites are its worst members on the holdout set",
    ),
    Mutation(
        "gpi-ls-per-on-td-not-gpi-target", "morlbench/core/gpi_ls.py",
        "target = y if y_gpi is None else y_gpi", "target = y",
        ("tests/unit/test_gpi_ls_pd.py",),
        "GPI-PD's priorities use the TD target instead of the GPI target",
    ),
    # ---- pd-morl
    Mutation(
        "pd-morl-angle-in-radians", "algorithms/pd_morl.py",
        "return torch.rad2deg(torch.arccos(cos.clamp(0.0, COS_MAX)))", "return torch.arccos(cos.clamp(0.0, COS_MAX))",
        ("tests/unit/test_pd_morl.py",),
        "PD-MORL's angle term in radians, not degrees",
    ),
    Mutation(
        "pd-morl-target-not-cosine-weighted", "algorithms/pd_morl.py",
        "return (cos * scalarise(q_next, pref)).argmax(dim=-1)", "return scalarise(q_next, pref).argmax(dim=-1)",
        ("tests/unit/test_pd_morl.py",),
        "the discrete target action ignores the cosine weighting",
    ),
    # ---- q-pensieve
    Mutation(
        "q-pensieve-no-max-over-snapshots", "algorithms/q_pensieve.py",
        "best = value.flatten(0, 1).max(dim=0)", "best = value[:1].flatten(0, 1).max(dim=0)",
        ("tests/unit/test_q_pensieve.py",),
        "the actor uses only the newest critic, not the max over snapshots × preferences",
    ),
    # ---- morld
    Mutation(
        "morld-psa-inverted", "algorithms/morld.py",
        "w = np.where(evals[i] >= closest, w * (1.0 + delta), w / (1.0 + delta))",
        "w = np.where(evals[i] < closest, w * (1.0 + delta), w / (1.0 + delta))",
        ("tests/unit/test_morld.py",),
        "PSA moves weights toward the objectives where the policy is already behind",
    ),
    # ---- sfols
    Mutation(
        "sfols-target-own-policy-only", "algorithms/sfols.py",
        "action, _ = gpi_actions(psi_next, pref)", "action, _ = gpi_actions(psi_next[-1:], pref)",
        ("tests/unit/test_sfols.py",),
        "the SF target action comes from the updated policy alone, not GPI over the set",
    ),
    # ---- pcn
    Mutation(
        "pcn-no-duplicate-penalty", "algorithms/pcn.py",
        "prio[~nd] -= DUPLICATE_PENALTY", "prio[~nd] -= 0.0",
        ("tests/unit/test_pcn.py",),
        "dominated episodes are not penalised in the heap priority",
    ),
    Mutation(
        "pcn-crowding-not-doubled", "algorithms/pcn.py",
        "prio[crowding_distance(r) <= threshold] *= 2.0", "prio[crowding_distance(r) > threshold] *= 2.0",
        ("tests/unit/test_pcn.py",),
        "the crowding penalty hits the uncrowded episodes",
    ),
    # ---- sac-expert
    Mutation(
        "sac-expert-first-objective-only", "algorithms/sac_expert.py",
        "y = soft_target(self.scalarise(reward), terminated, next_q, next_log_prob, cfg.gamma, alpha)",
        "y = soft_target(reward[:, :1], terminated, next_q, next_log_prob, cfg.gamma, alpha)",
        ("tests/unit/test_sac_expert.py",),
        "the SAC expert learns the first objective instead of λᵀr",
    ),
    # ---- fidelity report
    Mutation(
        "fidelity-verdict-interval-ignored", "reports/fidelity.py",
        "if poi.low <= 0.5 <= poi.high:", "if abs(poi.point - 0.5) < 0.1:",
        ("tests/test_fidelity_report.py",),
        "the verdict reads the POI point estimate, not its interval",
    ),
]


# --------------------------------------------------------------------------------------------- machinery


def _package_dirs() -> dict[str, str]:
    """``package → folder`` of the editable install (pyproject ``[tool.setuptools] package-dir``)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    return dict(data["tool"]["setuptools"]["package-dir"])


_SITECUSTOMIZE = '''\
"""Written by benchmarks/mutations.py: import the project's packages from the scratch copy."""
import sys
from importlib.machinery import PathFinder
from importlib.util import spec_from_file_location

MAPPING = {mapping!r}


class _ScratchFinder:
    @classmethod
    def find_spec(cls, fullname, path=None, target=None):
        if fullname in MAPPING:
            folder = MAPPING[fullname]
            return spec_from_file_location(fullname, folder + "/__init__.py", submodule_search_locations=[folder])
        parent, _, _ = fullname.rpartition(".")
        if parent in MAPPING:
            return PathFinder.find_spec(fullname, [MAPPING[parent]])
        return None


sys.meta_path[:] = [f for f in sys.meta_path if "Editable" not in getattr(f, "__name__", type(f).__name__)]
sys.meta_path.insert(0, _ScratchFinder)
'''


def _tracked_files() -> list[str]:
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                         check=True, capture_output=True).stdout
    return sorted({f for f in out.decode().split("\0") if f})


def make_scratch(base: Path) -> tuple[Path, dict[str, str]]:
    """Copy the working tree to ``base/repo`` and write ``base/site/sitecustomize.py``; returns the
    repo copy and the environment of a scratch run."""
    repo = base / "repo"
    for rel in _tracked_files():
        src = ROOT / rel
        if not src.is_file():  # deleted in the working tree, or a submodule
            continue
        dst = repo / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)
    mapping = {pkg: str(repo / folder) for pkg, folder in _package_dirs().items()}
    site = base / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(_SITECUSTOMIZE.format(mapping=mapping))
    env = dict(os.environ)
    env.update(PYTHONPATH=os.pathsep.join([str(site), str(repo)]), PYTHONDONTWRITEBYTECODE="1",
               MORLBENCH_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONHASHSEED="0")
    return repo, env


_PREFLIGHT = """
import importlib, json, sys
from pathlib import Path
NAMES = {names!r}
files = {{n: importlib.import_module(n).__file__ for n in NAMES}}
wrong = {{n: f for n, f in files.items() if not str(Path(f).resolve()).startswith({repo!r})}}
Path({out!r}).write_text(json.dumps(wrong))
"""


def preflight(repo: Path, env: dict[str, str], base: Path, *, fork: bool) -> None:
    """Fail unless every mapped package (and a module below each) is imported from the scratch copy, both in a
    fresh interpreter (what a test's child process gets) and in a forked pytest run."""
    import json

    names = [*_package_dirs(), "morlbench.core.fb", "morlbench.algorithms.capql", "morlbench.envs.handle"]
    for how in ("subprocess", "fork") if fork else ("subprocess",):
        out = base / f"preflight-{how}.json"
        script = _PREFLIGHT.format(names=names, repo=str(repo.resolve()), out=str(out))
        if how == "subprocess":
            res = subprocess.run([sys.executable, "-c", script], cwd=repo, env=env, capture_output=True, text=True)
            detail = res.stderr
        else:
            test = repo / "tests" / "_mutations_preflight_test.py"
            test.write_text(f"def test_imports():\n    exec({script!r}, {{}})\n")
            try:
                run_pytest(repo, env, [str(test.relative_to(repo))], base / "report.xml", fork=True, timeout=120)
            finally:
                test.unlink()
            detail = (base / "report.log").read_text(errors="replace")[-2000:]
        if not out.exists():
            raise SystemExit(f"preflight ({how}): importing from the scratch copy failed:\n{detail}")
        wrong = json.loads(out.read_text())
        if wrong:
            raise SystemExit(f"preflight ({how}): imported from outside the scratch copy: {wrong}")


def check_rows(rows: list[Mutation], root: Path) -> list[str]:
    """Problems with the rows themselves: duplicate ids, missing files, original text not found once."""
    problems, seen = [], set()
    for m in rows:
        if m.id in seen:
            problems.append(f"{m.id}: duplicate id")
        seen.add(m.id)
        path = root / m.file
        if not path.is_file():
            problems.append(f"{m.id}: {m.file} does not exist")
            continue
        n = path.read_text().count(m.original)
        if n != 1:
            problems.append(f"{m.id}: original text occurs {n} times in {m.file} (must be exactly once)")
        if m.original == m.replacement:
            problems.append(f"{m.id}: replacement equals the original")
    return problems


#: Third-party modules imported once by the parent and inherited by every forked pytest run (the
#: project's own modules are never imported by the parent, so each run imports the mutated code).
_PRELOAD = ("numpy", "scipy", "pandas", "pyarrow", "pyarrow.parquet", "torch", "gymnasium", "mujoco",
            "mo_gymnasium", "pymoo", "typer", "rich", "hypothesis", "pytest")
#: Set before anything imports torch, so its thread pools are sized for one core.
_THREAD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MORLBENCH_THREADS": "1",
               "PYTHONHASHSEED": "0"}


def _preload() -> None:
    import importlib
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in _PRELOAD:
            try:
                importlib.import_module(name)
            except Exception:  # an optional module missing only costs its import time later
                pass


def _failed_cases(report: Path) -> list[str]:
    failed = []
    if report.exists():
        for case in ET.parse(report).getroot().iter("testcase"):
            if case.find("failure") is not None or case.find("error") is not None:
                cls, name = case.get("classname", ""), case.get("name", "")
                failed.append(f"{cls.replace('.', '/')}.py::{name}" if cls else name)
    return failed


def _pytest_args(tests: list[str], report: Path) -> list[str]:
    return ["-q", "-p", "no:cacheprovider", "-o", "console_output_style=classic", f"--junitxml={report}", *tests]


def _forked_pytest(repo: Path, env: dict[str, str], site: Path, args: list[str], log: Path,
                   timeout: float) -> int | None:
    """pytest.main(args) in a forked child set up like a fresh interpreter of the scratch environment."""
    pid = os.fork()
    if pid == 0:  # child
        code = 70
        try:
            os.setpgid(0, 0)
            fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(fd, 1)
            os.dup2(fd, 2)
            os.chdir(repo)
            os.environ.clear()
            os.environ.update(env)
            sys.dont_write_bytecode = True
            sys.path[:] = [str(repo), *(p for p in sys.path[1:] if p and Path(p).resolve() != ROOT / "benchmarks")]
            exec(compile((site / "sitecustomize.py").read_text(), "sitecustomize", "exec"), {})
            import pytest

            code = int(pytest.main(args))
        except BaseException:
            import traceback

            traceback.print_exc()
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
    deadline = time.monotonic() + timeout
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        if time.monotonic() > deadline:
            try:
                os.killpg(pid, 9)
            except OSError:
                pass
            os.waitpid(pid, 0)
            return None
        time.sleep(0.05)


def run_pytest(repo: Path, env: dict[str, str], tests: list[str], report: Path, *, fork: bool = True,
               timeout: float = ROW_TIMEOUT_S) -> tuple[int | None, list[str], float]:
    """Run ``tests`` in the scratch copy; returns (exit code or None on timeout, failed test ids, seconds)."""
    if report.exists():
        report.unlink()
    log = report.with_suffix(".log")
    start = time.perf_counter()
    if fork:
        code = _forked_pytest(repo, env, report.parent / "site", _pytest_args(tests, report), log, timeout)
        output = log.read_text(errors="replace") if log.exists() else ""
    else:
        try:
            proc = subprocess.run([sys.executable, "-m", "pytest", *_pytest_args(tests, report)], cwd=repo, env=env,
                                  capture_output=True, text=True, timeout=timeout)
            code, output = proc.returncode, proc.stdout + proc.stderr
        except subprocess.TimeoutExpired:
            code, output = None, ""
    wall = time.perf_counter() - start
    if code is None:
        return None, [], wall
    failed = _failed_cases(report)
    if code not in (0, 1) and not failed:
        failed.append(f"<pytest exit {code}: {output[-400:].strip()}>")
    return code, failed, wall


def _summary(tests: list[str], verbose: bool) -> str:
    """``file.py::test_a[3 cases], file.py::test_b``: parametrised cases folded unless ``verbose``."""
    if verbose:
        return ", ".join(t.split("/")[-1] for t in tests)
    groups: dict[str, int] = {}
    for t in tests:
        key = t.split("/")[-1].split("[")[0]
        groups[key] = groups.get(key, 0) + 1
    return ", ".join(k if n == 1 else f"{k}[{n} cases]" for k, n in groups.items())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="+", metavar="ID", help="run only these rows")
    parser.add_argument("--list", action="store_true", help="list the rows and exit")
    parser.add_argument("--check", action="store_true", help="only check that every original text occurs once")
    parser.add_argument("--keep", action="store_true", help="keep the scratch copy (its path is printed)")
    parser.add_argument("--verbose", action="store_true", help="list every failing test case, not one per test")
    parser.add_argument("--no-fork", action="store_true",
                        help="start a fresh interpreter per pytest run instead of forking a preloaded one")
    args = parser.parse_args(argv)

    rows = MUTATIONS
    if args.only:
        unknown = sorted(set(args.only) - {m.id for m in rows})
        if unknown:
            parser.error(f"unknown row id(s): {', '.join(unknown)}")
        rows = [m for m in rows if m.id in args.only]
    if args.list:
        for m in rows:
            print(f"{m.id:38s} {m.file:32s} {m.what}")
        return 0
    problems = check_rows(rows, ROOT)
    for p in problems:
        print(f"ROW PROBLEM {p}")
    if args.check or problems:
        return 1 if problems else 0

    if any(os.environ.get(k) != v for k, v in _THREAD_ENV.items()):  # before torch is imported anywhere
        os.execve(sys.executable, [sys.executable, *sys.argv], {**os.environ, **_THREAD_ENV})
    fork = not args.no_fork and hasattr(os, "fork")
    start_wall, start_cpu = time.perf_counter(), _child_cpu()
    base = Path(tempfile.mkdtemp(prefix="morlbench-mutations-"))
    try:
        repo, env = make_scratch(base)
        if fork:
            _preload()
        preflight(repo, env, base, fork=fork)
        print(f"scratch copy: {repo} ({len(rows)} mutations, {'forked' if fork else 'fresh'} pytest runs)")
        report = base / "report.xml"
        all_tests = list(dict.fromkeys(t for m in rows for t in m.tests))
        code, baseline_failed, wall = run_pytest(repo, env, all_tests, report, fork=fork, timeout=4 * ROW_TIMEOUT_S)
        print(f"baseline (no mutation): {len(all_tests)} test targets, exit {code}, {wall:.0f} s")
        for t in baseline_failed:
            print(f"  BASELINE FAILURE {t}")
        broken = set(baseline_failed)
        survivors = []
        for m in rows:
            path = repo / m.file
            text = path.read_text()
            path.write_text(text.replace(m.original, m.replacement, 1))
            try:
                code, failed, wall = run_pytest(repo, env, list(m.tests), report, fork=fork)
            finally:
                path.write_text(text)
            caught = [t for t in failed if t not in broken]
            if code is None:
                print(f"[caught]   {m.id} ({m.file}, {wall:.0f} s): timed out after {ROW_TIMEOUT_S} s")
            elif caught:
                print(f"[caught]   {m.id} ({m.file}, {wall:.0f} s) by {len(caught)}: "
                      + _summary(caught, args.verbose))
            else:
                survivors.append(m.id)
                print(f"[SURVIVED] {m.id} ({m.file}, {wall:.0f} s): {m.what}")
        cpu = _child_cpu() - start_cpu
        print(f"{len(rows) - len(survivors)}/{len(rows)} caught; {len(survivors)} survived"
              + (f" ({', '.join(survivors)})" if survivors else "")
              + f"; wall {time.perf_counter() - start_wall:.0f} s, CPU {cpu:.0f} s")
        return 1 if survivors or baseline_failed else 0
    finally:
        if args.keep:
            print(f"kept {base}")
            sys.stdout.flush()
        else:
            shutil.rmtree(base, ignore_errors=True)


def _child_cpu() -> float:
    """CPU seconds (user + system) of this process and its finished children."""
    import resource

    return sum(u.ru_utime + u.ru_stime for u in (resource.getrusage(resource.RUSAGE_SELF),
                                                 resource.getrusage(resource.RUSAGE_CHILDREN)))


if __name__ == "__main__":
    sys.exit(main())
