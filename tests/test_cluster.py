"""Trials on a two-node local Ray cluster whose nodes share no run directory: records reach the driver."""

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PORT = 6391

DRIVER = r"""
import json, os, sys, time
from bench.runner import Trial, python, run_trials
root, address = sys.argv[1], sys.argv[2]
# Each trial notes where it ran (its working copy of the code lies under its node's temp dir) and the
# temporary run directory it wrote into, then sleeps so that the two nodes share the work.
write = ("import json, os, sys, time; time.sleep(2); "
         "json.dump(dict(cwd=os.getcwd(), run=sys.argv[1], x=int(sys.argv[2])), open(sys.argv[1] + '/eval.json', 'w'))")
p1 = [Trial(f'one/{i}', os.path.join(root, 'one', str(i)), python('-c', write, '{run}', str(i))) for i in range(4)]
print(json.dumps(run_trials(p1, engine='ray', address=address, cpus_per_trial=1, cwd=os.getcwd())))
# Phase 2 reads phase 1's output through an input, not through a shared disk.
read = ("import json, sys; x = json.load(open(sys.argv[1] + '/eval.json'))['x']; "
        "json.dump(dict(x=10 * x), open(sys.argv[2] + '/eval.json', 'w'))")
p2 = [Trial(f'two/{i}', os.path.join(root, 'two', str(i)), python('-c', read, '{in:src}', '{run}'),
            inputs=dict(src=os.path.join(root, 'one', str(i)))) for i in range(4)]
print(json.dumps(run_trials(p2, engine='ray', address=address, cpus_per_trial=1, cwd=os.getcwd())))
"""


def _start(*args):
  """A Ray node in the foreground (--block) in its own session, so that it and only it can be stopped."""
  return subprocess.Popen(
    [sys.executable, '-m', 'ray.scripts.scripts', 'start', '--block', '--num-cpus=1', '--disable-usage-stats', *args],
    stdout=subprocess.DEVNULL,
    stderr=subprocess.DEVNULL,
    start_new_session=True,
  )


def _stop(procs, grace=5.0):
  """SIGTERM to every node's session at once, SIGKILL to what is left after `grace` seconds (a worker node
  waits out its lost head for ~30 s otherwise, and the test's temp dirs go with it anyway)."""
  for p in procs:
    try:
      os.killpg(p.pid, signal.SIGTERM)
    except ProcessLookupError:
      pass
  deadline = time.time() + grace
  for p in procs:
    try:
      p.wait(timeout=max(deadline - time.time(), 0.1))
    except subprocess.TimeoutExpired:
      pass
    try:
      os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
      pass
    p.wait()


def _wait_for_nodes(address, n, timeout=90):
  code = (
    'import ray, sys; ray.init(address=sys.argv[1], log_to_driver=False); print(sum(x["Alive"] for x in ray.nodes()))'
  )
  deadline = time.time() + timeout
  while time.time() < deadline:
    r = subprocess.run([sys.executable, '-c', code, address], capture_output=True, text=True, timeout=60)
    if r.returncode == 0 and r.stdout.strip().splitlines()[-1] == str(n):
      return
    time.sleep(1)
  raise AssertionError(f'the {n}-node cluster at {address} did not come up: {r.stderr[-1000:]}')


@pytest.fixture()
def cluster():
  # Short paths: Ray's sockets live under the temp dir and AF_UNIX paths are capped at 107 bytes.
  head, node = tempfile.mkdtemp(prefix='rh'), tempfile.mkdtemp(prefix='rn')
  address = f'127.0.0.1:{PORT}'
  procs = [_start('--head', f'--port={PORT}', f'--temp-dir={head}', '--include-dashboard=false')]
  try:
    time.sleep(3)
    procs.append(_start(f'--address={address}', f'--temp-dir={node}'))
    _wait_for_nodes(address, 2)
    yield address, head, node
  finally:
    _stop(list(reversed(procs)))
    shutil.rmtree(head, ignore_errors=True)
    shutil.rmtree(node, ignore_errors=True)


def test_two_node_cluster_without_a_shared_run_directory(cluster, tmp_path):
  address, head, node = cluster
  root = str(tmp_path / 'driver')
  r = subprocess.run(
    [sys.executable, '-c', DRIVER, root, address], cwd=ROOT, capture_output=True, text=True, timeout=300
  )
  assert r.returncode == 0, r.stderr[-3000:]
  phase1, phase2 = [json.loads(line) for line in r.stdout.strip().splitlines()[-2:]]
  assert [s for _, s, _ in phase1] == ['ok'] * 4 and [s for _, s, _ in phase2] == ['ok'] * 4, (phase1, phase2)
  where = []
  for i in range(4):
    ev = json.load(open(os.path.join(root, 'one', str(i), 'eval.json')))
    assert ev['x'] == i and not os.path.exists(ev['run'])  # the node-local run directory is gone
    assert not ev['cwd'].startswith(ROOT)  # the code came as a Ray working directory
    where.append('head' if ev['cwd'].startswith(head) else 'node' if ev['cwd'].startswith(node) else ev['cwd'])
    assert json.load(open(os.path.join(root, 'two', str(i), 'eval.json'))) == {'x': 10 * i}
    assert os.path.getsize(os.path.join(root, 'one', str(i), 'trial.log')) == 0
  assert set(where) == {'head', 'node'}, where  # both nodes ran trials


def test_unreachable_cluster_is_one_clear_error_within_30_s():
  r = subprocess.run(
    [
      sys.executable,
      os.path.join(ROOT, 'benchmarks', 'compare.py'),
      '--quick',
      '--engine',
      'ray',
      '--address',
      '127.0.0.1:9',
      '--root',
      '/nonexistent-root-for-test',
    ],
    cwd=ROOT,
    capture_output=True,
    text=True,
    timeout=60,
  )
  assert r.returncode != 0 and 'cannot reach the Ray cluster at' in r.stderr and 'Traceback' not in r.stderr
