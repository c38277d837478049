"""How a method's times are summarised: a failing run counts as slower than any run that arrives."""

import math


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


MEDIAN_NOTE = ('Medians over seeds rank a seed that never reaches the goal after every seed that does; with an '
               'even number of seeds the median is the mean of the middle two, and "fails" if either fails.')
