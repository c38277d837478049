"""Model-free peers: stable-baselines3 SAC and PPO, sb3-contrib CrossQ and TQC, at the agent's interface.

  python -m baselines.sb3 --algo sac|ppo|crossq|tqc --logdir DIR [--xml FILE] [--seed 0] [--env-steps 12000]
                          [--eval-every 2000] [--set gradient_steps=4 --set batch_size=256 ...]
Through the agent's gym id (`crawler_env/CrawlerGait-v0`): a gait in [-1, 1]^d held for K control steps,
the K stacked readings since the last pick (imu then tof) as the observation; the budget counts control
steps, as the agent's env_steps do. Evaluated by the one protocol (`crawler_env/protocol.py`): every
--eval-every control steps on the selection seeds, the best policy snapshot kept (`best_policy.zip`),
the reported figure its median over 20 held-out seeds. Writes eval.json (the fields of every method),
episodes.csv and progress.json. --set passes a constructor argument of the algorithm (a Python literal).
"""

import argparse
import ast
import json
import os
import time

import gymnasium as gym
import numpy as np

import crawler_env  # noqa: F401  (registers the gym ids)
import rundir
from baselines import limit, oracle
from crawler_env import protocol
from crawler_env.agent_view import MILESTONES, WorldConfig, time_ratio
from crawler_env.gym_env import GAIT_ENV_ID
from crawler_env.stats import median_index

# algo -> (package, class, the project's defaults beside the library's).
ALGOS = dict(
  sac=('stable_baselines3', 'SAC', dict(learning_starts=200, batch_size=64)),
  ppo=('stable_baselines3', 'PPO', dict(n_steps=256, batch_size=64)),
  crossq=('sb3_contrib', 'CrossQ', dict(learning_starts=200)),
  tqc=('sb3_contrib', 'TQC', dict(learning_starts=200)),
)
BEST = 'best_policy.zip'


def algo_class(algo):
  import importlib

  if algo not in ALGOS:
    raise ValueError(f'algo must be one of {sorted(ALGOS)}, got {algo!r}')
  pkg, name, _ = ALGOS[algo]
  try:
    return getattr(importlib.import_module(pkg), name)
  except ImportError as e:
    raise SystemExit(f"error: {algo} needs {pkg} (pip install -e '.[peers]'): {e}") from None


def make_env(xml=None, seed=0):
  """The training env: the agent's view (train noise, 20 s episodes) through its gym id."""
  env = gym.make(GAIT_ENV_ID, xml=xml or '', seed=seed, train=True)
  env.reset(seed=seed)
  return env


def evaluator(model, xml=None, time_limit=None, oracle_s=None, limit_s=None, robust=False):
  """The protocol's evaluate(seeds) for the model's deterministic policy (noisy sensors, no process noise;
  robust: the robustness evaluation's world)."""
  world = WorldConfig(xml=xml or '', time_limit=time_limit or WorldConfig.time_limit)
  act = lambda obs, first: np.clip(model.predict(obs, deterministic=True)[0], -1, 1)
  return protocol.policy_evaluator(world, act, oracle_s, limit_s, robust=robust)


def gradient_steps(model, algo):
  """Gradient steps taken so far: off-policy learners gradient_steps per train_freq agent steps after
  learning_starts; PPO n_epochs passes of n_steps / batch_size minibatches per finished rollout."""
  n = model.num_timesteps
  if algo == 'ppo':
    return (n // model.n_steps) * model.n_epochs * (model.n_steps // model.batch_size)
  g = model.gradient_steps if model.gradient_steps > 0 else model.train_freq.frequency
  return max(n - model.learning_starts, 0) // model.train_freq.frequency * g


def train(
  algo,
  logdir,
  xml=None,
  seed=0,
  env_steps=12_000,
  eval_every=2_000,
  eval_time_limit=20.0,
  final_time_limit=None,
  settings=None,
  eval_episodes=protocol.EVAL_EPISODES,
  select_episodes=protocol.SELECT_EPISODES,
  final_episodes=protocol.FINAL_EPISODES,
  refs=None,
):
  """Trains `algo` for env_steps control steps, evaluating every eval_every by the protocol; returns
  eval.json. refs: (oracle_s, limit_s), else from the caches."""
  algo = algo.lower()
  cls = algo_class(algo)
  protocol.check_held_out(protocol.HELD_OUT_SEED, final_episodes, select_episodes)
  from stable_baselines3.common.callbacks import BaseCallback

  os.makedirs(logdir, exist_ok=True)
  oracle_s, limit_s = refs or (oracle.reference(xml)['time_to_goal_s'], limit.reference(xml)['time_to_goal_s'])
  env = make_env(xml, seed=seed)
  k = env.unwrapped.view.K
  kw = dict(ALGOS[algo][2], **(settings or {}))
  model = cls('MlpPolicy', env, seed=seed, device='cpu', verbose=0, **kw)
  select = protocol.Selection(evaluator(model, xml, eval_time_limit, oracle_s, limit_s), eval_episodes, select_episodes)
  t0 = time.time()
  progress = dict(
    dict.fromkeys(MILESTONES), oracle_time_to_goal_s=oracle_s, limit_time_to_goal_s=limit_s, evaluations=[]
  )
  episodes, best_at = [], dict(env_steps=None)

  def evaluation(steps):
    ev, st, sel, better = select(steps)
    protocol.note(progress, st, oracle_s, limit_s, env_steps=steps, wall_s=time.time() - t0)
    if better:
      model.save(os.path.join(logdir, BEST))
      best_at.update(env_steps=steps, selection=sel)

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
        evaluation(steps)
      return True

  model.learn(total_timesteps=env_steps // k, callback=Track())
  steps = env.unwrapped.control_steps
  if not progress['evaluations'] or progress['evaluations'][-1]['env_steps'] != steps:
    evaluation(steps)  # the last policy is always a candidate
  wall = time.time() - t0
  progress['grad_steps_per_s'] = gradient_steps(model, algo) / wall
  best = cls.load(os.path.join(logdir, BEST), device='cpu')
  final = evaluator(best, xml, final_time_limit, oracle_s, limit_s)
  seeds, results, st = protocol.final(final, final_episodes, select_episodes=select_episodes)
  robust = protocol.robustness(evaluator(best, xml, final_time_limit, oracle_s, limit_s, robust=True), seeds, limit_s)
  med = st['time_to_goal_s']
  shown = results[median_index(results)]  # the median episode's summary, as the agent's eval.json
  out = dict(
    shown,
    **st,
    method=algo,
    xml=xml or 'default',
    settings=kw,
    reached_goal=med is not None,
    mean_speed_mps=st['median_speed_mps'],
    oracle_ratio=time_ratio(med, oracle_s),
    limit_ratio=time_ratio(med, limit_s),
    checkpoint=BEST,
    checkpoint_env_steps=best_at['env_steps'],
    selection=best_at.get('selection'),
    seeds=seeds,
    **robust,
    all_episodes=results,
    env_steps=steps,
    wall_s=wall,
    grad_steps_per_s=progress['grad_steps_per_s'],
  )
  rundir.write_json(logdir, rundir.PROGRESS, progress)
  rundir.write_episodes(logdir, episodes)
  rundir.write_json(logdir, rundir.EVAL, out)  # last: a sweep treats a directory with eval.json as finished
  return out


def literal(item):
  """'name=value' -> (name, the value as a Python literal, else the string)."""
  name, sep, value = item.partition('=')
  if not sep or not name:
    raise argparse.ArgumentTypeError(f'--set takes name=value, got {item!r}')
  try:
    return name, ast.literal_eval(value)
  except (ValueError, SyntaxError):
    return name, value


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--algo', choices=sorted(ALGOS), required=True)
  p.add_argument('--logdir', required=True)
  p.add_argument('--xml')
  p.add_argument('--seed', type=int, default=0)
  p.add_argument('--env-steps', type=int, default=12_000)
  p.add_argument('--eval-every', type=int, default=2_000)
  p.add_argument('--eval-time-limit', type=float, default=20.0, help='s; the episodes of evaluations during training')
  p.add_argument('--final-time-limit', type=float, help="s; the final evaluation's (default the world's 200 s)")
  p.add_argument('--set', dest='settings', action='append', type=literal, default=[], metavar='NAME=VALUE')
  a = p.parse_args(argv)
  out = train(
    a.algo,
    a.logdir,
    a.xml,
    a.seed,
    a.env_steps,
    a.eval_every,
    a.eval_time_limit,
    a.final_time_limit,
    dict(a.settings),
  )
  print(
    json.dumps({k: out[k] for k in ('reached_goal', 'time_to_goal_s', 'limit_ratio', 'checkpoint_env_steps')}, indent=2)
  )


if __name__ == '__main__':
  main()
