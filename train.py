"""Train the latent model-based crawler agent, headless.

  python train.py --logdir runs/crawl [--preset cpu] [--xml FILE] [--seed N] [field=value ...]
  python train.py --resume runs/crawl
Writes config.json, metrics.csv, episodes.csv, TensorBoard scalars, checkpoint.pt and, at the end,
eval.json, gait.mp4 and the paper's figures (see agent/evaluate.py).
"""

import argparse
import csv
import dataclasses
import io
import json
import os
import pickle
import random
import sys
import time

import numpy as np
import torch

import crawler_env
from agent.agent import Agent
from agent.config import Config, apply_overrides, make_config
from agent.replay import Replay

CHECKPOINT = 'checkpoint.pt'
EPISODE_FIELDS = ['env_steps', 'wall_s', 'return', 'length_s', 'success']


class RunError(RuntimeError):
  """A run directory or checkpoint that cannot be used."""


class AgentEnv:
  """The crawler as the agent sees it: a gait held for K control steps, K stacked sensor readings."""

  def __init__(self, cfg, seed, sensor_noise=True, process_noise=0.0, time_limit=None, record=True,
               **task_kwargs):
    self.env = crawler_env.load(cfg.xml or None, sensor_noise=sensor_noise, process_noise=process_noise,
                                time_limit=time_limit or cfg.time_limit, seed=seed, **task_kwargs)
    spec = self.env.action_spec()
    self.low, self.high = spec.minimum, spec.maximum
    self.K = cfg.action_repeat
    self.dt = self.K * self.env.control_timestep()
    self.act_dim = spec.shape[0]
    self.record, self.render_every = record, 0
    self.frames, self.trace = [], []

  def gait(self, action):
    """[-1, 1]^d -> the env's gait bounds."""
    return self.low + (np.clip(action, -1, 1) + 1) / 2 * (self.high - self.low)

  def _record(self, ts):
    if not self.record:
      return
    ph = self.env.physics
    x = ph.positions()
    self.trace.append(np.concatenate([[ph.data.time], x, ph.center_of_mass()[:1], ts.observation['imu'],
                                      ts.observation['tof'], [self.env.task.u]]))
    if self.render_every and len(self.trace) % self.render_every == 1 and len(self.frames) < 500:
      self.frames.append(ph.render(360, 480, camera_id='track'))

  def _stack(self, readings):
    readings = readings + [readings[-1]] * (self.K - len(readings))
    return dict(imu=np.concatenate([r.observation['imu'] for r in readings]),
                tof=np.concatenate([r.observation['tof'] for r in readings]))

  def reset(self):
    self.frames, self.trace = [], []
    ts = self.env.reset()
    self._record(ts)
    return self._stack([ts] * self.K)

  def step(self, action):
    params = self.gait(action)
    readings, reward = [], 0.0
    for _ in range(self.K):
      ts = self.env.step(params)
      self._record(ts)
      reward += ts.reward
      readings.append(ts)
      if ts.last():
        break
    return self._stack(readings), reward, ts.last(), self.env.task.success


def make_agent(cfg, env):
  return Agent(cfg, imu_dim=2 * env.K, tof_dim=2 * env.K, act_dim=env.act_dim, dt=env.dt)


def seed_all(seed):
  random.seed(seed)
  np.random.seed(seed)
  torch.manual_seed(seed)


def run_episode(agent, env, mode='mode', max_agent_steps=None):
  """One episode with the agent; returns the summary and the per-agent-step data."""
  obs, carry, first = env.reset(), agent.initial(), True
  ret, gaits, steps, done, success = 0.0, [], [dict(obs=obs, prev_action=np.zeros(env.act_dim))], False, False
  while not done and (max_agent_steps is None or len(gaits) < max_agent_steps):
    action, carry = agent.policy(obs, carry, first, mode)
    obs, r, done, success = env.step(action)
    ret += r
    gaits.append(env.gait(action))
    steps.append(dict(obs=obs, prev_action=action))
    first = False
  trace = np.array(env.trace)
  t_end = trace[-1, 0]
  return dict(reached_goal=bool(success), time_to_goal_s=float(t_end) if success else None,
              mean_speed_mps=float(trace[-1, 3] / t_end), episode_return=float(ret),
              episode_time_s=float(t_end), gait_params_first=gaits[0].tolist(),
              gait_params_mean=np.mean(gaits, 0).tolist()), steps, trace


def _atomic_write(path, write):
  tmp = path + '.tmp'
  with open(tmp, 'wb') as f:
    write(f)
    f.flush()
    os.fsync(f.fileno())
  os.replace(tmp, path)


def load_checkpoint(logdir):
  path = os.path.join(logdir, CHECKPOINT)
  if not os.path.isfile(path):
    raise RunError(f'no checkpoint in {logdir} (expected {path})')
  try:
    ckpt = torch.load(path, map_location='cpu', weights_only=False)
  except (pickle.UnpicklingError, EOFError, RuntimeError, ValueError) as e:
    raise RunError(f'checkpoint {path} is corrupt or truncated: {e}') from None
  if not isinstance(ckpt, dict) or not {'agent', 'counters'} <= set(ckpt):
    raise RunError(f'checkpoint {path} is not a crawler agent checkpoint')
  return ckpt


def load_config(logdir):
  path = os.path.join(logdir, 'config.json')
  if not os.path.isfile(path):
    raise RunError(f'{logdir} is not a run directory (no config.json)')
  try:
    with open(path) as f:
      return Config(**json.load(f))
  except (json.JSONDecodeError, TypeError) as e:
    raise RunError(f'{path} is not a valid run config: {e}') from None


class Trainer:
  """Collect with the actor, train the world model and actor-critic, log, evaluate, checkpoint."""

  def __init__(self, cfg, logdir, resume=False, init_from=None):
    self.cfg, self.logdir = cfg, logdir
    os.makedirs(logdir, exist_ok=True)
    if cfg.threads:
      torch.set_num_threads(cfg.threads)
    seed_all(cfg.seed)
    self.env = AgentEnv(cfg, seed=cfg.seed, process_noise=cfg.process_noise, time_limit=cfg.train_time_limit,
                        record=False)
    self.agent = make_agent(cfg, self.env)
    dims = dict(imu=2 * self.env.K, tof=2 * self.env.K, prev_action=self.env.act_dim)
    self.replay = Replay(cfg.replay_capacity, dims)
    self.rng = np.random.default_rng(cfg.seed)
    self.counters = dict(iteration=0, env_steps=0, agent_steps=0, grad_steps=0, episodes=0, wall_s=0.0)
    self.episodes = []   # (env_steps, wall_s, return, length_s, success)
    self.first_goal = None
    self._metric_fields = None
    if resume:
      self._restore(load_checkpoint(logdir))
    else:
      if os.path.exists(self._path('metrics.csv')):
        os.remove(self._path('metrics.csv'))
      if init_from:
        self.agent.load_state_dict(load_checkpoint(init_from)['agent'], optimizers=False)
    self.pretrained = bool(init_from)
    # On --resume, overrides (e.g. more iterations) become the run's config.
    with open(self._path('config.json'), 'w') as f:
      f.write(cfg.to_json())
    self._write_csv(self._path('episodes.csv'), EPISODE_FIELDS,
                    [dict(zip(EPISODE_FIELDS, e)) for e in self.episodes])
    from torch.utils.tensorboard import SummaryWriter
    self.tb = SummaryWriter(self._path('tb'), purge_step=self.counters['env_steps'] or None)

  def _path(self, name):
    return os.path.join(self.logdir, name)

  # Checkpoints.
  def _rng_states(self):
    return dict(python=random.getstate(), numpy=np.random.get_state(), torch=torch.get_rng_state(),
                replay=self.rng.bit_generator.state, env=self.env.env.task.random.get_state())

  def save(self):
    state = dict(agent=self.agent.state_dict(), replay=self.replay.state_dict(), counters=self.counters,
                 episodes=self.episodes, first_goal=self.first_goal, rng=self._rng_states(),
                 config=dataclasses.asdict(self.cfg))
    buf = io.BytesIO()
    torch.save(state, buf)
    _atomic_write(self._path(CHECKPOINT), lambda f: f.write(buf.getvalue()))
    progress = json.dumps(dict(counters=self.counters, first_goal=self.first_goal,
                               grad_steps_per_s=self.counters['grad_steps'] / max(self.counters['wall_s'], 1e-9)))
    _atomic_write(self._path('progress.json'), lambda f: f.write(progress.encode()))

  def _restore(self, ckpt):
    self.agent.load_state_dict(ckpt['agent'])
    self.replay.load_state_dict(ckpt['replay'])
    self.counters, self.episodes, self.first_goal = ckpt['counters'], ckpt['episodes'], ckpt['first_goal']
    r = ckpt['rng']
    random.setstate(r['python'])
    np.random.set_state(r['numpy'])
    torch.set_rng_state(r['torch'])
    self.rng.bit_generator.state = r['replay']
    self.env.env.task.random.set_state(r['env'])
    # Drop metric rows written after the checkpoint so no step is repeated.
    path = self._path('metrics.csv')
    if os.path.exists(path):
      with open(path) as f:
        reader = csv.DictReader(f)
        rows = [r for r in reader if int(r['iteration']) <= self.counters['iteration']]
        self._metric_fields = reader.fieldnames
      self._write_csv(path, self._metric_fields, rows)

  @staticmethod
  def _write_csv(path, fields, rows):
    def write(f):
      s = io.StringIO()
      w = csv.DictWriter(s, fieldnames=fields)
      w.writeheader()
      w.writerows(rows)
      f.write(s.getvalue().encode())
    _atomic_write(path, write)

  def _log(self, row):
    new = self._metric_fields is None
    if new:
      self._metric_fields = list(row)
    with open(self._path('metrics.csv'), 'a', newline='') as f:
      w = csv.DictWriter(f, fieldnames=self._metric_fields, extrasaction='ignore')
      if new:
        w.writeheader()
      w.writerow(row)
    for k, v in row.items():
      if k not in ('step', 'iteration') and v is not None and np.isfinite(v):
        self.tb.add_scalar(k, v, row['step'])

  # Data collection.
  def _add(self, obs, prev_action, reward, first, terminal):
    self.agent.observe_stats(obs)
    self.replay.add(dict(imu=obs['imu'], tof=obs['tof'], prev_action=prev_action, reward=reward,
                         is_first=float(first), is_terminal=float(terminal)))

  def _start_episode(self):
    self.obs, self.carry, self.first, self.ep_ret = self.env.reset(), self.agent.initial(), True, 0.0
    self._add(self.obs, np.zeros(self.env.act_dim), 0.0, True, False)

  def collect(self, n):
    c = self.counters
    for _ in range(n):
      # A fresh agent fills the replay with random gaits; a pretrained one already has a gait to try.
      mode = 'random' if len(self.replay) < self.cfg.prefill and not self.pretrained else 'sample'
      action, self.carry = self.agent.policy(self.obs, self.carry, self.first, mode)
      self.obs, r, done, success = self.env.step(action)
      self.first = False
      self.ep_ret += r
      c['agent_steps'] += 1
      c['env_steps'] = c['agent_steps'] * self.env.K
      self._add(self.obs, action, r, False, success)
      if done:
        c['episodes'] += 1
        self.episodes.append((c['env_steps'], c['wall_s'] + time.time() - self._t0, self.ep_ret,
                              self.env.env.physics.data.time, bool(success)))
        with open(self._path('episodes.csv'), 'a', newline='') as f:
          csv.writer(f).writerow(self.episodes[-1])
        self._start_episode()

  def evaluate(self, episodes=None):
    env = AgentEnv(self.cfg, seed=10_000 + self.counters['iteration'], time_limit=self.cfg.time_limit)
    results = [run_episode(self.agent, env)[0] for _ in range(episodes or self.cfg.eval_episodes)]
    return results

  def run(self):
    from tqdm import tqdm
    cfg, c = self.cfg, self.counters
    self._t0 = time.time()
    wall0 = c['wall_s']
    self._start_episode()
    bar = tqdm(total=cfg.iterations, initial=c['iteration'], desc='train', dynamic_ncols=True,
               file=sys.stderr, mininterval=1.0)
    while c['iteration'] < cfg.iterations:
      self.collect(max(cfg.prefill - len(self.replay), 0) + cfg.env_steps_per_iter)
      ms = [self.agent.train(self.replay.sample(cfg.batch, cfg.seq_len, self.rng))
            for _ in range(cfg.grad_steps_per_iter)]
      c['grad_steps'] += cfg.grad_steps_per_iter
      c['iteration'] += 1
      c['wall_s'] = wall0 + time.time() - self._t0
      row = dict(step=c['env_steps'], iteration=c['iteration'], grad_steps=c['grad_steps'],
                 episodes=c['episodes'], wall_s=c['wall_s'])
      row.update({k: float(np.mean([m[k] for m in ms])) for k in ms[0]})
      recent = self.episodes[-20:]
      row['train_return'] = float(np.mean([e[2] for e in recent])) if recent else float('nan')
      row['train_success'] = float(np.mean([e[4] for e in recent])) if recent else float('nan')
      row.update(eval_return=float('nan'), eval_success=float('nan'), eval_time_to_goal=float('nan'))
      if c['iteration'] % cfg.eval_every == 0 or c['iteration'] == cfg.iterations:
        ev = self.evaluate()
        row['eval_return'] = float(np.mean([e['episode_return'] for e in ev]))
        row['eval_success'] = float(np.mean([e['reached_goal'] for e in ev]))
        times = [e['time_to_goal_s'] for e in ev if e['reached_goal']]
        row['eval_time_to_goal'] = float(np.mean(times)) if times else float('nan')
        if times and self.first_goal is None:
          self.first_goal = dict(env_steps=c['env_steps'], grad_steps=c['grad_steps'], wall_s=c['wall_s'],
                                 iteration=c['iteration'], time_to_goal_s=row['eval_time_to_goal'])
      self._log(row)
      bar.update(1)
      bar.set_postfix(ret=f"{row['train_return']:.2f}", eps=c['episodes'], model=f"{row['model_loss']:.2f}",
                      ttg=f"{row.get('eval_time_to_goal', float('nan')):.2f}", refresh=False)
      if c['iteration'] % cfg.checkpoint_every == 0 or c['iteration'] == cfg.iterations:
        self.save()
    bar.close()
    self.tb.close()


def main(argv=None):
  try:
    _main(argv)
  except (RunError, crawler_env.CrawlerModelError, ValueError) as e:
    sys.exit(f'error: {e}')


def _main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--logdir', help='run directory (created)')
  p.add_argument('--resume', metavar='DIR', help='continue the run in DIR from its last checkpoint')
  p.add_argument('--preset', default='paper', help='paper (default), cpu or smoke')
  p.add_argument('--xml', help='crawler MJCF to train on (default: the shipped body)')
  p.add_argument('--seed', type=int)
  p.add_argument('--device', help='cpu (default) or cuda')
  p.add_argument('--init-from', metavar='RUN_DIR', help='start from the agent weights of another run')
  p.add_argument('--no-eval', action='store_true', help='skip the final evaluation and figures')
  p.add_argument('overrides', nargs='*', help='config overrides, field=value')
  a = p.parse_args(argv)
  if a.resume:
    logdir = a.resume
    cfg = apply_overrides(load_config(logdir), a.overrides)   # e.g. iterations=... to extend a run
  else:
    if not a.logdir:
      p.error('--logdir or --resume is required')
    logdir = a.logdir
    cfg = make_config(a.preset, a.overrides)
    for field, value in (('xml', a.xml), ('seed', a.seed), ('device', a.device)):
      if value is not None:
        setattr(cfg, field, value)
    if cfg.xml:
      cfg.xml = os.path.abspath(cfg.xml)
      crawler_env.load(cfg.xml)   # fail fast on a broken body, before any work
  if cfg.device.startswith('cuda') and not torch.cuda.is_available():
    p.error('--device cuda requested but torch sees no CUDA device')
  trainer = Trainer(cfg, logdir, resume=bool(a.resume), init_from=a.init_from)
  trainer.run()
  if not a.no_eval:
    from agent.evaluate import evaluate_run
    summary = evaluate_run(logdir, agent=trainer.agent)
    print(json.dumps({k: summary[k] for k in ('reached_goal', 'time_to_goal_s', 'mean_speed_mps',
                                              'episode_return')}, indent=2))


if __name__ == '__main__':
  main()
