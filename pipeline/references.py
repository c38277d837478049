"""The yardsticks a learned gait is measured against."""

from baselines import oracle


def speed_oracle(cfg):
  """The body's speed-oracle time to goal (cached), or None when disabled."""
  if not cfg.run.oracle_evals:
    return None
  return oracle.reference(cfg.world.xml or None, cfg.run.oracle_evals)['time_to_goal_s']

