"""Model-free baselines: stable-baselines3 SAC and PPO with the agent's action space and sensors.

  python -m baselines.sb3 --algo sac --logdir DIR [--xml FILE] [--seed 0] [--env-steps 12000]
Like the agent, the policy picks a gait every 10 control steps and sees the 10 sensor readings
since its last pick; the budget counts control steps, as the agent's env_steps do. Writes
eval.json (the fields of agent.evaluate), episodes.csv and progress.json.
"""

import argparse
import csv
import json
import os
import time

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import crawler_env
from crawler_env.gym_env import ENV_ID

ACTION_REPEAT = 10
EPISODE_FIELDS = ['env_steps', 'wall_s', 'return', 'length_s', 'success']


class GaitHold(gym.Wrapper):
  """Holds each gait for k control steps; the observation is the k readings of the 4 sensors."""

  def __init__(self, env, k=ACTION_REPEAT):
    super().__init__(env)
    self.k = k
    self.observation_space = spaces.Box(-np.inf, np.inf, (4 * k,), np.float32)
    self.control_steps = 0

  def reset(self, **kw):
    obs, info = self.env.reset(**kw)
    return np.tile(obs, self.k), info

  def step(self, action):
    readings, total = [], 0.0
    for _ in range(self.k):
      obs, r, term, trunc, info = self.env.step(action)
      self.control_steps += 1
      readings.append(obs)
      total += r
      if term or trunc:
        break
    readings += [readings[-1]] * (self.k - len(readings))
    return np.concatenate(readings), total, term, trunc, info


def make_env(xml=None, train=True, seed=0, time_limit=None):
  env = gym.make(ENV_ID, xml_file=xml, sensor_noise=True,
                 process_noise=crawler_env.TRAINING_PROCESS_NOISE if train else None,
                 time_limit=time_limit or (20.0 if train else 200.0))
  env = GaitHold(env)
  env.reset(seed=seed)
  return env


def evaluate(model, xml=None, seed=123, time_limit=200.0):
  """Deterministic rollout on the true env (noisy sensors, no process noise): agent.evaluate's fields."""
  env = make_env(xml, train=False, seed=seed, time_limit=time_limit)
  obs, _ = env.reset(seed=seed)
  ret, gaits, done = 0.0, [], False
  while not done:
    action, _ = model.predict(obs, deterministic=True)
    obs, r, term, trunc, info = env.step(action)
    ret += r
    gaits.append(np.clip(action, env.action_space.low, env.action_space.high))
    done = term or trunc
  t = info['time']
  return dict(reached_goal=bool(term), time_to_goal_s=float(t) if term else None,
              mean_speed_mps=float(info['com_position'] / t), episode_return=float(ret), episode_time_s=float(t),
              gait_params_first=gaits[0].tolist(), gait_params_mean=np.mean(gaits, 0).tolist())


def train(algo, logdir, xml=None, seed=0, env_steps=12_000, eval_every=2_000, eval_time_limit=200.0):
  """Trains SB3 `algo` for env_steps control steps, evaluating every eval_every; returns eval.json."""
  import stable_baselines3 as sb3
  from stable_baselines3.common.callbacks import BaseCallback

  os.makedirs(logdir, exist_ok=True)
  env = make_env(xml, seed=seed)
  kw = dict(learning_starts=200, batch_size=64) if algo == 'SAC' else dict(n_steps=256, batch_size=64)
  model = getattr(sb3, algo)('MlpPolicy', env, seed=seed, device='cpu', verbose=0, **kw)
  t0 = time.time()
  progress = dict(first_goal=None, evaluations=[])
  episodes = []

  class Track(BaseCallback):
    def __init__(self):
      super().__init__()
      self.ret, self.next_eval = 0.0, eval_every

    def _on_step(self):
      info = self.locals['infos'][0]
      self.ret += float(self.locals['rewards'][0])
      if self.locals['dones'][0]:
        episodes.append((env.control_steps, time.time() - t0, self.ret, info['time'], bool(info['is_success'])))
        self.ret = 0.0
      if env.control_steps >= self.next_eval:
        self.next_eval += eval_every
        ev = evaluate(self.model, xml, time_limit=eval_time_limit)
        progress['evaluations'].append(dict(env_steps=env.control_steps, wall_s=time.time() - t0, **ev))
        if ev['reached_goal'] and progress['first_goal'] is None:
          progress['first_goal'] = dict(env_steps=env.control_steps, wall_s=time.time() - t0,
                                        time_to_goal_s=ev['time_to_goal_s'])
      return True

  model.learn(total_timesteps=env_steps // ACTION_REPEAT, callback=Track())
  wall = time.time() - t0
  # SAC counts gradient steps in _n_updates; PPO counts epochs, each of n_steps / batch_size minibatches.
  grad_steps = model._n_updates * (model.n_steps // model.batch_size if algo == 'PPO' else 1)
  progress['grad_steps_per_s'] = grad_steps / wall
  out = dict(evaluate(model, xml, time_limit=eval_time_limit), method=algo.lower(), xml=xml or 'default', env_steps=env.control_steps,
             wall_s=wall, grad_steps_per_s=progress['grad_steps_per_s'])
  with open(os.path.join(logdir, 'eval.json'), 'w') as f:
    json.dump(out, f, indent=2)
  with open(os.path.join(logdir, 'progress.json'), 'w') as f:
    json.dump(progress, f, indent=2)
  with open(os.path.join(logdir, 'episodes.csv'), 'w', newline='') as f:
    w = csv.writer(f)
    w.writerow(EPISODE_FIELDS)
    w.writerows(episodes)
  return out


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--algo', choices=['sac', 'ppo'], required=True)
  p.add_argument('--logdir', required=True)
  p.add_argument('--xml')
  p.add_argument('--seed', type=int, default=0)
  p.add_argument('--env-steps', type=int, default=12_000)
  p.add_argument('--eval-every', type=int, default=2_000)
  p.add_argument('--eval-time-limit', type=float, default=200.0)
  a = p.parse_args(argv)
  out = train(a.algo.upper(), a.logdir, a.xml, a.seed, a.env_steps, a.eval_every, a.eval_time_limit)
  print(json.dumps({k: out[k] for k in ('reached_goal', 'time_to_goal_s', 'mean_speed_mps', 'episode_return')},
                   indent=2))


if __name__ == '__main__':
  main()
