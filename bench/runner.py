"""Independent trials on Ray (local by default, a cluster given its address), or serially without Ray.

A trial is a command that fills a run directory. It runs wherever the scheduler puts it, in a
node-local temporary directory that is removed when it ends; the files it produced come back to the
driver as the trial's result (through Ray on a cluster), so nodes need no shared filesystem. A
resumable trial (hours long: DreamerV3 on a CPU) runs on this machine in `partial/` of its driver-side
directory instead, which outlives a stop: the same command run again goes on from what it left there, and
the folder is removed once the trial has landed. In a
command, `{run}` stands for that temporary run directory, `{in:NAME}` for a copy of the input run
directory NAME sent along with the trial (e.g. the agent an adaptation starts from), and `{python}`
for the node's Python. A trial whose driver-side directory already holds eval.json is finished and
skipped; a failed trial is reported and does not stop the others.
"""

import dataclasses
import fcntl
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time

from bench.common import ROOT
from rundir import atomic_write

# What a trial sends back by default, and what an input run directory carries to another trial.
OUTPUTS = (
  'eval.json',
  'progress.json',
  'config.json',
  'metrics.csv',
  'episodes.csv',
  'profile.json',
  'checkpoint.pt',
  'checkpoint.best.pt',
  'locomotion.png',
  'gait_vs_limit.png',
  'returns.png',
  'schedule.json',
  'trial.log',
)
INPUTS = (
  'config.json',
  'checkpoint.pt',
  'checkpoint.best.pt',
  'metrics.csv',
  'episodes.csv',
  'eval.json',
  'progress.json',
)
CONNECT_TIMEOUT_S = 10.0
# What the code sent to Ray workers leaves out: history, environments and run outputs.
EXCLUDES = ['.git', '.venv*', 'runs', '*.pt', '*.mp4', '__pycache__', '*.egg-info', 'tb', '.pytest_cache']
TRIAL_INFO = 'trial.json'  # written by the driver as a trial lands: its seconds and the commit it started from
PARTIAL = 'partial'  # a resumable trial's run directory, inside its driver-side one
RUNS = 'runs.json'  # in partial/: when each of its runs started and ended, so trial.json counts them all
LOCK = '.lock'  # in partial/: held by the run in progress (and its command), so two never share the folder


@dataclasses.dataclass
class Trial:
  name: str
  run_dir: str  # where the driver keeps the trial's files
  cmd: list  # with {run}, {in:NAME} and {python} placeholders
  inputs: dict = dataclasses.field(default_factory=dict)  # NAME -> a driver-side run directory
  outputs: tuple = OUTPUTS
  resumable: bool = False  # its command goes on from a run directory that an earlier, stopped run left
  gpus: float = 0.0  # on Ray, the share of one GPU it asks for

  def finished(self):
    return os.path.isfile(os.path.join(self.run_dir, 'eval.json'))


def python(*args):
  """A command run with the executing node's Python."""
  return ['{python}', *args]


def train_command(preset, seed, body, overrides=()):
  """`train.py` of a training trial on one thread: body is ['--xml', XML] or ['bodies=FILE']."""
  args = ['--logdir', '{run}', '--preset', preset, '--seed', str(seed), *body, 'threads=1', *overrides]
  return python('train.py', *args)


def pack(run_dir, names):
  """{file name: bytes} of the named files that exist in run_dir."""
  out = {}
  for n in names:
    p = os.path.join(run_dir, n)
    if os.path.isfile(p):
      with open(p, 'rb') as f:
        out[n] = f.read()
  return out


def code_version():
  """This checkout's commit, '+' when the code (docs aside) has uncommitted changes; None outside a git
  checkout (a Ray worker's copy). A record names the commit its trial started from."""
  git = lambda *a: subprocess.run(['git', *a], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
  try:
    head = git('rev-parse', 'HEAD')
    dirty = git('status', '--porcelain', '--untracked-files=no', '--', '.', ':!docs')
  except (OSError, subprocess.CalledProcessError):
    return None
  return head + ('+' if dirty else '')


def unpack(files, run_dir):
  os.makedirs(run_dir, exist_ok=True)
  for n, data in files.items():
    atomic_write(os.path.join(run_dir, n), data)


def execute(cmd, inputs, outputs, cwd=None, cpus=None, scratch=None):
  """Runs a trial command in a fresh temporary directory on this node; returns (exit code, seconds,
  {file: bytes} of the outputs and trial.log). The directory is removed before returning. scratch: a
  run directory on this node to use instead, kept (for the command to resume from) unless it succeeds;
  the seconds are then those of every run in it. A scratch folder that another process is running in (a
  comparison still going from an earlier session) is left to it: exit code 1, and nothing touched."""
  lock = _hold(scratch) if scratch else None
  if lock is False:
    return 1, 0.0, {'trial.log': f'another process is running this trial in {scratch}; left to it'.encode()}
  tmp = tempfile.mkdtemp(prefix='crawler-trial-')
  rc = None
  try:
    run = scratch or os.path.join(tmp, 'run')
    os.makedirs(run, exist_ok=True)
    subs = {'{run}': run, '{python}': sys.executable}
    for name, files in inputs.items():
      unpack(files, os.path.join(tmp, 'in', name))
      subs['{in:' + name + '}'] = os.path.join(tmp, 'in', name)
    args = []
    for c in cmd:
      for k, v in subs.items():
        c = c.replace(k, v)
      args.append(c)
    env = dict(os.environ, OMP_NUM_THREADS=str(cpus)) if cpus else None
    runs = [*_runs(scratch), [time.time(), None]] if scratch else [[time.time(), None]]
    if scratch:
      _keep_runs(scratch, runs)
    held = (lock.fileno(),) if lock else ()  # the command holds it too: a stray one outliving its parent
    with open(os.path.join(run, 'trial.log'), 'a' if scratch else 'w') as f:
      rc = subprocess.run(
        args, cwd=cwd or os.getcwd(), stdout=f, stderr=subprocess.STDOUT, env=env, pass_fds=held
      ).returncode
    runs[-1][1] = time.time()
    if scratch:
      _keep_runs(scratch, runs)
    return rc, sum(b - a for a, b in runs), pack(run, tuple(outputs) + ('trial.log',))
  finally:
    shutil.rmtree(tmp, ignore_errors=True)
    if scratch and rc == 0:
      shutil.rmtree(scratch, ignore_errors=True)
    if lock:
      lock.close()


def _hold(scratch):
  """The scratch folder's lock, open and held; False when another process holds it."""
  os.makedirs(scratch, exist_ok=True)
  f = open(os.path.join(scratch, LOCK), 'w')
  try:
    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
  except BlockingIOError:
    f.close()
    return False
  return f


def _runs(scratch):
  """[[start, end]] of the earlier runs in a resumable trial's folder. A run that a stop killed never
  wrote its end: it ended at the last file it wrote (its log, a checkpoint) before the next run began."""
  try:
    with open(os.path.join(scratch, RUNS)) as f:
      runs = json.load(f)
  except (OSError, ValueError):
    return []
  written = [
    os.path.getmtime(os.path.join(d, n)) for d, _, names in os.walk(scratch) for n in names if n not in (RUNS, LOCK)
  ]  # a DreamerV3 trial's own log stays empty while sheeprl writes its log and checkpoints
  nexts = [a for a, _ in runs[1:]] + [float('inf')]
  return [
    [a, b if b is not None else max([t for t in written if a <= t < n], default=a)] for (a, b), n in zip(runs, nexts)
  ]


def _keep_runs(scratch, runs):
  atomic_write(os.path.join(scratch, RUNS), json.dumps(runs).encode())


def scratch(trial, local=True):
  """Where a trial runs on this machine: its partial/ folder if it is resumable and runs here, else None
  (a temporary directory)."""
  return os.path.join(os.path.abspath(trial.run_dir), PARTIAL) if trial.resumable and local else None


def _inputs(trial):
  return {name: pack(d, INPUTS) for name, d in trial.inputs.items()}


def _land(trial, code, rc, seconds, files):
  """Writes a trial's returned files into its driver-side directory; (name, status, detail). code: the
  commit the driver started it from."""
  unpack({n: b for n, b in files.items() if n != 'eval.json'}, trial.run_dir)
  if rc == 0 and 'eval.json' in files:
    unpack({TRIAL_INFO: json.dumps(dict(seconds=seconds, code=code)).encode()}, trial.run_dir)
    unpack({'eval.json': files['eval.json']}, trial.run_dir)  # last: eval.json marks it finished
    return trial.name, 'ok', f'{seconds:.0f} s'
  tail = files.get('trial.log', b'').decode(errors='replace')[-400:]
  return trial.name, 'failed', f'exit {rc}: {tail.strip()}'


def run_trial(trial, cwd=None, cpus=None):
  """Runs one trial here; returns (name, status, detail)."""
  if trial.finished():
    return trial.name, 'skipped', 'eval.json present'
  code = code_version()
  return _land(trial, code, *execute(trial.cmd, _inputs(trial), trial.outputs, cwd, cpus, scratch(trial)))


def check_address(address, timeout=CONNECT_TIMEOUT_S):
  """Raises ConnectionError naming the address unless a Ray head answers there within timeout s."""
  if not address or address == 'auto' or address.startswith('ray://'):
    return
  host, _, port = address.rpartition(':')
  try:
    with socket.create_connection((host or 'localhost', int(port)), timeout=timeout):
      pass
  except (OSError, ValueError) as e:
    raise ConnectionError(f'cannot reach the Ray cluster at {address!r} within {timeout:.0f} s: {e}') from None


def run_trials(trials, engine='auto', address=None, cpus_per_trial=2, cwd=None):
  """[(name, status, detail)] of `iter_trials`, in the order the trials finished."""
  return list(iter_trials(trials, engine, address, cpus_per_trial, cwd))


def iter_trials(trials, engine='auto', address=None, cpus_per_trial=2, cwd=None):
  """Runs trials with Ray ('ray'), serially ('serial'), or Ray if it is installed ('auto'), yielding
  (name, status, detail) as each one ends, its files already landed in its run directory (so a caller
  can keep its record before the others finish).

  On Ray the code travels as the job's working directory (the repository without runs and
  environments), so a worker needs only the same Python packages installed."""
  cwd = cwd or os.getcwd()
  if engine == 'auto':
    try:
      import ray  # noqa: F401

      engine = 'ray'
    except ImportError:
      engine = 'serial'
  if engine == 'serial':
    for t in trials:
      yield run_trial(t, cwd, cpus_per_trial)
    return
  os.environ.setdefault('RAY_USAGE_STATS_ENABLED', '0')  # a benchmark reports nothing to Ray's servers
  import ray

  check_address(address)
  if not ray.is_initialized():
    ray.init(
      address=address,
      include_dashboard=False,
      log_to_driver=False,
      runtime_env=dict(working_dir=cwd, excludes=EXCLUDES),
    )
  remote = ray.remote(num_cpus=cpus_per_trial)(execute)
  pending, code = {}, code_version()  # every trial is submitted now, from this commit
  for t in trials:
    if t.finished():
      yield t.name, 'skipped', 'eval.json present'
    else:
      # On a cluster the node is anyone's: a resumable trial resumes only on a local Ray.
      where = scratch(t, local=address is None)
      task = remote.options(num_gpus=t.gpus) if t.gpus else remote
      pending[task.remote(t.cmd, _inputs(t), t.outputs, None, cpus_per_trial, where)] = t
  while pending:
    (ref,), _ = ray.wait(list(pending), num_returns=1)
    t = pending.pop(ref)
    try:
      yield _land(t, code, *ray.get(ref))
    except Exception as e:  # a crashed worker is one failed trial, not a failed sweep
      yield t.name, 'failed', f'ray: {e}'
