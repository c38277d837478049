"""Where a run's wall-clock goes: seconds by part, summed over the blocks timed under each name."""

import contextlib
import time


class Stopwatch:
  """`with watch('env_s'): ...` adds the block's seconds to watch.seconds['env_s']."""

  def __init__(self, *names):
    self.seconds = dict.fromkeys(names, 0.0)

  @contextlib.contextmanager
  def __call__(self, name):
    t = time.perf_counter()
    try:
      yield
    finally:
      self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t
