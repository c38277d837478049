"""benchmarks/adaptive.py: the family trials, the held-out set, and its table and targets from hand-made records."""

import argparse
import os

import pytest
from benchmark_scripts import load

from bench.common import ROOT

adaptive = load('adaptive')


def _args(tmp_path):
  return argparse.Namespace(seeds=3, preset='cpu', family=adaptive.FAMILY, root=str(tmp_path), overrides=[])


def test_the_held_out_set_and_the_trials(tmp_path):
  bodies = adaptive.held_out(adaptive.FAMILY, 8, write=False)  # the committed files, checked, not rewritten
  assert list(bodies)[:5] == [*adaptive.HARD, 'grip_change'] and list(bodies)[-1] == 'default'
  drawn = [b for b in bodies if b.startswith('drawn')]
  assert len(drawn) == 8 and all(os.path.isfile(bodies[b]) for b in drawn)
  train = adaptive.training_trials(_args(tmp_path))
  assert [t.name for t in train] == ['family/cpu/0', 'family/cpu/1', 'family/cpu/2']
  assert 'bodies=assets/families/crawler2.json' in train[0].cmd and '--xml' not in train[0].cmd
  evals = {t.name: t for t in adaptive.evaluation_trials(_args(tmp_path), bodies)}
  t = evals['heldout/drawn3/cpu/2']
  assert t.cmd[t.cmd.index('--xml') + 1] == 'assets/families/crawler2_held_out/drawn3.xml'
  assert t.inputs['src'].endswith(os.path.join('family', 'cpu', 'seed2'))
  assert 'zeroshot/default/0' not in evals and evals['zeroshot/stiff_body/1'].inputs['src'].endswith('seed1')
  assert len(evals) == 14 * 3 + 13 * 3
  assert os.path.commonpath([bodies['drawn0'], ROOT]) == ROOT


def _rec(t, limit_s, steps=None, wall=800.0):
  ev = dict(time_to_goal_s=t, limit_time_to_goal_s=limit_s, adaptation=dict(steps_to_adapt_median=steps))
  return dict(eval=ev, progress=dict(counters=dict(env_steps=34_000, wall_s=wall)))


def test_the_table_scores_the_hard_and_drawn_bodies_and_ranks_failures_last(tmp_path):
  recs = {}
  for s, (a, b, c) in enumerate([(2.0, 3.0, 1.5), (2.4, None, 1.6), (2.2, 3.3, 1.7)]):
    recs[f'heldout/stiff_body/cpu/{s}'] = _rec(a, 2.1, steps=10 + s)
    recs[f'heldout/drawn0/cpu/{s}'] = _rec(b, 2.6, steps=None)
    recs[f'heldout/default/cpu/{s}'] = _rec(c, 1.4)
    recs[f'family/cpu/{s}'] = dict(progress=dict(counters=dict(env_steps=34_000, wall_s=800.0 + s)))
  recs['zeroshot/stiff_body/0'] = _rec(None, 2.0)
  limits = dict(stiff_body=2.0, drawn0=2.5, default=1.33)  # the records' own limits above: 2.1, 2.6, 1.4
  rows = adaptive.table(recs, ['stiff_body', 'drawn0', 'default', 'grip_change'], 'cpu', 3, limits)
  by = {r['body']: r for r in rows}
  assert set(by) == {'stiff_body', 'drawn0', 'default'}  # no records, no row
  assert by['stiff_body']['limit_ratio'] == 2.2 / 2.0 and by['stiff_body']['worst_limit_ratio'] == 2.4 / 2.0
  assert by['stiff_body']['steps_to_adapt'] == 11 and by['stiff_body']['zeroshot_seeds'] == 1
  assert by['stiff_body']['zeroshot_limit_ratio'] is None  # it failed
  assert by['drawn0']['time_to_goal_s'] == 3.3 and by['drawn0']['worst_limit_ratio'] is None  # a seed failed
  train = [recs[f'family/cpu/{s}'] for s in range(3)]
  summ = adaptive.summary(rows, train)
  assert summ['bodies'] == 2 and summ['median_limit_ratio'] == (1.1 + 3.3 / 2.5) / 2
  assert summ['worst_limit_ratio'] == 3.3 / 2.5 and summ['default_limit_ratio'] == 1.6 / 1.33
  assert summ['train_wall_s'] == 801.0 and summ['train_env_steps'] == 34_000
  assert by['stiff_body']['body_code_rms_1s'] is None  # no body-identification head, no column
  assert 'body code error' not in adaptive.write(rows, summ, recs, str(tmp_path / 'a.md'), [], 'cpu')


def test_the_table_gives_the_body_identification_median_where_the_head_was_read(tmp_path):
  recs = {}
  for s, (rms, k) in enumerate([(0.3, 0.1), (0.5, 0.3), (0.4, 0.2)]):
    recs[f'heldout/drawn0/cpu/{s}'] = _rec(2.0, 2.6)
    recs[f'heldout/drawn0/cpu/{s}']['eval']['latent'] = dict(
      body_code_rms={'0.5': 9.0, '1': rms}, body_code_abs_error=dict(stiffness_1=k)
    )
  rows = adaptive.table(recs, ['drawn0'], 'cpu', 3, dict(drawn0=2.5))
  assert rows[0]['body_code_rms_1s'] == pytest.approx(0.4) and rows[0]['stiffness_code_error'] == pytest.approx(0.2)
  text = adaptive.write(rows, adaptive.summary(rows, []), recs, str(tmp_path / 'a.md'), [], 'cpu')
  assert '| 0.40 (0.20) |' in text


def test_a_family_under_other_ranges_is_measured_on_the_held_out_bodies_of_another(tmp_path):
  res = os.path.join(os.path.dirname(adaptive.FAMILY), 'crawler2_resonance.json')
  out = tmp_path / 'page.md'
  argv = ['--family', res, '--held-out', adaptive.FAMILY, '--records', str(tmp_path / 'r'), '--out', str(out)]
  adaptive.main([*argv, '--root', str(tmp_path), '--table-only'])
  text = out.read_text()
  assert 'trains from scratch on `assets/families/crawler2_resonance.json`' in text
  assert 'the drawn held-out bodies come from `assets/families/crawler2.json`' in text
  assert not os.path.exists(os.path.join(os.path.dirname(res), 'crawler2_resonance_held_out'))
  a = _args(tmp_path)
  a.family = res
  assert 'bodies=assets/families/crawler2_resonance.json' in adaptive.training_trials(a)[0].cmd
