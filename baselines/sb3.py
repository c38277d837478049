"""Model-free baselines: stable-baselines3 SAC and PPO with the agent's action space and sensors.

  python -m baselines.sb3 --algo sac --logdir DIR [--xml FILE] [--seed 0] [--env-steps 12000]
Through the same AgentView as the agent (crawler_env/agent_view.py): a gait in [-1, 1]^6 held for
10 control steps, the 10 stacked readings since the last pick (imu then tof) as the observation;
the budget counts control steps, as the agent's env_steps do. Writes eval.json (the fields of every
method), episodes.csv and progress.json.
"""

import argparse
import json
import os
import time

import gymnasium as gym
import numpy as np

import crawler_env  # noqa: F401  (registers the gym ids)
import rundir
from baselines import limit, oracle
from crawler_env.agent_view import MILESTONES, AgentView, WorldConfig, flat_obs, note_milestones, run_episode
from crawler_env.gym_env import GAIT_ENV_ID


def make_env(xml=None, seed=0):
  """The training env: the agent's view (train noise, 20 s episodes) through its gym id."""
  env = gym.make(GAIT_ENV_ID, xml=xml or '', seed=seed, train=True)
  env.reset(seed=seed)
  return env


def evaluate(model, xml=None, seed=123, time_limit=None, oracle_s=None, limit_s=None):
  """Deterministic rollout with noisy sensors, no process noise: the summary every method reports."""
  view = AgentView(WorldConfig(xml=xml or '', time_limit=time_limit or WorldConfig.time_limit), seed=seed)
  act = lambda obs, first: np.clip(model.predict(flat_obs(obs), deterministic=True)[0], -1, 1)
  return run_episode(view, act, oracle_s=oracle_s, limit_s=limit_s).summary


def gradient_steps(model, algo):
  """Gradient steps taken so far: SAC one per env step after learning_starts (train_freq 1); PPO
  n_epochs passes of n_steps / batch_size minibatches per finished rollout."""
  n = model.num_timesteps
  if algo == 'PPO':
    return (n // model.n_steps) * model.n_epochs * (model.n_steps // model.batch_size)
  return max(n - model.learning_starts, 0) * model.gradient_steps // model.train_freq.frequency


def train(algo, logdir, xml=None, seed=0, env_steps=12_000, eval_every=2_000, eval_time_limit=200.0):
  """Trains SB3 `algo` for env_steps control steps, evaluating every eval_every; returns eval.json."""
  import stable_baselines3 as sb3
  from stable_baselines3.common.callbacks import BaseCallback

  os.makedirs(logdir, exist_ok=True)
  oracle_s = oracle.reference(xml)['time_to_goal_s']
  limit_s = limit.reference(xml)['time_to_goal_s']
  env = make_env(xml, seed=seed)
  k = env.unwrapped.view.K
  kw = dict(learning_starts=200, batch_size=64) if algo == 'SAC' else dict(n_steps=256, batch_size=64)
  model = getattr(sb3, algo)('MlpPolicy', env, seed=seed, device='cpu', verbose=0, **kw)
  t0 = time.time()
  progress = dict(
    dict.fromkeys(MILESTONES), oracle_time_to_goal_s=oracle_s, limit_time_to_goal_s=limit_s, evaluations=[]
  )
  episodes = []

  class Track(BaseCallback):
    def __init__(self):
      super().__init__()
      self.ret, self.next_eval = 0.0, eval_every

    def _on_step(self):
      info = self.locals['infos'][0]
      self.ret += float(self.locals['rewards'][0])
      if self.locals['dones'][0]:
        episodes.append(
          (env.unwrapped.control_steps, time.time() - t0, self.ret, info['time'], bool(info['is_success']))
        )
        self.ret = 0.0
      steps = env.unwrapped.control_steps
      if steps >= self.next_eval:
        self.next_eval += eval_every
        ev = evaluate(self.model, xml, time_limit=eval_time_limit, oracle_s=oracle_s, limit_s=limit_s)
        progress['evaluations'].append(dict(env_steps=steps, wall_s=time.time() - t0, **ev))
        note_milestones(
          progress,
          dict(
            env_steps=steps,
            wall_s=time.time() - t0,
            time_to_goal_s=ev['time_to_goal_s'],
            oracle_ratio=ev['oracle_ratio'],
            limit_ratio=ev['limit_ratio'],
          ),
        )
      return True

  model.learn(total_timesteps=env_steps // k, callback=Track())
  wall = time.time() - t0
  grad_steps = gradient_steps(model, algo)
  progress['grad_steps_per_s'] = grad_steps / wall
  out = dict(
    evaluate(model, xml, time_limit=eval_time_limit, oracle_s=oracle_s, limit_s=limit_s),
    method=algo.lower(),
    xml=xml or 'default',
    env_steps=env.unwrapped.control_steps,
    wall_s=wall,
    grad_steps_per_s=progress['grad_steps_per_s'],
  )
  rundir.write_json(logdir, rundir.PROGRESS, progress)
  rundir.write_episodes(logdir, episodes)
  rundir.write_json(logdir, rundir.EVAL, out)  # last: a sweep treats a directory with eval.json as finished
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
  print(
    json.dumps({k: out[k] for k in ('reached_goal', 'time_to_goal_s', 'mean_speed_mps', 'episode_return')}, indent=2)
  )


if __name__ == '__main__':
  main()
