"""The schedule limit: a receding-horizon search whose schedule replays exactly through AgentView."""

import json
import os
import subprocess
import sys
import tempfile

import numpy as np
import pytest

import crawler_env
from baselines import limit, oracle
from crawler_env.agent_view import AgentView, WorldConfig

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = dict(candidates=16, rounds=2, oracle_evals=24)


def replay_time(result, world):
  """Time to goal of the schedule fed open loop to a fresh AgentView (clean sensors), or None."""
  view = AgentView(world, seed=0, sensor_noise=False)
  view.reset()
  for a in result['schedule']:
    _, _, done, success = view.step(np.asarray(a))
    if done:
      return view.physics.data.time if success else None
  return None


@pytest.mark.parametrize('repeat,phase', [(10, 'continuous'), (5, 'absolute')])
def test_schedule_replays_to_the_control_step_and_beats_the_fixed_gait(repeat, phase):
  out = limit.search(None, action_repeat=repeat, gait_phase=phase, **SMALL)
  t = out['time_to_goal_s']
  assert t is not None and out['source'] == 'search'
  assert replay_time(out, WorldConfig(action_repeat=repeat, gait_phase=phase)) == pytest.approx(t, abs=1e-9)
  assert len(out['schedule']) == int(np.ceil(round(t / 0.01) / repeat))
  o = oracle.reference(None, 24)['time_to_goal_s']
  assert t <= o and t < 0.6 * o  # re-picking every agent step is worth much more than any fixed gait
  ep = limit.replay(out)
  assert ep.success and ep.trace.t[-1] == pytest.approx(t) and len(ep.gaits) == len(out['schedule'])
  assert ep.summary['time_to_goal_s'] == pytest.approx(t) and ep.summary['limit_ratio'] == pytest.approx(1.0)


def test_never_slower_than_the_oracle_on_a_hard_body():
  xml = crawler_env.variants()['sticky_ground']
  out = limit.search(xml, **SMALL)
  o = oracle.reference(xml, 24)['time_to_goal_s']
  assert out['time_to_goal_s'] is not None and (o is None or out['time_to_goal_s'] <= o)
  assert replay_time(out, WorldConfig(xml=xml)) == pytest.approx(out['time_to_goal_s'], abs=1e-9)


def test_a_body_nothing_can_move_reports_none_with_the_distance():
  out = limit.search(
    None, candidates=8, rounds=1, oracle_evals=0, time_limit=1.0, numerics=dict(gait_bounds=(0.02, 40.0))
  )
  assert out['time_to_goal_s'] is None and 0 <= abs(out['distance_m']) < 0.05
  assert len(out['schedule']) == 10  # every agent step of the 1 s searched


def test_cli_writes_the_schedule_and_names_a_broken_body(tmp_path):
  out = tmp_path / 'sched.json'
  r = subprocess.run(
    [
      sys.executable,
      '-m',
      'baselines.limit',
      '--candidates',
      '16',
      '--rounds',
      '2',
      '--oracle-evals',
      '24',
      '--restarts',
      '1',
      '--polish-evals',
      '40',
      '--out',
      str(out),
      '--logdir',
      str(tmp_path / 'run'),
    ],
    cwd=ROOT,
    capture_output=True,
    text=True,
    timeout=300,
  )
  assert r.returncode == 0, r.stderr[-2000:]
  d = json.loads(out.read_text())
  assert 'schedule limit' in r.stdout and f'{d["time_to_goal_s"]:.2f} s' in r.stdout
  assert [s['name'] for s in d['searches']][
    -1
  ] == 'whole-schedule polish of the best' and 'receding seed 0: ' in r.stdout
  ev = json.loads((tmp_path / 'run' / 'eval.json').read_text())
  assert ev['method'] == 'limit' and ev['time_to_goal_s'] == pytest.approx(d['time_to_goal_s'], abs=1e-9)
  assert ev['limit_ratio'] == pytest.approx(1.0)
  bad = tmp_path / 'bad.xml'
  bad.write_text('<mujoco><worldbody/></mujoco>')
  r = subprocess.run(
    [sys.executable, '-m', 'baselines.limit', '--xml', str(bad)], cwd=ROOT, capture_output=True, text=True, timeout=60
  )
  assert r.returncode != 0 and 'missing body named "base"' in r.stderr and 'Traceback' not in r.stderr


def test_the_cache_reads_the_users_entry_then_the_shipped_one_then_computes(tmp_path, monkeypatch):
  from baselines import cache

  monkeypatch.setenv('CRAWLER_CACHE', str(tmp_path / 'user'))
  monkeypatch.setattr(cache, 'SHIPPED_DIR', str(tmp_path / 'shipped'))
  calls = []

  def compute(v):
    return lambda: calls.append(v) or dict(v=v)

  assert cache.cached('limit', 'k', compute(1)) == dict(v=1) and calls == [1]
  assert cache.cached('limit', 'k', compute(2)) == dict(v=1) and calls == [1]  # the user's entry
  cache.ship('limit', 'k', 'assets/x.xml')
  os.remove(tmp_path / 'user' / 'limit' / 'k.json')
  assert cache.cached('limit', 'k', compute(3)) == dict(v=1, xml='assets/x.xml') and calls == [1]
  assert cache.ship('limit', 'k', 'assets/x.xml') == dict(v=1, xml='assets/x.xml')  # shipped already: kept
  assert cache.lookup('limit', 'other') is None
  with pytest.raises(FileNotFoundError, match='no cached limit entry other'):
    cache.ship('limit', 'other', 'assets/x.xml')
  (tmp_path / 'shipped' / 'limit' / 'k.json').write_text('{broken')
  assert cache.cached('limit', 'k', compute(4)) == dict(v=4) and calls == [1, 4]


def test_cache_keys_are_the_entries_a_run_reads(monkeypatch):
  from baselines import cache
  from pipeline import references
  from pipeline.config import make_config

  read = []
  monkeypatch.setattr(cache, 'cached', lambda kind, key, compute: read.append((kind, key)) or dict(time_to_goal_s=1.0))
  for preset, xml in (('cpu', 'assets/variants/stiff_body.xml'), ('literal', '')):
    cfg = make_config(preset, [f'xml={xml}'])
    read.clear()
    refs = references.for_run(cfg)
    assert read == references.cache_keys(cfg) and [k for k, _ in read] == ['oracle', 'limit'] and refs.limit_s == 1.0


def test_every_shipped_body_ships_its_references_and_each_replays_to_its_time():
  from baselines import cache
  from bench.common import shipped_bodies
  from pipeline.config import make_config
  from pipeline.references import cache_keys

  for name, xml in shipped_bodies().items():
    cfg = make_config('cpu', [f'xml={xml}'])
    for kind, key in cache_keys(cfg):
      path = os.path.join(cache.SHIPPED_DIR, kind, key + '.json')
      assert os.path.isfile(path), f'{name} has no shipped {kind}: run python benchmarks/references.py'
      with open(path) as f:
        out = json.load(f)
      t = out['time_to_goal_s']
      if kind == 'limit':
        assert replay_time(out, WorldConfig(xml=xml)) == pytest.approx(t, abs=1e-9), name
      else:
        assert oracle.episode(xml, out['gait_params_first'])['time_to_goal_s'] == pytest.approx(t, abs=1e-9), name


def test_the_tests_never_use_the_users_cache():
  from baselines import cache

  home = os.path.join(os.path.expanduser('~'), '.cache', 'soft-crawler')
  assert os.path.realpath(cache.cache_dir()).startswith(os.path.realpath(tempfile.gettempdir()))
  assert not os.path.realpath(cache.cache_dir()).startswith(os.path.realpath(home))


def test_the_polish_never_slows_a_schedule_and_replays_exactly():
  r = limit.reference()  # the shipped default-body limit
  p = limit.polish(r, evals=120)
  assert p['time_to_goal_s'] <= r['time_to_goal_s'] and p['polish_evals'] >= 120
  assert limit.replay(p).summary['time_to_goal_s'] == pytest.approx(p['time_to_goal_s'], abs=1e-9)
  assert limit.polish(dict(r, time_to_goal_s=None))['time_to_goal_s'] is None  # nothing to start from


def test_the_strong_limit_states_each_search_and_keeps_the_repeat_10_schedule_at_repeat_1():
  small = dict(candidates=8, rounds=1, oracle_evals=0, restarts=1, polish_evals=40, time_limit=3.0)
  out = limit.strong(None, 1, 'absolute', **small)
  names = [s['name'] for s in out['searches']]
  assert names == [
    'receding seed 0',
    'receding, terminal value',
    'repeat-10 schedule replayed',
    'whole-schedule polish of the best',
  ]
  times = {s['name']: s['time_to_goal_s'] for s in out['searches']}
  assert out['time_to_goal_s'] == min(t for t in times.values() if t is not None)
  r10 = limit.search(None, 10, 'absolute', candidates=16, rounds=1, oracle_evals=0, time_limit=3.0)
  assert times['repeat-10 schedule replayed'] == r10['time_to_goal_s']  # replayed exactly at repeat 1
  assert out['time_to_goal_s'] <= r10['time_to_goal_s']
  world = WorldConfig(action_repeat=1, gait_phase='absolute')
  assert limit.replay(out, world).summary['time_to_goal_s'] == pytest.approx(out['time_to_goal_s'], abs=1e-9)


def test_a_cache_key_names_the_search_code(monkeypatch):
  key, okey = limit.reference_key(), oracle.body_key(oracle.rollout.physics_for(None), 600, 0)
  assert key.endswith('-v' + limit.search_code()) and okey.endswith('-c' + oracle.search_code())

  def other_search(*a, **k):  # another search: its entries must not be the old one's
    return None

  monkeypatch.setattr(oracle, 'search', other_search)
  assert oracle.body_key(oracle.rollout.physics_for(None), 600, 0) != okey
  assert limit.reference_key() != key  # the limit rests on the oracle's code too


def test_the_limits_table_marks_a_check_more_than_2_percent_faster_as_missed(tmp_path):
  from benchmark_scripts import load

  limits = load('limits')

  def rec(body, strong, check):
    return dict(
      body=body,
      action_repeat=10,
      gait_phase='continuous',
      yardstick_s=1.40,
      budgets=[dict(candidates=c, time_to_goal_s=t) for c, t in zip(limits.BUDGETS, (1.5, 1.4, 1.38))],
      strong_s=strong,
      searches=[
        dict(name='receding seed 0', time_to_goal_s=1.37),
        dict(name='receding seed 1', time_to_goal_s=None),
        dict(name='whole-schedule polish of the best', time_to_goal_s=strong),
      ],
      check_s=check,
      check_over_strong=check / strong,
      trial_s=100.0,
    )

  page = limits.table([rec('stiff_body', 1.30, 1.25), rec('default', 1.30, 1.28)], ['--bodies', 'default'])
  rows = {r.split('|')[1].strip(): r for r in page.splitlines() if r.startswith('| ') and not r.startswith('| body')}
  assert list(rows) == ['default', 'stiff_body']  # the shipped bodies' order
  assert '0.985 (met)' in rows['default'] and '0.962 (**missed**)' in rows['stiff_body']
  assert '| 1.50 / 1.40 / 1.38 | 1.37 |' in rows['default'] and '| 0.929 |' in rows['default']  # 1.30 / 1.40
  assert limits.plan(['default', 'stiff_body'], ['k10-continuous', 'k1-absolute']) == [
    ('default', 'k10-continuous'),
    ('stiff_body', 'k10-continuous'),
    ('default', 'k1-absolute'),
  ]
  with pytest.raises(SystemExit, match='k10-continuous or k1-absolute'):
    limits.interface('k0-sideways')


def test_the_limit_a_run_reads_is_the_best_of_its_stated_searches_and_is_cached():
  budgets = dict(oracle_evals=24, restarts=1, polish_evals=40, candidates=8, rounds=1)
  assert limit.reference(None, 10, 'continuous', compute=False, **budgets) is None  # nothing stored: no search
  r = limit.reference(None, 10, 'continuous', **budgets)
  names = [s['name'] for s in r['searches']]
  assert names == ['receding seed 0', 'receding, terminal value', 'whole-schedule polish of the best']
  assert r['time_to_goal_s'] == min(s['time_to_goal_s'] for s in r['searches'] if s['time_to_goal_s'] is not None)
  assert (
    r['time_to_goal_s']
    <= limit.search(None, 10, 'continuous', candidates=16, rounds=1, oracle_evals=24)['time_to_goal_s']
  )
  assert replay_time(r, WorldConfig()) == pytest.approx(r['time_to_goal_s'], abs=1e-9)
  assert limit.reference(None, 10, 'continuous', compute=False, **budgets) == r  # read back, not searched again
  assert limit.reference(None, 10, 'continuous', compute=False, **dict(budgets, restarts=2)) is None  # another key


def test_a_learners_faster_schedule_is_folded_into_the_limit_and_a_slower_one_is_not(tmp_path, monkeypatch):
  from baselines import cache

  good = limit.reference()  # the shipped default-body limit, 1.29 s
  o = oracle.reference(None, 600)['gait_params_first']  # the shipped speed oracle's fixed gait, 3.69 s
  monkeypatch.setenv('CRAWLER_CACHE', str(tmp_path / 'user'))
  monkeypatch.setattr(cache, 'SHIPPED_DIR', str(tmp_path / 'shipped'))
  cache.keep('limit', limit.reference_key(), dict(good, time_to_goal_s=2.0))  # a search that found 2.0 s
  assert limit.reference(compute=False)['time_to_goal_s'] == 2.0  # nothing kept yet

  assert limit.learn(None, 10, 'continuous', good['schedule'], 'run-a') == good['time_to_goal_s']
  sim = limit.Sim(limit.rollout.physics_for(None))
  fixed = limit.gait.to_unit(np.array(o), sim.low, sim.high)
  assert limit.learn(None, 10, 'continuous', [fixed] * 60, 'run-b', shipped=True) == pytest.approx(3.69)
  d = len(fixed)
  assert limit.learn(None, 10, 'continuous', np.zeros((30, d)), 'run-c') is None  # never arrives: not kept
  (tmp_path / 'user' / 'learned' / f'{limit.learned_key(None, 10, "continuous")}--run-d.json').write_text('{')
  with pytest.warns(UserWarning, match='run-d.json: not a readable JSON entry'):
    r = limit.reference(compute=False)
  assert r['time_to_goal_s'] == good['time_to_goal_s'] and r['source'] == 'learner' and r['learner'] == 'run-a'
  assert r['searches'][-1] == dict(name="learners' schedules (2)", time_to_goal_s=good['time_to_goal_s'])
  assert replay_time(r, WorldConfig()) == pytest.approx(good['time_to_goal_s'], abs=1e-9)
  assert len(r['schedule']) == round(good['time_to_goal_s'] / 0.1)
  assert cache.entries('learned', limit.learned_key(None, 5, 'continuous')) == {}  # another interface's own

  cache.keep('limit', limit.reference_key(), dict(good, time_to_goal_s=1.0))  # a search faster than any kept
  r = limit.reference(compute=False)
  assert r['time_to_goal_s'] == 1.0 and r['source'] == good['source']
  assert r['searches'][-1]['time_to_goal_s'] == good['time_to_goal_s']  # stated, not taken


def test_every_kept_learner_schedule_replays_to_its_time_and_bounds_its_bodys_limit():
  from baselines import cache
  from bench.common import shipped_bodies

  folder = os.path.join(cache.SHIPPED_DIR, limit.LEARNED)
  kept = sorted(os.listdir(folder))
  assert kept, 'benchmarks/learned.py keeps the sticky_ground schedules that beat the searches'
  bodies = {limit.learned_key(xml or None, 10, 'continuous'): xml for xml in shipped_bodies().values()}
  for f in kept:
    prefix = f.split('--')[0]
    assert prefix in bodies, f'{f}: no shipped body at repeat 10 has that compiled model'
    with open(os.path.join(folder, f)) as fh:
      entry = json.load(fh)
    world = WorldConfig(xml=bodies[prefix])
    assert replay_time(entry, world) == pytest.approx(entry['time_to_goal_s'], abs=1e-9), f
    assert limit.reference(bodies[prefix] or None, compute=False)['time_to_goal_s'] <= entry['time_to_goal_s']
