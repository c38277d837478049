"""Oracle search, the sweep runner and compare.py's quick mode."""

import json
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

import crawler_env
from baselines import oracle
from bench.runner import Trial, python, run_trials
from crawler_env import gait

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_oracle_episode_matches_the_env_and_search_beats_the_start():
  easy = crawler_env.variants()['easy_grip']  # the body before calibration: this gait took 1.47 s
  r = oracle.episode(easy, np.array([0, 1, 0, 0, 0, 20.0]), time_limit=5.0)
  assert r['reached_goal'] and r['time_to_goal_s'] == pytest.approx(1.47, abs=1e-9)
  low, high = crawler_env.load(easy).action_spec().minimum, crawler_env.load(easy).action_spec().maximum
  start = oracle.episode(easy, gait.from_unit(np.zeros(6), low, high))['time_to_goal_s']
  out = oracle.search(easy, evals=36, seed=0, restarts=1)
  assert out['reached_goal'] and out['time_to_goal_s'] < start
  assert np.all(np.array(out['gait_params_first']) >= low) and np.all(np.array(out['gait_params_first']) <= high)


def _trials(tmp_path):
  ok = Trial(
    'ok',
    str(tmp_path / 'ok'),
    python('-c', "import json, sys; json.dump({'x': 1}, open(sys.argv[1], 'w'))", '{run}/eval.json'),
  )
  bad = Trial('bad', str(tmp_path / 'bad'), python('-c', 'raise SystemExit("boom")'))
  done_dir = tmp_path / 'done'
  done_dir.mkdir(exist_ok=True)
  (done_dir / 'eval.json').write_text('{}')
  done = Trial('done', str(done_dir), python('-c', 'raise SystemExit(3)'))
  return [bad, ok, done]


def test_ray_trials_land_as_they_end(tmp_path):
  import ray

  from bench.runner import EXCLUDES, iter_trials

  # A local Ray holding one GPU (declared: this machine has none) lends it to the trial that asks for a share.
  ray.init(
    num_gpus=1, include_dashboard=False, log_to_driver=False, runtime_env=dict(working_dir=ROOT, excludes=EXCLUDES)
  )
  write = (
    'import json, os, sys, time; time.sleep(float(sys.argv[2]));'
    " json.dump({'cuda': os.environ.get('CUDA_VISIBLE_DEVICES')}, open(sys.argv[1], 'w'))"
  )
  slow = Trial('slow', str(tmp_path / 'slow'), python('-c', write, '{run}/eval.json', '6'))
  fast = Trial('fast', str(tmp_path / 'fast'), python('-c', write, '{run}/eval.json', '0'), gpus=0.5)
  try:
    it = iter_trials([slow, fast], engine='ray', cpus_per_trial=1, cwd=ROOT)
    first = next(it)
    assert first[:2] == ('fast', 'ok') and fast.finished() and not slow.finished()  # landed, the other still runs
    assert [x[:2] for x in it] == [('slow', 'ok')] and slow.finished()
  finally:
    ray.shutdown()
  assert json.load(open(tmp_path / 'fast' / 'eval.json'))['cuda'] == '0'
  assert json.load(open(tmp_path / 'slow' / 'eval.json'))['cuda'] in (None, '')
  # The driver timed each trial from start to end on its node.
  assert json.load(open(tmp_path / 'slow' / 'trial.json'))['seconds'] == pytest.approx(6.0, abs=3.0)
  assert json.load(open(tmp_path / 'fast' / 'trial.json'))['seconds'] < 3.0


@pytest.mark.parametrize('engine', ['serial', 'ray'])
def test_sweep_reports_failures_runs_the_rest_and_skips_finished(tmp_path, engine):
  out = {
    name: (status, detail)
    for name, status, detail in run_trials(_trials(tmp_path), engine=engine, cpus_per_trial=1, cwd=ROOT)
  }
  assert out['bad'][0] == 'failed' and 'boom' in out['bad'][1]
  assert out['ok'][0] == 'ok' and json.load(open(tmp_path / 'ok' / 'eval.json')) == {'x': 1}
  assert out['done'][0] == 'skipped'
  # The driver names the commit it started the trial from (a record carries it).
  from bench.runner import code_version

  assert json.load(open(tmp_path / 'ok' / 'trial.json'))['code'] == code_version() is not None
  again = {name: status for name, status, _ in run_trials(_trials(tmp_path)[1:2], engine='serial', cwd=ROOT)}
  assert again == {'ok': 'skipped'}
  if engine == 'ray':
    import ray

    ray.shutdown()


def test_a_resumable_trial_goes_on_from_what_its_stopped_run_left(tmp_path):
  import fcntl

  from bench.runner import scratch

  # The command counts its runs in its run directory and stops (fails) on its first.
  count = (
    "import json, os, sys; p = os.path.join(sys.argv[1], 'n');"
    " n = int(open(p).read()) + 1 if os.path.exists(p) else 1; open(p, 'w').write(str(n));"
    " n < 2 and sys.exit('stopped'); json.dump({'runs': n}, open(os.path.join(sys.argv[1], 'eval.json'), 'w'))"
  )
  trial = lambda name, resumable: Trial(name, str(tmp_path / name), python('-c', count, '{run}'), resumable=resumable)
  run = lambda t: [s for _, s, _ in run_trials([t], engine='serial', cpus_per_trial=1, cwd=ROOT)]
  assert run(trial('r', True)) == ['failed'] and (tmp_path / 'r' / 'partial' / 'n').read_text() == '1'
  # While another process runs in the folder (a comparison still going), the trial is left to it.
  with open(tmp_path / 'r' / 'partial' / '.lock', 'w') as held:
    fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
    ((_, status, detail),) = run_trials([trial('r', True)], engine='serial', cpus_per_trial=1, cwd=ROOT)
  assert status == 'failed' and 'another process is running this trial' in detail
  assert (tmp_path / 'r' / 'partial' / 'n').read_text() == '1' and len(
    json.load(open(tmp_path / 'r' / 'partial' / 'runs.json'))
  ) == 1
  # A run before these that a stop killed: it never wrote its end; its log's last line came 40 s in and the
  # last file it wrote (a checkpoint in a subfolder) 70 s in; the log's line 10 s in is the earlier run's.
  part = tmp_path / 'r' / 'partial'
  runs = json.load(open(part / 'runs.json'))
  (a, b), log, ckpt = runs[0], part / 'trial.log', part / 'logs' / 'ckpt'
  json.dump([[a - 200.0, None], [a - 100.0, None], [a, b]], open(part / 'runs.json', 'w'))
  os.makedirs(ckpt.parent)
  ckpt.write_text('')
  os.utime(ckpt, (a - 30.0, a - 30.0))
  os.utime(log, (a - 60.0, a - 60.0))
  (part / 'early').write_text('')
  os.utime(part / 'early', (a - 190.0, a - 190.0))
  assert run(trial('r', True)) == ['ok'] and json.load(open(tmp_path / 'r' / 'eval.json')) == {'runs': 2}
  # trial.json counts every run: 10 s and 70 s killed, then the two that ended (well under a second each).
  assert json.load(open(tmp_path / 'r' / 'trial.json'))['seconds'] == pytest.approx(10.0 + 70.0 + (b - a), abs=1.0)
  assert not (tmp_path / 'r' / 'partial').exists()  # landed: what it left is gone
  assert run(trial('t', False)) == run(trial('t', False)) == ['failed']  # another trial starts afresh each time
  # Ray runs it in the same folder on this machine; a cluster's node is anyone's, so there it starts afresh.
  assert scratch(trial('r', True)) == str(tmp_path / 'r' / 'partial') and scratch(trial('r', True), local=False) is None
  assert scratch(trial('t', False)) is None


def test_compare_quick_writes_the_table(tmp_path):
  out_md = tmp_path / 'table.md'
  # On Ray: two trials side by side, one core each, as the comparison runs.
  r = subprocess.run(
    [
      sys.executable,
      os.path.join(ROOT, 'benchmarks', 'compare.py'),
      '--quick',
      '--engine',
      'ray',
      '--root',
      str(tmp_path / 'runs'),
      '--out',
      str(out_md),
    ],
    cwd=ROOT,
    capture_output=True,
    text=True,
    timeout=900,
  )
  assert r.returncode == 0, r.stderr[-2000:]
  text = out_md.read_text()
  for method in ('limit', 'oracle', 'centre', 'random', 'agent', 'zeroshot', 'adapt', 'sac', 'ppo'):
    assert f'| {method} |' in text, method
  assert '| / limit |' in text and ROOT not in text
  assert 'failed' not in r.stdout, r.stdout
  rows = json.load(open(tmp_path / 'table.json'))
  assert {(x['method'], x['body']) for x in rows} >= {('agent', 'default'), ('adapt', 'soft_body')}
  oracle_row = next(x for x in rows if x['method'] == 'oracle' and x['body'] == 'default')
  assert oracle_row['oracle_ratio'] == 1.0 and oracle_row['seeds_reaching'] == 1
  limit_row = next(x for x in rows if x['method'] == 'limit' and x['body'] == 'default')
  assert limit_row['limit_ratio'] == 1.0 and oracle_row['limit_ratio'] > 1.5  # the schedule beats any fixed gait
  centre = next(x for x in rows if x['method'] == 'centre' and x['body'] == 'default')
  assert centre['time_to_goal_s'] is None or centre['oracle_ratio'] > 1.25  # the calibrated centre is slow
  assert os.path.isfile(tmp_path / 'figures' / 'compare-equal' / 'eval_time_default.png')
  # A fresh clone has the records but no run directories: only trials whose record is unusable run again.
  records = tmp_path / 'records'
  shutil.copytree(tmp_path / 'runs' / 'records', records)
  bodies_named = {json.loads(f.read_text())['eval'].get('xml') for f in records.glob('*.json')} - {None, 'default'}
  assert bodies_named and all(x.startswith('assets/') for x in bodies_named), bodies_named  # no worker's paths
  assert all(json.loads(f.read_text())['trial_s'] > 0 for f in records.glob('*.json'))  # the driver timed each
  assert all(re.fullmatch(r'[0-9a-f]{40}\+?', json.loads(f.read_text())['code']) for f in records.glob('*.json'))
  assert 'Trial time: ' in text and ' min two side by side' in text
  (records / 'centre__default.json').write_text('{"name": "centre/def')
  rec = json.loads((records / 'oracle__default.json').read_text())
  rec['key']['cmd'] = rec['key']['cmd'].replace('--evals 24', '--evals 25')
  (records / 'oracle__default.json').write_text(json.dumps(rec))
  r = subprocess.run(
    [
      sys.executable,
      os.path.join(ROOT, 'benchmarks', 'compare.py'),
      '--quick',
      '--engine',
      'serial',
      '--root',
      str(tmp_path / 'fresh'),
      '--records',
      str(records),
      '--out',
      str(out_md),
    ],
    cwd=ROOT,
    capture_output=True,
    text=True,
    timeout=600,
  )
  assert r.returncode == 0, r.stderr[-2000:]
  ran = sorted(line.split()[1].rstrip(':') for line in r.stdout.splitlines() if line.startswith('ok '))
  assert ran == ['centre/default', 'oracle/default'], r.stdout
  assert 'centre/default: ' in r.stdout and 'truncated or not a record' in r.stdout
  assert 'oracle/default: made with another preset, budget or body; rerunning' in r.stdout
  assert json.load(open(tmp_path / 'table.json')) == rows  # the same table from the records
  # --table-only runs nothing: the table of a comparison in progress names what is still to run.
  (records / 'ppo__default__0.json').unlink()
  r = subprocess.run(
    [
      sys.executable,
      os.path.join(ROOT, 'benchmarks', 'compare.py'),
      '--quick',
      '--engine',
      'serial',
      '--root',
      str(tmp_path / 'fresh'),
      '--records',
      str(records),
      '--out',
      str(out_md),
      '--table-only',
    ],
    cwd=ROOT,
    capture_output=True,
    text=True,
    timeout=300,
  )
  assert r.returncode == 0, r.stderr[-2000:]
  assert 'missing: ppo/default/0' in r.stdout and '\nok ' not in r.stdout
  assert 'Trials still to run: ppo/default/0.' in out_md.read_text() and '| ppo |' not in out_md.read_text()
  # A part of the comparison (one method on one body, its record reused) still writes the whole page.
  part = ['--methods', 'limit', '--bodies', 'soft_body']
  r = subprocess.run(
    [sys.executable, os.path.join(ROOT, 'benchmarks', 'compare.py'), '--quick', '--engine', 'serial', '--root',
     str(tmp_path / 'fresh'), '--records', str(records), '--out', str(out_md), *part],
    cwd=ROOT, capture_output=True, text=True, timeout=300,
  )  # fmt: skip
  assert r.returncode == 0, r.stderr[-2000:]
  assert '\nok ' not in r.stdout and 'reused' in r.stdout, r.stdout
  text = out_md.read_text()
  made_by = text.split('`')[1]
  assert made_by.endswith('--table-only') and '--methods' not in made_by and '--bodies' not in made_by, made_by
  assert (
    'Trials still to run: ppo/default/0.' in text and '| agent | default |' in text and '| adapt | soft_body |' in text
  )


def test_a_part_run_with_fewer_seeds_writes_the_page_of_every_seed():
  import argparse

  from benchmark_scripts import load

  plan, table_argv, whole = load('compare').plan, load('compare').table_argv, load('compare').whole

  a = argparse.Namespace(
    quick=False, iterations=0, root='/r', methods='agent,adapt', bodies='default,stiff_body', seeds=3,
    variant_seeds=2, peer_records=os.path.join(ROOT, 'docs', 'results', 'peers'),
  )  # fmt: skip
  names = lambda ns: {t.name for t in plan(ns)[0] + plan(ns)[1]}
  assert 'agent/default/2' in names(a) and 'agent/default/3' not in names(a) and 'agent/stiff_body/2' not in names(a)
  w = whole(a)
  assert (w.methods, w.bodies, w.seeds, w.variant_seeds) == (None, None, 5, 3)
  assert {'agent/default/4', 'agent/stiff_body/2', 'adapt/sticky_ground/2', 'sac/default/4'} <= names(w)
  part = ['--root', 'r', '--methods', 'agent', '--seeds', '3', '--variant-seeds=2', '--engine', 'serial']
  assert table_argv(part) == ['--root', 'r', '--table-only']
  # Without --methods or --bodies, --seeds names the comparison itself, and --table-only keeps it.
  whole_run = ['--seeds', '3', '--table-only']
  assert table_argv(whole_run, part=False) == whole_run
  assert whole(argparse.Namespace(**dict(vars(a), quick=True))).seeds == 1


def test_commands_in_docs_are_relative_to_the_repository():
  from bench.common import command

  inside = os.path.join(ROOT, 'runs', 'compare')
  assert (
    command('benchmarks/compare.py', ['--root', inside, f'--out={ROOT}/docs/x.md', '--seeds', '3'])
    == 'python benchmarks/compare.py --root runs/compare --out=docs/x.md --seeds 3'
  )
  assert command('b.py', ['--root', '/elsewhere/runs']) == 'python b.py --root /elsewhere/runs'


def test_a_record_key_follows_what_the_preset_resolves_to(monkeypatch):
  from bench.records import same_work, trial_key
  from bench.runner import Trial, python
  from pipeline import config

  trial = Trial(
    'agent/default/0',
    '/tmp/x',
    python('train.py', '--logdir', '{run}', '--xml', 'assets/crawler.xml', '--preset', 'smoke', 'eval_every=1'),
  )
  before = trial_key(trial)
  assert before['config'] == config.make_config('smoke', ['eval_every=1']).flat() and before == trial_key(trial)
  monkeypatch.setitem(config.PRESETS, 'smoke', dict(config.PRESETS['smoke'], iterations=5))
  after = trial_key(trial)
  assert after['cmd'] == before['cmd'] and after['config']['iterations'] == 5 and not same_work(before, after)


def test_a_record_resolves_by_its_stored_config_not_a_presets_name():
  """A record names the config it ran; a trial spelled by another preset and overrides that resolves to the same
  config is the same work. A stored config from before a field was removed or renamed into a group still
  resolves where the removed field is at the value the code now computes with, and not where it ran an idea
  since removed."""
  from bench.records import same_work, trial_key
  from bench.runner import Trial, python
  from pipeline.config import make_config

  key = lambda preset, *extra: trial_key(
    Trial('agent/default/0', '/tmp/x', python('train.py', '--xml', 'assets/crawler.xml', '--preset', preset, *extra))
  )
  family = key('family', 'iterations=120')
  spelled = key(
    'cpu', 'bodies=x.json', 'ground.on=false', 'train_goal=0.5', 'iterations=120', 'body_id=1', 'teacher_episodes=0.25'
  )
  assert same_work(family, spelled)  # the family preset is the cpu preset with these fields
  assert not same_work(family, key('family', 'iterations=121'))
  assert not same_work(family, dict(family, cmd=family['cmd'] + ' --seed 1'))  # another seed, another trial
  # A record made before version 1.0: the old flat fields, the removed switches at their off values.
  old = {k: v for k, v in make_config('cpu').flat().items() if not k.startswith('ground.')}
  old.update(ground=False, position_gain=0.0, fused=True, compile=False, imitate=0.0, act='actor', recurrent_in=100)
  now = key('cpu', 'ground.on=false')  # those records are the plain model's
  assert same_work(dict(now, config=old), now)
  assert not same_work(dict(now, config=dict(old, imitate=1.0)), now)  # it ran the imitation term
  assert not same_work(dict(now, config=dict(old, recurrent_in=64)), now)  # a GRU input the code no longer has
  grounded = key('cpu', 'ground.on=true')
  assert same_work(grounded, key('cpu'))  # the cpu preset's model is the grounded one
  group = grounded['config']
  assert 'ground.form' not in group and 'ground.f2_scale' not in group
  # A group stored while the filter form was beside today's (ground.form) is today's where it says light,
  # whatever its unused F2 scale; the filter's is an idea the code no longer has.
  light = dict(group, **{'ground.form': 'light', 'ground.f2_scale': 100.0})
  assert same_work(dict(grounded, config=light), grounded)
  assert not same_work(dict(grounded, config=dict(light, **{'ground.form': 'filter'})), grounded)
  # A group from before ground.form, or the old flat fields, ran the filter.
  assert not same_work(dict(grounded, config=dict(group, **{'ground.f2_scale': 100.0})), grounded)
  flat = dict(old, ground=True, model_input='force', position_gain=0.1, start_offsets=True, start_steps=1)
  flat.update(imu_physics=1.0, imu_form='newton', imu_spring=100.0, strain_unit=0.0, f2_scale=100.0)
  assert not same_work(dict(grounded, config=flat), grounded)
  # With the block off, its fields mean nothing, the filter's included.
  plain = key('cpu', 'ground.on=false')
  off = dict(plain['config'], **{'ground.form': 'filter', 'ground.f2_scale': 1.0, 'ground.position_gain': 0.5})
  assert same_work(dict(plain, config=off), plain)
  assert not same_work(dict(grounded, config=dict(group, **{'ground.position_gain': 0.0})), grounded)


def test_wall_benchmark_runs_live_under_their_resolved_config(monkeypatch):
  from benchmark_scripts import load

  from pipeline import config

  config_hash = load('learning').config_hash
  a = config_hash('smoke', [])
  assert a == config_hash('smoke', []) and a != config_hash('smoke', ['entropy=0.001'])
  monkeypatch.setitem(config.PRESETS, 'smoke', dict(config.PRESETS['smoke'], iterations=5))
  assert config_hash('smoke', []) != a


def test_throughput_times_the_force_fed_step_and_its_parts():
  from benchmark_scripts import load

  # The cpu preset feeds the model forces, which needs the interface's gait; the benchmark builds the agent as
  # train.py does, so it times that preset's step.
  first, rate, ms = load('learning').throughput('smoke', ['model_input=force'], 3)
  assert first > 0 and rate > 0 and ms['world_model_s'] > 0 and ms['actor_critic_s'] > 0
  assert (ms['world_model_s'] + ms['actor_critic_s']) / 1000 <= 1.0 / rate  # both parts lie inside a step


def test_a_wall_entry_carries_its_own_overrides():
  import argparse

  from benchmark_scripts import load

  learning = load('learning')
  config_hash = learning.config_hash
  a = argparse.Namespace(presets='smoke,smoke:entropy=0.001:kl=paper', seeds=2, root='/r', overrides=['iterations=3'])
  presets, trials = learning.wall_trials(a)
  assert presets == ['smoke', 'smoke:entropy=0.001:kl=paper'] and len(trials) == 4
  base, own = trials[0], trials[2]
  assert base.cmd[-2:] == ['threads=1', 'iterations=3'] and own.cmd[-3:] == [
    'iterations=3',
    'entropy=0.001',
    'kl=paper',
  ]
  assert own.run_dir == f'/r/smoke-{config_hash("smoke", ["iterations=3", "entropy=0.001", "kl=paper"])}/seed0'
  assert base.run_dir.startswith(f'/r/smoke-{config_hash("smoke", ["iterations=3"])}/') and base.run_dir != own.run_dir


def test_the_committed_comparison_is_this_codes():
  """Every trial of `python benchmarks/compare.py` at its defaults has a usable committed record but the DreamerV3
  trials still running (issue 55, one core each): a change to what a trial runs must come with its rerun."""
  import argparse

  from benchmark_scripts import load

  compare = load('compare')
  from bench.records import read_records

  a = argparse.Namespace(quick=False, root='runs/compare', seeds=5, variant_seeds=3, iterations=0, bodies=None)
  p1, p2, _ = compare.plan(a)
  recs = read_records(os.path.join(ROOT, compare.RECORDS), p1 + p2)
  missing = sorted(t.name for t in p1 + p2 if t.name not in recs)
  seeds = lambda b: range(5 if b == 'default' else 3)
  dv3 = {f'dreamerv3/{b}/{s}' for b in ('default', *compare.HARD) for s in seeds(b)}
  assert len(p1) + len(p2) == 158 and len(recs) >= 141 and set(missing) <= dv3 and 'dreamerv3/default/0' in recs


def test_a_finished_run_of_other_work_is_set_aside_not_recorded(tmp_path, capsys):
  from bench.records import read_record, run_phase, trial_key

  write = "import json, sys; json.dump({'time_to_goal_s': float(sys.argv[2])}, open(sys.argv[1], 'w'))"
  trial = lambda t: Trial(
    'random/default/0', str(tmp_path / 'run'), python('-c', write, '{run}/eval.json', t, '--xml', 'assets/crawler.xml')
  )
  # A run left by other work (here: before run directories kept their key), finished but never recorded.
  (tmp_path / 'run').mkdir()
  (tmp_path / 'run' / 'eval.json').write_text(json.dumps({'time_to_goal_s': 9.0}))
  (tmp_path / 'run' / 'trial.json').write_text(json.dumps({'seconds': 1.0}))
  recs = run_phase([trial('2.5')], str(tmp_path / 'records'), engine='serial')
  assert recs['random/default/0']['eval'] == {'time_to_goal_s': 2.5}
  assert json.load(open(tmp_path / 'run.stale0' / 'eval.json')) == {'time_to_goal_s': 9.0}
  assert 'kept as .stale0' in capsys.readouterr().out
  # The landed run names its work: with its record gone it is recorded again, not rerun.
  assert json.load(open(tmp_path / 'run' / 'trial.json'))['key'] == trial_key(trial('2.5'))
  os.remove(tmp_path / 'records' / 'random__default__0.json')
  (tmp_path / 'run' / 'eval.json').write_text(json.dumps({'time_to_goal_s': 2.0}))
  assert run_phase([trial('2.5')], str(tmp_path / 'records'), engine='serial')['random/default/0']['eval'] == {
    'time_to_goal_s': 2.0
  }
  assert not os.path.exists(tmp_path / 'run.stale1') and read_record(str(tmp_path / 'records'), trial('2.5'))


def test_a_page_says_which_records_the_code_it_stands_beside_made(tmp_path, monkeypatch):
  from bench.records import code_note

  git = lambda *a: subprocess.run(['git', *a], cwd=tmp_path, capture_output=True, text=True, check=True).stdout.strip()
  git('init', '-q')
  git('config', 'user.email', 't@t')
  git('config', 'user.name', 't')

  def commit(path, text, date):
    (tmp_path / path).parent.mkdir(exist_ok=True)
    (tmp_path / path).write_text(text)
    git('add', '.')
    env = dict(os.environ, GIT_COMMITTER_DATE=f'{date}T12:00:00', GIT_AUTHOR_DATE=f'{date}T12:00:00')
    subprocess.run(['git', 'commit', '-qm', path], cwd=tmp_path, env=env, check=True)
    return git('rev-parse', 'HEAD')

  a = commit('agent/x.py', 'a = 1\n', '2026-12-01')
  b = commit('crawler_env/y.py', 'b = 1\n', '2026-12-03')
  c = commit('agent/x.py', 'a = 2\n', '2026-12-05')  # the learner's last change
  d = commit('docs/z.md', 'words\n', '2026-12-07')  # docs only: its records are this code's
  e = commit('baselines/dreamerv3.py', 'x = 1\n', '2026-12-09')  # one peer's module: only its records change
  sb3, dv3 = (dict(cmd=f'-m baselines.{m} --logdir {{run}}') for m in ('sb3', 'dreamerv3'))
  what = "this checkout's world (`bench.records.WORLD`) and learner (the agent's `LEARNER`, a peer's own module)"
  assert code_note([dict(code=c), dict(code=d, key=sb3), dict(code=e, key=dv3)], root=tmp_path) == (
    f"Code: all 3 records were made by {what}, unchanged since each record's commit."
  )
  # A peer's record made before the agent's change (c) is still this code's; one made before the world's (b) is not.
  peers = [dict(code=b, key=sb3), dict(code=a, key=sb3)]
  recs = [dict(code=x) for x in (a, b, b, c, d, d + '+', '0' * 40)] + [{}, dict(code=d, key=dv3)] + peers
  assert code_note(recs, root=tmp_path) == (
    f"Code: 3 of 11 records were made by {what}, unchanged since each one's commit; the other 8 by code that "
    f'differs from it (last changed at {e[:7]}, 2026-12-09) and were not rerun since: 5 at commits from '
    '2026-12-01 to 2026-12-07; 1 at commits not in this history; 1 with uncommitted changes; 1 before records '
    "named their commit. Their figures are that code's."
  )
  monkeypatch.setenv('GIT_CEILING_DIRECTORIES', str(tmp_path))  # git looks no further up than the test's folder
  (tmp_path / 'plain' / 'inner').mkdir(parents=True)
  assert code_note(recs, root=tmp_path / 'plain' / 'inner') == '' and code_note([], root=tmp_path) == ''
