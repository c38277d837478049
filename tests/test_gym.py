"""The gymnasium face: check_env, vector envs, info, and an unmodified SB3 learner."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from crawler_env.gym_env import ENV_ID, GAIT_ENV_ID

FAST_GAIT = [0.16, 0.6, 0.56, -0.6, -0.58, 19.5]  # 3.68 s to the goal on the default body


@pytest.mark.parametrize('mode', ['gait', 'force'])
def test_check_env(mode):
  env = gym.make(ENV_ID, action_mode=mode)
  check_env(env.unwrapped, skip_render_check=True)
  assert env.observation_space.shape == (4,)


def test_info_carries_true_state_and_terms():
  env = gym.make(ENV_ID, sensor_noise=False)
  obs, info = env.reset(seed=0)
  np.testing.assert_allclose(obs[2:], [1.97, 1.87], atol=1e-6)
  for _ in range(10):
    obs, r, term, trunc, info = env.step(np.array(FAST_GAIT, np.float32))
  ph = env.unwrapped.physics
  assert info['com_position'] == ph.center_of_mass()[0]
  assert info['strain'] == ph.strain()[0]
  assert r == pytest.approx(info['r1'] + info['r2'] + info['r4'] + info['r5'])


def test_success_terminates_and_time_limit_truncates():
  env = gym.make(ENV_ID, sensor_noise=False)
  env.reset(seed=0)
  for n in range(1, 500):
    _, r, term, trunc, info = env.step(np.array(FAST_GAIT, np.float32))
    if term or trunc:
      break
  assert term and not trunc and info['is_success'] and info['r5'] == 2.0
  short = gym.make(ENV_ID, sensor_noise=False, time_limit=0.2)
  short.reset(seed=0)
  out = [short.step(np.zeros(6, np.float32)) for _ in range(20)]
  assert out[-1][3] and not out[-1][2] and out[-1][4]['r5'] == -1.0
  assert not any(o[2] or o[3] for o in out[:-1])


def test_reset_seed_reproduces_noise():
  env = gym.make(ENV_ID)
  a, _ = env.reset(seed=5)
  b, _ = env.reset(seed=5)
  c, _ = env.reset(seed=6)
  np.testing.assert_array_equal(a, b)
  assert not np.allclose(a, c)


@pytest.mark.parametrize('mode', ['sync', 'async'])
def test_make_vec(mode):
  envs = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode=mode, vector_kwargs=None)
  obs, _ = envs.reset(seed=[1, 2])
  assert obs.shape == (2, 4) and not np.allclose(obs[0], obs[1])
  obs, r, term, trunc, info = envs.step(np.tile(np.array(FAST_GAIT, np.float32), (2, 1)))
  assert obs.shape == (2, 4) and r.shape == (2,)
  envs.close()


def test_make_vec_of_the_agents_interface_matches_single_envs():
  """Four sync copies of the agent's gym id: sub-env i is the env reset with seed i, step for step."""
  envs = gym.make_vec(GAIT_ENV_ID, num_envs=4, vectorization_mode='sync')
  obs, _ = envs.reset(seed=0)
  assert obs.shape == (4, 40) and envs.action_space.shape == (4, 6)
  actions = np.linspace(-0.8, 0.8, 24, dtype=np.float32).reshape(4, 6)
  vobs, vr, _, _, _ = envs.step(actions)
  for i in range(4):
    env = gym.make(GAIT_ENV_ID)
    o, _ = env.reset(seed=i)
    np.testing.assert_array_equal(obs[i], o)
    o, r, _, _, _ = env.step(actions[i])
    np.testing.assert_array_equal(vobs[i], o)
    assert vr[i] == r
  assert len({round(float(x), 9) for x in vr}) == 4  # four different gaits, four different rewards
  envs.close()


def test_render_rgb_array():
  env = gym.make(ENV_ID, render_mode='rgb_array', width=64, height=48)
  env.reset(seed=0)
  frame = env.render()
  assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 5


@pytest.mark.parametrize('algo', ['PPO', 'SAC'])
def test_stable_baselines3_trains(algo):
  import stable_baselines3 as sb3

  env = gym.make(ENV_ID, time_limit=0.5)
  kw = dict(n_steps=64, batch_size=32, n_epochs=1) if algo == 'PPO' else dict(learning_starts=32, batch_size=32)
  model = getattr(sb3, algo)('MlpPolicy', env, seed=0, device='cpu', **kw)
  before = [p.detach().clone() for p in model.policy.parameters()]
  model.learn(total_timesteps=128)
  # It stepped the env for its budget and its updates moved the policy.
  assert model.num_timesteps == 128
  assert any(not torch.equal(a, b) for a, b in zip(before, model.policy.parameters()))
