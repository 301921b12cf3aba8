"""Environment specs: every per-env constant of the protocol, as data.

A spec binds a short name (the paper's task names) to a Gymnasium id plus kwargs, and carries
what MO-Gymnasium does not: objective names, the HV reference point (with its source), the
evaluation preference-set seed, the named budgets and the learning-curve schedule. Each spec's
``ref_point_source`` names where its reference point comes from; the protocol is docs/protocol.md.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from morlbench.core.termination import ObsBounds, TerminationRule, cell

BUDGET_NAMES = ("smoke", "cpu", "paper")


def _frozen(d: Mapping[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(d))


@dataclass(frozen=True, slots=True)
class EvalProtocol:
    """The final evaluation of a run: how many λ of Λ, episodes per λ, and an episode cap.

    Attributes:
        name: ``full`` (the benchmark's protocol: 500 λ × 5 episodes, the env's own time limit)
            or ``smoke`` (a reduced one that takes seconds, for checking that things run).
            Runs of different protocols are never pooled in a report.
        prefs: preferences of the final evaluation (the first ones of Λ).
        episodes: episodes per preference.
        max_episode_steps: cap on the length of every evaluation episode of the run (curve,
            final and grid evaluations); ``None``: the env's own time limit.
    """

    name: str
    prefs: int
    episodes: int
    max_episode_steps: int | None = None


#: The benchmark's evaluation protocol: 500 λ × 5 episodes at the env's time limit.
FULL_PROTOCOL = EvalProtocol("full", prefs=500, episodes=5)
#: ``smoke`` on MuJoCo envs: 20 λ × 2 episodes of at most 200 steps.
SMOKE_PROTOCOL_MUJOCO = EvalProtocol("smoke", prefs=20, episodes=2, max_episode_steps=200)
#: ``smoke`` on the discrete envs (whose episodes are short anyway): 20 λ × 2 episodes.
SMOKE_PROTOCOL_DISCRETE = EvalProtocol("smoke", prefs=20, episodes=2)


@dataclass(frozen=True, slots=True)
class Budget:
    """A named budget: training env steps, the learning-curve schedule, the final evaluation.

    Attributes:
        steps: training environment steps.
        eval_every: env steps between learning-curve evaluations.
        curve_prefs: number of preferences of the learning-curve set (the first ones of Λ).
        curve_episodes: episodes per preference in learning-curve evaluations.
        checkpoint_every: env steps between checkpoints.
        protocol: the evaluation protocol a run of this budget uses unless told otherwise
            (``--eval-protocol``, ``--eval-prefs``, ``--eval-episodes``).
    """

    steps: int
    eval_every: int
    curve_prefs: int
    curve_episodes: int
    checkpoint_every: int
    protocol: EvalProtocol = FULL_PROTOCOL


@dataclass(frozen=True, slots=True)
class EnvSpec:
    """Everything the protocol needs to know about one environment.

    Attributes:
        name: short name (``walker2d``); for an unlisted MO-Gymnasium id, the id itself.
        gym_id: the registered Gymnasium id.
        kwargs: keyword arguments for ``mo_gymnasium.make``.
        objectives: objective names, in reward-vector order.
        obs_dim: flat observation size (checked against the built env by the tests).
        action_kind: ``"discrete"`` or ``"continuous"``.
        action_dim: number of actions (discrete) or action-vector length.
        ref_point: HV reference point for undiscounted returns, or ``None`` if unknown.
        ref_point_source: where ``ref_point`` comes from.
        gamma: discount for the stored discounted returns.
        max_episode_steps: episode time limit.
        pref_seed: seed of the evaluation preference set Λ (500 λ ~ Dirichlet(1)).
        budgets: ``smoke`` / ``cpu`` / ``paper`` budgets.
        aliases: other accepted names.
        known_front: name of the frozen undiscounted Pareto front under ``envs/data``, or ``None``.
        hv_scale: power of ten the paper divides HV by in its tables (display only).
        ut_scale: power of ten the paper divides UT by in its tables (display only).
        custom: the id is one of morlbench's custom envs (``envs/custom.py``).
        description: one line for ``morlbench list envs``.
        termination: the env's rule for ``terminated``, as data (model-based methods imagine
            transitions with it); ``None`` where no rule is recorded.
        max_return: an upper bound of each objective's undiscounted episode return (and of any
            return-to-go), ``inf`` where the reward has none; ``None``: unknown. Command-
            conditioned methods (PCN) clip desired returns to it.
        return_scale: the magnitude of each objective's undiscounted episode return, for
            normalising return inputs (PCN's command scaling); ``None``: unknown.
    """

    name: str
    gym_id: str
    kwargs: Mapping[str, Any]
    objectives: tuple[str, ...]
    obs_dim: int
    action_kind: str
    action_dim: int
    ref_point: tuple[float, ...] | None
    ref_point_source: str
    gamma: float
    max_episode_steps: int
    pref_seed: int
    budgets: Mapping[str, Budget]
    aliases: tuple[str, ...] = ()
    known_front: str | None = None
    hv_scale: int = 0
    ut_scale: int = 0
    custom: bool = False
    description: str = ""
    termination: TerminationRule | None = None
    max_return: tuple[float, ...] | None = None
    return_scale: tuple[float, ...] | None = None
    extra: Mapping[str, Any] = field(default_factory=lambda: _frozen({}))

    @property
    def reward_dim(self) -> int:
        return len(self.objectives)

    def budget(self, name: str) -> Budget:
        """The named budget; raises ``KeyError`` with the valid names."""
        if name not in self.budgets:
            raise KeyError(f"unknown budget {name!r} (valid: {', '.join(self.budgets)})")
        return self.budgets[name]


def _mujoco_budgets(cpu_steps: int = 200_000) -> Mapping[str, Budget]:
    return _frozen(
        {
            "smoke": Budget(steps=2_000, eval_every=1_000, curve_prefs=4, curve_episodes=1, checkpoint_every=1_000,
                            protocol=SMOKE_PROTOCOL_MUJOCO),
            "cpu": Budget(
                steps=cpu_steps,
                eval_every=cpu_steps // 10,
                curve_prefs=16,
                curve_episodes=1,
                checkpoint_every=cpu_steps // 10,
            ),
            "paper": Budget(
                steps=3_000_000, eval_every=100_000, curve_prefs=50, curve_episodes=1, checkpoint_every=50_000
            ),
        }
    )


def _discrete_budgets(cpu_steps: int) -> Mapping[str, Budget]:
    return _frozen(
        {
            "smoke": Budget(steps=2_000, eval_every=1_000, curve_prefs=20, curve_episodes=1, checkpoint_every=1_000,
                            protocol=SMOKE_PROTOCOL_DISCRETE),
            "cpu": Budget(
                steps=cpu_steps,
                eval_every=cpu_steps // 20,
                curve_prefs=100,
                curve_episodes=1,
                checkpoint_every=cpu_steps // 10,
            ),
            "paper": Budget(
                steps=1_000_000, eval_every=20_000, curve_prefs=100, curve_episodes=5, checkpoint_every=50_000
            ),
        }
    )


_PAPER_REF = "MORL-FB paper tab:referencepoint (undiscounted returns)"

# Termination rules (terminate_when_unhealthy=True in every MuJoCo spec), read from the observation
# with the current x (and y) positions excluded, as every spec builds its env. The custom envs
# inherit their base env's rule.
HOPPER_V4_RULE = TerminationRule(
    healthy=(ObsBounds((0,), low=0.7), ObsBounds((1,), -0.2, 0.2), ObsBounds(tuple(range(1, 11)), -100.0, 100.0)),
    source="Gymnasium hopper_v4 is_healthy: z = obs[0] > 0.7, -0.2 < angle = obs[1] < 0.2, obs[1:] within ±100",
)
WALKER2D_V4_RULE = TerminationRule(
    healthy=(ObsBounds((0,), 0.8, 2.0), ObsBounds((1,), -1.0, 1.0)),
    source="Gymnasium walker2d_v4 is_healthy: 0.8 < z = obs[0] < 2.0, -1 < angle = obs[1] < 1",
)
ANT_V4_RULE = TerminationRule(
    healthy=(ObsBounds((0,), 0.2, 1.0, closed=True),),
    finite=True,
    source="Gymnasium ant_v4 is_healthy: the state is finite and 0.2 <= z = obs[0] <= 1.0",
)
HUMANOID_V4_RULE = TerminationRule(
    healthy=(ObsBounds((0,), 1.0, 2.0),),
    source="Gymnasium humanoid_v4 is_healthy: 1.0 < z = obs[0] < 2.0",
)
NEVER_RULE = TerminationRule(source="Gymnasium half_cheetah_v4: never terminates")
#: (row, column) of the ten treasures of MO-Gymnasium's default (convex) Deep Sea Treasure map.
DST_TREASURES = ((1, 0), (2, 1), (3, 2), (4, 3), (4, 4), (4, 5), (7, 6), (7, 7), (9, 8), (10, 9))
DST_RULE = TerminationRule(
    goals=tuple(cell(*c) for c in DST_TREASURES),
    source="MO-Gymnasium deep_sea_treasure: the submarine reaches a treasure cell",
)


def _fruit_tree_rule(depth: int) -> TerminationRule:
    return TerminationRule(
        goals=((ObsBounds((0,), depth - 0.5, closed=True),),),
        source=f"MO-Gymnasium fruit_tree: the row index obs[0] reaches the leaves (depth {depth})",
    )


#: Rules of MO-Gymnasium ids without a listed spec, by exact registered id.
GENERIC_TERMINATION: Mapping[str, TerminationRule] = _frozen(
    {
        "mo-mountaincarcontinuous-v0": TerminationRule(
            goals=((ObsBounds((0,), 0.45, closed=True), ObsBounds((1,), 0.0, closed=True)),),
            source="MO-Gymnasium continuous_mountain_car: position obs[0] >= 0.45 and velocity obs[1] >= 0",
        ),
    }
)
_HEALTHY = "+ healthy reward on every objective"

# Return bounds and scales (EnvSpec.max_return / return_scale). DST: the best treasure (23.7, the
# frozen front's maximum) and at least one step (time <= -1); time magnitude = the 50-step limit.
# Fruit Tree: every nutrient value of the depth-5/6/7 trees is below 10 (the frozen fronts' maxima
# are 9.64 / 9.59 / 9.50). MuJoCo: the energy objectives are -sum(a^2) (<= 0) plus the healthy reward
# 1.0 on each of at most 1000 steps, so <= 1000; HalfCheetah's -0.1*sum(a^2) is <= 0; velocity,
# height and elbow-speed objectives have no upper bound (inf). Scale: 1000-step episodes of rewards
# of order one per step.
_INF = math.inf
_MUJOCO_SCALE = 1000.0

SPECS: tuple[EnvSpec, ...] = (
    EnvSpec(
        name="dst",
        gym_id="deep-sea-treasure-v0",
        kwargs=_frozen({"max_episode_steps": 50}),
        objectives=("treasure", "time"),
        obs_dim=2,
        action_kind="discrete",
        action_dim=4,
        ref_point=(0.0, -50.0),
        ref_point_source=_PAPER_REF,
        gamma=0.99,
        max_episode_steps=50,
        pref_seed=1001,
        budgets=_discrete_budgets(200_000),
        aliases=("deep-sea-treasure",),
        known_front="dst_front.json",
        hv_scale=2,
        ut_scale=0,
        description="Deep Sea Treasure (convex map), 50-step episodes",
        termination=DST_RULE,
        max_return=(23.7, -1.0),
        return_scale=(23.7, 50.0),
    ),
    EnvSpec(
        name="fruit-tree",
        gym_id="fruit-tree-v0",
        kwargs=_frozen({"depth": 6, "max_episode_steps": 50}),
        objectives=("protein", "carbs", "fats", "vitamins", "minerals", "water"),
        obs_dim=2,
        action_kind="discrete",
        action_dim=2,
        ref_point=(0.0,) * 6,
        ref_point_source=_PAPER_REF,
        gamma=0.99,
        max_episode_steps=50,
        pref_seed=1002,
        budgets=_discrete_budgets(200_000),
        aliases=("ftn", "fruit-tree6", "fruit-tree-6"),
        known_front="fruit_tree_d6_front.json",
        hv_scale=4,
        ut_scale=0,
        description="Fruit Tree Navigation, depth 6 (episodes last 6 steps)",
        termination=_fruit_tree_rule(6),
        max_return=(10.0,) * 6,
        return_scale=(10.0,) * 6,
    ),
    EnvSpec(
        name="fruit-tree5",
        gym_id="fruit-tree-v0",
        kwargs=_frozen({"depth": 5, "max_episode_steps": 50}),
        objectives=("protein", "carbs", "fats", "vitamins", "minerals", "water"),
        obs_dim=2,
        action_kind="discrete",
        action_dim=2,
        ref_point=(0.0,) * 6,
        ref_point_source=_PAPER_REF,
        gamma=0.99,
        max_episode_steps=50,
        pref_seed=1003,
        budgets=_discrete_budgets(200_000),
        aliases=("ftn5", "fruit-tree-5"),
        known_front="fruit_tree_d5_front.json",
        hv_scale=4,
        description="Fruit Tree Navigation, depth 5",
        termination=_fruit_tree_rule(5),
        max_return=(10.0,) * 6,
        return_scale=(10.0,) * 6,
    ),
    EnvSpec(
        name="fruit-tree7",
        gym_id="fruit-tree-v0",
        kwargs=_frozen({"depth": 7, "max_episode_steps": 50}),
        objectives=("protein", "carbs", "fats", "vitamins", "minerals", "water"),
        obs_dim=2,
        action_kind="discrete",
        action_dim=2,
        ref_point=(0.0,) * 6,
        ref_point_source=_PAPER_REF,
        gamma=0.99,
        max_episode_steps=50,
        pref_seed=1004,
        budgets=_discrete_budgets(200_000),
        aliases=("ftn7", "fruit-tree-7"),
        known_front="fruit_tree_d7_front.json",
        hv_scale=4,
        description="Fruit Tree Navigation, depth 7",
        termination=_fruit_tree_rule(7),
        max_return=(10.0,) * 6,
        return_scale=(10.0,) * 6,
    ),
    EnvSpec(
        name="halfcheetah2d",
        gym_id="mo-halfcheetah-v4",
        kwargs=_frozen({"max_episode_steps": 1000}),
        objectives=("x_velocity", "control_cost"),
        obs_dim=17,
        action_kind="continuous",
        action_dim=6,
        ref_point=(0.0, -8000.0),
        ref_point_source=_PAPER_REF,
        gamma=0.99,
        max_episode_steps=1000,
        pref_seed=2001,
        budgets=_mujoco_budgets(),
        aliases=("halfcheetah", "cheetah"),
        hv_scale=8,
        ut_scale=3,
        description="HalfCheetah v4: [reward_run, −0.1·Σa²], no termination",
        termination=NEVER_RULE,
        max_return=(_INF, 0.0),
        return_scale=(_MUJOCO_SCALE,) * 2,
    ),
    EnvSpec(
        name="walker2d",
        gym_id="mo-walker2d-v4",
        kwargs=_frozen({"healthy_reward": 1.0}),
        objectives=("x_velocity", "energy"),
        obs_dim=17,
        action_kind="continuous",
        action_dim=6,
        ref_point=(0.0, -8000.0),
        ref_point_source=_PAPER_REF,
        gamma=0.99,
        max_episode_steps=1000,
        pref_seed=2002,
        budgets=_mujoco_budgets(),
        aliases=("walker",),
        hv_scale=7,
        ut_scale=3,
        description=f"Walker2d v4: [x_vel, −Σa²] {_HEALTHY}",
        termination=WALKER2D_V4_RULE,
        max_return=(_INF, 1000.0),
        return_scale=(_MUJOCO_SCALE,) * 2,
    ),
    EnvSpec(
        name="hopper2d",
        gym_id="mo-hopper2d-v0",
        kwargs=_frozen({}),
        objectives=("x_velocity", "energy"),
        obs_dim=11,
        action_kind="continuous",
        action_dim=3,
        ref_point=None,
        ref_point_source="none: the paper uses Hopper2d only as a transfer source",
        gamma=0.99,
        max_episode_steps=1000,
        pref_seed=2003,
        budgets=_mujoco_budgets(),
        custom=True,
        description=f"Hopper v4 (custom): [x_vel, −Σa²] {_HEALTHY}; transfer source",
        termination=HOPPER_V4_RULE,
        max_return=(_INF, 1000.0),
        return_scale=(_MUJOCO_SCALE,) * 2,
    ),
    EnvSpec(
        name="hopper3d",
        gym_id="mo-hopper-v4",
        kwargs=_frozen({"healthy_reward": 1.0}),
        objectives=("x_velocity", "height", "energy"),
        obs_dim=11,
        action_kind="continuous",
        action_dim=3,
        ref_point=(0.0, 0.0, -8000.0),
        ref_point_source=_PAPER_REF,
        gamma=0.99,
        max_episode_steps=1000,
        pref_seed=2004,
        budgets=_mujoco_budgets(),
        aliases=("hopper",),
        hv_scale=11,
        ut_scale=3,
        description=f"Hopper v4: [x_vel, 10·(z − z₀), −Σa²] {_HEALTHY}",
        termination=HOPPER_V4_RULE,
        max_return=(_INF, _INF, 1000.0),
        return_scale=(_MUJOCO_SCALE,) * 3,
    ),
    EnvSpec(
        name="hopper4d",
        gym_id="mo-hopper4d-v0",
        kwargs=_frozen({}),
        objectives=("x_velocity", "height", "energy", "z_velocity"),
        obs_dim=11,
        action_kind="continuous",
        action_dim=3,
        ref_point=(0.0, 0.0, -8000.0, 0.0),
        ref_point_source=_PAPER_REF,
        gamma=0.99,
        max_episode_steps=1000,
        pref_seed=2005,
        budgets=_mujoco_budgets(),
        custom=True,
        hv_scale=13,
        ut_scale=3,
        description=f"Hopper v4 (custom): [x_vel, 10·Δz, −Σa², z_vel] {_HEALTHY}",
        termination=HOPPER_V4_RULE,
        max_return=(_INF, _INF, 1000.0, _INF),
        return_scale=(_MUJOCO_SCALE,) * 4,
    ),
    EnvSpec(
        name="ant3d",
        gym_id="mo-ant-v4",
        kwargs=_frozen({"healthy_reward": 1.0}),
        objectives=("x_velocity", "y_velocity", "energy"),
        obs_dim=27,
        action_kind="continuous",
        action_dim=8,
        ref_point=(0.0, 0.0, -8000.0),
        ref_point_source=_PAPER_REF,
        gamma=0.99,
        max_episode_steps=1000,
        pref_seed=2006,
        budgets=_mujoco_budgets(),
        aliases=("ant",),
        hv_scale=11,
        ut_scale=3,
        description=f"Ant v4: [x_vel, y_vel, −Σa²] {_HEALTHY}",
        termination=ANT_V4_RULE,
        max_return=(_INF, _INF, 1000.0),
        return_scale=(_MUJOCO_SCALE,) * 3,
    ),
    EnvSpec(
        name="humanoid2d",
        gym_id="mo-humanoid-v4",
        kwargs=_frozen({"healthy_reward": 1.0}),
        objectives=("x_velocity", "energy"),
        obs_dim=376,
        action_kind="continuous",
        action_dim=17,
        ref_point=(0.0, -8000.0),
        ref_point_source=_PAPER_REF,
        gamma=0.99,
        max_episode_steps=1000,
        pref_seed=2007,
        budgets=_mujoco_budgets(),
        aliases=("humanoid",),
        hv_scale=7,
        ut_scale=2,
        description=f"Humanoid v4, healthy_reward 1.0: [x_vel, −Σctrl²] {_HEALTHY}",
        termination=HUMANOID_V4_RULE,
        max_return=(_INF, 1000.0),
        return_scale=(_MUJOCO_SCALE,) * 2,
    ),
    EnvSpec(
        name="humanoid5d",
        gym_id="mo-humanoid5d-v0",
        kwargs=_frozen({}),
        objectives=("x_velocity", "y_velocity", "left_elbow_speed", "right_elbow_speed", "energy"),
        obs_dim=376,
        action_kind="continuous",
        action_dim=17,
        ref_point=(0.0, 0.0, 0.0, 0.0, -8000.0),
        ref_point_source=_PAPER_REF,
        gamma=0.99,
        max_episode_steps=1000,
        pref_seed=2008,
        budgets=_mujoco_budgets(),
        custom=True,
        hv_scale=16,
        ut_scale=3,
        description=f"Humanoid v4 (custom): [x_vel, y_vel, |ω_l elbow|, |ω_r elbow|, −Σctrl²] {_HEALTHY}",
        termination=HUMANOID_V4_RULE,
        max_return=(_INF, _INF, _INF, _INF, 1000.0),
        return_scale=(_MUJOCO_SCALE,) * 5,
    ),
)

_BY_NAME: dict[str, EnvSpec] = {}
for _spec in SPECS:
    for _key in (_spec.name, *_spec.aliases):
        _BY_NAME[_key] = _spec


class UnknownEnvError(KeyError):
    """Neither a short name nor a registered Gymnasium id."""

    def __str__(self) -> str:
        return str(self.args[0])


def spec_names() -> list[str]:
    """Short names of the listed envs, in table order."""
    return [s.name for s in SPECS]


def lookup(name: str) -> EnvSpec | None:
    """The listed spec for a short name or alias, or ``None``."""
    return _BY_NAME.get(name)


def suggest(name: str) -> str | None:
    """Closest short name or alias to ``name``."""
    hit = difflib.get_close_matches(name, list(_BY_NAME), n=1, cutoff=0.5)
    return hit[0] if hit else None
