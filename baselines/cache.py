"""On-disk cache of per-body references (speed oracle, schedule limit), keyed by the compiled model.

The shipped bodies' references at the presets' budgets come with the package (baselines/shipped/, written by
`python benchmarks/references.py`), so a fresh clone does not search for them; any other body, or another
budget, is searched once and kept in the user's cache."""

import hashlib
import inspect
import json
import os
import warnings

import mujoco
import numpy as np

SHIPPED_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'shipped')


def cache_dir():
  return os.environ.get('CRAWLER_CACHE', os.path.join(os.path.expanduser('~'), '.cache', 'soft-crawler'))


def model_hash(physics):
  """Identifies a compiled body (includes and numerics resolved)."""
  m = physics.model.ptr
  buf = np.zeros(mujoco.mj_sizeModel(m), np.uint8)
  mujoco.mj_saveModel(m, None, buf)
  return hashlib.sha1(buf.tobytes()).hexdigest()[:16]


def code_version(*objects):
  """A short hash of the source of the functions, classes and modules a cached search runs: part of its
  key, so an entry made by other search code is searched again, not reused."""
  return hashlib.sha1(''.join(inspect.getsource(o) for o in objects).encode()).hexdigest()[:8]


def physics_code():
  """The simulation a search runs on: the crawler physics (friction before every substep), the gait
  oscillator and the fixed-gait rollout."""
  from crawler_env import crawler, friction, gait, rollout

  return (crawler.Physics, friction, gait.Gait, rollout.hold, rollout.time_to_goal)


def _read(path):
  try:
    with open(path) as f:
      return json.load(f)
  except (OSError, json.JSONDecodeError):
    return None


def _write(path, out, indent=None):
  os.makedirs(os.path.dirname(path), exist_ok=True)
  tmp = f'{path}.{os.getpid()}.tmp'
  with open(tmp, 'w') as f:
    json.dump(out, f, indent=indent)
  os.replace(tmp, path)


def lookup(kind, key):
  """The stored entry (the user's cache, then the shipped one), or None: reads, never computes."""
  for p in (os.path.join(cache_dir(), kind, key + '.json'), os.path.join(SHIPPED_DIR, kind, key + '.json')):
    out = _read(p) if os.path.isfile(p) else None
    if out is not None:
      return out
  return None


def cached(kind, key, compute):
  """compute()'s JSON result, stored under cache_dir()/kind/key.json (or shipped with the package); a
  broken entry is recomputed."""
  out = lookup(kind, key)
  if out is not None:
    return out
  out = compute()
  _write(os.path.join(cache_dir(), kind, key + '.json'), out)
  return out


def entries(kind, prefix):
  """Every stored entry whose key starts with prefix (the user's, then the shipped ones, a key once):
  {key: entry}. A broken one is left out with a warning naming it."""
  out = {}
  for d in (os.path.join(cache_dir(), kind), os.path.join(SHIPPED_DIR, kind)):
    for f in sorted(os.listdir(d)) if os.path.isdir(d) else []:
      key = f[:-5]
      if f.endswith('.json') and key.startswith(prefix) and key not in out:
        entry = _read(os.path.join(d, f))
        if entry is None:
          warnings.warn(f'{os.path.join(d, f)}: not a readable JSON entry; left out', stacklevel=2)
        else:
          out[key] = entry
  return out


def keep(kind, key, out, shipped=False):
  """Stores an entry under key in the user's cache, or with shipped=True in SHIPPED_DIR (committed)."""
  _write(os.path.join(SHIPPED_DIR if shipped else cache_dir(), kind, key + '.json'), out, indent=1)


def ship(kind, key, xml):
  """Copies a cached entry into SHIPPED_DIR, its body named by xml (a repository path, or 'default')."""
  out = _read(os.path.join(cache_dir(), kind, key + '.json'))
  shipped = _read(os.path.join(SHIPPED_DIR, kind, key + '.json')) if out is None else None
  if shipped is not None:
    return shipped  # shipped already
  if out is None:
    raise FileNotFoundError(f'no cached {kind} entry {key}')
  _write(os.path.join(SHIPPED_DIR, kind, key + '.json'), dict(out, xml=xml), indent=1)
  return out
