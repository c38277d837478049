"""Sensors, rewards, actions and episode ends of the crawler task."""

import math

import numpy as np
import pytest

import crawler_env
from crawler_env import crawler, gait
from tests.test_physics import ode_params, ode_rhs

# Near the speed oracle's gait on the default body: reaches the goal in 3.68 s (benchmarks/landscape.py).
GAIT = np.array([0.16, 0.6, 0.56, -0.6, -0.58, 19.5])


def test_observation_is_sensors_only():
  env = crawler_env.load()
  obs = env.reset().observation
  assert list(obs) == ['imu', 'tof'] and obs['imu'].shape == (2,) and obs['tof'].shape == (2,)


def test_clean_sensors_equal_true_quantities_at_the_current_state():
  env = crawler_env.load(sensor_noise=False)
  env.reset()
  p = ode_params(env.physics)
  wall_front = 2.0 - 0.01
  for _ in range(60):
    obs = env.step(GAIT).observation
    ph = env.physics
    state = np.concatenate([ph.positions(), ph.velocities()])
    # The accelerometer is the ODE's acceleration at this state with this step's u: not one substep old.
    np.testing.assert_allclose(obs['imu'], ode_rhs(state, env.task.u, p)[2:], atol=1e-6)
    np.testing.assert_allclose(obs['tof'], wall_front - (ph.body_x() + 0.02), atol=1e-9)


def test_noisy_sensors_have_paper_bias_and_std():
  env = crawler_env.load(seed=3)
  env.reset()
  imu_err, tof_err = [], []
  for _ in range(3000):
    obs = env.step(GAIT).observation
    imu_err.append(obs['imu'] - env.physics.acceleration())
    tof_err.append(obs['tof'] - env.physics.tof_range())
    if env.task.success:
      env.reset()
  imu_err, tof_err = np.array(imu_err), np.array(tof_err)
  np.testing.assert_allclose(imu_err.mean(0), [0.05, 0.05], atol=0.015)
  np.testing.assert_allclose(imu_err.std(0), [0.2, 0.2], atol=0.01)
  np.testing.assert_allclose(tof_err.mean(0), [0.0, 0.0], atol=0.015)
  np.testing.assert_allclose(tof_err.std(0), [0.2, 0.2], atol=0.01)


def test_sensor_noise_is_seeded():
  a = [crawler_env.load(seed=7).reset().observation['tof'] for _ in range(2)]
  b = crawler_env.load(seed=8).reset().observation['tof']
  np.testing.assert_array_equal(a[0], a[1])
  assert not np.allclose(a[0], b)


def test_reward_terms_hand_computed():
  assert crawler.locomotion_reward(0.30, 0.28, 0.4) == pytest.approx(0.25 * 0.02 + 0.5 * 0.4)
  assert crawler.locomotion_reward(0.30, 0.31, -0.4) == pytest.approx(0.25 * -0.01)
  assert crawler.effort_reward(2.0, 1.0, -1.0) == pytest.approx(-0.01 * 4 - 0.01 * 1 - 0.01 * 9)
  assert crawler.self_intersection_reward(-0.05) == pytest.approx(-0.0005)
  assert crawler.self_intersection_reward(0.005) == pytest.approx(-0.00005)
  assert crawler.self_intersection_reward(0.02) == 0.0


def test_env_reward_is_sum_of_terms_from_true_state():
  env = crawler_env.load(action_mode='force', sensor_noise=False)
  env.reset()
  s1_prev, us = 0.0, [0.0, 0.0]
  for i in range(40):
    u = 1.2 * math.sin(0.2 * i)
    ts = env.step([u])
    s1, w1 = env.physics.center_of_mass()
    s2 = env.physics.strain()[0]
    expected = (
      0.25 * (s1 - s1_prev)
      + 0.5 * max(0, w1)
      - 0.01 * u * u
      - 0.01 * (u - us[0]) ** 2
      - 0.01 * (u - us[1]) ** 2
      - (0.01 * abs(s2) if s2 < 0.01 else 0.0)
    )
    assert ts.reward == pytest.approx(expected, abs=1e-12)
    assert ts.reward == pytest.approx(sum(env.task.reward_terms.values()))
    s1_prev, us = s1, [u, us[0]]


def test_success_ends_episode_with_bonus():
  env = crawler_env.load(sensor_noise=False)
  env.reset()
  n = 0
  while True:
    ts = env.step(GAIT)
    n += 1
    if ts.last():
      break
  assert env.task.success and ts.discount == 0.0
  assert env.task.reward_terms['r5'] == 2.0
  assert env.physics.center_of_mass()[0] >= 0.5
  assert n == 368  # this gait reaches the goal in 3.68 s


def test_time_limit_ends_episode_with_penalty():
  env = crawler_env.load(sensor_noise=False, time_limit=0.5)
  env.reset()
  rewards = [env.step(np.zeros(6)) for _ in range(50)]
  assert rewards[-1].last() and rewards[-1].discount == 1.0
  assert env.task.reward_terms['r5'] == -1.0
  assert not any(ts.last() for ts in rewards[:-1])


def test_gait_phase_is_continuous_when_omega_changes():
  g = gait.Gait(0.01)
  params = np.array([0.2, 0.7, 0.3, -0.4, 0.1, 5.0])
  us, phase = [], 0.0
  for i in range(400):
    params[-1] = 5.0 if i < 230 else 30.0
    assert g.phase == pytest.approx(math.fmod(phase, 2 * math.pi))
    us.append(g.step(params)[0])
    phase += params[-1] * 0.01
  # Max slope of u is sum_k k omega (|A_k| + |B_k|): no jump larger than one step of it.
  bound = 30.0 * 0.01 * (0.7 + 0.4 + 2 * (0.3 + 0.1))
  assert np.abs(np.diff(us)).max() <= bound + 1e-9
  # The paper's sin(k omega t) would jump at the switch (t = 2.3 s):
  t = 2.3
  naive = [gait.force(params, w * t) for w in (5.0, 30.0)]
  assert abs(naive[1] - naive[0]) > bound


def test_gait_force_matches_formula():
  a = np.array([0.1, 0.5, -0.2, 0.3, 0.4, 7.0])
  phi = 1.3
  expected = 0.1 + 0.5 * math.sin(phi) - 0.2 * math.sin(2 * phi) + 0.3 * math.cos(phi) + 0.4 * math.cos(2 * phi)
  assert gait.force(a, phi) == pytest.approx(expected)


def test_action_bounds_clipping_and_errors():
  env = crawler_env.load(sensor_noise=False)
  spec = env.action_spec()
  np.testing.assert_array_equal(spec.minimum, [-0.6, 0, -0.6, -0.6, -0.6, 0])
  np.testing.assert_array_equal(spec.maximum, [0.6, 0.6, 0.6, 0.6, 0.6, 40])
  env.reset()
  env.step([5.0, 0, 0, 0, 0, 100.0])
  np.testing.assert_array_equal(env.task.gait_params, [0.6, 0, 0, 0, 0, 40.0])
  assert env.task.u == [0.6]
  with pytest.raises(ValueError, match='NaN or inf'):
    env.step([np.nan, 0, 0, 0, 0, 1])
  with pytest.raises(ValueError, match='shape'):
    env.step([0.0, 1.0])
  force = crawler_env.load(action_mode='force', sensor_noise=False)
  assert force.action_spec().shape == (1,)
  np.testing.assert_array_equal(force.action_spec().maximum, [5.0])
  force.reset()
  force.step([9.0])
  assert force.task.u == [5.0]
  with pytest.raises(ValueError, match='NaN or inf'):
    force.step([np.inf])
  with pytest.raises(ValueError, match='action_mode'):
    crawler_env.load(action_mode='torque')


def test_more_harmonics_widen_the_action():
  env = crawler_env.load(n_harmonics=3)
  assert env.action_spec().shape == (8,)


def test_absolute_gait_phase_is_the_papers_sin_k_omega_t():
  cont = crawler_env.load(sensor_noise=False)
  absl = crawler_env.load(sensor_noise=False, gait_phase='absolute')
  a, b = [0.1, 0.5, 0.2, -0.3, 0.1, 20.0], [0.1, 0.5, 0.2, -0.3, 0.1, 30.0]
  for env in (cont, absl):
    env.reset()
  us = []
  for n in range(40):
    p = a if n < 25 else b
    cont.step(p)
    absl.step(p)
    us.append((cont.task.u[0], absl.task.u[0]))
  us = np.array(us)
  np.testing.assert_allclose(us[:25, 0], us[:25, 1], atol=1e-12)  # constant omega: the same forces
  t = 30 * 0.01
  assert us[30, 1] == pytest.approx(gait.force(b, 30.0 * t), abs=1e-12)  # omega' t, jumps at the switch
  phi = 25 * 20.0 * 0.01 + 5 * 30.0 * 0.01
  assert us[30, 0] == pytest.approx(gait.force(b, phi), abs=1e-9)  # continuous: phase carried on
  with pytest.raises(ValueError, match='gait_phase'):
    crawler_env.load(gait_phase='relative')


CRAWLER3 = crawler_env.variants()['crawler3']


def test_travelling_wave_lags_each_actuator_by_dphi():
  a = [0.1, 0.5, -0.2, 0.3, 0.4, 1.1, 7.0]  # (A0, A1, A2, B1, B2, dphi, omega)
  g = gait.Gait(0.01, phase=0.4, n_act=3)
  u = g.step(a)
  assert u == pytest.approx([gait.force(a, 0.4 - j * 1.1) for j in range(3)])
  assert gait.force(a, 0.4) == gait.force(a[:5] + a[6:], 0.4)  # dphi is not a harmonic
  assert g.phase == pytest.approx(0.4 + 7.0 * 0.01)
  low, high = gait.bounds(2, 0.6, 40.0, n_act=2)
  np.testing.assert_allclose(low, [-0.6, 0, -0.6, -0.6, -0.6, 0, 0])
  np.testing.assert_allclose(high, [0.6, 0.6, 0.6, 0.6, 0.6, 2 * math.pi, 40])
  assert gait.names(2, n_act=2)[-2:] == ['dphi', 'omega'] and gait.action_size(2, 1) == 6


def test_three_mass_task_sizes_rewards_and_forces():
  env = crawler_env.load(CRAWLER3, sensor_noise=False)
  assert env.action_spec().shape == (7,)
  obs = env.reset().observation
  assert obs['imu'].shape == (3,) and obs['tof'].shape == (3,)
  force = crawler_env.load(CRAWLER3, action_mode='force', sensor_noise=False)
  assert force.action_spec().shape == (2,)
  force.reset()
  s1_prev, hist, on = force.physics.center_of_mass()[0], [np.zeros(2), np.zeros(2)], np.zeros(2)
  for i in range(60):
    u = np.array([1.5 * math.sin(0.2 * i), -1.0 * math.cos(0.3 * i)])
    ts = force.step(u)
    ph = force.physics
    np.testing.assert_allclose(ph.data.qfrc_actuator, [u[0], u[1] - u[0], -u[1]], atol=1e-12)
    s1, w1 = ph.center_of_mass()
    s = ph.strain()[:2]
    effort = sum(-0.01 * x * x - 0.01 * (x - a) ** 2 - 0.01 * (x - b) ** 2 for x, a, b in zip(u, *hist))
    contact = sum(-0.01 * abs(x) for x in s if x < 0.01)
    assert ts.reward == pytest.approx(0.25 * (s1 - s1_prev) + 0.5 * max(0, w1) + effort + contact, abs=1e-12)
    s1_prev, hist, on = s1, [u, hist[0]], on + (s < 0.01)
  assert np.all((0 < on) & (on < 60))  # each link's r4 term was on for some steps and off for others
