"""benchmarks/bodies.py: one trial per body and seed, and its table from hand-made records."""

import argparse
import dataclasses

import pytest
from benchmark_scripts import load

bodies = load('bodies')


def _args(tmp_path, **kw):
  return argparse.Namespace(
    **dict(dict(bodies=None, seeds=3, preset='cpu', root=str(tmp_path), overrides=['iterations=2']), **kw)
  )


def test_plan_has_every_shipped_body_and_seed(tmp_path):
  trials = bodies.plan(_args(tmp_path))
  assert len(trials) == 8 * 3 and len({t.run_dir for t in trials}) == 24
  t = {t.name: t for t in trials}['sticky_ground/cpu/2']
  assert t.cmd[t.cmd.index('--xml') + 1] == 'assets/variants/sticky_ground.xml'
  assert t.cmd[-2:] == ['threads=1', 'iterations=2'] and t.cmd[t.cmd.index('--seed') + 1] == '2'
  with pytest.raises(SystemExit, match='unknown bodies'):
    bodies.plan(_args(tmp_path, bodies='default,no_such_body'))


def _rec(t, episodes, limit_s, curve=(), wall=300.0, speed=0.2, length=1.0):
  """A record whose evaluations during training were curve: (env steps, time or None, wall s)."""
  progress = dict(limit_time_to_goal_s=limit_s, counters=dict(env_steps=26_000, wall_s=wall))
  ev = dict(time_to_goal_s=t, episode_times_s=episodes, mean_speed_mps=speed, episode_time_s=length)
  x, y, w = zip(*curve) if curve else ((), (), ())
  return dict(eval=ev, progress=progress, curve=dict(env_steps=list(x), time_to_goal_s=list(y), wall_s=list(w)))


def test_table_ranks_failures_last_and_reports_the_worst_seed():
  recs = {
    'stiff_body/cpu/0': _rec(2.0, [2.0] * 10 + [1.8] * 10, 1.7, [(4_000, None, 40.0), (8_000, 2.2, 90.0)]),
    'stiff_body/cpu/1': _rec(None, [None] * 20, 1.7, [(4_000, 3.0, 40.0)], wall=500.0),
    'stiff_body/cpu/2': _rec(3.2, [3.2] * 20, 1.7, [(12_000, 2.3, 150.0)], wall=400.0),
  }
  # Against the current limit (1.6 s), not the one each trial was measured against during training (1.7 s).
  [row] = bodies.table(recs, ['stiff_body', 'default'], 'cpu', 3, limits=dict(stiff_body=1.6))
  assert row['time_to_goal_s'] == 3.2 and row['limit_ratio'] == pytest.approx(2.0) and row['limit_s'] == 1.6
  assert row['receding_limit_s'] == 1.7
  assert row['worst_limit_ratio'] is None and row['seeds_reaching'] == 2  # one seed never arrives
  # 60 episodes: 10 at 1.8 s, 10 at 2.0, 20 at 3.2, 20 failures.
  assert row['p10_s'] == 1.8 and row['p90_s'] is None
  # Within 1.5 x 1.6 = 2.4 s: seed 0 at 8,000 env steps, seed 2 at 12,000, seed 1 never (3.0 s): the median 12,000.
  assert row['env_steps_to_1.5x'] == 12_000 and row['wall_s_to_1.5x'] == 150.0 and row['seeds_to_1.5x'] == 2
  assert row['env_steps_to_1.25x'] is None and row['seeds_to_1.25x'] == 0  # 2.0 s: none
  assert row['train_wall_s'] == 400.0 and row['distance_m'] is None


def test_a_record_without_the_wall_clock_in_its_curve_keeps_its_own_milestones_only():
  from bench.records import milestone

  old = _rec(2.0, [2.0] * 20, 1.7, [(4_000, 2.5, 40.0), (8_000, 2.2, 90.0)])
  old['curve'].pop('wall_s')
  old['progress']['first_within_1.5x_limit'] = dict(env_steps=4_000, wall_s=40.0)  # 2.5 <= 1.5 x 1.7
  assert milestone(old, 1.7) == dict(env_steps=4_000, wall_s=40.0)
  assert milestone(old, 1.6) == dict(env_steps=8_000, wall_s=None)  # 2.5 > 2.4: another evaluation, its time unknown
  assert milestone(old, None) is None and milestone(old, 1.0) is None


def test_a_body_with_no_limit_and_no_arrival_shows_the_distance(tmp_path):
  recs = {f'crawler4/cpu/{s}': _rec(None, [None] * 20, None, speed=0.001 * (s + 1), length=200.0) for s in range(3)}
  [row] = bodies.table(recs, ['crawler4'], 'cpu', 3, limits={})
  assert row['limit_s'] is None and row['limit_ratio'] is None and row['distance_m'] == pytest.approx(0.4)
  text = bodies.write([row], recs, str(tmp_path / 'b.md'), ['--bodies', 'crawler4'], 'cpu')
  assert '| crawler4 | fails (0.40 m) |' in text and '| none |' in text


def test_beside_the_plain_model_pairs_seed_with_seed_and_takes_medians():
  def rec(t, wall, res=None, own=None, f1=None):
    r = _rec(t, [t] * 20, 1.3, wall=wall)
    if res is not None:
      r['eval']['latent'] = dict(
        com_residual_m=res, com_filter_error_m=own, forecast_com_error_m={'1': f1, '2': 2 * f1}
      )
    return r

  grounded = {
    'default/cpu/0': rec(1.46, 700.0, 0.007, 0.015, 0.03),
    'default/cpu/1': rec(1.49, 1000.0, 0.010, 0.020, 0.01),
    'default/cpu/2': rec(1.40, 900.0, 0.008, 0.012, 0.04),  # no plain seed 2: not a pair
    'stiff_body/cpu/0': rec(2.0, 500.0),
  }
  plain = {'default/cpu/0': rec(1.5, 640.0), 'default/cpu/1': rec(1.52, 900.0), 'crawler3/cpu/0': rec(2.0, 1.0)}
  head, _, row = bodies.beside(grounded, plain, ['default', 'stiff_body', 'crawler3'], 'cpu', 3)
  cells = row.strip('| ').split(' | ')
  assert cells[:4] == ['default', '2', '1.48', '1.51']  # the pairs' medians: (1.46 + 1.49) / 2, (1.5 + 1.52) / 2
  assert cells[4] == f'{1.475 / 1.51 - 1:+.1%}' == '-2.3%'
  assert cells[5:9] == ['850', '770', f'{850 / 770 - 1:+.1%}', '+9.4%, +11.1%']  # 700 / 640, 1000 / 900
  assert cells[9:] == ['0.85', '1.75', '2.00', '4.00']  # cm: medians of the two pairs' grounded figures
  assert head.startswith('| body | pairs |')


def test_table_only_reads_the_records_and_runs_nothing(tmp_path, capsys):
  import json

  from baselines import limit
  from bench.common import repo_path, shipped_bodies
  from bench.records import record_path, trial_key

  records, out = tmp_path / 'records', tmp_path / 'bodies.md'
  records.mkdir()
  [trial] = [t for t in bodies.plan(_args(tmp_path, bodies='crawler3', overrides=[])) if t.name.endswith('/1')]
  rec = dict(_rec(1.9, [1.9] * 20, 1.0), name=trial.name, key=trial_key(trial), trial_s=60.0)
  open(record_path(str(records), trial.name), 'w').write(json.dumps(rec))
  bodies.main(['--bodies', 'crawler3', '--table-only', '--records', str(records), '--out', str(out)])
  text = out.read_text()
  # One seed of three recorded, against crawler3's shipped limit (read, not searched), not the record's 1.0 s.
  lim = limit.reference(repo_path(shipped_bodies()['crawler3']), compute=False)['time_to_goal_s']
  assert f'| crawler3 | 1.90 | 1.90 | 1.90-1.90 | {lim:.2f} | {1.9 / lim:.2f} | {1.9 / lim:.2f} | 1.00 |' in text
  assert 'Trial time: 1 min summed' in text and 'ok ' not in capsys.readouterr().out


def test_the_latent_table_takes_medians_over_the_records_that_measured_it():
  bench_latent = load('latent')

  def lat(res, e1):
    return dict(
      com_residual_m=res,
      strain_residual_of_range=0.05,
      step_mean_strain_residual_of_range=res * 10,
      forecast_com_error_m={'0.5': e1 / 2, '1': e1, '2': 2 * e1},
      forecast_sensor_error={'tof_base': {'0.5': 0.2, '1': 0.3, '2': 0.4}},
    )

  runs = [_rec(1.5, [1.5] * 20, 1.33), _rec(1.6, [1.6] * 20, 1.33), _rec(1.4, [1.4] * 20, 1.33)]
  runs[0]['eval']['latent'], runs[1]['eval']['latent'] = lat(0.004, 0.01), lat(0.008, 0.03)
  row = bench_latent.row('grounded', runs, limit_s=1.25)
  assert row['seeds'] == 3 and row['time_to_goal_s'] == 1.5 and row['latent_seeds'] == 2 and row['limit_ratio'] == 1.2
  assert row['com_residual_m'] == pytest.approx(0.006) and row['com_error_1s_m'] == pytest.approx(0.02)
  assert row['com_error_2s_m'] == pytest.approx(0.04) and row['sensor_error_1s'] == {'tof_base': 0.3}
  assert row['step_mean_strain_residual_of_range'] == pytest.approx(0.06)
  empty = bench_latent.row('plain', runs[2:], limit_s=1.25)
  assert empty['latent_seeds'] == 0 and empty['com_residual_m'] is None and empty['sensor_error_1s'] == {}
  assert empty['step_mean_strain_residual_of_range'] is None


def test_limit_of_reads_the_current_limit_of_a_records_body_and_interface():
  from baselines import limit
  from bench.records import limit_of

  rec = lambda cmd: dict(key=dict(cmd=cmd))
  stiff = limit.reference('assets/variants/stiff_body.xml', compute=False)['time_to_goal_s']
  assert (
    limit_of(rec('train.py --logdir {run} --preset cpu --seed 1 --xml assets/variants/stiff_body.xml threads=1'))
    == stiff
  )
  # A peer's own flags and `--set name=value` are not the run config's; it ran at the agent's interface.
  peer = '-m baselines.sb3 --algo sac --xml assets/variants/stiff_body.xml --set gradient_steps=4 --env-steps 10'
  assert limit_of(rec(peer)) == stiff
  assert limit_of(rec('train.py --logdir {run} --preset cpu bodies=assets/families/crawler2.json')) is None
  # The literal preset's interface (repeat 1, absolute phase) has a limit of its own; None until it is stored.
  lit = limit.reference(None, 1, 'absolute', compute=False)
  assert limit_of(rec('train.py --logdir {run} --preset literal --xml assets/crawler.xml')) == (
    lit['time_to_goal_s'] if lit else None
  )
  assert limit_of(rec('train.py --logdir {run} --preset no_such_preset')) is None


def test_the_latent_pages_rows_are_the_groups_defaults_then_one_refinement_away_each():
  from agent.config import GroundConfig
  from pipeline.config import make_config

  ground = lambda overrides: make_config('cpu', overrides).learner.ground
  rows = load('latent').VARIANTS
  assert "the group's defaults" in rows[0][0] and ground(rows[0][1]) == ground([]) == GroundConfig(on=True)
  assert ground(rows[-1][1]) == GroundConfig.bare()
  default = dataclasses.asdict(GroundConfig(on=True))
  for name, overrides, tag in rows[1:-1]:
    moved = {k for k, v in dataclasses.asdict(ground(overrides)).items() if v != default[k]}
    assert moved and all(f'{k}=' in name for k in moved), (tag, moved)  # the row names what it changes
