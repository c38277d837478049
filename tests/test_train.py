"""train.py end to end: the smoke preset writes every artifact; resume continues after kill -9."""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _train(*args, timeout=600):  # a guard against a hung run, not a speed claim
  return subprocess.run(
    [sys.executable, os.path.join(ROOT, 'train.py'), *args], cwd=ROOT, timeout=timeout, capture_output=True, text=True
  )


def _rows(run):
  with open(os.path.join(run, 'metrics.csv')) as f:
    return list(csv.DictReader(f))


@pytest.mark.xdist_group('smoke_run')  # one worker builds the shared run
def test_smoke_run_writes_every_artifact(smoke_run):
  run = smoke_run
  for name in (
    'config.json',
    'metrics.csv',
    'episodes.csv',
    'checkpoint.pt',
    'checkpoint.best.pt',
    'eval.json',
    'gait.mp4',
    'locomotion.png',
    'observations.png',
    'returns.png',
    'forecast.png',
    'gait_vs_limit.png',
  ):
    assert os.path.getsize(os.path.join(run, name)) > 100, name
  assert any(f.startswith('events.out.tfevents') for f in os.listdir(os.path.join(run, 'tb')))
  cfg = json.load(open(os.path.join(run, 'config.json')))
  assert cfg['run']['seed'] == 3 and cfg['learner']['deter'] == 32 and cfg['world']['action_repeat'] == 10
  ev = json.load(open(os.path.join(run, 'eval.json')))
  for k in (
    'reached_goal',
    'time_to_goal_s',
    'mean_speed_mps',
    'episode_return',
    'gait_params_first',
    'time_to_goal_p10_s',
    'time_to_goal_p90_s',
    'reached_goal_fraction',
    'limit_time_to_goal_s',
    'limit_ratio',
    'robust_time_to_goal_s',
    'robust_reached_goal_fraction',
  ):
    assert k in ev
  assert ev['episodes'] == 20 and len(ev['all_episodes']) == 20 and ev['seeds'] == list(range(123, 143))
  assert ev['checkpoint'] == 'best' and ev['limit_time_to_goal_s'] < ev['oracle_time_to_goal_s']
  assert len(ev['gait_params_first']) == 6 and 0 <= ev['gait_params_first'][-1] <= 40
  rows = _rows(run)
  assert [int(r['iteration']) for r in rows] == [1, 2, 3, 4]
  steps = [int(r['step']) for r in rows]
  assert steps == sorted(steps) and len(set(steps)) == 4
  for k in ('kl_dyn', 'kl_rep', 'recon_imu', 'recon_tof', 'ret_005', 'ret_095', 'adv_std', 'ent'):
    assert np.isfinite(float(rows[-1][k])), k
  assert 'eval_limit_ratio' in rows[0] and 'eval_time_to_goal_p90' in rows[0] and rows[1]['eval_success'] != ''
  progress = json.load(open(os.path.join(run, 'progress.json')))
  assert progress['limit_time_to_goal_s'] == ev['limit_time_to_goal_s']
  prof = json.load(open(os.path.join(run, 'profile.json')))
  parts = [
    k
    for k in prof
    if k.endswith('_s') and 'total' not in k and not k.startswith('final_') and k not in ('video_s', 'figures_s')
  ]
  assert {'env_s', 'policy_s', 'world_model_s', 'actor_critic_s', 'evaluation_s', 'references_s'} <= set(parts)
  assert 0 < sum(prof[k] for k in parts) <= prof['training_total_s'] <= prof['total_s']
  assert prof['final_episodes_s'] + prof['video_s'] + prof['figures_s'] <= prof['final_evaluation_total_s']
  best = __import__('torch').load(os.path.join(run, 'checkpoint.best.pt'), weights_only=True)
  assert best['counters']['iteration'] in (2, 4) and ev['checkpoint_iteration'] == best['counters']['iteration']


@pytest.mark.xdist_group('smoke_run')  # one worker builds the shared run
def test_evaluation_is_reproducible_and_takes_a_goal(smoke_run, tmp_path):
  from pipeline.evaluation import evaluate_run

  quiet = ['video=false']  # the video is tested on the run itself
  a = evaluate_run(smoke_run, episodes=3, seed=7, out_dir=str(tmp_path / 'a'), overrides=quiet)
  b = evaluate_run(smoke_run, episodes=3, seed=7, out_dir=str(tmp_path / 'b'), overrides=quiet)
  assert a['all_episodes'] == b['all_episodes'] and a['seeds'] == [7, 8, 9]
  assert a['time_to_goal_s'] == b['time_to_goal_s'] and a['mean_speed_mps'] == b['mean_speed_mps']
  c = evaluate_run(smoke_run, episodes=3, seed=8, out_dir=str(tmp_path / 'c'), overrides=quiet)
  assert c['all_episodes'][:2] == a['all_episodes'][1:]  # an episode's numbers depend on its seed only
  last = evaluate_run(
    smoke_run, episodes=2, seed=7, out_dir=str(tmp_path / 'd'), checkpoint='last', goal=1.0, overrides=quiet
  )
  assert last['checkpoint'] == 'last' and last['checkpoint_iteration'] == 4 and last['goal_m'] == 1.0
  # The smoke world's 3 s limit scales to 6 s at twice the goal; no references at a goal they were not made for.
  assert all(e['episode_time_s'] <= 6.0 + 1e-9 for e in last['all_episodes'])
  assert max(e['episode_time_s'] for e in last['all_episodes']) > 3.0 or last['reached_goal_fraction'] > 0
  assert last['limit_ratio'] is None and last['limit_time_to_goal_s'] is None
  assert not os.path.exists(tmp_path / 'a' / 'gait.mp4') and os.path.isfile(tmp_path / 'a' / 'locomotion.png')
  cmd = [sys.executable, os.path.join(ROOT, 'evaluate.py'), smoke_run, '--no-video', '--episodes', '1']
  r = subprocess.run(cmd + ['--out', str(tmp_path / 'f')], cwd=ROOT, capture_output=True, text=True, timeout=300)
  assert r.returncode == 0, r.stderr[-2000:]
  assert not os.path.exists(tmp_path / 'f' / 'gait.mp4') and os.path.isfile(tmp_path / 'f' / 'eval.json')
  for bad in ('-1', 'nan'):
    with pytest.raises(ValueError, match='goal must be a positive'):
      evaluate_run(smoke_run, episodes=1, out_dir=str(tmp_path / 'e'), goal=bad)
  r = subprocess.run(  # the command says it in one line
    [sys.executable, os.path.join(ROOT, 'evaluate.py'), smoke_run, '--goal', 'far', '--out', str(tmp_path / 'e')],
    cwd=ROOT,
    capture_output=True,
    text=True,
    timeout=120,
  )
  assert r.returncode != 0 and 'goal must be a positive' in r.stderr and 'Traceback' not in r.stderr


def test_a_killed_run_resumed_is_the_uninterrupted_run_row_for_row(tmp_path):
  run = str(tmp_path / 'run')
  args = ['--logdir', run, '--preset', 'smoke', 'iterations=400', 'eval_every=1000', '--no-eval']
  proc = subprocess.Popen(
    [sys.executable, os.path.join(ROOT, 'train.py'), *args],
    cwd=ROOT,
    stdout=subprocess.DEVNULL,
    stderr=subprocess.DEVNULL,
  )
  deadline = time.time() + 120
  while time.time() < deadline:
    if (
      os.path.exists(os.path.join(run, 'checkpoint.pt'))
      and os.path.exists(os.path.join(run, 'metrics.csv'))
      and len(_rows(run)) >= 3
    ):
      break
    time.sleep(0.2)
  proc.send_signal(signal.SIGKILL)
  proc.wait()
  killed_rows = len(_rows(run))
  assert 3 <= killed_rows < 400
  import torch

  done = torch.load(os.path.join(run, 'checkpoint.pt'), weights_only=True)['counters']['iteration']
  target = done + 3
  out = _train('--resume', run, f'iterations={target}', '--no-eval')
  assert out.returncode == 0, out.stderr[-2000:]
  rows = _rows(run)
  assert [int(r['iteration']) for r in rows] == list(range(1, target + 1))  # nothing repeated or skipped
  steps = [int(r['step']) for r in rows]
  assert all(b > a for a, b in zip(steps, steps[1:]))
  grad = [int(r['grad_steps']) for r in rows]
  assert grad == [2 * i for i in range(1, target + 1)]
  assert torch.load(os.path.join(run, 'checkpoint.pt'), weights_only=True)['counters']['iteration'] == target
  # Row for row the run that was never killed, wall-clock aside.
  full = str(tmp_path / 'full')
  out = _train('--logdir', full, '--preset', 'smoke', f'iterations={target}', 'eval_every=1000', '--no-eval')
  assert out.returncode == 0, out.stderr[-2000:]
  assert _table(os.path.join(full, 'metrics.csv')) == _table(os.path.join(run, 'metrics.csv'))
  assert _table(os.path.join(full, 'episodes.csv')) == _table(os.path.join(run, 'episodes.csv'))


def test_corrupt_checkpoint_gives_clear_error(tmp_path):
  run = tmp_path / 'run'
  run.mkdir()
  (run / 'config.json').write_text(json.dumps({'deter': 32}))
  out = _train('--resume', str(run))
  assert out.returncode != 0 and 'config.json: expected the parts' in out.stderr and 'Traceback' not in out.stderr
  from pipeline.config import make_config

  (run / 'config.json').write_text(json.dumps(make_config('smoke').to_dict()))
  (run / 'checkpoint.pt').write_bytes(b'not a checkpoint')
  out = _train('--resume', str(run))
  assert out.returncode != 0 and 'checkpoint.pt is unreadable' in out.stderr and 'Traceback' not in out.stderr


def test_broken_xml_fails_fast(tmp_path):
  bad = tmp_path / 'bad.xml'
  bad.write_text('<mujoco><worldbody/></mujoco>')
  out = _train('--logdir', str(tmp_path / 'r'), '--preset', 'smoke', '--xml', str(bad))
  assert out.returncode != 0 and 'missing body named "base"' in out.stderr
  assert not os.path.exists(tmp_path / 'r' / 'checkpoint.pt')


def test_a_body_no_schedule_moves_trains_and_says_so(tmp_path):
  # A gait box of 0.02 N: nothing reaches the goal, the limit included; the run still trains and evaluates.
  shutil.copy(os.path.join(ROOT, 'assets', 'scene.xml'), tmp_path)
  with open(os.path.join(ROOT, 'assets', 'crawler.xml')) as f:
    text = f.read().replace('name="gait_bounds" data="0.6 40"', 'name="gait_bounds" data="0.02 40"')
  (tmp_path / 'weak.xml').write_text(text)
  run = str(tmp_path / 'r')
  small = ['iterations=2', 'final_episodes=2', 'time_limit=1.0', 'oracle_evals=0', 'limit_candidates=8']
  small.append('limit_rounds=1')
  out = _train('--logdir', run, '--preset', 'smoke', '--xml', str(tmp_path / 'weak.xml'), *small, 'video=false')
  assert out.returncode == 0, out.stderr[-2000:]
  assert 'no gait schedule of the limit search reaches the 0.5 m goal' in out.stderr
  with open(os.path.join(run, 'eval.json')) as f:
    ev = json.load(f)
  assert ev['limit_time_to_goal_s'] is None and ev['limit_ratio'] is None and ev['time_to_goal_s'] is None
  assert 0 <= abs(ev['distance_m']) < 0.05


LITERAL_SMOKE = [
  'deter=32',
  'hidden=32',
  'reward_hidden=32',
  'ac_hidden=32',
  'embed=4',
  'batch=4',
  'seq_len=8',
  'imag_starts=16',
  'horizon=5',
  'iterations=3',
  'grad_steps_per_iter=2',
  'env_steps_per_iter=20',
  'prefill=40',
  'eval_every=2',
  'checkpoint_every=1',
  'train_time_limit=1.0',
  'time_limit=1.5',
  # No references (the repeat-1 limit search is baselines' test), no video, 3 final episodes: the pipeline at
  # action repeat 1 is what this test is about.
  'oracle_evals=0',
  'limit_candidates=0',
  'video=false',
  'final_episodes=3',
]


def test_literal_preset_trains_resumes_and_evaluates(tmp_path):
  run = str(tmp_path / 'lit')
  out = _train('--logdir', run, '--preset', 'literal', *LITERAL_SMOKE, '--no-eval')  # evaluate.py runs it below
  assert out.returncode == 0, out.stderr[-2000:]
  cfg = json.load(open(os.path.join(run, 'config.json')))
  assert cfg['world']['action_repeat'] == 1 and cfg['world']['gait_phase'] == 'absolute'
  assert (cfg['learner']['model_input'], cfg['learner']['kl'], cfg['learner']['free_latent']) == ('force', 'paper', 0)
  rows = _rows(run)
  # The reset step is the replay's first, so prefill needs 39 more; one control step per agent step.
  assert [int(r['step']) for r in rows] == [39 + 20 * i for i in range(1, 4)]
  out = _train('--resume', run, 'iterations=5', '--no-eval')
  assert out.returncode == 0, out.stderr[-2000:]
  assert [int(r['iteration']) for r in _rows(run)] == [1, 2, 3, 4, 5]
  r = subprocess.run(
    [sys.executable, os.path.join(ROOT, 'evaluate.py'), run, '--out', str(tmp_path / 'ev')],
    cwd=ROOT,
    capture_output=True,
    text=True,
    timeout=600,
  )
  assert r.returncode == 0, r.stderr[-2000:]
  ev = json.load(open(tmp_path / 'ev' / 'eval.json'))
  assert ev['method'] == 'agent' and len(ev['gait_params_first']) == 6
  assert os.path.getsize(tmp_path / 'ev' / 'forecast.png') > 1000


def _table(path, drop=('wall_s',)):
  with open(path) as f:
    return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(f)]


def test_resume_is_exact_and_episode_stamps_follow_the_metrics_clock(tmp_path):
  """Stopped after 2 iterations and resumed to 4, a run writes the uninterrupted run's metrics and
  episodes (the episode in progress at the checkpoint goes on where it stopped). The uninterrupted run has
  two cores (threads=2: each actor-critic update beside the next model update), the cut one one: the same
  numbers either way."""
  full, cut = str(tmp_path / 'full'), str(tmp_path / 'cut')
  args = ['--preset', 'smoke', 'seed=5', '--no-eval']
  assert _train('--logdir', full, *args, 'threads=2').returncode == 0
  out = _train('--logdir', cut, *args, 'iterations=2')
  assert out.returncode == 0, out.stderr[-2000:]
  ckpt = __import__('torch').load(os.path.join(cut, 'checkpoint.pt'), weights_only=True)
  assert ckpt['episode']['view']['task']['steps'] > 0  # stopped inside an episode
  out = _train('--resume', cut, 'iterations=4', '--no-eval')
  assert out.returncode == 0, out.stderr[-2000:]
  a, b = _table(os.path.join(full, 'metrics.csv')), _table(os.path.join(cut, 'metrics.csv'))
  assert len(a) == 4 and a == b
  assert _table(os.path.join(full, 'episodes.csv')) == _table(os.path.join(cut, 'episodes.csv'))
  # Episode stamps are on the metrics clock: none later than the last row's wall_s.
  last = float(_rows(full)[-1]['wall_s'])
  stamps = [float(r['wall_s']) for r in run_dir_rows(full, 'episodes.csv')]
  assert stamps and max(stamps) <= last


def run_dir_rows(run, name):
  with open(os.path.join(run, name)) as f:
    return list(csv.DictReader(f))


def test_eval_time_limit_cuts_only_the_evaluations_during_training(tmp_path):
  from pipeline.config import make_config, validate
  from pipeline.episodes import make_view
  from pipeline.trainer import Trainer

  cfg = make_config('smoke', ['eval_time_limit=0.5'])
  trainer = Trainer(cfg, str(tmp_path / 'run'))
  # Everything a checkpoint holds exists from the constructor on: saving before training works and resumes.
  trainer.save()
  again = Trainer(cfg, str(tmp_path / 'run'), resume=True)
  assert again.counters == trainer.counters and again.replay.state_dict()['size'] == 1
  np.testing.assert_array_equal(again.obs['imu'], trainer.obs['imu'])
  a, b = again.view.noise_state(), trainer.view.noise_state()
  assert a[2] == b[2] and np.array_equal(a[1], b[1])
  ev = trainer.evaluate(episodes=2)
  assert [e['episode_time_s'] for e in ev] == pytest.approx([0.5, 0.5]) and not any(e['reached_goal'] for e in ev)
  final = make_view(cfg, 0)
  assert final.env.task.time_limit == 3.0  # the smoke world's limit, untouched
  with pytest.raises(ValueError, match='eval_time_limit'):
    validate(make_config('smoke', ['eval_time_limit=nan']))


def test_prefill_gaits_fill_the_replay_from_the_box_or_its_corners(tmp_path):
  from pipeline.config import make_config, validate
  from pipeline.trainer import Trainer

  acts = {}
  for mode in ('uniform', 'corners'):
    trainer = Trainer(make_config('smoke', [f'prefill_gaits={mode}', 'seed=1']), str(tmp_path / mode))
    trainer.collect(trainer.cfg.run.prefill - len(trainer.replay))  # as run() does
    d = trainer.replay.state_dict()
    acts[mode] = d['prev_action'][d['is_first'] == 0]
    assert len(acts[mode]) >= trainer.cfg.run.prefill - 3  # a smoke episode may end inside the prefill
  # Amplitudes at a bound (each a fair coin), omega anywhere; uniform draws fill the box, never on a bound.
  assert set(np.unique(acts['corners'][:, :-1])) == {-1.0, 1.0} and abs(acts['corners'][:, :-1].mean()) < 0.25
  assert np.all(np.abs(acts['corners'][:, -1]) < 1)
  assert np.all(np.abs(acts['uniform']) < 1) and acts['uniform'].std() == pytest.approx(1 / np.sqrt(3), abs=0.1)
  with pytest.raises(ValueError, match='prefill_gaits'):
    validate(make_config('smoke', ['prefill_gaits=edges']))


def test_the_trainer_evaluates_on_the_protocols_selection_seeds(tmp_path):
  from pipeline import trainer as tr
  from pipeline.config import make_config, validate

  # The extra seeds of a selection continue the evaluation's own.
  trainer = tr.Trainer(make_config('smoke', ['select_episodes=3', 'eval_episodes=2']), str(tmp_path / 'run'))
  assert trainer.selection.eval_episodes == 2 and trainer.selection.select_episodes == 3
  a, b = trainer.evaluate(episodes=3), trainer.evaluate(seeds=[10_002])
  assert a[2]['time_to_goal_s'] == b[0]['time_to_goal_s'] and a[2]['episode_return'] == b[0]['episode_return']
  with pytest.raises(ValueError, match='select_episodes'):
    validate(make_config('smoke', ['select_episodes=2', 'eval_episodes=2']))
  with pytest.raises(ValueError, match='overlap the selection seeds'):
    validate(make_config('smoke', ['final_episodes=10000']))


def test_two_cores_overlap_the_updates_and_one_does_not(tmp_path):
  import torch

  from pipeline.config import make_config
  from pipeline.trainer import Trainer

  before = torch.get_num_threads()
  try:
    for over, (overlap, streams) in {
      ('threads=1',): (False, 1),
      ('threads=2',): (True, 1),
      ('threads=4',): (True, 2),
    }.items():
      t = Trainer(make_config('smoke', list(over)), str(tmp_path / over[0]))
      t.tb.close()
      assert (t.overlap, t.stream_threads, torch.get_num_threads()) == (overlap, streams, streams), over
    t = Trainer(make_config('smoke', ['threads=2', 'overlap=false']), str(tmp_path / 'off'))
    t.tb.close()
    assert (t.overlap, t.stream_threads) == (False, 2)
  finally:
    torch.set_num_threads(before)
