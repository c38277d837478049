"""Every peer of the comparison trains a few hundred env steps on the agent's gym id and is measured by the
one protocol: its selection ran on the selection seeds, its figure on the held-out ones."""

import json
import os

import numpy as np
import pytest

from crawler_env import protocol
from crawler_env.stats import median_index

SMALL = dict(eval_time_limit=1.0, final_time_limit=1.0, eval_episodes=2, select_episodes=3, final_episodes=3)


@pytest.fixture
def calls(monkeypatch):
  """Counts the protocol's selections and final evaluations, and the seeds each evaluation ran."""
  seen = dict(select=0, final=0, seeds=[])
  real_select, real_final = protocol.Selection.__call__, protocol.final

  def select(self, step):
    seen['select'] += 1
    inner = self.evaluate
    self.evaluate = lambda s: (seen['seeds'].append(list(s)), inner(s))[1]
    try:
      return real_select(self, step)
    finally:
      self.evaluate = inner

  def final(evaluate, *a, **k):
    seen['final'] += 1
    return real_final(evaluate, *a, **k)

  monkeypatch.setattr(protocol.Selection, '__call__', select)
  monkeypatch.setattr(protocol, 'final', final)
  return seen


def check(out, seen, logdir, evaluations):
  assert seen['final'] == 1 and seen['select'] == evaluations
  assert all(s[0] >= protocol.SELECT_SEED for s in seen['seeds']) and seen['seeds'][0] == [10_000, 10_001]
  assert out['seeds'] == [123, 124, 125] and out['episodes'] == 3 and len(out['all_episodes']) == 3
  at = [e['env_steps'] for e in json.load(open(os.path.join(logdir, 'progress.json')))['evaluations']]
  # Every 1,000 control steps (a 20 s episode's last agent step may hold fewer than 10 of them).
  assert at == pytest.approx([1000 * (i + 1) for i in range(evaluations)], abs=10) and out['checkpoint_env_steps'] in at
  # The summary is the held-out episodes': the distance the median one shows, the fraction that arrived.
  ep = out['all_episodes']
  assert out['distance_m'] == ep[median_index(ep)]['distance_m'] != 0.0
  assert out['reached_goal_fraction'] == np.mean([e['time_to_goal_s'] is not None for e in ep])
  assert json.load(open(os.path.join(logdir, 'eval.json')))['seeds'] == out['seeds']


@pytest.mark.parametrize('algo', ['sac', 'ppo', 'crossq', 'tqc'])
def test_an_sb3_peer_trains_and_is_measured_by_the_protocol(algo, tmp_path, calls):
  from baselines import sb3

  small = dict(learning_starts=50, batch_size=32) if algo != 'ppo' else dict(n_steps=100, batch_size=50)
  logdir = str(tmp_path / algo)
  out = sb3.train(algo, logdir, env_steps=2000, eval_every=1000, refs=(3.69, 1.33), settings=small, **SMALL)
  check(out, calls, logdir, 2)
  assert out['method'] == algo and os.path.isfile(os.path.join(logdir, sb3.BEST)) and out['grad_steps_per_s'] > 0


def test_sheeprl_dreamerv3_trains_and_is_measured_by_the_protocol(tmp_path, calls, monkeypatch):
  import shutil
  import subprocess

  from baselines import dreamerv3
  from crawler_env.crawler import ASSETS_DIR

  logdir = str(tmp_path / 'dv3')
  tiny = ['algo=dreamer_v3_XS', 'algo.learning_starts=150', 'algo.replay_ratio=0.05']
  run = lambda xml, **k: dreamerv3.train(logdir, xml, env_steps=2000, eval_every=1000, refs=(3.69, 1.33), **SMALL, **k)
  # The body is read from a copy of the repository that moves between the runs of a trial (a Ray worker's).
  os.makedirs(tmp_path / 'a')
  for f in ('crawler.xml', 'scene.xml'):
    shutil.copy(os.path.join(ASSETS_DIR, f), tmp_path / 'a' / f)
  # Stopped after its checkpoint at 100 of 200 agent steps, while it wrote the next one (cut short): the same
  # call goes on from the last whole checkpoint with its replay buffer.
  real = subprocess.run

  def stopped(cmd, **kw):
    real([c.replace('algo.total_steps=200', 'algo.total_steps=100') for c in cmd], **kw)
    raise KeyboardInterrupt

  monkeypatch.setattr(subprocess, 'run', stopped)
  with pytest.raises(KeyboardInterrupt):
    run(str(tmp_path / 'a' / 'crawler.xml'), extra=tiny)
  monkeypatch.setattr(subprocess, 'run', real)
  ((steps, first),) = dreamerv3.checkpoints(logdir)
  buffer = first.replace('/checkpoint/', '/checkpoint_buffers/')[: -len('_0.ckpt')] + '_buffer_rank_0.pt'
  assert steps == 100 and os.path.isfile(buffer)
  with open(first, 'rb') as f, open(first.replace('ckpt_100_0', 'ckpt_150_0'), 'wb') as cut:
    cut.write(f.read(4096))
  shutil.move(tmp_path / 'a', tmp_path / 'b')
  with pytest.raises(ValueError, match='another body'):
    run(os.path.join(ASSETS_DIR, 'variants', 'soft_body.xml'), extra=tiny)
  out = run(str(tmp_path / 'b' / 'crawler.xml'), extra=tiny)
  check(out, calls, logdir, 2)
  assert out['runs'] == 2 and out['env_steps'] == 2000  # two runs: 0-100 agent steps, then 100-200
  assert out['method'] == 'dreamerv3' and out['sheeprl'] == dreamerv3.SHEEPRL
  assert os.path.isfile(os.path.join(logdir, out['checkpoint'])) and not dreamerv3.checkpoints(logdir)
  # The kept checkpoint acts as it was measured: the same seeds give the same episodes.
  again = dreamerv3.evaluator(os.path.join(logdir, out['checkpoint']), time_limit=1.0)([123, 124, 125])
  assert [e['distance_m'] for e in again] == pytest.approx([e['distance_m'] for e in out['all_episodes']], abs=1e-12)
  with pytest.raises(ValueError, match='other settings .*algo.horizon=5'):
    run(str(tmp_path / 'b' / 'crawler.xml'), extra=[*tiny, 'algo.horizon=5'])  # what the folder holds is not this run


def test_dreamerv3_on_a_gpu_that_is_not_there_is_one_error_before_anything_is_written(tmp_path, monkeypatch):
  import torch

  from baselines import dreamerv3

  monkeypatch.setattr(torch.cuda, 'is_available', lambda: False)  # the same on a machine that has one
  with pytest.raises(SystemExit, match='--accelerator gpu, but torch .* sees no CUDA GPU here'):
    dreamerv3.main(['--logdir', str(tmp_path / 'dv3'), '--accelerator', 'gpu'])
  assert not (tmp_path / 'dv3').exists()
  # Where one is, sheeprl trains there, and only the accelerator differs from a CPU trial's overrides.
  cpu, gpu = (dreamerv3.overrides('b.xml', 0, 500, 200, accelerator=x) for x in ('cpu', 'gpu'))
  assert sorted(set(cpu) ^ set(gpu)) == ['fabric.accelerator=cpu', 'fabric.accelerator=gpu'] and len(gpu) == len(cpu)


def test_a_resumed_trial_counts_training_time_without_what_a_stop_threw_away(tmp_path):
  from baselines.dreamerv3 import training_clock

  # Runs started at 100 s and 1,000 s; the first wrote checkpoints at 150 and 200 s and was stopped later.
  paths = {}
  for name, t in (('a', 150), ('b', 200), ('c', 1100)):
    paths[name] = str(tmp_path / name)
    open(paths[name], 'w').close()
    os.utime(paths[name], (t, t))
  clock = training_clock([1000.0, 100.0], [(1, paths['a']), (2, paths['b']), (3, paths['c'])])
  assert clock == {paths['a']: 50.0, paths['b']: 100.0, paths['c']: 200.0}


def test_a_peer_named_wrong_is_one_error():
  from baselines import sb3

  with pytest.raises(ValueError, match='algo must be one of'):
    sb3.algo_class('ddpg-ish')


def test_the_sweep_plans_three_settings_per_peer_and_tables_their_records(tmp_path, monkeypatch):
  from bench.records import trial_key
  from pipeline import references

  monkeypatch.setattr(references, 'limit_s', lambda cfg, compute=True: 1.25)  # the current limit, not the record's
  import argparse

  from benchmark_scripts import load

  peers = load('peers')

  a = argparse.Namespace(seeds=2, algos='sac,crossq', root=str(tmp_path / 'runs'))
  trials = peers.plan(a)
  assert len(trials) == 12 and trials[2].name == 'sac/agent_ratio/0'
  cmd = ' '.join(trials[2].cmd)
  assert '--set train_freq=8 --set gradient_steps=5 --set batch_size=512' in cmd and '--env-steps 49990' in cmd
  assert '--eval-every 2500 --eval-time-limit 20.0' in cmd
  by_name = {t.name: t for t in trials}
  ev = lambda n, t: dict(
    key=trial_key(by_name[n]), eval=dict(time_to_goal_s=t), progress=dict(limit_time_to_goal_s=1.3)
  )
  recs = {n: ev(n, t) for n, t in (('sac/agent_ratio/0', 2.0), ('sac/agent_ratio/1', None), ('crossq/utd4/0', 1.5))}
  rows = peers.table(recs, trials)
  assert [(r['algo'], r['setting']) for r in rows] == [('sac', 'agent_ratio'), ('crossq', 'utd4')]
  assert rows[0]['time_to_goal_s'] is None and rows[0]['seeds_reaching'] == 1  # a failing seed ranks last
  assert rows[1]['time_to_goal_s'] == 1.5 and rows[1]['limit_ratio'] == 1.2
  text = peers.write(rows, recs, str(tmp_path / 'peers.md'), [])
  assert '| sac | agent_ratio (train_freq=8, gradient_steps=5, batch_size=512) | fails | 2.00, fails |' in text
  with pytest.raises(SystemExit, match='unknown peer'):
    peers.plan(argparse.Namespace(seeds=1, algos='ddpg', root='r'))


def test_the_equal_comparison_runs_every_peer_at_its_sweeps_best_on_every_body(tmp_path, monkeypatch):
  import argparse
  import json

  from pipeline import references

  monkeypatch.setattr(references, 'limit_s', lambda cfg, compute=True: 1.33)

  from benchmark_scripts import load

  compare, peers = load('compare'), load('peers')
  from bench.records import record_path, trial_key

  a = argparse.Namespace(
    quick=False,
    root=str(tmp_path),
    seeds=5,
    variant_seeds=3,
    iterations=0,
    bodies=None,
    peer_records=str(tmp_path / 'sweep'),
  )
  with pytest.raises(SystemExit, match='run `python benchmarks/peers.py` first'):
    compare.plan(a)
  # A finished sweep: the fastest setting wins, a failure ranks last, a tie goes to fewer env steps.
  times = {'sac': (3.0, None, 2.0), 'crossq': (1.6, 1.6, 1.7), 'tqc': (None, None, 4.0)}
  (tmp_path / 'sweep').mkdir()
  for t in peers.plan(argparse.Namespace(seeds=1, algos=','.join(peers.SWEEP), root=str(tmp_path / 'r'))):
    algo, setting, _ = t.name.split('/')
    i = list(peers.SWEEP[algo]).index(setting)
    rec = dict(
      name=t.name,
      key=trial_key(t),
      eval=dict(time_to_goal_s=times[algo][i]),
      progress={'limit_time_to_goal_s': 1.33},
      curve=dict(env_steps=[30_000 - 10_000 * i], time_to_goal_s=[1.9], wall_s=[100.0]),  # within 1.5 x 1.33
    )
    open(record_path(str(tmp_path / 'sweep'), t.name), 'w').write(json.dumps(rec))
  assert peers.best_settings(str(tmp_path / 'sweep')) == {
    'sac': peers.SWEEP['sac']['utd4'],
    'crossq': peers.SWEEP['crossq']['agent_ratio'],
    'tqc': peers.SWEEP['tqc']['utd4'],
  }
  p1, p2, budget = compare.plan(a)
  names = {t.name for t in p1 + p2}
  for m in ('sac', 'ppo', 'crossq', 'tqc', 'dreamerv3', 'agent', 'random'):
    assert {f'{m}/default/{s}' for s in range(5)} <= names and {f'{m}/stiff_body/{s}' for s in range(3)} <= names, m
  assert len(p1) + len(p2) == 3 + 5 * 7 + 4 * (3 + 3 * 9)  # references, 7 learners a seed, zero-shot, adapted
  cmd = {t.name: ' '.join(t.cmd) for t in p1 + p2}
  # One budget and one evaluation cadence for every learner: the cpu agent's (an evaluation every 5 iterations).
  assert budget == 50_000 and '--preset cpu iterations=120' in cmd['agent/default/0']
  assert 'eval_every' not in cmd['agent/default/0'] and 'select_episodes' not in cmd['agent/default/0']
  for m in ('sac', 'ppo', 'crossq', 'tqc'):
    assert '--env-steps 50000 --eval-every 2000 --eval-time-limit 20.0' in cmd[f'{m}/heavy_body/2'], m
  # DreamerV3 at its authors' ratio on a budget that fits a trial here, the same cadence.
  assert '--env-steps 25000 --eval-every 2000 --eval-time-limit 20.0' in cmd['dreamerv3/heavy_body/2']
  assert '--set gradient_steps=4 --set batch_size=256' in cmd['sac/default/0']
  assert '--set train_freq=8 --set gradient_steps=5 --set batch_size=512' in cmd['crossq/soft_body/1']
  assert '--set' not in cmd['ppo/default/0'] and '--set' not in cmd['dreamerv3/default/0']
  # DreamerV3's hours-long trials go on after a stop; the others are rerun whole.
  assert {t.name.split('/')[0] for t in p1 + p2 if t.resumable} == {'dreamerv3'}
  assert not any(t.gpus for t in p1 + p2)
  # On a GPU DreamerV3 trains there, each trial with its share of one; its records serve the CPU's plan too.
  g1, _, _ = compare.plan(argparse.Namespace(**dict(vars(a), dreamerv3_accelerator='gpu', gpus_per_trial=0.25)))
  gpu = {t.name: t for t in g1}
  assert {n for n, t in gpu.items() if t.gpus == 0.25} == {n for n in gpu if n.startswith('dreamerv3/')}
  assert ' '.join(gpu['dreamerv3/soft_body/1'].cmd).endswith('--eval-time-limit 20.0 --accelerator gpu')
  cpu = {t.name: t for t in p1}
  assert (
    all(trial_key(gpu[n]) == trial_key(cpu[n]) for n in gpu) and gpu['sac/default/0'].cmd == cpu['sac/default/0'].cmd
  )
  # --methods runs a part (the CPU's share while DreamerV3 waits for a GPU); an unknown name is one error.
  part, _, _ = compare.plan(argparse.Namespace(**dict(vars(a), methods='limit,sac,tqc')))
  assert {t.name.split('/')[0] for t in part} == {'limit', 'sac', 'tqc'}
  assert len(part) == 5 + 2 * (5 + 4 * 3)  # a limit per body, two learners' seeds
  with pytest.raises(SystemExit, match=r"unknown methods \['dreamer'\]"):
    compare.plan(argparse.Namespace(**dict(vars(a), methods='sac,dreamer')))


def test_dreamerv3s_size1m_recipe_is_its_authors_proprioceptive_setting_in_sheeprls_keys():
  """deter 512, hidden 64, 4 classes, 64 units, batch 16 x 64 at train ratio 1024 (replay ratio 1.0), learning
  from the agent's 200 prefill steps on: what sheeprl composes from the recipe's overrides (docs/baselines.md)."""
  import sheeprl
  from hydra import compose, initialize_config_dir

  from baselines import dreamerv3

  configs = os.path.join(os.path.dirname(sheeprl.__file__), 'configs')
  with initialize_config_dir(config_dir=configs, version_base='1.3'):
    algo = compose(config_name='config', overrides=dreamerv3.overrides('b.xml', 0, 5000, 200)).algo
    s = compose(config_name='config', overrides=dreamerv3.overrides('b.xml', 0, 5000, 200, recipe='S')).algo
  wm = algo.world_model
  got = (wm.recurrent_model.recurrent_state_size, wm.transition_model.hidden_size, wm.representation_model.hidden_size)
  assert got == (512, 64, 64) and (wm.discrete_size, wm.stochastic_size, algo.dense_units) == (4, 32, 64)
  assert (algo.per_rank_batch_size, algo.per_rank_sequence_length, algo.replay_ratio) == (16, 64, 1.0)
  assert 1024 / (algo.per_rank_batch_size * algo.per_rank_sequence_length) == algo.replay_ratio
  assert algo.learning_starts == 200 and algo.total_steps == 5000
  assert (s.world_model.recurrent_model.recurrent_state_size, s.dense_units, s.replay_ratio) == (512, 512, 0.5)
  with pytest.raises(ValueError, match='unknown recipe'):
    dreamerv3.overrides('b.xml', 0, 5000, 200, recipe='XL')
