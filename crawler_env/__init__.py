"""Soft inchworm crawler: MuJoCo body, dm_control task, gymnasium env, video."""

import ctypes.util
import os

# Offscreen rendering: EGL where libEGL exists, else OSMesa; must precede dm_control's import.
if 'MUJOCO_GL' not in os.environ:
  os.environ['MUJOCO_GL'] = 'egl' if ctypes.util.find_library('EGL') else 'osmesa'

from crawler_env import gait  # noqa: E402
from crawler_env.crawler import (  # noqa: E402
  DEFAULT_XML,
  TRAINING_PROCESS_NOISE,
  VARIANTS_DIR,
  Crawler,
  CrawlerModelError,
  Physics,
  load,
)
from crawler_env.gym_env import CrawlerEnv, register  # noqa: E402

register()

__all__ = [
  'DEFAULT_XML',
  'VARIANTS_DIR',
  'TRAINING_PROCESS_NOISE',
  'CrawlerModelError',
  'Physics',
  'Crawler',
  'CrawlerEnv',
  'load',
  'gait',
  'variants',
]


def variants():
  """Paths of the shipped variant bodies, by name."""
  return {f[:-4]: os.path.join(VARIANTS_DIR, f) for f in sorted(os.listdir(VARIANTS_DIR)) if f.endswith('.xml')}
