"""Which body a family's next training episode plays: a new draw, or a revisit of one the actor crawled
slowly on (`body_replay=F`; docs/adaptive.md, "Revisiting slow bodies").

A specialist improves its gait because every episode tests the last update on its one body; a family run
draws a new body each episode, so the actor's change on a body is tested only when a similar one comes
back. This keeps the last bodies the actor played, each scored by how slowly its centre of mass moved
in its latest episode there, and revisits them as prioritized level replay does (Jiang et al., 2021):
by rank of the score, with a share by staleness so that every kept body comes back now and then.
"""

import numpy as np

from crawler_env import family

CAPACITY = 32  # bodies kept
MIN_BODIES = 8  # kept before any revisit
TEMPERATURE = 0.3  # rank prioritization's beta: weights (1 / rank) ** (1 / beta)
STALENESS = 0.1  # the share of the revisits drawn by episodes since the last visit
STREAM = 4  # family.rng's stream for the curriculum's choices (1-3 are the draws')


class BodyReplay:
  """fraction: the share of the actor's episodes that revisit a kept body (0: none, every body new)."""

  def __init__(self, fraction, seed, capacity=CAPACITY):
    if not 0 <= fraction < 1:
      raise ValueError(f'body_replay is a fraction of the training episodes, in [0, 1); got {fraction}')
    self.fraction, self.capacity = float(fraction), int(capacity)
    self.rng = family.rng(STREAM, seed)
    self.bodies = []  # dicts: params, score, visit (the episode count at its latest visit)
    self.episodes = 0  # episodes scored
    self.revisits = 0

  def probabilities(self):
    """Each kept body's chance of the next revisit: (1 - STALENESS) by rank of score (the highest first)
    plus STALENESS by episodes since its latest visit."""
    n = len(self.bodies)
    score = np.array([b['score'] for b in self.bodies], float)
    rank = np.empty(n)
    rank[np.argsort(-score, kind='stable')] = np.arange(1, n + 1)
    by_rank = (1 / rank) ** (1 / TEMPERATURE)
    stale = self.episodes - np.array([b['visit'] for b in self.bodies], float)
    by_age = stale / stale.sum() if stale.sum() > 0 else np.full(n, 1 / n)
    return (1 - STALENESS) * by_rank / by_rank.sum() + STALENESS * by_age

  def choose(self):
    """A kept body's parameters to play next, or None for a new draw."""
    if not self.fraction or len(self.bodies) < MIN_BODIES or self.rng.random() >= self.fraction:
      return None
    self.revisits += 1
    return self.bodies[self.rng.choice(len(self.bodies), p=self.probabilities())]['params']

  def update(self, params, speed):
    """After an actor's episode on `params`: its centre of mass's mean speed (m/s). A kept body takes the
    new score; a new one is kept, in place of the fastest kept body once full."""
    self.episodes += 1
    entry = dict(params=params, score=-float(speed), visit=self.episodes)
    for i, b in enumerate(self.bodies):
      if b['params'] == params:
        self.bodies[i] = entry
        return
    if len(self.bodies) >= self.capacity:
      self.bodies.pop(int(np.argmin([b['score'] for b in self.bodies])))
    self.bodies.append(entry)

  def state_dict(self):
    return dict(
      bodies=[dict(b) for b in self.bodies],
      episodes=self.episodes,
      revisits=self.revisits,
      rng=self.rng.bit_generator.state,
    )

  def load_state_dict(self, d):
    self.bodies = [dict(b) for b in d['bodies']]
    self.episodes, self.revisits = int(d['episodes']), int(d['revisits'])
    self.rng.bit_generator.state = d['rng']
