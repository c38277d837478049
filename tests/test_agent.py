"""The learner's maths: shapes, gradients, KL terms, lambda-returns, normaliser, kinematic prior."""

import os

import numpy as np
import pytest
import torch

from agent.agent import Agent
from agent.behavior import Actor, ReturnNormalizer, lambda_return
from agent.replay import Replay
from agent.world_model import WorldModel, kl_terms
from pipeline.config import make_config

IMU, TOF, ACT, DT = 20, 20, 6, 0.1


def small_cfg(**kw):
  """The plain model fed the gait parameters: the learner's machinery on made-up sensor sizes (the grounded
  block, which reads the body's masses and forces, is tests/test_latent.py's)."""
  kw = dict({'ground.on': False, 'model_input': 'action'}, **kw)
  return make_config('smoke', [f'{k}={v}' for k, v in kw.items()]).learner


def batch(B=3, T=5, seed=0):
  g = torch.Generator().manual_seed(seed)
  first = torch.zeros(B, T)
  first[:, 0] = 1
  return dict(
    imu=torch.randn(B, T, IMU, generator=g),
    tof=torch.randn(B, T, TOF, generator=g),
    prev_action=torch.rand(B, T, ACT, generator=g) * 2 - 1,
    reward=torch.randn(B, T, generator=g),
    is_first=first,
    is_terminal=torch.zeros(B, T),
  )


def test_shapes_and_gradient_flow():
  cfg = small_cfg()
  wm = WorldModel(cfg, IMU, TOF, ACT, DT)
  loss, states, metrics, _ = wm.loss(batch())
  assert states['h'].shape == (3, 5, cfg.deter) and states['s'].shape == (3, 5, 4 + cfg.free_latent)
  loss.backward()
  for name in (
    'enc_imu',
    'enc_tof',
    'gru',
    'f1',
    'f2',
    'prior_net',
    'post_net',
    'dec_imu',
    'dec_tof',
    'dec_reward',
    'dec_cont',
  ):
    grads = [p.grad for p in getattr(wm, name).parameters()]
    assert all(g is not None for g in grads) and sum(g.abs().sum() for g in grads) > 0, name
  for k in ('kl_dyn', 'kl_rep', 'recon_imu', 'recon_tof', 'reward_nll'):
    assert np.isfinite(metrics[k])


def _gauss(n, seed):
  g = torch.Generator().manual_seed(seed)
  return (torch.randn(n, 3, generator=g).requires_grad_(), (torch.rand(n, 3, generator=g) + 0.5).requires_grad_())


def test_kl_terms_send_gradients_where_they_should():
  prior, post = _gauss(4, 1), _gauss(4, 2)
  kl_dyn, kl_rep = kl_terms(prior, post)
  torch.testing.assert_close(kl_dyn, kl_rep)  # same value, different gradient paths
  g = torch.autograd.grad(kl_dyn.sum(), [*prior, *post], allow_unused=True)
  assert g[0] is not None and g[1] is not None and g[2] is None and g[3] is None  # dyn trains the prior
  kl_dyn, kl_rep = kl_terms(prior, post)
  g = torch.autograd.grad(kl_rep.sum(), [*prior, *post], allow_unused=True)
  assert g[0] is None and g[1] is None and g[2] is not None and g[3] is not None  # rep trains the posterior
  # Closed form for one dimension: KL[N(m1, s1) || N(m2, s2)].
  m1, s1, m2, s2 = 0.3, 0.5, -0.2, 1.5
  expected = np.log(s2 / s1) + (s1**2 + (m1 - m2) ** 2) / (2 * s2**2) - 0.5
  kd, _ = kl_terms((torch.tensor([[m2]]), torch.tensor([[s2]])), (torch.tensor([[m1]]), torch.tensor([[s1]])))
  assert kd.item() == pytest.approx(expected, rel=1e-6)


def test_free_bits_clamp_stops_gradient_below_two_nats():
  cfg = small_cfg()
  wm = WorldModel(cfg, IMU, TOF, ACT, DT)
  b = batch()
  _, _, metrics, _ = wm.loss(b)
  assert metrics['loss_dyn'] >= cfg.free_bits - 1e-6 and metrics['loss_rep'] >= cfg.free_bits - 1e-6
  kl = torch.tensor([0.5, 1.0, 3.0], requires_grad=True)
  clamped = torch.clamp(kl, min=2.0).sum()
  clamped.backward()
  np.testing.assert_array_equal(kl.grad.numpy(), [0.0, 0.0, 1.0])
  assert clamped.item() == pytest.approx(2.0 + 2.0 + 3.0)


def test_lambda_return_hand_computed():
  r = torch.tensor([[1.0], [2.0]])
  v = torch.tensor([[0.5], [1.0], [3.0]])
  c = torch.tensor([[1.0], [0.5]])
  g, lam = 0.9, 0.8
  R1 = 2.0 + g * 0.5 * 3.0  # last step bootstraps from v_H
  R0 = 1.0 + g * 1.0 * ((1 - lam) * 1.0 + lam * R1)
  torch.testing.assert_close(lambda_return(r, v, c, g, lam), torch.tensor([[R0], [R1]]))
  # lam = 0 is the one-step TD target, lam = 1 the discounted Monte-Carlo return bootstrapped at H.
  torch.testing.assert_close(lambda_return(r, v, c, g, 0.0)[:, 0], torch.tensor([1 + g * 1.0, 2 + g * 0.5 * 3.0]))
  torch.testing.assert_close(
    lambda_return(r, v, torch.ones_like(c), g, 1.0)[0, 0], torch.tensor(1 + g * 2 + g * g * 3.0)
  )


def test_return_normaliser_percentiles_and_ema():
  n = ReturnNormalizer(decay=0.99)
  x = torch.arange(101, dtype=torch.float32)  # P5 = 5, P95 = 95
  assert n.update(x) == pytest.approx(90.0)
  assert n.update(x * 0) == pytest.approx(0.99 * 90.0)
  assert n.divisor() == pytest.approx(89.1)
  small = ReturnNormalizer()
  small.update(torch.full((10,), 0.3))
  assert small.divisor() == 1.0  # max(1, S)


@pytest.mark.parametrize('links', [1, 2, 3])
def test_prior_positions_integrate_velocities_exactly(links):
  cfg = small_cfg()
  wm = WorldModel(cfg, IMU, TOF, ACT, DT, links=links)
  P = 2 + 2 * links  # (s1, w1, s_2..s_N, w_2..w_N)
  assert wm.latent == P + cfg.free_latent
  s_prev = torch.randn(7, P + cfg.free_latent)
  h = torch.randn(7, cfg.deter)
  a = torch.rand(7, ACT)
  mean, std = wm.prior(h, s_prev, a)
  # Semi-implicit: the positions advance by the step's new velocities.
  torch.testing.assert_close(mean[:, 0], s_prev[:, 0] + DT * mean[:, 1])
  for j in range(links):  # each link's strain advances by its own new rate
    torch.testing.assert_close(mean[:, 2 + j], s_prev[:, 2 + j] + DT * mean[:, 2 + links + j])
  assert not torch.allclose(mean[:, 1], s_prev[:, 1])  # F1 moved the velocity, so the two integrators differ
  # F1 sees only velocities: shifting the positions leaves the rigid velocity update unchanged.
  shifted = s_prev.clone()
  shifted[:, 0] += 5.0
  m2, _ = wm.prior(h, shifted, a)
  torch.testing.assert_close(m2[:, 1], mean[:, 1])
  # The free dims' mean comes from h alone.
  other = s_prev.clone()
  other[:, :P] += 1.0
  m3, _ = wm.prior(h, other, a)
  torch.testing.assert_close(m3[:, P:], mean[:, P:])
  assert (std > 0).all()


def test_actor_samples_stay_in_bounds_and_log_prob_is_consistent():
  torch.manual_seed(0)
  actor = Actor(8, ACT, 16)
  feat = torch.randn(2000, 8) * 10
  a, pre = actor.sample(feat)
  assert a.min() >= -1 and a.max() <= 1
  from crawler_env import gait

  low, high = gait.bounds()
  env_a = gait.from_unit(a.numpy(), low, high)
  assert (env_a >= low).all() and (env_a <= high).all()
  # tanh change of variables against the direct formula.
  d = actor.dist(feat[:5])
  lp = Actor.log_prob(d, pre[:5])
  direct = (d.log_prob(pre[:5]) - torch.log(1 - torch.tanh(pre[:5]) ** 2)).sum(-1)
  torch.testing.assert_close(lp, direct, rtol=1e-4, atol=1e-4)


def test_replay_sampling_is_consecutive_and_marks_first():
  rep = Replay(50, dict(imu=2, tof=2, prev_action=3))
  for i in range(80):  # wraps around the ring
    rep.add(dict(imu=[i, i], tof=[0, 0], prev_action=[0, 0, 0], reward=i, is_first=float(i % 10 == 0), is_terminal=0.0))
  assert len(rep) == 50
  s = rep.sample(64, 6, np.random.default_rng(0))
  r = s['reward']
  assert s['imu'].shape == (64, 6, 2)
  np.testing.assert_array_equal(np.diff(r, axis=1), np.ones((64, 5)))  # consecutive, never across the write head
  assert r.min() >= 30 and r.max() <= 79  # only the 50 newest steps
  assert (s['is_first'][:, 0] == 1).all()
  with pytest.raises(ValueError, match='fewer than'):
    Replay(10, dict(imu=2, tof=2, prev_action=3)).sample(1, 5, np.random.default_rng(0))


def test_one_agent_train_step_reduces_nothing_to_nan():
  cfg = small_cfg()
  agent = Agent(cfg, IMU, TOF, ACT, DT)
  b = {k: v.numpy() for k, v in batch(4, 8).items()}
  m = agent.train(b)
  for k in ('model_loss', 'actor_loss', 'critic_loss', 'ret_005', 'ret_095', 'adv_std', 'ent'):
    assert np.isfinite(m[k]), k
  action, carry = agent.policy(dict(imu=np.zeros(IMU), tof=np.zeros(TOF)), agent.initial(), True)
  assert action.shape == (ACT,) and np.abs(action).max() <= 1


def test_forecast_rows_survive_an_episode_ending_inside_an_agent_step():
  from pipeline.forecast import step_rows

  np.testing.assert_array_equal(step_rows(4, 10, 41), [0, 10, 20, 30])
  np.testing.assert_array_equal(step_rows(5, 10, 35), [0, 10, 20, 30, 34])


def _numpy_batch(cfg, seed):
  rng = np.random.default_rng(seed)
  B, T = cfg.batch, cfg.seq_len
  return dict(
    imu=rng.normal(size=(B, T, IMU)).astype(np.float32),
    tof=rng.normal(size=(B, T, TOF)).astype(np.float32),
    prev_action=rng.uniform(-1, 1, (B, T, ACT)).astype(np.float32),
    reward=rng.normal(size=(B, T)).astype(np.float32),
    is_first=np.eye(B, T, 3, dtype=np.float32),
    is_terminal=np.zeros((B, T), np.float32),
  )


def per_step(agent):
  """The agent with the world model's per-step loops (the reference maths) in place of the fused ones."""
  agent.wm.observe_fused, agent.wm.imagine_fused = agent.wm.observe, agent.wm.imagine
  return agent


def _train_metrics(fused, steps=2):
  cfg = small_cfg(ac_warmup=0)
  torch.manual_seed(0)
  agent = Agent(cfg, IMU, TOF, ACT, DT)
  if not fused:
    per_step(agent)
  batch = _numpy_batch(cfg, 0)
  torch.manual_seed(1)
  return [agent.train(batch) for _ in range(steps)], agent


def test_fused_step_gives_the_plain_steps_losses():
  plain, a = _train_metrics(False)
  fused, b = _train_metrics(True)
  for mp, mf in zip(plain, fused):
    assert set(mp) == set(mf)
    for k in mp:
      assert mf[k] == pytest.approx(mp[k], rel=1e-4, abs=1e-5), k
  for (n, p), q in zip(a.wm.named_parameters(), b.wm.parameters()):
    torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-5, msg=n)


@pytest.mark.parametrize('phase', ['continuous', 'absolute'])
@pytest.mark.parametrize('repeat,body', [(1, None), (10, None), (10, 'crawler4')])
def test_torch_gait_gives_the_worlds_forces(phase, repeat, body):
  import crawler_env
  from agent.agent import GaitForces
  from crawler_env.agent_view import AgentView, WorldConfig

  xml = crawler_env.variants()[body] if body else ''
  view = AgentView(WorldConfig(xml=xml, action_repeat=repeat, gait_phase=phase), seed=0, sensor_noise=False, own=True)
  g = GaitForces(view.gait_spec, 'cpu')
  assert g.size == repeat * view.n_act
  obs, rng = view.reset(), np.random.default_rng(1)
  clock, ph = torch.zeros(1, 1), torch.zeros(1, 1)
  for _ in range(15):
    a = rng.uniform(-1, 1, view.act_dim)
    u, clock, ph = g(torch.tensor(a, dtype=torch.float32)[None], clock, ph)
    obs, _, _, _ = view.step(a)
    np.testing.assert_allclose(u[0].numpy(), obs['u'], atol=1e-4)
    assert clock.item() == pytest.approx(obs['clock'][0], abs=1e-5)
    assert np.cos(ph.item()) == pytest.approx(np.cos(obs['phase'][0]), abs=1e-4)


def test_paper_kl_direction_and_stop_gradients():
  p_mean, p_std = torch.zeros(3, 4, requires_grad=True), torch.ones(3, 4, requires_grad=True)
  q_mean, q_std = torch.full((3, 4), 0.5, requires_grad=True), torch.full((3, 4), 2.0, requires_grad=True)
  dyn, rep = kl_terms((p_mean, p_std), (q_mean, q_std), 'paper')
  # KL[N(0, 1) || N(0.5, 2)] per dim = log 2 + (1 + 0.25) / 8 - 1/2, times 4 dims.
  expected = 4 * (np.log(2.0) + 1.25 / 8 - 0.5)
  assert dyn[0].item() == pytest.approx(expected, rel=1e-5) and rep[0].item() == pytest.approx(expected, rel=1e-5)
  g = torch.autograd.grad(dyn.sum(), [p_mean, p_std, q_mean, q_std], allow_unused=True)
  assert g[0] is not None and g[1] is not None and g[2] is None and g[3] is None  # L2 trains the prior
  g = torch.autograd.grad(rep.sum(), [p_mean, p_std, q_mean, q_std], allow_unused=True)
  assert g[0] is None and g[1] is None and g[2] is not None and g[3] is not None  # L1 trains the posterior
  d_dyn, _ = kl_terms((p_mean, p_std), (q_mean, q_std), 'dreamer')
  assert d_dyn[0].item() != pytest.approx(expected, rel=1e-3)  # the other direction differs
  with pytest.raises(ValueError, match='kl'):
    kl_terms((p_mean, p_std), (q_mean, q_std), 'reverse')


def test_a_batch_row_depends_on_its_own_inputs_and_noise_only():
  cfg = small_cfg()
  torch.manual_seed(0)
  agent = Agent(cfg, IMU, TOF, ACT, DT)
  rng = np.random.default_rng(0)
  n = 6
  obs = dict(imu=rng.normal(size=(n, IMU)), tof=rng.normal(size=(n, TOF)))
  noise = rng.normal(size=(n, agent.wm.noise_size))
  a, carry = agent.policy_batch(obs, agent.initial(n), [True] * n, 'mode', noise)
  # Row 2 alone in the same batch size, the other rows replaced: the same action and latent, bit for bit.
  other = dict(imu=rng.normal(size=(n, IMU)), tof=rng.normal(size=(n, TOF)))
  other_noise = rng.normal(size=(n, agent.wm.noise_size))
  for k in other:
    other[k][4] = obs[k][2]
  other_noise[4] = noise[2]
  b, carry_b = agent.policy_batch(other, agent.initial(n), [True] * n, 'mode', other_noise)
  assert np.array_equal(a[2], b[4]) and torch.equal(carry['state']['s'][2], carry_b['state']['s'][4])
  assert not np.array_equal(a[2], b[2])
  # The noise is the posterior's draw: s = mean + std * noise (the last latent-size columns).
  _, _, (mean, std) = agent.wm.obs_step(
    agent.wm.initial(n),
    torch.zeros(n, ACT),
    torch.as_tensor(agent.norm['imu'](obs['imu'])),
    torch.as_tensor(agent.norm['tof'](obs['tof'])),
    torch.ones(n),
    noise=torch.as_tensor(noise, dtype=torch.float32),
  )
  e = cfg.embed
  torch.testing.assert_close(carry['state']['s'], mean + std * torch.as_tensor(noise[:, 2 * e :], dtype=torch.float32))


def test_corner_actions_are_bang_bang_amplitudes_at_any_phase():
  import crawler_env
  from agent.agent import random_actions
  from crawler_env import gait
  from crawler_env.agent_view import AgentView, WorldConfig

  view = AgentView(WorldConfig(xml=crawler_env.variants()['crawler3']), seed=0, record=False)
  assert view.phase_dims == [5, 6] and gait.names(2, view.n_act)[5:] == ['dphi', 'omega']
  assert AgentView(WorldConfig(), seed=0, record=False).phase_dims == [5]  # omega of A0, A1, A2, B1, B2, omega
  a = random_actions('corners', 4000, view.act_dim, view.phase_dims, generator=torch.Generator().manual_seed(0))
  bang = a[:, :5]
  assert set(bang.unique().tolist()) == {-1.0, 1.0} and abs(float(bang.mean())) < 0.03
  # The force is linear in the amplitudes only: the frequency and the wave's offset are drawn over their range.
  ph = a[:, 5:]
  assert float(ph.abs().max()) < 1 and ph.std(0).tolist() == pytest.approx([1 / np.sqrt(3)] * 2, abs=0.02)
  u = random_actions('random', 4000, 3, generator=torch.Generator().manual_seed(0))
  assert float(u.abs().max()) < 1 and float(u.std()) == pytest.approx(1 / np.sqrt(3), abs=0.02)


def _teacher_batch(cfg, seed):
  """_numpy_batch with the steps of even rows from step 3 on marked as the teacher's."""
  b = _numpy_batch(cfg, seed)
  b['teacher'] = np.zeros(b['reward'].shape + (1,), np.float32)
  b['teacher'][::2, 3:] = 1
  return b


def test_overlapped_updates_give_the_sequential_steps_numbers():
  """Step t's actor-critic update beside step t + 1's model update (train_many(overlap=True)) gives the
  metrics and weights of one step after another, bit for bit, warm-up included, and leaves torch's generator
  where they leave it."""
  cfg = small_cfg(ac_warmup=1)
  make = _numpy_batch

  def run(overlap):
    torch.manual_seed(3)
    agent = Agent(cfg, IMU, TOF, ACT, DT)
    metrics = agent.train_many([make(cfg, s) for s in range(4)], overlap=overlap)
    return metrics, agent, torch.rand(1).item()

  (seq, a, ra), (ovl, b, rb) = run(False), run(True)
  assert ra == rb and np.isnan(seq[0]['actor_loss']) and np.isnan(ovl[0]['actor_loss'])
  model_only = lambda m: {k: v for k, v in m.items() if np.isfinite(v)}
  assert model_only(seq[0]) == model_only(ovl[0]) and seq[1:] == ovl[1:]
  assert len(seq[1]) > len(model_only(seq[0]))  # the later steps carry the actor-critic's metrics too
  for (n, p), q in zip([*a.wm.named_parameters(), *a.ac.named_parameters()], [*b.wm.parameters(), *b.ac.parameters()]):
    assert torch.equal(p, q), n
  # The optimisers' moments and the return scale came back from the worker as the sequential steps left them.
  sa, sb = a.ac_state(), b.ac_state()
  assert sa['ret_norm'] == sb['ret_norm'] and sa['ret_norm']['scale'] is not None
  for k in ('actor_opt', 'critic_opt'):
    for i, st in sa[k]['state'].items():
      assert all(torch.equal(v, sb[k]['state'][i][n]) for n, v in st.items()), (k, i)
  b.close()


def test_a_dead_actor_critic_process_is_one_clear_error_and_leaves_no_file():
  cfg = small_cfg(ac_warmup=0)
  agent = Agent(cfg, IMU, TOF, ACT, DT)
  agent.train_many([_numpy_batch(cfg, 0)], overlap=True)
  proc = agent._worker.proc
  assert not os.path.exists(agent._worker.weights_path)  # unlinked once both mapped it (other tests' may exist)
  proc.kill()
  proc.wait()
  with pytest.raises(RuntimeError, match='actor-critic worker process'):
    agent.train_many([_numpy_batch(cfg, 1)], overlap=True)
  agent.close()


def test_the_body_head_adds_its_weighted_squared_error_and_nothing_else():
  cfg = small_cfg(body_id=2.0)
  torch.manual_seed(0)
  wm = WorldModel(cfg, IMU, TOF, ACT, DT, body_dim=3)
  b = dict(batch(), body=torch.tensor([[0.5, -1.0, 0.25]]).expand(3, 5, 3))
  torch.manual_seed(1)
  total, states, metrics, _ = wm.loss(b)
  by_hand = 0.5 * (wm.dec_body(wm.feat(states)) - b['body']).pow(2).sum(-1).mean().detach()
  assert metrics['body_nll'] == pytest.approx(float(by_hand), rel=1e-6)
  wm.cfg = small_cfg(body_id=0.0)  # same weights and noise, the term's weight 0
  torch.manual_seed(1)
  without, *_ = wm.loss(b)
  assert float(total - without) == pytest.approx(2.0 * cfg.beta_pred * float(by_hand), rel=1e-5)
  total.backward()
  assert sum(p.grad.abs().sum() for p in wm.gru.parameters()) > 0  # it shapes the recurrent state
  # No family, no head.
  assert WorldModel(cfg, IMU, TOF, ACT, DT).dec_body is None
