"""Teacher episodes (`teacher_episodes=F`): a fraction of the training episodes play a schedule searched on
the true simulator for that episode's body, so that the world model sees what a fast gait does there.

A family run draws a new body every episode, and its model learns only the gaits its actor plays: on the
bodies where the actor is slow, the model ranks the faster schedule below the actor's own gait
(`benchmarks/imagination.py`) and imagination gives the actor no gradient toward it. A teacher episode plays
the receding-horizon search of `baselines/limit.py` (a smaller budget than the limit's: one search, no
polish) from the body's rest state, open loop through the training world (its process and sensor noise),
and the replay keeps it as any other episode. The actor learns only from imagination, as before; the
search reads the true state and the true body, in training only.
"""

import json
import os
import tempfile

import numpy as np

from baselines import limit

CANDIDATES, ROUNDS = 64, 4  # within 1.05-1.2x of the strong limit on the bodies tried, 10-30 s a body
KEEP = 64  # schedules kept per run (a revisited body is not searched again)


class Teacher:
  """Schedules for a view's bodies, searched once per body (deterministic: seed 0)."""

  def __init__(self, candidates=None, rounds=None):
    self.candidates, self.rounds = int(candidates or CANDIDATES), int(rounds or ROUNDS)
    self._schedules = {}
    self.searches = 0

  def schedule(self, view):
    """The unit actions, one per agent step, of the search on the view's current body."""
    params = view.body_params if view.family else None
    key = json.dumps(params, sort_keys=True) if params else view.world.xml or 'default'
    if key not in self._schedules:
      if len(self._schedules) >= KEEP:
        self._schedules.pop(next(iter(self._schedules)))
      w = view.world
      opts = dict(
        action_repeat=w.action_repeat,
        gait_phase=w.gait_phase,
        candidates=self.candidates,
        rounds=self.rounds,
        time_limit=view.env.task.time_limit,
        oracle_evals=0,
      )
      if params:
        with tempfile.TemporaryDirectory() as d:  # the search reads a body from a file
          out = limit.search(view.family.write(params, os.path.join(d, 'body.xml')), **opts)
      else:
        out = limit.search(w.xml or None, **opts)
      self.searches += 1
      self._schedules[key] = [np.asarray(a, float) for a in out['schedule']]
    return self._schedules[key]


class Playback:
  """One teacher episode's actions: the schedule, then its last action held (the search stops at the
  evaluation's goal; a training goal further on holds the gait it arrived with)."""

  def __init__(self, schedule, step=0):
    self.schedule, self.step = list(schedule), int(step)

  def next(self):
    a = self.schedule[min(self.step, len(self.schedule) - 1)]
    self.step += 1
    return a

  def state_dict(self):
    return dict(schedule=[a.tolist() for a in self.schedule], step=self.step)

  @classmethod
  def from_state(cls, d):
    return cls([np.asarray(a, float) for a in d['schedule']], d['step'])
