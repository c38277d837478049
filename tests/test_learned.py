"""benchmarks/learned.py: a deterministic evaluation episode is an open-loop schedule of the limit's interface."""

import os

import numpy as np
import pytest
from benchmark_scripts import load

from baselines import limit
from crawler_env import rollout

learned = load('learned')


@pytest.mark.xdist_group('smoke_run')  # one worker builds the shared run
def test_an_evaluation_episode_replayed_open_loop_covers_the_same_distance(smoke_run):
  seed = learned.read_eval(smoke_run)['seeds'][0]
  ep, actions, cfg = learned.play_episode(smoke_run, None, seed)
  k = cfg.world.action_repeat
  assert len(actions) == len(ep.gaits) and np.all(np.abs(actions) <= 1)
  sim = limit.Sim(rollout.physics_for(None), cfg.world.gait_phase)
  sim.goal = cfg.world.goal
  arrived, steps, dist = limit.play(sim, actions, k)
  # the sensors' noise steers the actions but never moves the body: the same actions from rest, the same body
  assert arrived == ep.success and dist == pytest.approx(ep.summary['distance_m'], abs=1e-9)
  assert steps == len(actions) * k or arrived


def test_the_page_says_which_body_a_learner_beats_by_more_than_two_percent(tmp_path):
  rec = lambda xml, rep, pol: dict(
    run=f'runs/{xml}',
    xml=xml,
    seed=123,
    eval_s=rep,
    replay_s=rep,
    polished_s=pol,
    limit_s=1.62,
    replay_over_limit=rep / 1.62,
    polished_over_limit=pol / 1.62,
  )
  held = [rec('a.xml', 1.61, 1.60)]  # 0.988: within 2%
  assert 'Target met' in learned.page(held, [], str(tmp_path / 'p.md'))
  text = learned.page([*held, rec('b.xml', 1.57, 1.56)], [], str(tmp_path / 'p.md'))
  assert 'Target missed: b.xml (0.96)' in text and '| 1.57 | 1.56 | 1.62 | 0.97 | 0.96 |' in text


def test_a_polished_schedule_under_the_limit_is_kept_and_becomes_the_limit(tmp_path, monkeypatch):
  from baselines import cache

  good = limit.reference()  # the shipped default-body limit
  monkeypatch.setenv('CRAWLER_CACHE', str(tmp_path / 'user'))
  monkeypatch.setattr(cache, 'SHIPPED_DIR', str(tmp_path / 'shipped'))
  cache.keep('limit', limit.reference_key(), dict(good, time_to_goal_s=1.5))  # a limit 16% slower than known
  t = good['time_to_goal_s']
  rec = dict(run='runs/a', xml='default', action_repeat=10, gait_phase='continuous', polished_s=t, limit_s=1.5)
  rec.update(schedule=good['schedule'], goal_m=0.5)
  assert learned.fold(dict(rec, goal_m=0.4), 'a.json') is None  # another goal: not the references'
  assert learned.fold(rec, 'a.json') == t and os.path.isfile(
    tmp_path / 'shipped' / 'learned' / (f'{limit.learned_key(None, 10, "continuous")}--a.json')
  )
  assert learned.limit_now(rec) == t and limit.reference(compute=False)['learner'] == 'a'
  assert learned.fold(rec, 'a.json') is None  # the limit already: nothing more kept
  text = learned.page(
    [dict(rec, seed=1, eval_s=t, replay_s=t, replay_over_limit=t / 1.5, polished_over_limit=t / 1.5)],
    [],
    str(tmp_path / 'p.md'),
    {'runs/a': t},
  )
  assert f'| {t / 1.5:.2f} | {t / 1.5:.2f} | {t:.2f} |' in text and 'Target missed: default' in text
  assert 'Against the limit now (each schedule under the limit then is kept and folded in): none' in text
  text = learned.page(
    [dict(rec, seed=1, eval_s=t, replay_s=t, replay_over_limit=t / 1.5, polished_over_limit=t / 1.5)],
    [],
    str(tmp_path / 'p.md'),
    {'runs/a': 1.5},
  )  # nothing kept: the limit now is the limit then
  assert 'limit now (each schedule under the limit then is kept and folded in): runs/a under it by more' in text
