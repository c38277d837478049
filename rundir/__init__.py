"""Run-directory I/O: config.json, checkpoints, metrics.csv, episodes.csv, eval.json, progress.json.

Knows nothing of the simulator. Checkpoints load with `weights_only=True` (opening someone else's run
cannot execute code); the previous checkpoint is kept beside the latest and used, with a warning,
when the latest is unreadable; every other problem is one `RunError` naming the file.
"""

import csv
import fcntl
import io
import json
import os
import pickle
import shutil
import warnings
import zipfile

import numpy as np
import torch

CONFIG, CHECKPOINT, PREVIOUS, BEST = 'config.json', 'checkpoint.pt', 'checkpoint.prev.pt', 'checkpoint.best.pt'
METRICS, EPISODES, EVAL, PROGRESS = 'metrics.csv', 'episodes.csv', 'eval.json', 'progress.json'
EPISODE_FIELDS = ['env_steps', 'wall_s', 'return', 'length_s', 'success']
LAYOUT = 2  # checkpoint layout version; bumped when the saved structure changes
_REQUIRED = ('layout', 'agent', 'counters')


class RunError(ValueError):
  """A run directory, config or checkpoint that cannot be used (a ValueError: a bad value given to a run)."""


def atomic_write(path, data):
  """Writes bytes or str to path via a temporary file, so a crash leaves the old file or the new one."""
  tmp = path + '.tmp'
  with open(tmp, 'wb') as f:
    f.write(data.encode() if isinstance(data, str) else data)
    f.flush()
    os.fsync(f.fileno())
  os.replace(tmp, path)


# Claiming a directory.
LOCK = '.lock'
RUN_FILES = (CONFIG, CHECKPOINT, PREVIOUS, BEST, METRICS)  # any of these: the directory holds a run


def holds_run(run_dir):
  return any(os.path.exists(os.path.join(run_dir, f)) for f in RUN_FILES)


class Claim:
  """This process's hold on a run directory: an exclusive lock on its .lock file (flock, so the kernel lets
  go of it when the process ends, killed or not), released by close()."""

  def __init__(self, run_dir):
    os.makedirs(run_dir, exist_ok=True)
    self.run_dir = run_dir
    self._f = open(os.path.join(run_dir, LOCK), 'a+')
    try:
      fcntl.flock(self._f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
      self._f.close()
      raise RunError(f'{run_dir} is in use by another process (it holds the lock on {LOCK})') from None
    self._f.seek(0)
    self._f.truncate()
    self._f.write(f'{os.getpid()}\n')
    self._f.flush()

  def close(self):
    if not self._f.closed:
      fcntl.flock(self._f, fcntl.LOCK_UN)
      self._f.close()

  def __enter__(self):
    return self

  def __exit__(self, *exc):
    self.close()


def claim(run_dir, new, overwrite=False):
  """Takes the lock on run_dir for a new run (new=True) or for going on with the one it holds. A new run in a
  directory that holds one is refused unless overwrite, which first removes everything in it."""
  c = Claim(run_dir)
  try:
    if new and holds_run(run_dir):
      if not overwrite:
        raise RunError(f'{run_dir} already holds a run: --resume {run_dir} goes on with it, --overwrite replaces it')
      for name in os.listdir(run_dir):
        if name != LOCK:
          path = os.path.join(run_dir, name)
          shutil.rmtree(path) if os.path.isdir(path) and not os.path.islink(path) else os.remove(path)
    elif not new and not os.path.isfile(os.path.join(run_dir, CONFIG)):
      raise RunError(f'{run_dir} is not a run directory (no {CONFIG})')
  except BaseException:
    c.close()
    raise
  return c


# Config.
def write_config(run_dir, config_dict):
  os.makedirs(run_dir, exist_ok=True)
  atomic_write(os.path.join(run_dir, CONFIG), json.dumps(config_dict, indent=2))


def read_config(run_dir):
  """config.json as a dict."""
  path = os.path.join(run_dir, CONFIG)
  if not os.path.isfile(path):
    raise RunError(f'{run_dir} is not a run directory (no {CONFIG})')
  try:
    with open(path) as f:
      d = json.load(f)
  except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
    raise RunError(f'{path} is not a valid run config: {e}') from None
  if not isinstance(d, dict):
    raise RunError(f'{path} is not a valid run config: expected an object, got {type(d).__name__}')
  return d


# Checkpoints: tensors, numbers, strings, lists and dicts only, so weights_only=True can read them.
def to_safe(x):
  """numpy arrays and scalars -> tensors and Python numbers (recursively), for a weights-only checkpoint."""
  if isinstance(x, np.ndarray):
    return torch.from_numpy(np.ascontiguousarray(x))
  if isinstance(x, np.generic):
    return x.item()
  if isinstance(x, dict):
    return {k: to_safe(v) for k, v in x.items()}
  if isinstance(x, (list, tuple)):
    return type(x)(to_safe(v) for v in x)
  return x


def save_checkpoint(run_dir, state, name=CHECKPOINT):
  """Writes the checkpoint atomically; the latest one it replaces becomes checkpoint.prev.pt."""
  buf = io.BytesIO()
  torch.save(to_safe(dict(state, layout=LAYOUT)), buf)
  path = os.path.join(run_dir, name)
  if name == CHECKPOINT and os.path.isfile(path):
    os.replace(path, os.path.join(run_dir, PREVIOUS))
  atomic_write(path, buf.getvalue())


def _read_checkpoint(path):
  try:
    ckpt = torch.load(path, map_location='cpu', weights_only=True)
  except (
    pickle.UnpicklingError,
    EOFError,
    RuntimeError,
    ValueError,
    OSError,
    zipfile.BadZipFile,
    AttributeError,
    TypeError,
  ) as e:
    msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    raise RunError(f'checkpoint {path} is unreadable (truncated, corrupt or not a checkpoint): {msg}') from None
  if not isinstance(ckpt, dict) or not set(_REQUIRED) <= set(ckpt):
    raise RunError(f'checkpoint {path} is not a crawler agent checkpoint')
  if ckpt['layout'] != LAYOUT:
    raise RunError(f'checkpoint {path} has layout {ckpt["layout"]}, this version reads layout {LAYOUT}')
  return ckpt


def load_checkpoint(run_dir, which='last'):
  """The latest readable checkpoint ('last'; falls back to the previous one with a warning), or the
  one of the best evaluation ('best')."""
  if which == 'best':
    path = os.path.join(run_dir, BEST)
    if not os.path.isfile(path):
      raise RunError(f'no best checkpoint in {run_dir} (expected {path}; the run has no evaluation yet)')
    return _read_checkpoint(path)
  if which != 'last':
    raise RunError(f"checkpoint must be 'best' or 'last', got {which!r}")
  path, prev = os.path.join(run_dir, CHECKPOINT), os.path.join(run_dir, PREVIOUS)
  if not os.path.isfile(path):
    if os.path.isfile(prev):
      warnings.warn(f'{path} is missing; using the previous checkpoint {prev}')
      return _read_checkpoint(prev)
    raise RunError(f'no checkpoint in {run_dir} (expected {path})')
  try:
    return _read_checkpoint(path)
  except RunError as e:
    if not os.path.isfile(prev):
      raise
    try:
      ckpt = _read_checkpoint(prev)
    except RunError:
      raise e from None
    warnings.warn(f'{e}; using the previous checkpoint {prev}')
    return ckpt


# Tables.
def write_csv(path, fields, rows):
  s = io.StringIO()
  w = csv.DictWriter(s, fieldnames=fields)
  w.writeheader()
  w.writerows(rows)
  atomic_write(path, s.getvalue())


def read_csv(path):
  if not os.path.isfile(path):
    return []
  with open(path, newline='') as f:
    return list(csv.DictReader(f))


class MetricsLog:
  """metrics.csv, one row per iteration; None is an empty cell. The header is fixed by the first row."""

  def __init__(self, run_dir):
    self.path = os.path.join(run_dir, METRICS)
    self.fields = None

  def truncate(self, last_iteration):
    """Drops rows written after the checkpoint so no iteration is repeated."""
    if not os.path.isfile(self.path):
      return
    with open(self.path, newline='') as f:
      reader = csv.DictReader(f)
      rows = [r for r in reader if int(r['iteration']) <= last_iteration]
      self.fields = reader.fieldnames
    write_csv(self.path, self.fields, rows)

  def reset(self):
    if os.path.exists(self.path):
      os.remove(self.path)
    self.fields = None

  def append(self, row):
    new = self.fields is None
    if new:
      self.fields = list(row)
    with open(self.path, 'a', newline='') as f:
      w = csv.DictWriter(f, fieldnames=self.fields, extrasaction='ignore')
      if new:
        w.writeheader()
      w.writerow(row)


def write_episodes(run_dir, episodes, extra_fields=()):
  """episodes.csv: EPISODE_FIELDS per episode, then extra_fields (e.g. a family's drawn body, who played it)."""
  fields = EPISODE_FIELDS + list(extra_fields)
  write_csv(os.path.join(run_dir, EPISODES), fields, [dict(zip(fields, e)) for e in episodes])


def append_episode(run_dir, episode):
  with open(os.path.join(run_dir, EPISODES), 'a', newline='') as f:
    csv.writer(f).writerow(episode)


def episode_returns(run_dir):
  """(episode index from 1, return) from episodes.csv."""
  rows = read_csv(os.path.join(run_dir, EPISODES))
  return np.arange(1, len(rows) + 1), np.array([float(r['return']) for r in rows])


def eval_rows(run_dir):
  """The rows of metrics.csv that hold an evaluation."""
  return [r for r in read_csv(os.path.join(run_dir, METRICS)) if r.get('eval_success') not in (None, '', 'nan')]


def eval_times(run_dir, rows=None):
  """(env_steps, time to goal, nan where it failed) of the evaluations in metrics.csv (or of its eval_rows)."""
  rows = eval_rows(run_dir) if rows is None else rows
  return (
    np.array([float(r['step']) for r in rows]),
    np.array([float(r['eval_time_to_goal']) if r.get('eval_time_to_goal') not in (None, '') else np.nan for r in rows]),
  )


# JSON results.
def write_json(run_dir, name, obj):
  os.makedirs(run_dir, exist_ok=True)
  atomic_write(os.path.join(run_dir, name), json.dumps(obj, indent=2))


def read_json(run_dir, name):
  """The JSON file or None if absent; a broken one is a RunError."""
  path = os.path.join(run_dir, name)
  if not os.path.isfile(path):
    return None
  try:
    with open(path) as f:
      return json.load(f)
  except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
    raise RunError(f'{path} is broken: {e}') from None
