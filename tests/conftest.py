import atexit
import os
import shutil
import subprocess
import sys
import tempfile
import time

import pytest

os.environ.setdefault('MUJOCO_GL', 'egl')
# One cache of references for the whole test session, never the user's: a fresh clone's tests neither read
# entries an older search wrote nor leave theirs behind (subprocesses inherit it).
os.environ['CRAWLER_CACHE'] = tempfile.mkdtemp(prefix='crawler-test-cache-')
atexit.register(shutil.rmtree, os.environ['CRAWLER_CACHE'], ignore_errors=True)


@pytest.fixture(scope='session')
def smoke_run(tmp_path_factory):
  """One `--preset smoke` run with its final evaluation, shared by the tests that only read it (they share an
  xdist group, so under `-n 2 --dist loadgroup` one worker builds it)."""
  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  run = str(tmp_path_factory.mktemp('smoke') / 'run')
  t = time.time()
  cmd = [sys.executable, os.path.join(root, 'train.py'), '--logdir', run, '--preset', 'smoke', 'seed=3']
  cmd += ['video=true', 'final_episodes=20']  # every artifact, as a user's run has them
  out = subprocess.run(cmd, cwd=root, timeout=600, capture_output=True, text=True)
  assert out.returncode == 0, out.stderr[-2000:]
  assert time.time() - t < 180
  return run
