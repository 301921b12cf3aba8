"""The three custom environments of the official MORL-FB code, on Gymnasium v4 MuJoCo dynamics.

`mo-hopper2d-v0`, `mo-hopper4d-v0` and `mo-humanoid5d-v0` follow `continuous/environments/*.py` of
`rl-bandits-lab/MORL-FB` (github.com/rl-bandits-lab/MORL-FB) and the MO-Gymnasium contract: `reward_dim`, an
unbounded `reward_space` Box of shape (d,), a float32 vector reward, and the base env's healthy rule for
`terminated` (Hopper: z > 0.7, |angle| < 0.2, state within ±100; Humanoid: 1.0 < z < 2.0). The healthy
reward h is added to every objective and, as in v4, is paid on
the terminal step too (Gymnasium #526). Call `register_custom_envs()` before `mo_gymnasium.make(id)`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.mujoco.hopper_v4 import HopperEnv
from gymnasium.envs.mujoco.humanoid_v4 import HumanoidEnv
from gymnasium.spaces import Box
from gymnasium.utils import EzPickle

MAX_EPISODE_STEPS = 1000
"""Episode limit the official code registers the three ids with."""

HEIGHT_WEIGHT = 10.0
"""Scale of the Hopper height objective 10·(z − z_init), as in MO-Gymnasium's `mo-hopper-v4`."""

ELBOW_WEIGHT = 0.15
"""Scale of the Humanoid5d elbow angular-speed objectives."""

LEFT_ELBOW_OBS = 21
"""Observation index of the left elbow angle (qpos[23]) with the current positions excluded."""

RIGHT_ELBOW_OBS = 18
"""Observation index of the right elbow angle (qpos[20]) with the current positions excluded."""


class _MOHopperEnv(HopperEnv):
    """Hopper v4 with a vector reward; subclasses pick the objectives from the step's components."""

    reward_dim: int

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        EzPickle.__init__(self, **kwargs)
        self.reward_space = Box(low=-np.inf, high=np.inf, shape=(self.reward_dim,), dtype=np.float32)

    def _objectives(
        self, x_velocity: float, height: float, energy_cost: float, observation: np.ndarray
    ) -> list[float]:
        raise NotImplementedError

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool, bool, dict[str, Any]]:
        """Advance `frame_skip` MuJoCo steps; the reward is float32 of shape (reward_dim,)."""
        x_position_before = self.data.qpos[0]
        self.do_simulation(action, self.frame_skip)
        x_position_after = self.data.qpos[0]
        x_velocity = (x_position_after - x_position_before) / self.dt
        healthy_reward = self.healthy_reward
        observation = self._get_obs()
        terminated = self.terminated

        height = HEIGHT_WEIGHT * (self.data.qpos[1] - self.init_qpos[1])
        energy_cost = np.sum(np.square(action))
        objectives = self._objectives(x_velocity, height, energy_cost, observation)
        vec_reward = np.array(objectives, dtype=np.float32)
        vec_reward += healthy_reward

        info = {
            "x_position": x_position_after,
            "x_velocity": x_velocity,
            "height_reward": height,
            "energy_reward": -energy_cost,
        }
        if self.render_mode == "human":
            self.render()
        return observation, vec_reward, terminated, False, info


class MOHopper2dEnv(_MOHopperEnv):
    """`mo-hopper2d-v0`: Hopper v4 with the 2-dimensional reward [x_vel, −Σa²] + h.

    Observation (11,), action (3,) in [−1, 1]. Objectives, in order:

    - 0: forward speed x_vel = Δqpos[0] / dt, dt = 0.008 s;
    - 1: energy −Σa² of the raw action.

    h = `healthy_reward` (default 1.0) is added to both. Not MO-Gymnasium's `mo-hopper-2d-v4`, which folds the
    cost into [x_vel, 10Δz]. Source: the official `continuous/environments/` Hopper class.
    """

    reward_dim = 2

    def _objectives(
        self, x_velocity: float, height: float, energy_cost: float, observation: np.ndarray
    ) -> list[float]:
        return [x_velocity, -energy_cost]


class MOHopper4dEnv(_MOHopperEnv):
    """`mo-hopper4d-v0`: Hopper v4 with the 4-dimensional reward [x_vel, 10·(z − z_init), −Σa², z_vel] + h.

    Observation (11,), action (3,) in [−1, 1]. Objectives, in order (fixed by the reference point
    (0, 0, −8000, 0)):

    - 0: forward speed x_vel = Δqpos[0] / dt, dt = 0.008 s;
    - 1: height 10·(z − z_init), z = qpos[1] after the step, z_init = init_qpos[1] = 1.25;
    - 2: energy −Σa² of the raw action;
    - 3: z_vel = obs[6] of the observation the step returns, i.e. qvel[1] clipped to [−10, 10] as Hopper v4's
      observation clips velocities.

    h = `healthy_reward` (default 1.0) is added to all four. Source: the official `continuous/environments/`
    Hopper class.
    """

    reward_dim = 4

    def _objectives(
        self, x_velocity: float, height: float, energy_cost: float, observation: np.ndarray
    ) -> list[float]:
        return [x_velocity, height, -energy_cost, observation[6]]


class MOHumanoid5dEnv(HumanoidEnv):
    """`mo-humanoid5d-v0`: Humanoid v4 with the 5-dimensional reward below, healthy reward 1.0.

    Observation (376,), action (17,) in [−0.4, 0.4]. Objectives, in order:

    - 0, 1: centre-of-mass velocities x_vel, y_vel, as Humanoid v4 computes them (`info["x_velocity"]`,
      `info["y_velocity"]`);
    - 2: left elbow 0.15·|Δobs[21]| / dt;
    - 3: right elbow 0.15·|Δobs[18]| / dt;
    - 4: energy −Σctrl².

    Δobs is the observation after the step minus the one before it, dt = 0.003 × 5 = 0.015 s.
    obs[21] = qpos[23] (`left_elbow`) and obs[18] = qpos[20] (`right_elbow`), so 2 and 3 are absolute
    finite-difference elbow speeds, not the signed qvel. h = `healthy_reward` (here default 1.0, not v4's 5.0)
    is added to all five. The official class docstring calls it 2-dimensional; it is 5-dimensional.
    Source: the official `continuous/environments/` Humanoid class.
    """

    reward_dim = 5

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault("healthy_reward", 1.0)
        super().__init__(**kwargs)
        EzPickle.__init__(self, **kwargs)
        self.reward_space = Box(low=-np.inf, high=np.inf, shape=(self.reward_dim,), dtype=np.float32)

    def _elbow_angles(self) -> np.ndarray:
        """[obs[21], obs[18]] read from qpos (the observation's first entries are qpos[2:] or qpos)."""
        offset = 2 if self._exclude_current_positions_from_observation else 0
        return self.data.qpos[[LEFT_ELBOW_OBS + offset, RIGHT_ELBOW_OBS + offset]]

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool, bool, dict[str, Any]]:
        """Advance `frame_skip` MuJoCo steps; the reward is float32 of shape (5,)."""
        elbows_before = self._elbow_angles()
        observation, _, terminated, truncated, info = super().step(action)
        elbow_speed = np.abs(self._elbow_angles() - elbows_before) / self.dt
        info["left_elbow_velocity"] = elbow_speed[0]
        info["right_elbow_velocity"] = elbow_speed[1]
        vec_reward = np.array(
            [
                info["x_velocity"],
                info["y_velocity"],
                ELBOW_WEIGHT * elbow_speed[0],
                ELBOW_WEIGHT * elbow_speed[1],
                -np.sum(np.square(self.data.ctrl)),
            ],
            dtype=np.float32,
        )
        vec_reward += self.healthy_reward
        return observation, vec_reward, terminated, truncated, info


CUSTOM_ENVS: dict[str, type[gym.Env]] = {
    "mo-hopper2d-v0": MOHopper2dEnv,
    "mo-hopper4d-v0": MOHopper4dEnv,
    "mo-humanoid5d-v0": MOHumanoid5dEnv,
}
"""Registered id -> class, as the official code names them."""


def register_custom_envs() -> None:
    """Register the three custom ids with Gymnasium (`max_episode_steps=1000`); a second call is a no-op."""
    for env_id, cls in CUSTOM_ENVS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id, entry_point=f"{__name__}:{cls.__name__}", max_episode_steps=MAX_EPISODE_STEPS
            )
