"""The MuJoCo crawler against the paper's equations, integrated independently."""

import math

import numpy as np
import pytest

import crawler_env
from crawler_env import friction


def ode_params(physics):
  b = physics.body
  return dict(
    m=b.masses,
    k=np.array(b.stiffnesses),
    c=np.array(b.dampings),
    F=b.friction_amplitude,
    N=b.anisotropy,
    eps=b.smoothing,
  )


def ode_rhs(state, u, p):
  """Paper eq. (2) for N masses in a row: d/dt (x_1..x_N, v_1..v_N); link j (k_j, c_j) joins masses j
  and j+1 and its actuator adds +u_j to mass j and -u_j to mass j+1 (N = 2: F_u = (+u, -u))."""
  n = len(p['m'])
  x, v = state[:n], state[n:]
  u = np.broadcast_to(np.asarray(u, float), (n - 1,))
  link = p['k'] * np.diff(x) + p['c'] * np.diff(v) + u  # tension of each link, pulling its ends together
  f = p['F'] * friction.sigma(v, p['N'], p['eps'])
  f[:-1] += link
  f[1:] -= link
  return np.concatenate([v, f / p['m']])


def rk4(state, u, p, h, n):
  for _ in range(n):
    k1 = ode_rhs(state, u, p)
    k2 = ode_rhs(state + h / 2 * k1, u, p)
    k3 = ode_rhs(state + h / 2 * k2, u, p)
    k4 = ode_rhs(state + h * k3, u, p)
    state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
  return state


def forcing(i, n_act):
  """u_j = 0.6 sin(2 pi 1.5 t - j) at control step i: crawls, and stays inside every link's range."""
  return [0.6 * math.sin(2 * math.pi * 1.5 * i * 0.01 - j) for j in range(n_act)]


@pytest.mark.parametrize('xml', [None, 'crawler3', 'crawler4'])
def test_dynamics_match_independent_ode_over_10s(xml):
  env = crawler_env.load(xml and crawler_env.variants()[xml], action_mode='force', sensor_noise=False)
  env.reset()
  ph = env.physics
  p, n = ode_params(ph), ph.body.n_masses
  state = np.zeros(2 * n)
  worst, strains = 0.0, []
  for i in range(1000):  # 10 s, held per control step
    u = forcing(i, n - 1)
    env.step(u)
    state = rk4(state, u, p, 5e-4, 20)  # RK4's own error here is < 1e-7 m (the same worst as at 1e-4 s)
    worst = max(worst, np.abs(ph.positions() - state[:n]).max())
    strains.append(ph.strain()[: n - 1])
  lo = -np.array(ph.body.rest_lengths) + 0.03  # the tendons' range (the ODE has no limit)
  assert np.min(np.array(strains) - lo) > 0.01 and np.max(strains) < 0.1
  assert ph.center_of_mass()[0] > 0.05  # it did crawl, so friction was exercised
  assert worst < 1e-3


def test_parameters_read_from_model_are_the_papers():
  p = ode_params(crawler_env.load().physics)
  np.testing.assert_allclose(p['m'], [0.2, 0.2])
  assert (p['k'], p['c'], p['N'], p['eps']) == (50.0, 0.1, 2.0, 0.01)  # N_f calibrated (docs/model.md)
  np.testing.assert_allclose(p['F'], [1.0, 1.0])


def test_actuator_pushes_base_forward_and_head_back():
  env = crawler_env.load(action_mode='force', sensor_noise=False)
  env.reset()
  env.physics.set_control([2.0])
  env.physics.forward()
  np.testing.assert_allclose(env.physics.data.qfrc_actuator, [2.0, -2.0])


def test_rigid_internal_decomposition():
  env = crawler_env.load(action_mode='force', sensor_noise=False)
  env.reset()
  for i in range(37):
    env.step([1.5 * math.sin(0.3 * i)])
  ph = env.physics
  m, M = ph.body.masses, ph.body.masses.sum()
  (x1, x2), (v1, v2) = ph.positions(), ph.velocities()
  s1, w1 = ph.center_of_mass()
  s2, w2 = ph.strain()
  assert s1 == pytest.approx((m[0] * x1 + m[1] * x2) / M)
  assert w1 == pytest.approx((m[0] * v1 + m[1] * v2) / M)
  assert (s2, w2) == pytest.approx((x2 - x1, v2 - v1))
  # Inverse map: x1 = s1 - m2 s2 / M, x2 = s1 + m1 s2 / M.
  assert (x1, x2) == pytest.approx((s1 - m[1] * s2 / M, s1 + m[0] * s2 / M))
  # Rigid motion: only the ground moves the centre of mass, M dw1/dt = F1 Sigma1 + F2 Sigma2.
  a = ph.data.qacc[ph.body.dof_adr]
  F = ph.body.friction_amplitude
  sig1 = friction.sigma((M * w1 - m[1] * w2) / M, ph.body.anisotropy, ph.body.smoothing)
  sig2 = friction.sigma((M * w1 + m[0] * w2) / M, ph.body.anisotropy, ph.body.smoothing)
  assert (m[0] * a[0] + m[1] * a[1]) == pytest.approx(F[0] * sig1 + F[1] * sig2, rel=1e-9)
  # Internal motion, derived from eq. (2): dw2/dt = -k mu s2 - b mu w2 + F2 S2/m2 - F1 S1/m1 - mu u.
  mu = 1 / m[0] + 1 / m[1]
  k, c, u = ph.body.stiffness, ph.body.damping, env.task.u[0]
  expected = -k * mu * s2 - c * mu * w2 + F[1] * sig2 / m[1] - F[0] * sig1 / m[0] - mu * u
  assert a[1] - a[0] == pytest.approx(expected, rel=1e-9)


def test_sigma_zero_at_rest_and_limits():
  for n, e in [(1.5, 0.01), (1.2, 0.05), (3.0, 0.002)]:
    assert friction.sigma(0.0, n, e) == pytest.approx(0.0, abs=1e-12)
    assert friction.sigma(-1e3, n, e) == pytest.approx(1.0)  # backward: full resistance
    assert friction.sigma(1e3, n, e) == pytest.approx((1 - n) / 2)  # forward: (1 - N_f) / 2
    v = np.linspace(-0.5, 0.5, 101)
    np.testing.assert_allclose(
      [friction.scalar_sigma(n, e)(x) for x in v], friction.sigma(v, n, e), rtol=1e-12, atol=1e-15
    )
  assert np.all(np.diff(friction.sigma(np.linspace(-1, 1, 201), 1.5, 0.01)) <= 0)
  with pytest.raises(ValueError, match='N_f must be > 1'):
    friction.v_offset(1.0, 0.01)


def test_friction_forces_applied_each_substep():
  env = crawler_env.load(action_mode='force', sensor_noise=False)
  env.reset()
  for _ in range(5):
    env.step([1.0])
  ph = env.physics
  np.testing.assert_allclose(ph.data.xfrc_applied[ph.body.body_ids, 0], ph.ground_force(), rtol=1e-12)


def test_process_noise_off_by_default_and_seeded_when_on():
  def run(**kw):
    env = crawler_env.load(action_mode='force', sensor_noise=False, **kw)
    env.reset()
    for _ in range(50):
      env.step([0.0])
    return env.physics.positions()

  np.testing.assert_array_equal(run(), np.zeros(2))
  a, b, c = run(process_noise=0.05, seed=1), run(process_noise=0.05, seed=1), run(process_noise=0.05, seed=2)
  np.testing.assert_array_equal(a, b)
  assert np.abs(a).max() > 1e-5 and not np.allclose(a, c)
