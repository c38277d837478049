"""The agent in the world: views made from a config, agents and their weights, one episode."""

import contextlib
import random

import numpy as np
import torch

import rundir
from agent.agent import Agent
from crawler_env import agent_view
from crawler_env.agent_view import AgentView
from rundir import RunError


def seed_all(seed):
  random.seed(seed)
  np.random.seed(seed)
  torch.manual_seed(seed)


def make_view(cfg, seed, **kwargs):
  """The learner's view of cfg's world; a force-fed learner also observes its own actuator."""
  return AgentView(cfg.world, seed=seed, own=cfg.learner.model_input == 'force', **kwargs)


def make_agent(cfg, view, family=None):
  """The learner for view's body; family (default view's): the one a body-identification head was made for,
  so that a family agent evaluated on one body keeps its head's weights."""
  family = family or view.family
  return Agent(
    cfg.learner,
    imu_dim=view.obs_dims['imu'],
    tof_dim=view.obs_dims['tof'],
    act_dim=view.act_dim,
    dt=view.dt,
    device=cfg.run.device,
    gait_spec=view.gait_spec,
    links=view.n_act,
    masses=view.masses,
    strain_scale=view.strain_scale,
    body_dim=len(family.coded_fields()) if family and cfg.learner.body_id else 0,
  )


def load_weights(agent, logdir, which='last'):
  """Loads the agent weights of the run in logdir, its 'last' or 'best' checkpoint (RunError if they
  do not fit this agent); returns the checkpoint's counters."""
  ckpt = rundir.load_checkpoint(logdir, which)
  try:
    agent.load_state_dict(ckpt['agent'], optimizers=False)
  except (KeyError, RuntimeError, ValueError, TypeError) as e:
    what, missing = _shape_mismatch(agent, ckpt['agent']), _missing(agent, ckpt['agent'])
    if what:
      detail = f'{what} (a body with other sensors or actuators, e.g. another number of segments, needs its own run)'
    elif missing:
      detail = f'it has no {missing}: an older version of the model made it (train the run again)'
    else:
      detail = f'{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ""}'
    raise RunError(f'checkpoint in {logdir} does not fit this agent: {detail}') from None
  return ckpt['counters']


def _missing(agent, saved):
  """The first of this agent's weights and buffers that a saved agent lacks, named, or None."""
  for part in ('wm', 'ac'):
    got = (saved.get(part) or {}) if isinstance(saved, dict) else {}
    for k in getattr(agent, part).state_dict():
      if isinstance(got, dict) and k not in got:
        return f'{part}.{k}'
  return None


def _shape_mismatch(agent, saved):
  """The first weight whose shape differs between a saved agent and this one, in words, or None."""
  for part in ('wm', 'ac'):
    module = getattr(agent, part)
    own = module.state_dict()
    learned = [k for k, _ in module.named_parameters()]  # a weight names the sensor or part; buffers after
    got = (saved.get(part) or {}) if isinstance(saved, dict) else {}
    for k in learned + [k for k in own if k not in learned]:
      v = got.get(k)
      if hasattr(v, 'shape') and tuple(v.shape) != tuple(own[k].shape):
        return f'{part}.{k} is {tuple(v.shape)} in the checkpoint and {tuple(own[k].shape)} here'
  return None


def acting(agent, mode='mode'):
  """The agent as an episode's act(obs, first): its recurrent carry starts afresh with each episode."""
  carry = None

  def act(obs, first):
    nonlocal carry
    if first:
      carry = agent.initial()
    action, carry = agent.policy(obs, carry, first, mode)
    return action

  return act


def run_episode(agent, view, mode='mode', max_agent_steps=None, oracle_s=None, limit_s=None):
  """One episode with the agent (an agent_view.Episode)."""
  return agent_view.run_episode(view, acting(agent, mode), max_agent_steps, oracle_s, limit_s)


@contextlib.contextmanager
def seeded_torch(seed, device):
  """Torch's generators seeded for a block and restored after it, so an evaluation is reproducible
  and leaves training's random stream as it found it."""
  dev = torch.device(device)
  with torch.random.fork_rng(devices=[dev.index or 0] if dev.type == 'cuda' else []):
    torch.manual_seed(seed)
    yield


def run_seeded(agent, view, seed, **kwargs):
  """run_episode with every random source from one seed: the sensor noise and the agent's latent draws."""
  view.reseed(seed)
  with seeded_torch(seed, agent.device):
    return run_episode(agent, view, **kwargs)


# Evaluation episodes are stepped together in batches of this many rows (unused rows padded). A row's
# numbers depend on its inputs and the batch's row count only, so a fixed count makes an episode
# depend on its seed only, whichever seeds share its batch.
EVAL_BATCH = 20


def acting_batch(agent, seeds, width=EVAL_BATCH):
  """The agent as run_episodes' act for one deterministic episode per seed, in `width` rows: each
  episode's latent draws come from a generator seeded with its seed."""
  assert len(seeds) <= width, (len(seeds), width)
  gens = [torch.Generator().manual_seed(int(s)) for s in seeds]
  carry, zero = None, None

  def act(obs, first):
    nonlocal carry, zero
    if first:
      carry = agent.initial(width)
      zero = {k: np.zeros_like(v) for k, v in obs[0].items()}
    rows = [o if o is not None else zero for o in obs] + [zero] * (width - len(obs))
    batch = {k: np.stack([r[k] for r in rows]) for k in zero}
    noise = torch.zeros(width, agent.wm.noise_size)
    for i, (g, o) in enumerate(zip(gens, obs)):
      if o is not None:
        noise[i] = torch.randn(agent.wm.noise_size, generator=g)
    actions, carry = agent.policy_batch(batch, carry, [first] * width, 'mode', noise)
    return actions[: len(obs)]

  return act


def run_batch(agent, views, seeds, oracle_s=None, limit_s=None, max_agent_steps=None):
  """One deterministic episode per (view, seed), stepped together; each view reseeded with its seed."""
  for view, s in zip(views, seeds):
    view.reseed(s)
  act = acting_batch(agent, seeds)
  return agent_view.run_episodes(views, act, max_agent_steps, oracle_s=oracle_s, limit_s=limit_s)
