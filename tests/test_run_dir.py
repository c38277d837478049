"""Run directories: weights-only checkpoints, fallback to the previous one, one RunError per problem,
and an agent package that loads without the simulator."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

import rundir
from rundir import RunError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _state(i):
  return dict(
    agent=dict(w=torch.full((3,), float(i)), mean=np.arange(3.0), n=np.int64(4)),
    counters=dict(iteration=i),
    rng=dict(numpy=['MT19937', [1, 2, 3], 0, 0, 0.0]),
  )


def test_roundtrip_is_weights_only_and_keeps_numpy_values(tmp_path):
  rundir.save_checkpoint(str(tmp_path), _state(1))
  ckpt = torch.load(tmp_path / rundir.CHECKPOINT, weights_only=True)  # would raise on pickled objects
  assert ckpt['layout'] == rundir.LAYOUT and ckpt['counters'] == dict(iteration=1)
  np.testing.assert_array_equal(np.asarray(ckpt['agent']['mean']), [0, 1, 2])
  assert ckpt['agent']['n'] == 4 and isinstance(ckpt['agent']['n'], int)


def test_previous_checkpoint_is_kept_and_used_when_the_latest_is_truncated(tmp_path):
  d = str(tmp_path)
  rundir.save_checkpoint(d, _state(1))
  rundir.save_checkpoint(d, _state(2))
  assert rundir.load_checkpoint(d)['counters']['iteration'] == 2
  latest = tmp_path / rundir.CHECKPOINT
  latest.write_bytes(latest.read_bytes()[:100])
  with pytest.warns(UserWarning, match='using the previous checkpoint'):
    assert rundir.load_checkpoint(d)['counters']['iteration'] == 1


@pytest.mark.parametrize(
  'make,message',
  [
    (lambda p: p.write_bytes(b''), 'unreadable'),
    (lambda p: p.write_bytes(b'PK\x03\x04 truncated zip'), 'unreadable'),
    (lambda p: torch.save([1, 2, 3], p), 'not a crawler agent checkpoint'),
    (lambda p: torch.save(dict(layout=1, agent={}, counters={}), p), 'has layout 1'),
  ],
)
def test_every_bad_checkpoint_is_one_run_error(tmp_path, make, message):
  make(tmp_path / rundir.CHECKPOINT)
  with pytest.raises(RunError, match=message) as e:
    rundir.load_checkpoint(str(tmp_path))
  assert rundir.CHECKPOINT in str(e.value)


class _Evil:
  def __reduce__(self):
    return (os.system, ('touch pwned',))


def test_a_pickled_object_is_refused_not_executed(tmp_path):
  torch.save(dict(layout=rundir.LAYOUT, agent=_Evil(), counters={}), tmp_path / rundir.CHECKPOINT)
  cwd = os.getcwd()
  os.chdir(tmp_path)
  try:
    with pytest.raises(RunError, match='unreadable'):
      rundir.load_checkpoint(str(tmp_path))
  finally:
    os.chdir(cwd)
  assert not (tmp_path / 'pwned').exists()


def test_missing_and_broken_config_and_json(tmp_path):
  with pytest.raises(RunError, match='not a run directory'):
    rundir.read_config(str(tmp_path))
  (tmp_path / rundir.CONFIG).write_text('{"world": ')
  with pytest.raises(RunError, match='config.json is not a valid run config'):
    rundir.read_config(str(tmp_path))
  (tmp_path / rundir.CONFIG).write_text('[1]')
  with pytest.raises(RunError, match='expected an object'):
    rundir.read_config(str(tmp_path))
  with pytest.raises(RunError, match='no checkpoint'):
    rundir.load_checkpoint(str(tmp_path))
  assert rundir.read_json(str(tmp_path), 'eval.json') is None
  (tmp_path / 'eval.json').write_text('{')
  with pytest.raises(RunError, match='eval.json is broken'):
    rundir.read_json(str(tmp_path), 'eval.json')


def test_config_from_another_version_is_a_run_error(tmp_path):
  from pipeline.config import load_config, make_config

  d = make_config('smoke').to_dict()
  d['learner']['not_a_field'] = 1
  (tmp_path / rundir.CONFIG).write_text(json.dumps(d))
  with pytest.raises(RunError, match='not_a_field'):
    load_config(str(tmp_path))


def test_metrics_log_writes_empty_cells_and_truncates(tmp_path):
  log = rundir.MetricsLog(str(tmp_path))
  for i in range(1, 4):
    log.append(dict(step=10 * i, iteration=i, eval_time_to_goal=None if i < 3 else 4.5))
  log.truncate(2)
  rows = rundir.read_csv(os.path.join(tmp_path, rundir.METRICS))
  assert [r['iteration'] for r in rows] == ['1', '2'] and rows[0]['eval_time_to_goal'] == ''


def _imports_without(blocked, code):
  """Runs code in a fresh Python where importing any of `blocked` fails; returns its stdout."""
  head = 'import sys\nfor name in %r:\n  sys.modules[name] = None\n' % (blocked,)
  r = subprocess.run([sys.executable, '-c', head + code], cwd=ROOT, capture_output=True, text=True, timeout=120)
  assert r.returncode == 0, r.stderr[-2000:]
  return r.stdout


def test_agent_package_imports_without_the_simulator():
  out = _imports_without(
    ('mujoco', 'dm_control', 'crawler_env', 'pipeline', 'baselines', 'rundir'),
    'import pkgutil, importlib, agent\n'
    'mods = [m.name for m in pkgutil.iter_modules(agent.__path__)]\n'
    'for m in mods:\n'
    '  importlib.import_module("agent." + m)\n'
    'print(sorted(mods))\n',
  )
  for m in ('agent', 'ac_worker', 'behavior', 'config', 'ground', 'nets', 'replay', 'world_model'):
    assert f"'{m}'" in out


def test_run_directory_io_knows_neither_world_nor_learner():
  out = _imports_without(
    ('mujoco', 'dm_control', 'crawler_env', 'agent', 'pipeline', 'baselines'),
    'import rundir\nprint(rundir.CHECKPOINT, rundir.LAYOUT)\n',
  )
  assert out.split() == ['checkpoint.pt', str(rundir.LAYOUT)]


def test_a_directory_holding_a_run_is_refused_unless_overwritten(tmp_path):
  """A new run into a finished one names --resume and --overwrite and changes nothing; overwrite empties it."""
  from pipeline.trainer import train

  run = tmp_path / 'run'
  run.mkdir()
  (run / rundir.CONFIG).write_text('{}')
  (run / rundir.METRICS).write_text('step\n1\n')
  (run / 'gait.mp4').write_bytes(b'old')
  with pytest.raises(
    rundir.RunError, match=r'already holds a run: --resume .* goes on with it, --overwrite replaces it'
  ):
    train(logdir=str(run), preset='smoke')
  assert (run / rundir.METRICS).read_text() == 'step\n1\n' and (run / 'gait.mp4').exists()
  with rundir.claim(str(run), new=True, overwrite=True):
    assert sorted(os.listdir(run)) == [rundir.LOCK]
  with rundir.claim(str(run), new=True):  # an empty directory, or a new one, is free to use
    pass
  with pytest.raises(rundir.RunError, match='is not a run directory'):
    rundir.claim(str(tmp_path / 'none'), new=False)


def test_a_directory_in_use_is_refused_and_a_killed_run_leaves_no_stuck_lock(tmp_path):
  import signal
  import subprocess
  import sys

  run = str(tmp_path / 'run')
  hold = f'import rundir, time; c = rundir.claim({run!r}, new=True); print("held", flush=True); time.sleep(60)'
  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  proc = subprocess.Popen([sys.executable, '-c', hold], cwd=root, stdout=subprocess.PIPE, text=True)
  try:
    assert proc.stdout.readline().strip() == 'held'
    with pytest.raises(rundir.RunError, match='is in use by another process'):
      rundir.claim(run, new=True)
  finally:
    proc.send_signal(signal.SIGKILL)
    proc.wait()
  with rundir.claim(run, new=True):  # the kernel let go of the dead process's lock
    pass
