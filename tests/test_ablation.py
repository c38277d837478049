"""benchmarks/ablation.py: equal budgets across the switches, and its table."""

import argparse
import json

import pytest
from benchmark_scripts import load

import rundir
from pipeline.config import make_config

ablation = load('ablation')


def _cfg(row):
  return make_config('cpu', ablation.overrides(row))


@pytest.mark.parametrize('row', list(ablation.ROWS))
def test_every_row_has_the_cpu_presets_budget(row):
  cfg, cpu = _cfg(row), make_config('cpu', ablation.CPU60)
  control = lambda c: (c.run.prefill + c.run.iterations * c.run.env_steps_per_iter) * c.world.action_repeat
  assert control(cfg) == control(cpu) == 26_000
  assert cfg.run.iterations * cfg.run.grad_steps_per_iter == 1_500
  assert (cfg.learner.deter, cfg.learner.batch, cfg.learner.seq_len) == (256, 16, 32)


def test_literal_row_and_single_switches():
  lit = _cfg('literal')
  assert (
    lit.world.action_repeat,
    lit.world.gait_phase,
    lit.learner.free_latent,
    lit.learner.model_input,
    lit.learner.kl,
  ) == (1, 'absolute', 0, 'force', 'paper')
  assert make_config('literal').world.action_repeat == 1 and make_config('literal').learner.kl == 'paper'
  one = _cfg('literal + GRU fed a')
  assert one.learner.model_input == 'action' and one.world.action_repeat == 1 and one.learner.kl == 'paper'
  proj = _cfg('project (cpu preset)')
  assert (
    proj.world.action_repeat,
    proj.world.gait_phase,
    proj.learner.free_latent,
    proj.learner.model_input,
    proj.learner.kl,
  ) == (10, 'continuous', 12, 'action', 'dreamer')
  back = _cfg('project with GRU fed u')
  assert (
    back.world.action_repeat,
    back.world.gait_phase,
    back.learner.free_latent,
    back.learner.model_input,
    back.learner.kl,
  ) == (10, 'continuous', 12, 'force', 'dreamer')


def _record(trial, t, env_steps_to_limit=None):
  from bench.records import trial_key

  progress = dict(
    oracle_time_to_goal_s=4.0,
    limit_time_to_goal_s=2.2,  # the limit during training; the tables divide by the current one
    counters=dict(env_steps=26_000, wall_s=60.0 + int(trial.name[-1])),
  )
  # Its evaluations during training: within 1.5 x the 2.0 s limit at env_steps_to_limit, if ever.
  x, y = ([5_000, env_steps_to_limit], [3.5, 2.9]) if env_steps_to_limit else ([5_000], [3.5])
  curve = dict(env_steps=x, time_to_goal_s=y, wall_s=[10.0] * len(x))
  rec = dict(name=trial.name, key=trial_key(trial), eval=dict(time_to_goal_s=t), progress=progress, trial_s=100.0)
  return dict(rec, curve=curve)


def test_table_from_records_counts_failures_as_slow(tmp_path, capsys, monkeypatch):
  from pipeline import references

  monkeypatch.setattr(references, 'limit_s', lambda cfg, compute=True: 2.0)  # the body's current limit
  a = argparse.Namespace(root=str(tmp_path / 'runs'), seeds=3, quick=False)
  records = tmp_path / 'records'
  trials = {t.name: t for t in ablation.plan(a)}
  for s, t in enumerate([5.0, None, 4.0]):
    name = f'default/literal/{s}'
    rundir.write_json(
      str(records), name.replace('/', '__') + '.json', _record(trials[name], t, 9_000 if t == 4.0 else None)
    )
  recs = {
    n: json.load(open(records / (n.replace('/', '__') + '.json'))) for n in trials if n.startswith('default/literal/')
  }
  [row] = ablation.table(recs, 3)
  assert row['time_to_goal_s'] == 5.0 and row['oracle_ratio'] == 1.25 and row['limit_ratio'] == 2.5
  assert row['seeds_reaching'] == 2 and row['seed_times_s'] == [5.0, None, 4.0] and row['wall_s'] == 61.0
  # One seed of three got within 1.5x: the median seed never did.
  assert row['env_steps_to_within_limit'] is None and row['seeds_within_limit'] == 1
  two = dict(recs, **{'default/literal/0': _record(trials['default/literal/0'], 5.0, 12_000)})
  [row] = ablation.table(two, 3)
  assert row['env_steps_to_within_limit'] == 12_000 and row['seeds_within_limit'] == 2
  # With --only naming the recorded row, a rerun runs nothing and the table comes from the records.
  out = tmp_path / 'abl.md'
  ablation.main(
    ['--root', a.root, '--records', str(records), '--engine', 'serial', '--only', 'default/literal', '--out', str(out)]
  )
  printed = capsys.readouterr().out
  assert 'records 3 of 3 trials (3 reused)' in printed and '\nok ' not in printed
  text = out.read_text()
  assert '| default | literal | 5.00 | 5.00, fails, 4.00 | 1.25 | 2.50 | 2/3 |' in text
  assert 'Trial time: 5 min summed, 2 min two side by side.' in text
  assert json.load(open(tmp_path / 'abl.json'))[0]['seed_times_s'] == [5.0, None, 4.0]


def test_every_committed_record_is_this_codes():
  """A committed ablation record that no longer matches its trial's key would be rerun silently."""
  import os

  from bench.records import read_record, record_path

  a = argparse.Namespace(root='runs/ablation', seeds=3, quick=False)
  records = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'docs', 'results', 'ablation')
  trials = [t for t in ablation.plan(a) if os.path.isfile(record_path(records, t.name))]
  assert len(trials) == len([f for f in os.listdir(records) if f.endswith('.json')]) >= 2
  assert all(read_record(records, t) is not None for t in trials)
