"""The yardsticks a learned gait is measured against: the speed oracle (the best fixed gait) and the
schedule limit (the best gait schedule at the agent's interface). Both are for the body's training
goal (0.5 m); a run evaluated at another goal has neither (its ratios are None)."""

from baselines import limit, oracle
from crawler_env import crawler


def _at_goal(cfg):
  return abs(cfg.world.goal - crawler.GOAL_DISTANCE) < 1e-12


def speed_oracle(cfg):
  """The body's speed-oracle time to goal (cached), or None when disabled."""
  if not cfg.run.oracle_evals or not _at_goal(cfg):
    return None
  return oracle.reference(cfg.world.xml or None, cfg.run.oracle_evals)['time_to_goal_s']


def schedule_limit_result(cfg):
  """The schedule limit's dict for the run's body and interface (cached), or None when disabled."""
  if not cfg.run.limit_candidates or not _at_goal(cfg):
    return None
  return limit.reference(cfg.world.xml or None, cfg.world.action_repeat, cfg.world.gait_phase, cfg.run.oracle_evals,
                         candidates=cfg.run.limit_candidates, rounds=cfg.run.limit_rounds)


def schedule_limit(cfg):
  """The schedule limit's time to goal, or None (disabled, or no schedule arrives)."""
  out = schedule_limit_result(cfg)
  return out['time_to_goal_s'] if out else None
