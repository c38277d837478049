"""The training loop: collect with the actor, train world model and actor-critic, evaluate, checkpoint.

A checkpoint holds everything continuing needs (weights, optimisers, replay, every RNG, and the episode
in progress: physics, task, oscillator, the observation and the agent's carry), so a resumed run
writes the same metrics.csv as an uninterrupted one with the same seed (wall-clock columns aside).
"""

import dataclasses
import os
import random
import sys
import time

import numpy as np
import torch

import crawler_env
import rundir
from agent.replay import Replay
from crawler_env import protocol
from crawler_env.agent_view import MILESTONES, note_milestones, time_ratio
from crawler_env.family import Family
from pipeline import latent, references
from pipeline.config import DEFAULT_PRESET, PREFILL_MODES, load_config, make_config, validate
from pipeline.episodes import load_weights, make_agent, make_view, seed_all
from pipeline.evaluation import evaluate_agent, evaluate_run
from pipeline.profiling import Stopwatch
from pipeline.teacher import Playback, Teacher
from rundir import RunError


def _np_state(state):
  """numpy's legacy RNG state with its key as a list, so a weights-only checkpoint can hold it."""
  name, key, pos, has_gauss, cached = state
  return [name, np.asarray(key).tolist(), int(pos), int(has_gauss), float(cached)]


def _np_tuple(state):
  """_np_state's list back to the tuple numpy's set_state takes."""
  name, key, pos, has_gauss, cached = state
  return (name, np.asarray(key, dtype=np.uint32), int(pos), int(has_gauss), float(cached))


def _numpy(x):
  """A checkpoint's tensors back to numpy arrays (recursively)."""
  if isinstance(x, torch.Tensor):
    return x.numpy()
  if isinstance(x, dict):
    return {k: _numpy(v) for k, v in x.items()}
  return x


# The parts of a run's wall-clock, in profile.json's order.
PROFILE = ('references_s', 'env_s', 'policy_s', 'replay_s', 'evaluation_s', 'checkpoint_s', 'logging_s')


class Trainer:
  """Collect with the actor, train the world model and actor-critic, log, evaluate, checkpoint.

  cfg: a config `validate` passed (`train` checks it; the trainer does not again). refs: the run's
  yardsticks (`references.for_run`), asked for before the trainer is built; without them evaluations have no
  ratios. watch: the Stopwatch the run's profile is kept in."""

  def __init__(self, cfg, logdir, refs=None, resume=False, init_from=None, watch=None):
    self.cfg, self.logdir = cfg, logdir
    run = cfg.run
    refs = refs or references.References()
    self.oracle_s, self.limit_s = refs.oracle_s, refs.limit_s
    # Where the wall-clock goes (seconds, this process; a resumed run starts from the checkpoint's).
    self.watch = watch or Stopwatch(*PROFILE)
    os.makedirs(logdir, exist_ok=True)
    # run.threads cores (0: torch's default). With two or more on the CPU (and run.overlap), each gradient
    # step's actor-critic update runs beside the next world-model update, each on half of them: the same numbers.
    cores = run.threads or torch.get_num_threads()
    self.overlap = run.overlap and cores >= 2 and torch.device(run.device).type == 'cpu'
    self.stream_threads = max(1, cores // 2) if self.overlap else cores
    torch.set_num_threads(self.stream_threads)
    seed_all(run.seed)
    self.view = make_view(cfg, run.seed, train=True, record=False)
    self.agent = make_agent(cfg, self.view)
    own = self.view.own_dims if self.view.own else {}
    # A body-identification head learns from each step's body code (privileged, training only).
    self.body = self.agent.wm.dec_body is not None
    if self.body:
      own = dict(own, body=self.view.body_code.size)
    self.replay = Replay(cfg.learner.replay_capacity, dict(self.view.obs_dims, prev_action=self.view.act_dim, **own))
    self.rng = np.random.default_rng(run.seed)
    self.counters = dict(iteration=0, env_steps=0, agent_steps=0, grad_steps=0, episodes=0, wall_s=0.0)
    self.episodes = []  # (env_steps, wall_s, return, length_s, success)
    self.milestones = dict.fromkeys(MILESTONES)
    self.last_eval = dict(time_to_goal=None, oracle_ratio=None, limit_ratio=None)
    # The one protocol's selection: the best checkpoint by evaluations on the selection seeds.
    self.selection = protocol.Selection(
      lambda seeds: self.evaluate(seeds=seeds), run.eval_episodes, run.select_episodes
    )
    # The episode in progress: from the checkpoint on resume, else started at the end of __init__.
    self.obs, self.carry, self.first, self.ep_ret = None, None, True, 0.0
    self.teacher = Teacher() if run.teacher_episodes else None
    self.playback = None  # this episode's teacher schedule (teacher_episodes)
    self.actor_episode, self.com0 = False, 0.0  # whether the episode scores its body; its start's centre of mass
    self.t0, self.wall0 = time.time(), self.counters['wall_s']  # the wall clock this process adds to
    # A gait slower than eval_time_limit is no candidate for the best checkpoint: its evaluations stop
    # there (the final evaluation keeps the world's limit).
    ecfg = (
      cfg
      if run.eval_time_limit <= 0
      else dataclasses.replace(cfg, world=dataclasses.replace(cfg.world, time_limit=run.eval_time_limit))
    )
    self.eval_cfg, self.eval_views = ecfg, [make_view(ecfg, seed=protocol.SELECT_SEED)]
    self.forecast_views = []
    self.metrics = rundir.MetricsLog(logdir)
    if resume:
      self._restore(rundir.load_checkpoint(logdir))
    else:
      self.metrics.reset()
      if init_from:
        load_weights(self.agent, init_from)
    self.pretrained = bool(init_from)
    # On --resume, overrides (e.g. more iterations) become the run's config.
    rundir.write_config(logdir, cfg.to_dict())
    body_fields = self.view.family.fields() if self.view.family else []
    rundir.write_episodes(logdir, self.episodes, [*body_fields, 'played'])
    from torch.utils.tensorboard import SummaryWriter

    self.tb = SummaryWriter(os.path.join(logdir, 'tb'), purge_step=self.counters['env_steps'] or None)
    if self.obs is None:
      self._start_episode()

  # Checkpoints.
  def _rng_states(self):
    return dict(
      python=list(random.getstate()),
      numpy=_np_state(np.random.get_state()),
      torch=torch.get_rng_state(),
      replay=self.rng.bit_generator.state,
      env=_np_state(self.view.noise_state()),
    )

  def save(self):
    episode = dict(
      view=self.view.episode_state(),
      obs=self.obs,
      carry=self.carry,
      first=self.first,
      ep_ret=self.ep_ret,
      actor_episode=self.actor_episode,
      com0=self.com0,
      playback=self.playback and self.playback.state_dict(),
    )
    state = dict(
      agent=self.agent.state_dict(),
      replay=self.replay.state_dict(),
      counters=self.counters,
      episodes=[list(e) for e in self.episodes],
      last_eval=self.last_eval,
      rng=self._rng_states(),
      config=self.cfg.to_dict(),
      episode=episode,
      best=self.selection.best,
      **self.milestones,
    )
    rundir.save_checkpoint(self.logdir, state)
    c = self.counters
    rundir.write_json(
      self.logdir,
      rundir.PROGRESS,
      dict(
        counters=c,
        **self.milestones,
        oracle_time_to_goal_s=self.oracle_s,
        limit_time_to_goal_s=self.limit_s,
        best_evaluation=self.selection.best,
        grad_steps_per_s=c['grad_steps'] / max(c['wall_s'], 1e-9),
        time_profile=self.time_profile(),
      ),
    )

  def time_profile(self):
    """Seconds by part since this process started training (gradient steps split by the agent)."""
    return dict(self.watch.seconds, **self.agent.timing)

  def _restore(self, ckpt):
    try:
      self.agent.load_state_dict(ckpt['agent'])
      self.replay.load_state_dict(ckpt['replay'])
      self.counters = ckpt['counters']
      self.episodes = [tuple(e) for e in ckpt['episodes']]
      self.milestones = {k: ckpt.get(k) for k in self.milestones}
      self.last_eval = dict(self.last_eval, **ckpt['last_eval'])
      self.selection.best = ckpt.get('best')
      r = ckpt['rng']
      py = r['python']
      random.setstate((py[0], tuple(py[1]), py[2]))
      np.random.set_state(_np_tuple(r['numpy']))
      torch.set_rng_state(r['torch'])
      self.rng.bit_generator.state = r['replay']
      self.view.set_noise_state(_np_tuple(r['env']))
      if 'episode' in ckpt:  # checkpoints before exact resume start a fresh episode
        ep = ckpt['episode']
        self.view.load_episode_state(_numpy(ep['view']))
        dev = self.agent.device
        self.obs = _numpy(ep['obs'])
        self.carry = dict(
          state={k: v.to(dev) for k, v in ep['carry']['state'].items()}, action=ep['carry']['action'].to(dev)
        )
        self.first, self.ep_ret = bool(ep['first']), float(ep['ep_ret'])
        self.playback = Playback.from_state(ep['playback']) if ep.get('playback') else None
        self.actor_episode, self.com0 = bool(ep.get('actor_episode', False)), float(ep.get('com0', 0.0))
    except (KeyError, RuntimeError, ValueError, TypeError, AttributeError) as e:
      raise RunError(
        f'checkpoint in {self.logdir} does not fit this version or config: '
        f'{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ""}'
      ) from None
    self.metrics.truncate(self.counters['iteration'])

  def _log(self, row):
    self.metrics.append(row)
    for k, v in row.items():
      if k not in ('step', 'iteration') and v is not None and np.isfinite(v):  # None: empty cell
        self.tb.add_scalar(k, v, row['step'])

  # Data collection.
  def _add(self, obs, prev_action, reward, first, terminal):
    self.agent.observe_stats(obs, start=first)
    step = dict(obs, prev_action=prev_action, reward=reward, is_first=float(first), is_terminal=float(terminal))
    if self.body:
      step['body'] = self.view.body_code
    self.replay.add(step)

  def _start_episode(self):
    actor = len(self.replay) >= self.cfg.run.prefill or self.pretrained
    self.obs, self.carry, self.first, self.ep_ret = self.view.reset(), self.agent.initial(), True, 0.0
    self.com0 = float(self.view.physics.center_of_mass()[0])
    # Drawn only when asked for, so that a run without teacher episodes keeps its random numbers.
    teach = self.cfg.run.teacher_episodes
    self.playback = None
    if teach and len(self.replay) >= self.cfg.run.prefill and self.rng.random() < teach:
      with self.watch('teacher_s'):
        self.playback = Playback(self.teacher.schedule(self.view))
    self.actor_episode = actor and self.playback is None
    self._add(self.obs, np.zeros(self.view.act_dim), 0.0, True, False)

  @property
  def played(self):
    """Who played the episode in progress: 'actor', 'prefill' (random gaits) or 'teacher'."""
    if self.playback is not None:
      return 'teacher'
    return 'actor' if self.actor_episode else 'prefill'

  def _wall(self):
    return self.wall0 + time.time() - self.t0

  def collect(self, n):
    c = self.counters
    for _ in range(n):
      # A fresh agent fills the replay with random gaits; a pretrained one already has a gait to try.
      prefill = len(self.replay) < self.cfg.run.prefill and not self.pretrained
      mode = PREFILL_MODES[self.cfg.run.prefill_gaits] if prefill else 'sample'
      if self.playback is not None:
        action = self.playback.next()  # the actor's carry is not needed: the next episode resets it
      else:
        with self.watch('policy_s'):
          action, self.carry = self.agent.policy(self.obs, self.carry, self.first, mode)
      with self.watch('env_s'):
        self.obs, r, done, success = self.view.step(action)
      self.first = False
      self.ep_ret += r
      c['agent_steps'] += 1
      c['env_steps'] = c['agent_steps'] * self.view.K
      self._add(self.obs, action, r, False, success)
      if done:
        c['episodes'] += 1
        body = self.view.family.flat(self.view.body_params) if self.view.family else []
        self.episodes.append(
          (c['env_steps'], self._wall(), self.ep_ret, self.view.physics.data.time, bool(success), *body, self.played)
        )
        rundir.append_episode(self.logdir, self.episodes[-1])
        self._start_episode()

  def evaluate(self, episodes=None, seeds=None):
    """Summaries over the same selection seeds at every evaluation, so evaluations compare checkpoints."""
    if seeds is None:
      seeds = protocol.seeds(protocol.SELECT_SEED, episodes or self.cfg.run.eval_episodes)
    seeds = list(seeds)
    return evaluate_agent(self.agent, self.eval_cfg, seeds, self.oracle_s, self.limit_s, self.eval_views)

  def run(self):
    from tqdm import tqdm

    run, learner, c = self.cfg.run, self.cfg.learner, self.counters
    self.t0, self.wall0 = time.time(), c['wall_s']
    bar = tqdm(
      total=run.iterations, initial=c['iteration'], desc='train', dynamic_ncols=True, file=sys.stderr, mininterval=1.0
    )
    while c['iteration'] < run.iterations:
      self.collect(max(run.prefill - len(self.replay), 0) + run.env_steps_per_iter)
      with self.watch('replay_s'):
        batches = [self.replay.sample(learner.batch, learner.seq_len, self.rng) for _ in range(run.grad_steps_per_iter)]
      ms = self.agent.train_many(batches, self.overlap, self.stream_threads)
      c['grad_steps'] += run.grad_steps_per_iter
      c['iteration'] += 1
      c['wall_s'] = self._wall()
      row = dict(
        step=c['env_steps'],
        iteration=c['iteration'],
        grad_steps=c['grad_steps'],
        episodes=c['episodes'],
        wall_s=c['wall_s'],
      )
      row.update({k: float(np.mean([m[k] for m in ms])) for k in ms[0]})
      recent = self.episodes[-20:]
      row['train_return'] = float(np.mean([e[2] for e in recent])) if recent else float('nan')
      row['train_success'] = float(np.mean([e[4] for e in recent])) if recent else float('nan')
      row.update(
        eval_return=None,
        eval_success=None,
        eval_time_to_goal=None,
        eval_oracle_ratio=None,
        eval_time_to_goal_p90=None,
        eval_limit_ratio=None,
        eval_forecast_com_1s_m=None,
      )
      if self.body:
        row['eval_body_code_rms_1s'] = None
      if c['iteration'] % run.eval_every == 0 or c['iteration'] == run.iterations:
        with self.watch('evaluation_s'):
          self._evaluation(row)
      with self.watch('logging_s'):
        self._log(row)
        self._progress_bar(bar, row)
      if c['iteration'] % run.checkpoint_every == 0 or c['iteration'] == run.iterations:
        with self.watch('checkpoint_s'):
          self.save()
    bar.close()
    self.tb.close()
    self.agent.close()

  def _progress_bar(self, bar, row):
    c, le = self.counters, self.last_eval
    bar.update(1)
    bar.set_postfix(
      ret=f'{row["train_return"]:.2f}',
      eps=c['episodes'],
      model=f'{row["model_loss"]:.2f}',
      ttg='fail' if le['time_to_goal'] is None else f'{le["time_to_goal"]:.2f}',
      oracle='-' if le['oracle_ratio'] is None else f'{le["oracle_ratio"]:.2f}x',
      limit='-' if le['limit_ratio'] is None else f'{le["limit_ratio"]:.2f}x',
      refresh=False,
    )

  def _evaluation(self, row):
    c = self.counters
    ev, st, sel, better = self.selection(c['iteration'])
    ttg = st['time_to_goal_s']  # the median over seeds, failures ranked last
    ratio, lratio = time_ratio(ttg, self.oracle_s), time_ratio(ttg, self.limit_s)
    row.update(
      eval_return=float(np.mean([e['episode_return'] for e in ev])),
      eval_success=st['reached_goal_fraction'],
      eval_time_to_goal=ttg,
      eval_oracle_ratio=ratio,
      eval_time_to_goal_p90=st['time_to_goal_p90_s'],
      eval_limit_ratio=lratio,
    )
    self.last_eval = dict(time_to_goal=ttg, oracle_ratio=ratio, limit_ratio=lratio)
    # How well the model knows the body, at every evaluation: its centre-of-mass forecast 1 s ahead.
    seeds = protocol.seeds(protocol.SELECT_SEED, self.cfg.run.eval_episodes)
    lat = latent.measure(
      self.agent, self.eval_cfg, seeds, horizons_s=(1.0,), views=self.forecast_views, say=None, family=self.view.family
    )
    row['eval_forecast_com_1s_m'] = lat['forecast_com_error_m']['1']
    if 'body_code_rms' in lat:  # how well it tells the selection seeds' bodies apart after 1 s
      row['eval_body_code_rms_1s'] = lat['body_code_rms']['1']
    note_milestones(
      self.milestones,
      dict(
        env_steps=c['env_steps'],
        grad_steps=c['grad_steps'],
        wall_s=c['wall_s'],
        iteration=c['iteration'],
        time_to_goal_s=ttg,
        oracle_ratio=ratio,
        limit_ratio=lratio,
      ),
    )
    if better:
      rundir.save_checkpoint(
        self.logdir, dict(agent=self.agent.state_dict(), counters=dict(c), evaluation=sel), name=rundir.BEST
      )


def train(
  *,
  logdir=None,
  resume=None,
  preset=DEFAULT_PRESET,
  overrides=None,
  xml=None,
  seed=None,
  device=None,
  init_from=None,
  final_eval=True,
  overwrite=False,
):
  """Trains a new run in logdir (or continues the run in resume) and, unless final_eval is off,
  evaluates it (eval.json, figures, video). Returns the eval summary or None.

  A directory that holds a run is refused unless overwrite (which replaces it); one that another process
  is training in is refused always."""
  if resume and logdir:
    raise RunError('give a new run directory (logdir) or a run to resume, not both')
  if resume:
    logdir, cfg = resume, load_config(resume, overrides)
  else:
    if not logdir:
      raise RunError('a run directory (logdir) or a run to resume is required')
    cfg = make_config(preset, overrides).set(xml=xml, seed=seed, device=device)
    if cfg.world.xml:
      cfg.world.xml = os.path.abspath(cfg.world.xml)
    if cfg.world.bodies:
      cfg.world.bodies = os.path.abspath(cfg.world.bodies)
  validate(cfg)
  if not resume:
    if cfg.world.xml:
      crawler_env.load(cfg.world.xml)  # fail fast on a broken body, before any work
    if cfg.world.bodies:
      fam = Family.load(cfg.world.bodies)  # fail fast on a broken family, naming the field
      if cfg.learner.body_id and not fam.coded_fields():
        raise RunError(f'body_id: every field of {cfg.world.bodies} is fixed; there is no body to identify')
    if init_from:
      rundir.load_checkpoint(init_from)  # fail fast on a broken source run
  if cfg.run.device.startswith('cuda') and not torch.cuda.is_available():
    raise RunError('--device cuda requested but torch sees no CUDA device')
  with rundir.claim(logdir, new=not resume, overwrite=overwrite):
    return _train(cfg, logdir, bool(resume), init_from, final_eval)


def _train(cfg, logdir, resume, init_from, final_eval):
  t0 = time.perf_counter()
  watch = Stopwatch(*PROFILE)
  with watch('references_s'):
    refs = references.for_run(cfg)
  if refs.limit is not None and refs.limit_s is None:
    print(
      f'note: no gait schedule of the limit search reaches the {cfg.world.goal:g} m goal on this body; it trains '
      'without a schedule limit (its ratios stay empty; eval.json gives the distance travelled, distance_m)',
      file=sys.stderr,
    )
  trainer = Trainer(cfg, logdir, refs, resume=resume, init_from=init_from, watch=watch)
  trainer.run()
  profile = dict(trainer.time_profile(), training_total_s=time.perf_counter() - t0)
  out = None
  if final_eval:
    t = time.perf_counter()
    out = evaluate_run(logdir, profile=profile)
    profile['final_evaluation_total_s'] = time.perf_counter() - t
  profile['total_s'] = time.perf_counter() - t0
  rundir.write_json(logdir, 'profile.json', profile)
  return out
