"""The one interface every learner uses: gait held K steps, K stacked readings, named traces."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import crawler_env
from crawler_env import gait
from crawler_env.agent_view import AgentView, AgentViewEnv, WorldConfig, flat_obs, summary

FAST_GAIT = np.array([0.16, 0.6, 0.56, -0.6, -0.58, 19.5])  # 3.68 s to the goal on the default body


def test_unit_map_hits_the_bounds_and_inverts():
  low, high = crawler_env.load().physics.body.gait_bounds()
  np.testing.assert_allclose(gait.from_unit(-np.ones(6), low, high), low)
  np.testing.assert_allclose(gait.from_unit(np.ones(6), low, high), high)
  np.testing.assert_allclose(gait.from_unit(np.zeros(6), low, high), [0, 0.3, 0, 0, 0, 20])
  np.testing.assert_allclose(gait.from_unit(gait.to_unit(FAST_GAIT, low, high), low, high), FAST_GAIT)
  np.testing.assert_allclose(gait.from_unit(5 * np.ones(6), low, high), high)  # clipped


def test_view_holds_the_gait_and_stacks_readings_like_the_env():
  world = WorldConfig(time_limit=20.0)
  view = AgentView(world, seed=7)
  env = crawler_env.load(sensor_noise=True, seed=7, time_limit=20.0)
  action = gait.to_unit(FAST_GAIT, view.low, view.high)
  obs = view.reset()
  env.reset()
  assert obs['imu'].shape == (20,) and obs['tof'].shape == (20,)
  for _ in range(3):
    obs, r, done, success = view.step(action)
    steps = [env.step(view.gait(action)) for _ in range(10)]
    np.testing.assert_allclose(obs['imu'], np.concatenate([s.observation['imu'] for s in steps]))
    np.testing.assert_allclose(obs['tof'], np.concatenate([s.observation['tof'] for s in steps]))
    assert r == pytest.approx(sum(s.reward for s in steps)) and not done
  tr = view.trace()
  assert len(tr) == 31 and tr.t[0] == 0.0 and tr.t[-1] == pytest.approx(0.3)
  ph = view.physics
  assert tr.x1[-1] == ph.positions()[0] and tr.x2[-1] == ph.positions()[1] and tr.s1[-1] == ph.center_of_mass()[0]
  assert tr.imu.shape == (31, 2) and tr.u[-1] == view.env.task.u
  assert view.rest_length == pytest.approx(0.1)


def test_episode_ends_inside_an_agent_step_and_the_summary_reports_it():
  view = AgentView(WorldConfig(time_limit=20.0), seed=0, sensor_noise=False)
  action = gait.to_unit(FAST_GAIT, view.low, view.high)
  view.reset()
  done, n, ret = False, 0, 0.0
  while not done:
    obs, r, done, success = view.step(action)
    ret += r
    n += 1
  assert success and n == 37  # 368 control steps: the last agent step is cut after 8
  assert obs['imu'].shape == (20,)
  out = summary(view.trace(), ret, success, [FAST_GAIT] * n, oracle_s=3.2)
  assert out['time_to_goal_s'] == pytest.approx(3.68) and out['oracle_ratio'] == pytest.approx(3.68 / 3.2)
  assert out['mean_speed_mps'] == pytest.approx(view.physics.center_of_mass()[0] / 3.68)
  assert out['gait_params_first'] == pytest.approx(FAST_GAIT.tolist())
  with pytest.raises(ValueError, match='NaN'):
    view.step(np.full(6, np.nan))
  with pytest.raises(ValueError, match='shape'):
    view.step(np.zeros(3))


def test_gym_face_is_the_same_view():
  check_env(AgentViewEnv(WorldConfig(), seed=3, train=False), skip_render_check=True)
  env = AgentViewEnv(WorldConfig(), seed=3, train=False)
  obs, _ = env.reset(seed=3)
  view = AgentView(WorldConfig(), seed=3)
  np.testing.assert_allclose(obs, flat_obs(view.reset()), rtol=1e-6)
  a = np.array([0.2, 1, -0.5, 0.1, 0, 0.3], np.float32)
  o1, r1, term, trunc, info = env.step(a)
  o2, r2, _, _ = view.step(a.astype(float))
  np.testing.assert_allclose(o1, flat_obs(o2), rtol=1e-6)
  assert r1 == pytest.approx(r2) and env.control_steps == 10 and not (term or trunc)
  assert env.action_space.low.tolist() == [-1] * 6 and env.observation_space.shape == (40,)


def test_agent_interface_gym_id_passes_the_checker_and_is_the_view():
  import warnings

  import gymnasium as gym

  from crawler_env.gym_env import GAIT_ENV_ID

  with warnings.catch_warnings():
    warnings.simplefilter('error')
    warnings.filterwarnings('ignore', message='.*infinity')  # unbounded readings, as gymnasium's MuJoCo envs
    env = gym.make(GAIT_ENV_ID, action_repeat=5, train=False, render_mode='rgb_array')
    check_env(env.unwrapped)
  assert env.observation_space.shape == (20,) and env.unwrapped.view.K == 5
  obs, _ = env.reset(seed=4)
  assert env.render().shape == (360, 480, 3)
  view = AgentView(WorldConfig(action_repeat=5), seed=4)
  np.testing.assert_allclose(obs, flat_obs(view.reset()), rtol=1e-6)
  a = np.array([0.2, 1, -0.5, 0.1, 0, 0.3], np.float32)
  before = env.unwrapped.control_steps  # a running total over episodes (the SB3 budget)
  np.testing.assert_allclose(env.step(a)[0], flat_obs(view.step(a.astype(float))[0]), rtol=1e-6)
  assert env.unwrapped.control_steps - before == 5
  train_env = gym.make(GAIT_ENV_ID, xml=crawler_env.variants()['soft_body'], train=True).unwrapped
  assert train_env.view.world.xml.endswith('soft_body.xml') and train_env.view.world.action_repeat == 10
  assert train_env.view.env.task.process_noise > 0


def test_own_actuator_arrays_only_when_asked():
  action = gait.to_unit(FAST_GAIT, *crawler_env.load().physics.body.gait_bounds())
  plain, own = AgentView(WorldConfig(), seed=2), AgentView(WorldConfig(), seed=2, own=True)
  assert set(plain.reset()) == {'imu', 'tof'} and set(own.reset()) == {'imu', 'tof', 'u', 'clock', 'phase'}
  a, b = plain.step(action)[0], own.step(action)[0]
  np.testing.assert_array_equal(a['imu'], b['imu'])
  forces = [gait.force(FAST_GAIT, FAST_GAIT[-1] * 0.01 * i) for i in range(10)]
  np.testing.assert_allclose(b['u'], forces, rtol=1e-9)
  assert b['clock'][0] == pytest.approx(0.1) and b['phase'][0] == pytest.approx(FAST_GAIT[-1] * 0.1)


def test_episode_state_continues_an_episode_exactly():
  """Save mid-episode, run on, restore into a fresh view with the saved RNG: the same readings."""
  world = WorldConfig()
  view = AgentView(world, seed=9, train=True)
  action = gait.to_unit(FAST_GAIT, view.low, view.high)
  view.reset()
  for _ in range(4):
    view.step(action)
  state, rng = view.episode_state(), view.env.task.random.get_state()
  ahead = [view.step(action) for _ in range(3)]
  other = AgentView(world, seed=1, train=True)
  other.env.task.random.set_state(rng)
  other.load_episode_state(state)
  again = [other.step(action) for _ in range(3)]
  for (o1, r1, d1, s1), (o2, r2, d2, s2) in zip(ahead, again):
    np.testing.assert_array_equal(o1['imu'], o2['imu'])
    np.testing.assert_array_equal(o1['tof'], o2['tof'])
    assert (r1, d1, s1) == (r2, d2, s2)
  assert other.physics.data.time == view.physics.data.time == pytest.approx(0.7)


def test_lockstep_episodes_are_the_single_episodes():
  # Three views stepped together, each with its own open-loop schedule and time limit, end where
  # run_episode ends them; an ended episode gets no further observation.
  from crawler_env.agent_view import run_episode, run_episodes

  limits = (0.5, 1.0, 0.8)
  rng = np.random.default_rng(3)
  plans = [rng.uniform(-1, 1, size=(12, 6)) for _ in limits]
  views = [AgentView(WorldConfig(time_limit=t), seed=s) for s, t in enumerate(limits)]
  counters = [0, 0, 0]

  def act(obs, first):
    out = []
    for i, o in enumerate(obs):
      out.append(None if o is None else plans[i][counters[i]])
      counters[i] += o is not None
    return out

  together = run_episodes(views, act, max_agent_steps=12)
  for s, t in enumerate(limits):
    steps = iter(plans[s])
    alone = run_episode(AgentView(WorldConfig(time_limit=t), seed=s), lambda obs, first: next(steps), 12)
    ep = together[s]
    assert ep.summary == alone.summary and ep.episode_return == alone.episode_return
    np.testing.assert_array_equal(ep.trace.s1, alone.trace.s1)
    np.testing.assert_array_equal(ep.trace.imu, alone.trace.imu)
  # 0.1 s per agent step: the episodes end on their time limits after 5, 10 and 8 steps.
  assert [len(ep.gaits) for ep in together] == [5, 10, 8] and counters == [5, 10, 8]
