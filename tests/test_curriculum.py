"""The body curriculum (`body_replay`): revisit chances by hand, the slowest kept, the draws' stream
untouched by revisits, and a resumed run choosing the same bodies."""

import os

import numpy as np
import pytest

import crawler_env
from pipeline import curriculum
from pipeline.config import make_config
from pipeline.curriculum import BodyReplay

FAMILY = os.path.join(os.path.dirname(crawler_env.DEFAULT_XML), 'families', 'crawler2.json')


def _body(i):
  return dict(mass=[0.2, 0.2 + i / 100], stiffness=[50.0])


def test_revisit_chances_by_hand():
  r = BodyReplay(0.5, seed=0)
  for i, speed in enumerate([0.3, 0.1, 0.2]):  # visits 1, 2, 3
    r.update(_body(i), speed)
  # Ranks by slowness: body 1 (0.1 m/s) first, body 2 second, body 0 third; staleness 2, 1, 0 episodes.
  w = np.array([3.0, 1.0, 2.0]) ** (-1 / 0.3)
  want = 0.9 * w / w.sum() + 0.1 * np.array([2, 1, 0]) / 3
  np.testing.assert_allclose(r.probabilities(), want, rtol=1e-12)
  assert r.probabilities() == pytest.approx([0.0872, 0.8334, 0.0794], abs=1e-4)  # on paper, to 4 places


def test_a_revisit_comes_only_after_enough_bodies_and_at_its_share():
  r = BodyReplay(0.25, seed=3)
  for i in range(curriculum.MIN_BODIES - 1):
    r.update(_body(i), 0.1 + i / 100)
  assert all(r.choose() is None for _ in range(50))  # too few kept: every body new
  r.update(_body(99), 0.05)
  picks = [r.choose() for _ in range(4000)]
  revisits = [p for p in picks if p is not None]
  assert len(revisits) / len(picks) == pytest.approx(0.25, abs=0.02) and r.revisits == len(revisits)
  p = r.probabilities()
  slowest = sum(b == _body(99) for b in revisits) / len(revisits)
  assert slowest == pytest.approx(p[-1], abs=0.03) and p[-1] == p.max()
  assert BodyReplay(0.0, seed=3).choose() is None
  with pytest.raises(ValueError, match='body_replay'):
    BodyReplay(1.0, seed=0)


def test_a_full_curriculum_keeps_the_slowest_and_rescores_a_revisited_body():
  r = BodyReplay(0.5, seed=0, capacity=3)
  for i, speed in enumerate([0.3, 0.1, 0.2, 0.15]):
    r.update(_body(i), speed)
  assert [b['params'] for b in r.bodies] == [_body(1), _body(2), _body(3)]  # the fastest (0.3) dropped
  r.update(_body(1), 0.4)
  assert [b['score'] for b in r.bodies] == [-0.4, -0.2, -0.15] and r.bodies[0]['visit'] == 5


def _bodies_over_episodes(trainer, n):
  out = []
  while len(out) < n:
    trainer.collect(1)
    if trainer.first:
      out.append(trainer.view.body_params)
  return out


def test_a_family_run_revisits_its_bodies_draws_the_same_new_ones_and_resumes_exactly(tmp_path):
  from pipeline.trainer import Trainer

  over = [f'bodies={FAMILY}', 'train_time_limit=0.3', 'seed=2']
  plain = Trainer(make_config('smoke', over), str(tmp_path / 'plain'))
  tr = Trainer(make_config('smoke', over + ['body_replay=0.6']), str(tmp_path / 'cur'))
  got = _bodies_over_episodes(tr, 30)
  assert tr.curriculum.revisits > 5
  new = []
  for b in got:
    if b not in new:
      new.append(b)
  assert len(new) == 30 - tr.curriculum.revisits
  # A revisit leaves the training stream alone: the new bodies are the plain run's, in its order.
  assert _bodies_over_episodes(plain, len(new)) == new
  # Scores are the episodes' centre-of-mass speeds: the kept bodies are ones already played.
  assert all(b['params'] in got for b in tr.curriculum.bodies)
  tr.save()
  after = _bodies_over_episodes(tr, 12)
  # Resumed (the checkpoint restores the global random states too), it chooses the same next bodies.
  again = Trainer(make_config('smoke', over + ['body_replay=0.6']), str(tmp_path / 'cur'), resume=True)
  assert _bodies_over_episodes(again, 12) == after and again.curriculum.revisits == tr.curriculum.revisits
  with pytest.raises(ValueError, match='body_replay needs a family'):
    Trainer(make_config('smoke', ['body_replay=0.5']), str(tmp_path / 'one'))
  from pipeline.trainer import train

  with pytest.raises(ValueError, match='body_replay needs a family'):  # before the references are searched
    train(str(tmp_path / 'one_cmd'), preset='smoke', overrides=['body_replay=0.5'])
  assert not os.path.exists(tmp_path / 'one_cmd')
  with pytest.raises(ValueError, match='body_replay'):
    Trainer(make_config('smoke', over + ['body_replay=1']), str(tmp_path / 'bad'))
