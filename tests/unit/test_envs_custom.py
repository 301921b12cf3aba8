"""Custom MORL-FB envs: ids, dimensions, reward components and termination against the official MORL-FB classes."""

import pickle

import gymnasium as gym
import mo_gymnasium as mo_gym
import numpy as np
import pytest

from morlbench.envs.custom import CUSTOM_ENVS, register_custom_envs

register_custom_envs()

DIMS = {"mo-hopper2d-v0": (11, 3, 2), "mo-hopper4d-v0": (11, 3, 4), "mo-humanoid5d-v0": (376, 17, 5)}


@pytest.fixture(scope="module")
def envs():
    made = {env_id: mo_gym.make(env_id) for env_id in CUSTOM_ENVS}
    yield made
    for env in made.values():
        env.close()


def _actions(env, n, seed):
    rng = np.random.default_rng(seed)
    space = env.action_space
    return [rng.uniform(space.low, space.high).astype(space.dtype) for _ in range(n)]


def test_register_is_idempotent():
    register_custom_envs()
    register_custom_envs()
    for env_id in CUSTOM_ENVS:
        assert gym.spec(env_id).max_episode_steps == 1000


@pytest.mark.parametrize("env_id", sorted(DIMS))
def test_dimensions(envs, env_id):
    env = envs[env_id]
    obs_dim, act_dim, reward_dim = DIMS[env_id]
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape == (obs_dim,)
    assert env.action_space.shape == (act_dim,)
    assert env.unwrapped.reward_dim == reward_dim
    assert env.unwrapped.reward_space.shape == (reward_dim,)
    assert env.spec.max_episode_steps == 1000
    _, reward, *_ = env.step(env.action_space.sample())
    assert reward.dtype == np.float32 and reward.shape == (reward_dim,)


def test_humanoid5d_action_bounds_and_healthy_reward(envs):
    env = envs["mo-humanoid5d-v0"]
    np.testing.assert_array_equal(env.action_space.low, np.float32(-0.4))
    np.testing.assert_array_equal(env.action_space.high, np.float32(0.4))
    assert env.unwrapped._healthy_reward == 1.0
    assert env.unwrapped.dt == pytest.approx(0.015)


def test_hopper4d_components(envs):
    env = envs["mo-hopper4d-v0"]
    base = env.unwrapped
    assert base.init_qpos[1] == 1.25
    env.reset(seed=1)
    for action in _actions(env, 6, seed=2):
        x_before = base.data.qpos[0]
        obs, reward, terminated, _, _ = env.step(action)
        qpos, qvel = base.data.qpos, base.data.qvel
        assert obs[6] == np.clip(qvel[1], -10, 10)
        expected = np.array(
            [
                (qpos[0] - x_before) / base.dt,
                10 * (qpos[1] - 1.25),
                -np.sum(np.square(action)),
                obs[6],
            ],
            dtype=np.float32,
        )
        np.testing.assert_array_equal(reward, expected + np.float32(1.0))
        assert not terminated


def test_hopper2d_components(envs):
    env = envs["mo-hopper2d-v0"]
    base = env.unwrapped
    env.reset(seed=3)
    for action in _actions(env, 6, seed=4):
        x_before = base.data.qpos[0]
        _, reward, _, _, _ = env.step(action)
        x_velocity = (base.data.qpos[0] - x_before) / base.dt
        expected = np.array([x_velocity, -np.sum(np.square(action))], dtype=np.float32)
        np.testing.assert_array_equal(reward, expected + np.float32(1.0))


def test_humanoid5d_components(envs):
    env = envs["mo-humanoid5d-v0"]
    base = env.unwrapped
    mass = base.model.body_mass
    obs, _ = env.reset(seed=5)
    for action in _actions(env, 4, seed=6):
        com_before = (mass @ base.data.xipos)[:2] / mass.sum()
        obs_before = obs
        obs, reward, _, _, info = env.step(action)
        assert obs[21] == base.data.qpos[23] and obs[18] == base.data.qpos[20]
        com_after = (mass @ base.data.xipos)[:2] / mass.sum()
        velocity = (com_after - com_before) / 0.015
        elbows = 0.15 * np.abs(obs[[21, 18]] - obs_before[[21, 18]]) / 0.015
        energy = -np.sum(np.square(action.astype(np.float64)))  # data.ctrl holds the action as float64
        expected = np.array([*velocity, *elbows, energy], dtype=np.float32) + np.float32(1.0)
        np.testing.assert_allclose(reward, expected, rtol=1e-6, atol=1e-6)
        assert reward[4] == expected[4]
        assert reward[0] == np.float32(info["x_velocity"]) + np.float32(1.0)


@pytest.mark.parametrize("env_id", ["mo-hopper2d-v0", "mo-hopper4d-v0"])
def test_healthy_reward_added_to_every_objective(env_id):
    rewards = []
    for healthy_reward in (0.0, 1.0):
        env = mo_gym.make(env_id, healthy_reward=healthy_reward)
        env.reset(seed=7)
        rewards.append(np.array([env.step(a)[1] for a in _actions(env, 5, seed=8)]))
    np.testing.assert_allclose(rewards[1] - rewards[0], 1.0, atol=1e-6)


@pytest.mark.parametrize("env_id", ["mo-hopper2d-v0", "mo-hopper4d-v0"])
def test_hopper_terminates_when_unhealthy_and_still_pays_h(envs, env_id):
    env = envs[env_id]
    base = env.unwrapped
    env.reset(seed=9)
    qpos = base.init_qpos.copy()
    qpos[1] = 0.5
    base.set_state(qpos, base.init_qvel.copy())
    _, reward, terminated, truncated, info = env.step(np.zeros(3, dtype=np.float32))
    assert terminated and not truncated
    assert not base.is_healthy
    assert reward[0] == np.float32(info["x_velocity"]) + np.float32(1.0)


def test_humanoid5d_terminates_when_unhealthy(envs):
    env = envs["mo-humanoid5d-v0"]
    base = env.unwrapped
    env.reset(seed=10)
    qpos = base.init_qpos.copy()
    qpos[2] = 0.6
    base.set_state(qpos, base.init_qvel.copy())
    _, reward, terminated, _, _ = env.step(np.zeros(17, dtype=np.float32))
    assert terminated
    assert reward[4] == np.float32(1.0)


def test_pickle_keeps_kwargs():
    env = mo_gym.make("mo-hopper4d-v0", healthy_reward=0.5)
    clone = pickle.loads(pickle.dumps(env.unwrapped))
    assert clone._healthy_reward == 0.5 and clone.reward_dim == 4
