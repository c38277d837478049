"""Fixed-gait rollouts, the speed oracle (resonance check, cache) and benchmarks/landscape.py."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from benchmark_scripts import load

import crawler_env
from baselines import oracle
from crawler_env import rollout
from crawler_env.agent_view import time_ratio

landscape = load('landscape')

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LANDSCAPE = os.path.join(ROOT, 'benchmarks', 'landscape.py')


def test_fast_rollout_gives_the_environments_trajectory():
  physics = rollout.physics_for()
  low, high = physics.body.gait_bounds()
  for g in [rollout.box_centre((low, high))] + list(rollout.random_gaits(4, (low, high), seed=5)):
    fast, dist = rollout.time_to_goal(physics, g)
    ep = oracle.episode(None, g, time_limit=20.0)
    assert (fast is None) == (not ep['reached_goal'])
    if fast is not None:
      assert fast == pytest.approx(ep['time_to_goal_s'], abs=1e-9)
    else:
      assert dist == pytest.approx(ep['mean_speed_mps'] * 20.0, abs=1e-9)


def test_fail_score_hand_computed():
  assert rollout.fail_score(3.5, 0.5) == 3.5
  assert rollout.fail_score(None, 0.25) == pytest.approx(30.0)  # 20 s + 20 s x half the goal left
  assert rollout.fail_score(None, -0.1) == pytest.approx(44.0)
  assert rollout.fail_score(None, 0.6) == 20.0


def test_calibrated_default_body_discriminates():
  """Item 1's three criteria, at a reduced sample: centre fails, few random gaits arrive, a known gait <= 5 s."""
  physics = rollout.physics_for()
  bounds = physics.body.gait_bounds()
  assert rollout.time_to_goal(physics, rollout.box_centre(bounds))[0] is None
  reach = [rollout.time_to_goal(physics, g)[0] is not None for g in rollout.random_gaits(40, bounds, seed=1)]
  assert np.mean(reach) <= 1 / 3
  t, _ = rollout.time_to_goal(physics, [0.16, 0.6, 0.56, -0.6, -0.58, 19.5])
  assert t is not None and t <= 5.0


def test_speed_oracle_finds_the_resonance_of_a_pure_sine():
  """Shen et al.: a sinusoidal drive moves the two-mass crawler fastest near its natural frequency.

  On easy_grip (amplitude bound 1 N) a pure sine A1 sin(omega t) reaches the goal; on the calibrated
  default body a pure sine within 0.6 N does not, so the check runs where the result applies.
  """
  xml = crawler_env.variants()['easy_grip']
  body = rollout.physics_for(xml).body
  w_n = math.sqrt(body.stiffness * (1 / body.masses[0] + 1 / body.masses[1]))
  assert w_n == pytest.approx(22.36, abs=0.01)
  out = oracle.search(xml, evals=90, restarts=1, fixed=dict(A0=0, A2=0, B1=0, B2=0))
  A0, A1, A2, B1, B2, omega = out['gait_params_first']
  assert (A0, A2, B1, B2) == (0, 0, 0, 0)
  assert omega == pytest.approx(w_n, rel=0.1)
  assert A1 > 0.9  # the largest allowed drive
  # Independent check: a grid over omega at full amplitude peaks in the same place.
  physics = rollout.physics_for(xml)
  grid = np.arange(10.0, 40.1, 2.0)
  times = [rollout.fail_score(*rollout.time_to_goal(physics, [0, 1, 0, 0, 0, w], time_limit=10)) for w in grid]
  assert abs(grid[int(np.argmin(times))] - w_n) <= 2.5
  assert out['time_to_goal_s'] <= min(times) + 0.02


def test_speed_oracle_beats_the_return_oracle_on_time(tmp_path):
  xml = crawler_env.variants()['easy_grip']
  fast = oracle.search(xml, evals=48, restarts=1, objective='time')
  ret = oracle.search(xml, evals=48, restarts=1, objective='return')
  assert fast['objective'] == 'time' and ret['objective'] == 'return'
  assert fast['time_to_goal_s'] <= ret['time_to_goal_s']
  with pytest.raises(ValueError, match='objective'):
    oracle.search(xml, objective='distance')


def test_oracle_cache_reuses_by_compiled_body(tmp_path, monkeypatch):
  monkeypatch.setenv('CRAWLER_CACHE', str(tmp_path))
  calls = []
  monkeypatch.setattr(oracle, 'search', lambda *a, **k: calls.append(a) or dict(time_to_goal_s=3.0 + len(calls)))
  assert oracle.reference(evals=10)['time_to_goal_s'] == 4.0
  assert oracle.reference(evals=10)['time_to_goal_s'] == 4.0 and len(calls) == 1
  assert oracle.reference(crawler_env.variants()['soft_body'], evals=10)['time_to_goal_s'] == 5.0
  assert time_ratio(4.6, 4.0) == pytest.approx(1.15) and time_ratio(None, 4.0) is None


def test_landscape_reports_a_body_no_gait_moves():
  row = landscape.landscape(None, n_random=3, oracle_evals=12, numerics=dict(gait_bounds=(1e-3, 40)))  # a 1 mN drive
  assert row['centre_s'] is None and row['random_reach'] == 0.0 and row['random_median_s'] is None
  assert row['oracle_s'] is None


def test_landscape_cli_row_and_bad_xml(tmp_path):
  out = tmp_path / 'rows.json'
  r = subprocess.run(
    [
      sys.executable,
      LANDSCAPE,
      crawler_env.DEFAULT_XML,
      '--random',
      '6',
      '--oracle-evals',
      '24',
      '--jobs',
      '1',
      '--limit-candidates',  # the smoke preset's limit budget: one search per test session
      '16',
      '--limit-rounds',
      '2',
      '--limit-restarts',
      '1',
      '--limit-polish',
      '40',
      '--json',
      str(out),
    ],
    cwd=ROOT,
    capture_output=True,
    text=True,
    timeout=300,
  )
  assert r.returncode == 0, r.stderr[-2000:]
  row = json.load(open(out))[0]
  assert row['centre_s'] is None and 0 <= row['random_reach'] <= 1 and row['random_n'] == 6
  assert '| crawler | 2 | 0.01 | 0.6 | none |' in r.stdout
  assert row['limit_s'] is not None and row['limit_s'] < 0.6 * row['oracle_s'] and 'schedule limit (s)' in r.stdout
  bad = tmp_path / 'bad.xml'
  bad.write_text('<mujoco><worldbody/></mujoco>')
  for cmd in ([LANDSCAPE, str(bad)], ['-m', 'baselines.oracle', '--xml', str(bad)]):
    r = subprocess.run([sys.executable, *cmd], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and 'missing body named "base"' in r.stderr and 'Traceback' not in r.stderr
