"""Ring replay of agent steps; samples fixed-length sequences."""

import numpy as np

FLAGS = ('reward', 'is_first', 'is_terminal')


class Replay:
  """Step i holds obs_i, the action that led to it, the reward on arrival and episode flags.

  dims: the vector fields and their sizes (e.g. imu, tof, prev_action); the flags are scalars.
  """

  def __init__(self, capacity, dims):
    self.capacity = int(capacity)
    self.keys = tuple(dims) + FLAGS
    self.data = {k: np.zeros((self.capacity,) + tuple(np.atleast_1d(dims.get(k, ()))), np.float32) for k in self.keys}
    self.size = 0
    self.pos = 0

  def add(self, step):
    for k in self.keys:
      self.data[k][self.pos] = step[k]
    self.pos = (self.pos + 1) % self.capacity
    self.size = min(self.size + 1, self.capacity)

  def __len__(self):
    return self.size

  def sample(self, batch, length, rng):
    """(batch, length) sequences of consecutive steps; the first of each starts a fresh carry (is_first),
    is_start marks the episodes' own first steps."""
    if self.size < length:
      raise ValueError(f'replay holds {self.size} steps, fewer than the sequence length {length}')
    # Valid starts: sequences that do not run over the write position of the ring.
    starts = rng.integers(0, self.size - length + 1, size=batch)
    if self.size == self.capacity:
      starts = (starts + self.pos) % self.capacity
    idx = (starts[:, None] + np.arange(length)[None]) % self.capacity
    out = {k: v[idx] for k, v in self.data.items()}
    out['is_start'] = out['is_first']  # where an episode really starts (the crawler at rest, at the origin)
    out['is_first'] = out['is_first'].copy()
    out['is_first'][:, 0] = 1.0
    return out

  def state_dict(self):
    return dict(size=self.size, pos=self.pos, **{k: v[: self.size].copy() for k, v in self.data.items()})

  def load_state_dict(self, d):
    self.size, self.pos = int(d['size']), int(d['pos'])
    for k in self.keys:
      self.data[k][: self.size] = np.asarray(d[k])
