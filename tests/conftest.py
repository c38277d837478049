import atexit
import os
import shutil
import subprocess
import sys
import tempfile

import pytest

os.environ.setdefault('MUJOCO_GL', 'egl')
# No Ray cluster the tests start reports usage to Ray's servers.
os.environ.setdefault('RAY_USAGE_STATS_ENABLED', '0')
# One torch/OpenMP thread per test process (subprocesses inherit it): two xdist workers, each with its own
# subprocesses, on two cores. With more threads than cores, OpenMP's waiting threads stall every small
# parallel op (a layer norm of a 32-wide policy took 1 ms), and the suite ran at less than half its speed.
os.environ.setdefault('OMP_NUM_THREADS', '1')
# One cache of references for the whole test session, never the user's: a fresh clone's tests neither read
# entries an older search wrote nor leave theirs behind. The first process (xdist's controller, or plain pytest)
# makes it and removes it at exit; its xdist workers and every subprocess inherit it, so a reference is searched
# once per session (entries are written atomically, so workers may share them).
if 'CRAWLER_TEST_CACHE' not in os.environ:
  os.environ['CRAWLER_TEST_CACHE'] = tempfile.mkdtemp(prefix='crawler-test-cache-')
  atexit.register(shutil.rmtree, os.environ['CRAWLER_TEST_CACHE'], ignore_errors=True)
os.environ['CRAWLER_CACHE'] = os.environ['CRAWLER_TEST_CACHE']


@pytest.fixture(scope='session')
def smoke_run(tmp_path_factory):
  """One `--preset smoke` run with its final evaluation, shared by the tests that only read it (they share an
  xdist group, so under `-n 2 --dist loadgroup` one worker builds it)."""
  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  run = str(tmp_path_factory.mktemp('smoke') / 'run')
  cmd = [sys.executable, os.path.join(root, 'train.py'), '--logdir', run, '--preset', 'smoke', 'seed=3']
  cmd += ['video=true', 'final_episodes=20']  # every artifact, as a user's run has them
  out = subprocess.run(cmd, cwd=root, timeout=600, capture_output=True, text=True)
  assert out.returncode == 0, out.stderr[-2000:]
  return run
