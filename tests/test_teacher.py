"""Teacher episodes (`teacher_episodes`): a teacher episode plays the search's schedule for its own body,
exactly; off, nothing is searched and the run's random numbers are untouched; a run resumed inside a
teacher episode plays the rest of it."""

import os
import tempfile

import numpy as np
import pytest

import crawler_env
import rundir
from baselines import limit
from pipeline import teacher
from pipeline.config import make_config, validate
from pipeline.trainer import Trainer

FAMILY = os.path.join(os.path.dirname(crawler_env.DEFAULT_XML), 'families', 'crawler2.json')


@pytest.fixture(autouse=True)
def small_search(monkeypatch):
  monkeypatch.setattr(teacher, 'CANDIDATES', 8)
  monkeypatch.setattr(teacher, 'ROUNDS', 2)


def _after_prefill(tmp_path, name, over):
  cfg = make_config('smoke', ['seed=1', *over])
  tr = Trainer(cfg, str(tmp_path / name))
  tr.collect(cfg.run.prefill - len(tr.replay))
  while not tr.first:  # the prefill's last episode
    tr.collect(1)
  return tr


def _episode_actions(tr):
  """The actions of the episode whose reset was just added (tr.first), to its end."""
  start = len(tr.replay)
  tr.collect(1)
  while not tr.first:
    tr.collect(1)
  d = tr.replay.state_dict()
  return d['prev_action'][start:-1]  # the last step added is the next episode's reset


def test_playback_holds_the_last_action_past_the_schedule():
  p = teacher.Playback([np.array([0.1, 0.2]), np.array([-0.3, 0.4])])
  got = [p.next().tolist() for _ in range(4)]
  assert got == [[0.1, 0.2], [-0.3, 0.4], [-0.3, 0.4], [-0.3, 0.4]]
  again = teacher.Playback.from_state(p.state_dict())
  assert again.step == 4 and again.next().tolist() == [-0.3, 0.4]


def test_a_teacher_episode_plays_the_search_for_its_own_drawn_body(tmp_path):
  tr = _after_prefill(
    tmp_path, 'fam', [f'bodies={FAMILY}', 'ground.on=false', 'train_time_limit=0.5', 'teacher_episodes=1']
  )
  body = dict(tr.view.body_params)
  assert tr.playback is not None and not tr.actor_episode
  acts = _episode_actions(tr)
  # The same search, run here on the drawn body written out by the family.
  with tempfile.TemporaryDirectory() as d:
    path = tr.view.family.write(body, os.path.join(d, 'b.xml'))
    want = limit.search(path, candidates=8, rounds=2, time_limit=0.5, oracle_evals=0)['schedule']
  n = len(acts)
  assert n == int(round(0.5 / tr.view.dt))  # the episode ran to its time limit
  expect = np.array([want[min(i, len(want) - 1)] for i in range(n)])
  np.testing.assert_allclose(acts, expect, atol=1e-6)
  assert tr.teacher.searches >= 1 and tr.view.body_params != body  # the next episode drew a new body
  played = [r['played'] for r in rundir.read_csv(os.path.join(tr.logdir, rundir.EPISODES))]
  assert played[-1] == 'teacher' and set(played[:-1]) == {'prefill'}, played


def test_one_body_is_searched_once_and_off_nothing_changes(tmp_path):
  tr = _after_prefill(tmp_path, 'one', ['train_time_limit=0.5', 'teacher_episodes=1'])
  a, b = _episode_actions(tr), _episode_actions(tr)
  np.testing.assert_array_equal(a, b)  # the same body: the same schedule, searched once
  assert tr.teacher.searches == 1 and len(a) == 5
  off = _after_prefill(tmp_path, 'off', ['train_time_limit=0.5'])
  state = off.rng.bit_generator.state
  acts = _episode_actions(off)
  assert off.teacher is None and off.playback is None and off.rng.bit_generator.state == state
  assert rundir.read_csv(os.path.join(off.logdir, rundir.EPISODES))[-1]['played'] == 'actor'
  assert not np.allclose(acts, a[: len(acts)])  # the actor's own gait
  with pytest.raises(ValueError, match='teacher_episodes'):
    validate(make_config('smoke', ['teacher_episodes=1.5']))


def test_a_run_resumed_inside_a_teacher_episode_plays_the_rest_of_it(tmp_path):
  over = [f'bodies={FAMILY}', 'ground.on=false', 'train_time_limit=0.5', 'teacher_episodes=1']
  tr = _after_prefill(tmp_path, 'res', over)
  tr.collect(2)
  tr.save()
  start = len(tr.replay)
  while not tr.first:
    tr.collect(1)
  rest = tr.replay.state_dict()['prev_action'][start:-1]
  again = Trainer(make_config('smoke', ['seed=1', *over]), str(tmp_path / 'res'), resume=True)
  assert again.playback is not None and again.playback.step == 2
  while not again.first:
    again.collect(1)
  got = again.replay.state_dict()['prev_action'][start:-1]
  assert len(rest) == 3
  np.testing.assert_array_equal(got, rest)
