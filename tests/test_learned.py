"""benchmarks/learned.py: a deterministic evaluation episode is an open-loop schedule of the limit's interface."""

import numpy as np
import pytest

from baselines import limit
from bench import learned
from crawler_env import rollout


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
