"""How a method's times are summarised: a failing run counts as slower than any run that arrives."""

import math

import numpy as np


def median_time(times):
  """Median of times to goal where None (no arrival) ranks after every arrival. With an even count the
  median is the mean of the two middle times, or None if either of them fails."""
  if not times:
    return None
  ranked = sorted(times, key=lambda t: math.inf if t is None else t)
  n = len(ranked)
  if n % 2:
    return ranked[n // 2]
  a, b = ranked[n // 2 - 1], ranked[n // 2]
  return None if a is None or b is None else (a + b) / 2


MEDIAN_NOTE = (
  'Medians over seeds rank a seed that never reaches the goal after every seed that does; with an '
  'even number of seeds the median is the mean of the middle two, and "fails" if either fails.'
)


def percentile_time(times, q):
  """The q-quantile (0..1) of times to goal, failures ranked last (None if it lands on a failure): the
  time of an actual episode (numpy's inverted-CDF quantile)."""
  if not times:
    return None
  x = np.array([math.inf if t is None else t for t in times], float)
  v = float(np.quantile(x, q, method='inverted_cdf'))
  return v if math.isfinite(v) else None


def episode_stats(summaries):
  """What an evaluation over several sensor-noise seeds reports: the median time to goal (failures
  ranked last), its 10th and 90th percentiles, the fraction that arrives, the median speed."""
  times = [s['time_to_goal_s'] for s in summaries]
  med, p90 = median_time(times), percentile_time(times, 0.9)
  return dict(
    episodes=len(summaries),
    time_to_goal_s=med,
    time_to_goal_p10_s=percentile_time(times, 0.1),
    time_to_goal_p90_s=p90,
    p90_over_median=p90 / med if med and p90 else None,
    reached_goal_fraction=float(np.mean([t is not None for t in times])) if times else 0.0,
    median_speed_mps=float(np.median([s['mean_speed_mps'] for s in summaries])) if summaries else None,
  )


def median_index(summaries):
  """Index of the episode whose time is the (lower) median, failures ranked last: the one to show."""
  order = sorted(
    range(len(summaries)),
    key=lambda i: (
      summaries[i]['time_to_goal_s'] is None,
      summaries[i]['time_to_goal_s'] or 0.0,
      -summaries[i]['mean_speed_mps'],
    ),
  )
  return order[(len(order) - 1) // 2]
