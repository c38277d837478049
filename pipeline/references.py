"""The yardsticks a learned gait is measured against: the speed oracle (the best fixed gait) and the
schedule limit (the best gait schedule at the agent's interface). Both are for the body's training
goal (0.5 m); a run evaluated at another goal, or on a body family, has neither (its ratios are None).
Both are cached on disk by `baselines`, so asking again costs a file read."""

import dataclasses

from baselines import limit, oracle
from crawler_env import crawler, rollout


@dataclasses.dataclass(frozen=True)
class References:
  """A run's yardsticks: the speed oracle's time and the schedule limit's result (None where off)."""

  oracle_s: float = None
  limit: dict = None

  @property
  def limit_s(self):
    """The schedule limit's time to goal, or None (off, or no schedule arrives)."""
    return self.limit['time_to_goal_s'] if self.limit else None


def at_goal(cfg):
  """Whether the run is measured at the goal its references are made for."""
  return abs(cfg.world.goal - crawler.GOAL_DISTANCE) < 1e-12


def _limit_args(cfg):
  """The body, interface and search budget of a run's limit: the arguments of limit.reference."""
  w, run = cfg.world, cfg.run
  return (w.xml or None, w.action_repeat, w.gait_phase, run.oracle_evals, run.limit_restarts, run.limit_polish), dict(
    candidates=run.limit_candidates, rounds=run.limit_rounds
  )


def for_run(cfg):
  """The References of a run's body, interface and budgets (run.oracle_evals, run.limit_candidates)."""
  if not at_goal(cfg) or cfg.world.bodies:  # a family has no one body to measure against
    return References()
  run = cfg.run
  oracle_s = oracle.reference(cfg.world.xml or None, run.oracle_evals)['time_to_goal_s'] if run.oracle_evals else None
  result = None
  if run.limit_candidates:
    args, kwargs = _limit_args(cfg)
    result = limit.reference(*args, **kwargs)
  return References(oracle_s, result)


def limit_s(cfg, compute=True):
  """The schedule limit's time for a run's body and interface (None: off, a family, another goal, no
  schedule arrives, or with compute=False nothing stored)."""
  if not at_goal(cfg) or cfg.world.bodies or not cfg.run.limit_candidates:
    return None
  args, kwargs = _limit_args(cfg)
  r = limit.reference(*args, compute=compute, **kwargs)
  return r['time_to_goal_s'] if r else None


def cache_keys(cfg):
  """(kind, key) of the cache entries for_run(cfg) reads, in its order."""
  out = []
  if cfg.world.bodies:
    return out
  if cfg.run.oracle_evals:
    physics = rollout.physics_for(cfg.world.xml or None)
    out.append(('oracle', oracle.body_key(physics, cfg.run.oracle_evals, 0)))
  if cfg.run.limit_candidates:
    args, kwargs = _limit_args(cfg)
    out.append(('limit', limit.reference_key(*args, **kwargs)))
  return out
