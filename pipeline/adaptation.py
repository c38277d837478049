"""Adaptation inside an episode: the crawler's speed against time, and when it settles near the limit's.

Speed at t is the centre of mass's travel over the WINDOW_S before t (a few gait cycles, so the cycle's own
surge averages out). The reference is the schedule limit's mean speed over its run (goal / limit time). An
episode has adapted after the first agent step from which its speed stays within WITHIN of the reference
(at least (1 - WITHIN) times it) until the episode ends; the limit's own replay, measured the same way,
shows how much of that is the run-up from rest that any gait needs.
"""

import numpy as np

from crawler_env.stats import median_time

WINDOW_S = 0.5
WITHIN = 0.2
CURVE_STEP_S = 0.1  # the speed curve's sampling in eval.json
CURVE_END_S = 10.0


def windowed_speed(t, s1, window=WINDOW_S):
  """(times from `window` on, speed over the window before each), m/s."""
  t, s1 = np.asarray(t, float), np.asarray(s1, float)
  dt = t[1] - t[0]
  k = int(round(window / dt))
  if len(t) <= k:
    return t[:0], s1[:0]
  return t[k:], (s1[k:] - s1[:-k]) / (t[k:] - t[:-k])


def adapted_at(t, s1, reference_mps, agent_dt, window=WINDOW_S, within=WITHIN):
  """Agent steps from the reset after which the windowed speed stays >= (1 - within) x reference_mps to the
  episode's end; None if it never does (or the episode is shorter than the window)."""
  tw, v = windowed_speed(t, s1, window)
  if not len(v):
    return None
  ok = v >= (1.0 - within) * reference_mps
  if not ok[-1]:
    return None
  bad = np.flatnonzero(~ok)
  start = tw[bad[-1] + 1] if len(bad) else tw[0]
  return int(np.ceil(round(start / agent_dt, 6)))


def speed_curve(curves, window=WINDOW_S, step=CURVE_STEP_S, end=CURVE_END_S):
  """(sample times, median windowed speed over the episodes still running at each); curves: (t, s1) each."""
  grid = np.round(np.arange(window, end + 1e-9, step), 6)
  speeds = [windowed_speed(t, s1, window) for t, s1 in curves]
  med = []
  for g in grid:
    vals = []
    for tw, v in speeds:
      i = np.searchsorted(np.round(tw, 6), g)
      if i < len(tw) and abs(tw[i] - g) < 1e-6:
        vals.append(v[i])
    med.append(float(np.median(vals)) if vals else None)
  keep = [i for i, m in enumerate(med) if m is not None]
  return grid[keep].tolist(), [med[i] for i in keep]


def measure(curves, agent_dt, goal, limit_s=None, limit_curve=None):
  """eval.json's `adaptation`: the median speed curve and, against the limit (when there is one), the
  reference speed, each episode's steps to adapt, their median (episodes that never adapt ranked last) and
  the limit replay's own."""
  t, v = speed_curve(curves)
  out = dict(window_s=WINDOW_S, within=WITHIN, t_s=t, speed_median_mps=v, reference_speed_mps=None)
  if limit_s:
    ref = goal / limit_s
    steps = [adapted_at(ct, cs, ref, agent_dt) for ct, cs in curves]
    out.update(
      reference_speed_mps=ref,
      steps_to_adapt=steps,
      steps_to_adapt_median=median_time(steps),
      limit_steps_to_adapt=adapted_at(*limit_curve, ref, agent_dt) if limit_curve is not None else None,
    )
  return out
