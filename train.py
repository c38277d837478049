"""Train the latent model-based crawler agent, headless.

  python train.py --logdir runs/crawl [--preset cpu] [--xml FILE] [--seed N] [field=value ...]
  python train.py --resume runs/crawl
Writes config.json, metrics.csv, episodes.csv, TensorBoard scalars, checkpoint.pt (and the previous
one, checkpoint.prev.pt) and, at the end, eval.json, gait.mp4 and the paper's figures (evaluate.py).
"""

import argparse
import dataclasses
import json
import os
import random
import sys
import time

import numpy as np
import torch

import crawler_env
from agent import run_dir
from agent.agent import Agent
from agent.config import LearnerConfig, RunConfig, apply_overrides, field_owner
from agent.replay import Replay
from agent.run_dir import RunError
from baselines import oracle
from crawler_env.agent_view import NEAR_ORACLE, AgentView, WorldConfig, oracle_ratio, summary

@dataclasses.dataclass
class Config:
  """world (crawler_env), learner and run (agent): one `field=value` namespace across the three."""
  world: WorldConfig = dataclasses.field(default_factory=WorldConfig)
  learner: LearnerConfig = dataclasses.field(default_factory=LearnerConfig)
  run: RunConfig = dataclasses.field(default_factory=RunConfig)

  def parts(self):
    return (self.world, self.learner, self.run)

  def to_dict(self):
    return dataclasses.asdict(self)

  @classmethod
  def from_dict(cls, d, source='config'):
    """From config.json's nested layout; unknown or missing parts and fields are a RunError."""
    parts = dict(world=WorldConfig, learner=LearnerConfig, run=RunConfig)
    if not isinstance(d, dict) or set(d) != set(parts):
      raise RunError(f'{source}: expected the parts {sorted(parts)}, got {sorted(d) if isinstance(d, dict) else d!r}')
    try:
      return cls(**{k: parts[k](**v) for k, v in d.items()})
    except TypeError as e:
      raise RunError(f'{source}: {e}') from None


PRESETS = {
    'paper': {},
    # Sized for a 2-core CPU (docs/results.md).
    'cpu': dict(deter=256, batch=16, seq_len=32, imag_starts=128, iterations=60,
                grad_steps_per_iter=25, env_steps_per_iter=40, prefill=200, model_lr=3e-4,
                actor_lr=1e-4, critic_lr=2e-4, ac_warmup=300, eval_every=5, checkpoint_every=5),
    # The paper as written (docs/agent.md, "The literal preset"): one reading per 0.01 s step, H = 15 such
    # steps, sin(k omega t) in episode time, the GRU fed u, the latent exactly (s1, w1, s2, w2), the
    # paper's KL direction; the paper's sizes and schedule.
    'literal': dict(action_repeat=1, gait_phase='absolute', model_input='force', free_latent=0, kl='paper'),
    # Tiny end-to-end run for tests: well under 3 minutes on 2 cores.
    'smoke': dict(deter=32, hidden=32, recurrent_in=32, reward_hidden=32, ac_hidden=32, embed=4,
                  free_latent=4, batch=4, seq_len=8, imag_starts=16, horizon=5, iterations=4,
                  grad_steps_per_iter=2, env_steps_per_iter=10, prefill=20, eval_every=2,
                  checkpoint_every=1, train_time_limit=2.0, time_limit=3.0, oracle_evals=24),
}


def make_config(preset='paper', overrides=None):
  """Config for a preset with `field=value` overrides."""
  if preset not in PRESETS:
    raise ValueError(f'unknown preset {preset!r}; choose from {sorted(PRESETS)}')
  cfg = Config()
  apply_overrides(cfg.parts(), [f'{k}={v}' for k, v in PRESETS[preset].items()])
  apply_overrides(cfg.parts(), overrides)
  return cfg


def load_config(logdir):
  return Config.from_dict(run_dir.read_config(logdir), os.path.join(logdir, run_dir.CONFIG))


def make_agent(cfg, view):
  return Agent(cfg.learner, imu_dim=view.obs_dims['imu'], tof_dim=view.obs_dims['tof'], act_dim=view.act_dim,
               dt=view.dt, device=cfg.run.device, gait_spec=view.gait_spec)


def load_weights(agent, logdir):
  """Loads the agent weights of the run in logdir (RunError if they do not fit this agent)."""
  ckpt = run_dir.load_checkpoint(logdir)
  try:
    agent.load_state_dict(ckpt['agent'], optimizers=False)
  except (KeyError, RuntimeError, ValueError, TypeError) as e:
    raise RunError(f'checkpoint in {logdir} does not fit this agent: {type(e).__name__}: '
                   f'{str(e).splitlines()[0] if str(e) else ""}') from None
  return agent


def speed_oracle(cfg):
  """The body's speed-oracle time to goal (cached), or None when disabled."""
  return oracle.reference(cfg.world.xml or None, cfg.run.oracle_evals)['time_to_goal_s'] if cfg.run.oracle_evals else None


def seed_all(seed):
  random.seed(seed)
  np.random.seed(seed)
  torch.manual_seed(seed)


def run_episode(agent, view, mode='mode', max_agent_steps=None, oracle_s=None):
  """One episode with the agent; returns the eval summary, the per-agent-step data and the trace."""
  obs, carry, first = view.reset(), agent.initial(), True
  ret, gaits, steps, done, success = 0.0, [], [dict(obs=obs, prev_action=np.zeros(view.act_dim))], False, False
  while not done and (max_agent_steps is None or len(gaits) < max_agent_steps):
    action, carry = agent.policy(obs, carry, first, mode)
    obs, r, done, success = view.step(action)
    ret += r
    gaits.append(view.gait(action))
    steps.append(dict(obs=obs, prev_action=action))
    first = False
  trace = view.trace()
  return summary(trace, ret, success, gaits, oracle_s), steps, trace


def _np_state(state):
  """numpy's legacy RNG state with its key as a list, so a weights-only checkpoint can hold it."""
  name, key, pos, has_gauss, cached = state
  return [name, np.asarray(key).tolist(), int(pos), int(has_gauss), float(cached)]


def _set_np_state(rs, state):
  name, key, pos, has_gauss, cached = state
  rs.set_state((name, np.asarray(key, dtype=np.uint32), int(pos), int(has_gauss), float(cached)))


class Trainer:
  """Collect with the actor, train the world model and actor-critic, log, evaluate, checkpoint."""

  def __init__(self, cfg, logdir, resume=False, init_from=None):
    self.cfg, self.logdir = cfg, logdir
    w, run = cfg.world, cfg.run
    os.makedirs(logdir, exist_ok=True)
    if run.threads:
      torch.set_num_threads(run.threads)
    seed_all(run.seed)
    self.view = AgentView(w, seed=run.seed, train=True, record=False)
    self.agent = make_agent(cfg, self.view)
    self.replay = Replay(cfg.learner.replay_capacity,
                         dict(self.view.obs_dims, prev_action=self.view.act_dim, **self.view.own_dims))
    self.rng = np.random.default_rng(run.seed)
    self.counters = dict(iteration=0, env_steps=0, agent_steps=0, grad_steps=0, episodes=0, wall_s=0.0)
    self.episodes = []   # (env_steps, wall_s, return, length_s, success)
    self.first_goal = None
    self.first_near_oracle = None   # first evaluation within NEAR_ORACLE x the speed oracle's time
    self.last_eval = dict(time_to_goal=None, oracle_ratio=None)
    self.oracle_s = speed_oracle(cfg)
    self.metrics = run_dir.MetricsLog(logdir)
    if resume:
      self._restore(run_dir.load_checkpoint(logdir))
    else:
      self.metrics.reset()
      if init_from:
        load_weights(self.agent, init_from)
    self.pretrained = bool(init_from)
    # On --resume, overrides (e.g. more iterations) become the run's config.
    run_dir.write_config(logdir, cfg.to_dict())
    run_dir.write_episodes(logdir, self.episodes)
    from torch.utils.tensorboard import SummaryWriter
    self.tb = SummaryWriter(os.path.join(logdir, 'tb'), purge_step=self.counters['env_steps'] or None)

  # Checkpoints.
  def _rng_states(self):
    return dict(python=list(random.getstate()), numpy=_np_state(np.random.get_state()), torch=torch.get_rng_state(),
                replay=self.rng.bit_generator.state, env=_np_state(self.view.env.task.random.get_state()))

  def save(self):
    state = dict(agent=self.agent.state_dict(), replay=self.replay.state_dict(), counters=self.counters,
                 episodes=[list(e) for e in self.episodes], first_goal=self.first_goal,
                 first_near_oracle=self.first_near_oracle, last_eval=self.last_eval, rng=self._rng_states(),
                 config=self.cfg.to_dict())
    run_dir.save_checkpoint(self.logdir, state)
    c = self.counters
    run_dir.write_json(self.logdir, run_dir.PROGRESS, dict(
        counters=c, first_goal=self.first_goal, first_near_oracle=self.first_near_oracle,
        oracle_time_to_goal_s=self.oracle_s, grad_steps_per_s=c['grad_steps'] / max(c['wall_s'], 1e-9)))

  def _restore(self, ckpt):
    try:
      self.agent.load_state_dict(ckpt['agent'])
      self.replay.load_state_dict(ckpt['replay'])
      self.counters, self.first_goal = ckpt['counters'], ckpt['first_goal']
      self.episodes = [tuple(e) for e in ckpt['episodes']]
      self.first_near_oracle, self.last_eval = ckpt['first_near_oracle'], ckpt['last_eval']
      r = ckpt['rng']
      py = r['python']
      random.setstate((py[0], tuple(py[1]), py[2]))
      _set_np_state(np.random, r['numpy'])
      torch.set_rng_state(r['torch'])
      self.rng.bit_generator.state = r['replay']
      _set_np_state(self.view.env.task.random, r['env'])
    except (KeyError, RuntimeError, ValueError, TypeError) as e:
      raise RunError(f'checkpoint in {self.logdir} does not fit this version or config: '
                     f'{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ""}') from None
    self.metrics.truncate(self.counters['iteration'])

  def _log(self, row):
    self.metrics.append(row)
    for k, v in row.items():
      if k not in ('step', 'iteration') and v is not None and np.isfinite(v):   # None: empty cell
        self.tb.add_scalar(k, v, row['step'])

  # Data collection.
  def _add(self, obs, prev_action, reward, first, terminal):
    self.agent.observe_stats(obs)
    self.replay.add(dict(obs, prev_action=prev_action, reward=reward, is_first=float(first),
                         is_terminal=float(terminal)))

  def _start_episode(self):
    self.obs, self.carry, self.first, self.ep_ret = self.view.reset(), self.agent.initial(), True, 0.0
    self._add(self.obs, np.zeros(self.view.act_dim), 0.0, True, False)

  def collect(self, n):
    c = self.counters
    for _ in range(n):
      # A fresh agent fills the replay with random gaits; a pretrained one already has a gait to try.
      mode = 'random' if len(self.replay) < self.cfg.run.prefill and not self.pretrained else 'sample'
      action, self.carry = self.agent.policy(self.obs, self.carry, self.first, mode)
      self.obs, r, done, success = self.view.step(action)
      self.first = False
      self.ep_ret += r
      c['agent_steps'] += 1
      c['env_steps'] = c['agent_steps'] * self.view.K
      self._add(self.obs, action, r, False, success)
      if done:
        c['episodes'] += 1
        self.episodes.append((c['env_steps'], c['wall_s'] + time.time() - self._t0, self.ep_ret,
                              self.view.physics.data.time, bool(success)))
        run_dir.append_episode(self.logdir, self.episodes[-1])
        self._start_episode()

  def evaluate(self, episodes=None):
    view = AgentView(self.cfg.world, seed=10_000 + self.counters['iteration'])
    return [run_episode(self.agent, view, oracle_s=self.oracle_s)[0]
            for _ in range(episodes or self.cfg.run.eval_episodes)]

  def run(self):
    from tqdm import tqdm
    run, learner, c = self.cfg.run, self.cfg.learner, self.counters
    self._t0 = time.time()
    wall0 = c['wall_s']
    self._start_episode()
    bar = tqdm(total=run.iterations, initial=c['iteration'], desc='train', dynamic_ncols=True,
               file=sys.stderr, mininterval=1.0)
    while c['iteration'] < run.iterations:
      self.collect(max(run.prefill - len(self.replay), 0) + run.env_steps_per_iter)
      ms = [self.agent.train(self.replay.sample(learner.batch, learner.seq_len, self.rng))
            for _ in range(run.grad_steps_per_iter)]
      c['grad_steps'] += run.grad_steps_per_iter
      c['iteration'] += 1
      c['wall_s'] = wall0 + time.time() - self._t0
      row = dict(step=c['env_steps'], iteration=c['iteration'], grad_steps=c['grad_steps'],
                 episodes=c['episodes'], wall_s=c['wall_s'])
      row.update({k: float(np.mean([m[k] for m in ms])) for k in ms[0]})
      recent = self.episodes[-20:]
      row['train_return'] = float(np.mean([e[2] for e in recent])) if recent else float('nan')
      row['train_success'] = float(np.mean([e[4] for e in recent])) if recent else float('nan')
      row.update(eval_return=None, eval_success=None, eval_time_to_goal=None, eval_oracle_ratio=None)
      if c['iteration'] % run.eval_every == 0 or c['iteration'] == run.iterations:
        self._evaluation(row)
      self._log(row)
      bar.update(1)
      le = self.last_eval
      bar.set_postfix(ret=f"{row['train_return']:.2f}", eps=c['episodes'], model=f"{row['model_loss']:.2f}",
                      ttg='fail' if le['time_to_goal'] is None else f"{le['time_to_goal']:.2f}",
                      oracle='-' if le['oracle_ratio'] is None else f"{le['oracle_ratio']:.2f}x", refresh=False)
      if c['iteration'] % run.checkpoint_every == 0 or c['iteration'] == run.iterations:
        self.save()
    bar.close()
    self.tb.close()

  def _evaluation(self, row):
    c = self.counters
    ev = self.evaluate()
    row['eval_return'] = float(np.mean([e['episode_return'] for e in ev]))
    row['eval_success'] = float(np.mean([e['reached_goal'] for e in ev]))
    # An evaluation counts as reaching the goal only if every episode does.
    times = [e['time_to_goal_s'] for e in ev]
    ttg = float(np.mean(times)) if all(t is not None for t in times) else None
    ratio = oracle_ratio(ttg, self.oracle_s)
    row['eval_time_to_goal'], row['eval_oracle_ratio'] = ttg, ratio
    self.last_eval = dict(time_to_goal=ttg, oracle_ratio=ratio)
    at = dict(env_steps=c['env_steps'], grad_steps=c['grad_steps'], wall_s=c['wall_s'], iteration=c['iteration'],
              time_to_goal_s=ttg, oracle_ratio=ratio)
    if ttg is not None and self.first_goal is None:
      self.first_goal = at
    if ratio is not None and ratio <= NEAR_ORACLE and self.first_near_oracle is None:
      self.first_near_oracle = at


def main(argv=None):
  try:
    _main(argv)
  except (RunError, crawler_env.CrawlerModelError, ValueError) as e:
    sys.exit(f'error: {e}')


def _main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--logdir', help='run directory (created)')
  p.add_argument('--resume', metavar='DIR', help='continue the run in DIR from its last checkpoint')
  p.add_argument('--preset', default='paper', help=f'one of {sorted(PRESETS)} (default paper)')
  p.add_argument('--xml', help='crawler MJCF to train on (default: the shipped body)')
  p.add_argument('--seed', type=int)
  p.add_argument('--device', help='cpu (default) or cuda')
  p.add_argument('--init-from', metavar='RUN_DIR', help='start from the agent weights of another run')
  p.add_argument('--no-eval', action='store_true', help='skip the final evaluation and figures')
  p.add_argument('overrides', nargs='*', help='config overrides, field=value')
  a = p.parse_args(argv)
  if a.resume:
    logdir = a.resume
    cfg = load_config(logdir)
    apply_overrides(cfg.parts(), a.overrides)   # e.g. iterations=... to extend a run
  else:
    if not a.logdir:
      p.error('--logdir or --resume is required')
    logdir = a.logdir
    cfg = make_config(a.preset, a.overrides)
    for field, value in (('xml', a.xml), ('seed', a.seed), ('device', a.device)):
      if value is not None:
        setattr(field_owner(cfg.parts())[field], field, value)
    if cfg.world.xml:
      cfg.world.xml = os.path.abspath(cfg.world.xml)
      crawler_env.load(cfg.world.xml)   # fail fast on a broken body, before any work
    if a.init_from:
      run_dir.load_checkpoint(a.init_from)   # fail fast on a broken source run
  if cfg.run.device.startswith('cuda') and not torch.cuda.is_available():
    p.error('--device cuda requested but torch sees no CUDA device')
  trainer = Trainer(cfg, logdir, resume=bool(a.resume), init_from=a.init_from)
  trainer.run()
  if not a.no_eval:
    from evaluate import evaluate_run
    out = evaluate_run(logdir, agent=trainer.agent)
    print(json.dumps({k: out[k] for k in ('reached_goal', 'time_to_goal_s', 'oracle_ratio', 'mean_speed_mps',
                                          'episode_return')}, indent=2))


if __name__ == '__main__':
  main()
