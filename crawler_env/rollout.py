"""Fixed-gait rollouts on the true physics, without the Environment's per-step bookkeeping.

One gait held for a whole episode is what the landscape, the speed oracle and the resonance check
measure: only the centre-of-mass travel matters, so the loop steps `Physics` directly (about 20% cheaper
than `Environment.step`) and gives the same trajectory (`tests/test_landscape.py`).
"""

import math

import numpy as np

from crawler_env import crawler, gait
from crawler_env.agent_view import TRAIN_TIME_LIMIT


def physics_for(xml_file=None, **numerics):
  """The checked crawler physics of an MJCF (CrawlerModelError like `crawler_env.load`).

  numerics replace `<custom><numeric>` values, e.g. friction_anisotropy=2.0, gait_bounds=(0.5, 40).
  """
  return crawler.physics_from_xml(crawler.get_model_and_assets(xml_file), numerics)


def time_to_goal(physics, params, time_limit=TRAIN_TIME_LIMIT, goal=crawler.GOAL_DISTANCE, bounds=None):
  """(time to goal in s or None, distance travelled in m) for one gait held from rest.

  params are clipped to `bounds` (default: the body's gait bounds), as the task clips actions.
  """
  p = np.asarray(params, dtype=float)
  n_act = physics.body.n_act
  if p.ndim != 1 or p.size < 4 or p.size != gait.action_size(gait.n_harmonics_of(p.size), n_act):
    dphi = ', dphi' if n_act > 1 else ''
    raise ValueError(
      f'gait params must be (A0, A1..A_N, B1..B_N{dphi}, omega) on a body with {n_act} actuator(s), got shape {p.shape}'
    )
  if not np.all(np.isfinite(p)):
    raise ValueError(f'gait params contain NaN or inf: {p.tolist()}')
  low, high = bounds if bounds is not None else physics.body.gait_bounds(gait.n_harmonics_of(p.size))
  p = np.clip(p, low, high).tolist()
  dt = crawler.CONTROL_TIMESTEP
  with physics.reset_context():
    pass
  start = physics.center_of_mass().item(0)
  arrived, steps = hold(physics, gait.Gait(dt, n_act=n_act), p, int(round(time_limit / dt)), start, goal)
  d = float(physics.center_of_mass().item(0) - start)
  return (steps * dt if arrived else None), d


def hold(physics, oscillator, params, n, start, goal=crawler.GOAL_DISTANCE):
  """Drives the actuator with `oscillator` under gait params (a list, already in the gait box) for up
  to n control steps, stopping once the centre of mass is `goal` past `start`; (arrived, steps taken)."""
  lo, hi = physics.body.ctrl_range
  n_sub = int(round(crawler.CONTROL_TIMESTEP / physics.model.opt.timestep))
  ctrl = physics.data.ctrl
  for i in range(1, n + 1):
    for j, u in enumerate(oscillator.step(params)):
      ctrl[j] = min(max(u, lo), hi)
    physics.step(n_sub)
    d = physics.center_of_mass().item(0) - start
    if d >= goal:
      return True, i
    if not math.isfinite(d):
      raise FloatingPointError(f'the simulation diverged under gait {params}')
  return False, n


def fail_score(time_s, distance, time_limit=TRAIN_TIME_LIMIT, goal=crawler.GOAL_DISTANCE):
  """Speed objective to minimise: the time to goal, or time_limit plus the distance left (in s at goal/time_limit)."""
  if time_s is not None:
    return time_s
  return time_limit * (1.0 + max(goal - distance, 0.0) / goal)


def random_gaits(n, bounds, seed=0):
  """n gaits drawn uniformly from the gait box (low, high)."""
  low, high = bounds
  return np.random.default_rng(seed).uniform(low, high, size=(n, len(low)))


def box_centre(bounds):
  """Centre of the gait box (low, high)."""
  low, high = bounds
  return (np.asarray(low) + np.asarray(high)) / 2
