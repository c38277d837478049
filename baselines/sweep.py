"""Independent trials on Ray (local by default, a cluster given its address), or serially without Ray.

Each trial is a command that fills an ordinary run directory; a trial whose directory already holds
eval.json is finished and skipped; a failed trial is reported and does not stop the others.
"""

import dataclasses
import os
import subprocess
import sys
import time


@dataclasses.dataclass
class Trial:
  name: str
  run_dir: str
  cmd: list

  def finished(self):
    return os.path.isfile(os.path.join(self.run_dir, 'eval.json'))


def run_trial(trial, cwd, cpus=None):
  """Runs one trial's command, its output going to run_dir/trial.log; returns (name, status, detail).

  cpus caps the trial's math-library threads (OMP_NUM_THREADS), so parallel trials do not oversubscribe.
  """
  if trial.finished():
    return trial.name, 'skipped', 'eval.json present'
  os.makedirs(trial.run_dir, exist_ok=True)
  log = os.path.join(trial.run_dir, 'trial.log')
  t = time.time()
  with open(log, 'w') as f:
    env = dict(os.environ, OMP_NUM_THREADS=str(cpus)) if cpus else None
    rc = subprocess.run(trial.cmd, cwd=cwd, stdout=f, stderr=subprocess.STDOUT, env=env).returncode
  if rc != 0 or not trial.finished():
    with open(log) as f:
      tail = f.read()[-400:]
    return trial.name, 'failed', f'exit {rc}: {tail.strip()}'
  return trial.name, 'ok', f'{time.time() - t:.0f} s'


def run_trials(trials, engine='auto', address=None, cpus_per_trial=2, cwd=None):
  """Runs trials with Ray ('ray'), serially ('serial'), or Ray if it is installed ('auto')."""
  cwd = cwd or os.getcwd()
  if engine == 'auto':
    try:
      import ray  # noqa: F401
      engine = 'ray'
    except ImportError:
      engine = 'serial'
  if engine == 'serial':
    return [run_trial(t, cwd, cpus_per_trial) for t in trials]
  import ray
  if not ray.is_initialized():
    ray.init(address=address, include_dashboard=False, log_to_driver=False,
             runtime_env=dict(env_vars={'PYTHONPATH': cwd}))
  remote = ray.remote(num_cpus=cpus_per_trial)(run_trial)
  refs = [remote.remote(t, cwd, cpus_per_trial) for t in trials]
  out = []
  for t, ref in zip(trials, refs):
    try:
      out.append(ray.get(ref))
    except Exception as e:  # a crashed worker is one failed trial, not a failed sweep
      out.append((t.name, 'failed', f'ray: {e}'))
  return out


def python(*args):
  return [sys.executable, *args]
