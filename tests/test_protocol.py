"""The one evaluation protocol: hand-computed selections, and for every learner a planted policy whose last
snapshot is worse than an earlier one is reported at the earlier one, on held-out seeds."""

import numpy as np
import pytest

from crawler_env import protocol

HELD_OUT = list(range(protocol.HELD_OUT_SEED, protocol.HELD_OUT_SEED + protocol.FINAL_EPISODES))


def summaries(times):
  return [dict(time_to_goal_s=t, mean_speed_mps=0.0 if t is None else 0.5 / t) for t in times]


def test_selection_runs_near_the_best_on_to_more_seeds_and_competes_there():
  times = {10_000 + i: t for i, t in enumerate([2.0, 1.0, 3.0, 2.0, 1.0, 4.0, 4.0, 4.0])}
  asked = []

  def evaluate(seeds):
    asked.append(list(seeds))
    return summaries([times[s] for s in seeds])

  # Off: the five seeds decide.
  sel = protocol.Selection(evaluate, 5, 0)
  ev, st, used, better = sel(7)
  assert st['time_to_goal_s'] == 2.0 and used is st and better and sel.best == [2.0, -1.0, 0.0, 7]
  assert asked == [[10_000, 10_001, 10_002, 10_003, 10_004]]
  # Near the best (2.0 <= 1.15 x 1.8): runs on to 8 seeds, 10,005-10,007, and competes on their median.
  asked.clear()
  sel = protocol.Selection(evaluate, 5, 8, best=[1.8, -1.0, 0.0, 3])
  ev, st, used, better = sel(7)
  assert asked[1] == [10_005, 10_006, 10_007] and used['episodes'] == 8 and st['episodes'] == 5
  assert not better and sel.best == [1.8, -1.0, 0.0, 3]  # median of 1, 1, 2, 2, 3, 4, 4, 4 is 2.5
  assert sel.key(ev, st, 7)[0] == [2.5, -1.0, 0.0, 7]
  # Beyond the margin (2.0 > 1.15 x 1.7): no candidate, nothing more run.
  asked.clear()
  sel = protocol.Selection(evaluate, 5, 8, best=[1.7, -1.0, 0.0, 3])
  assert sel(7)[3] is False and len(asked) == 1
  # A failing evaluation never runs on, and any arrival beats it.
  sel = protocol.Selection(lambda s: summaries([None] * len(s)), 5, 8)
  assert sel(1)[3] and sel.best == [np.inf, -0.0, -0.0, 1]
  # Among snapshots that never arrive, the one that crawls furthest (median speed) wins, not the first.
  now = dict(speed=0.0)
  sel = protocol.Selection(lambda s: [dict(time_to_goal_s=None, mean_speed_mps=now['speed'])] * len(s), 5, 8)
  wins = []
  for step, speed in ((1, 0.002), (2, 0.004), (3, 0.001)):
    now['speed'] = speed
    wins.append(sel(step)[3])
  assert wins == [True, True, False] and sel.best == [np.inf, -0.0, -0.004, 2]
  # A checkpoint's best from before the speed ([time, -fraction, step]) still compares.
  sel = protocol.Selection(evaluate, 5, 0, best=[1.5, -1.0, 3])
  assert sel(9)[3] is False and sel.best == [1.5, -1.0, 0.0, 3]
  with pytest.raises(ValueError, match='select_episodes'):
    protocol.Selection(evaluate, 5, 5)


def test_final_seeds_are_held_out_from_every_selection():
  seeds, ev, st = protocol.final(lambda s: summaries([1.0 + 0.1 * (x - 123) for x in s]), 5)
  assert seeds == [123, 124, 125, 126, 127] and st['time_to_goal_s'] == pytest.approx(1.2)
  with pytest.raises(ValueError, match='overlap the selection seeds'):
    protocol.final(lambda s: summaries([1.0] * len(s)), 20, first=9_990)


def test_the_policy_evaluator_steps_seeds_in_lockstep_as_one_by_one():
  from crawler_env.agent_view import AgentView, WorldConfig, flat_obs, run_episode

  world = WorldConfig(time_limit=0.5)
  w = np.linspace(-1, 1, 60)
  policy = lambda obs, first: np.tanh(np.asarray(obs)[:, :6] * w[:6] * 50)  # feedback on the readings
  batched = protocol.policy_evaluator(world, policy, width=2)([5, 6, 7])
  for s, b in zip([5, 6, 7], batched):
    one = run_episode(AgentView(world, seed=s), lambda o, first: policy(flat_obs(o)[None], first)[0]).summary
    assert one['distance_m'] == pytest.approx(b['distance_m'], abs=1e-12)
    assert one['episode_return'] == pytest.approx(b['episode_return'], abs=1e-12)
  assert batched[0]['distance_m'] != batched[1]['distance_m']  # the seeds' sensor noise differs


def test_sb3_reports_its_best_snapshot_not_its_last(tmp_path, monkeypatch):
  from baselines import sb3

  asked = []
  planted = {100: 3.0, 200: 1.5, 300: 2.5}  # agent steps -> time to goal of that policy

  def evaluator(model, xml=None, time_limit=None, oracle_s=None, limit_s=None, robust=False):
    def evaluate(seeds):
      asked.append((model.num_timesteps, list(seeds)))
      return summaries([planted[model.num_timesteps]] * len(seeds))

    return evaluate

  monkeypatch.setattr(sb3, 'evaluator', evaluator)
  out = sb3.train(
    'sac', str(tmp_path / 'sac'), env_steps=3000, eval_every=1000, refs=(3.0, 1.0), settings=dict(learning_starts=50)
  )
  assert out['time_to_goal_s'] == 1.5 and out['checkpoint_env_steps'] == 2000 and out['limit_ratio'] == 1.5
  assert out['seeds'] == HELD_OUT and out['episodes'] == 20 and out['checkpoint'] == sb3.BEST
  sel = [s for n, s in asked if s[0] >= protocol.SELECT_SEED]
  assert sel[0] == protocol.seeds(protocol.SELECT_SEED, 5) and all(set(s).isdisjoint(HELD_OUT) for s in sel)
  assert asked[-1] == (200, HELD_OUT)  # the final evaluation ran the reloaded best snapshot


def test_random_gaits_report_the_gait_the_protocol_chose(monkeypatch):
  from baselines import oracle

  train_times = iter(np.linspace(10.0, 1.0, 500))  # every new gait trains faster than the one before
  monkeypatch.setattr(oracle.rollout, 'time_to_goal', lambda physics, g: (float(next(train_times)), None))
  order, planted = [], [3.0, 1.5, 2.5]

  def evaluator(world, policy, oracle_s=None, limit_s=None, width=20, robust=False):
    def evaluate(seeds):
      a = tuple(np.round(policy([None], True)[0], 9))
      if a not in order:
        order.append(a)
      i = order.index(a)
      return summaries([planted[min(i, 2)]] * len(seeds))

    return evaluate

  monkeypatch.setattr(oracle.protocol, 'policy_evaluator', evaluator)
  out, progress = oracle.fixed_gait_baselines(None, 'random', 3 * 2000, 0, 3.0, 1.0, eval_every=2000)
  # At 2,000, 4,000 and 6,000 control steps, and where the budget ran out (the last gait is a candidate).
  assert [e['time_to_goal_s'] for e in progress['evaluations']] == [3.0, 1.5, 2.5, 2.5]
  assert [e['env_steps'] for e in progress['evaluations']][:3] == [2000, 4000, 6000]
  assert out['time_to_goal_s'] == 1.5 and out['checkpoint_env_steps'] == 4000 and out['seeds'] == HELD_OUT


def test_the_agent_reports_its_best_checkpoint_not_its_last(tmp_path, monkeypatch):
  from pipeline import trainer as tr

  real = tr.Trainer.evaluate

  def planted(self, episodes=None, seeds=None):
    seeds = list(seeds) if seeds is not None else protocol.seeds(protocol.SELECT_SEED, episodes or 5)
    t = {2: 1.5, 4: 2.5}[self.counters['iteration']]
    return [dict(s, time_to_goal_s=t) for s in real(self, seeds=seeds)]

  monkeypatch.setattr(tr.Trainer, 'evaluate', planted)
  ev = tr.train(logdir=str(tmp_path / 'run'), preset='smoke', overrides=['final_episodes=2', 'video=false'])
  assert ev['checkpoint'] == 'best' and ev['checkpoint_iteration'] == 2 and ev['seeds'] == [123, 124]


def test_the_robust_world_starts_strained_and_moving_with_process_noise():
  from crawler_env import crawler
  from crawler_env.agent_view import AgentView, WorldConfig

  world = WorldConfig(xml=crawler_env_variant('crawler3'))
  starts = []
  for seed in (1, 2, 1):
    view = AgentView(world, seed=seed, robust=True)
    view.reset()
    ph = view.physics
    starts.append((ph.positions().copy(), ph.velocities().copy()))
    rest = ph.body.rest_lengths
    assert np.all(np.abs(np.diff(starts[-1][0])) <= crawler.START_STRAIN * np.array(rest) + 1e-12)
    assert np.all(np.abs(starts[-1][1]) <= crawler.START_SPEED) and abs(ph.center_of_mass()[0]) < 1e-12
    assert view.env.task.process_noise == world.process_noise > 0
  assert np.array_equal(starts[0][0], starts[2][0]) and np.array_equal(starts[0][1], starts[2][1])
  assert not np.allclose(starts[0][0], starts[1][0]) and np.abs(np.diff(starts[1][0])).max() > 0.01 * min(rest)
  plain = AgentView(world, seed=1)
  plain.reset()
  assert np.all(plain.physics.positions() == 0) and plain.env.task.process_noise == 0


def crawler_env_variant(name):
  import crawler_env

  return crawler_env.variants()[name]
