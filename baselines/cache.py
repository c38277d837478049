"""On-disk cache of per-body references (speed oracle, schedule limit), keyed by the compiled model."""

import hashlib
import json
import os

import mujoco
import numpy as np


def cache_dir():
  return os.environ.get('CRAWLER_CACHE', os.path.join(os.path.expanduser('~'), '.cache', 'soft-crawler'))


def model_hash(physics):
  """Identifies a compiled body (includes and numerics resolved)."""
  m = physics.model.ptr
  buf = np.zeros(mujoco.mj_sizeModel(m), np.uint8)
  mujoco.mj_saveModel(m, None, buf)
  return hashlib.sha1(buf.tobytes()).hexdigest()[:16]


def cached(kind, key, compute):
  """compute()'s JSON result, stored under cache_dir()/kind/key.json; a broken entry is recomputed."""
  path = os.path.join(cache_dir(), kind, key + '.json')
  if os.path.isfile(path):
    try:
      with open(path) as f:
        return json.load(f)
    except (OSError, json.JSONDecodeError):
      pass
  out = compute()
  os.makedirs(os.path.dirname(path), exist_ok=True)
  tmp = f'{path}.{os.getpid()}.tmp'
  with open(tmp, 'w') as f:
    json.dump(out, f)
  os.replace(tmp, path)
  return out
