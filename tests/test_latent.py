"""The grounded latent: the physical TOF decoder against MuJoCo's rangefinders, translation invariance,
the fit and forecast measures, forecast.mp4 on a smoke run."""

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from agent.config import GroundConfig
from agent.ground import POSITION_UNIT, STRAIN_UNIT, PhysicalTOF, com_offsets
from agent.world_model import WorldModel
from crawler_env.agent_view import AgentView, WorldConfig
from pipeline import latent
from pipeline.config import make_config, validate
from pipeline.forecast import open_loop
from rundir import RunError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GAIT = np.array([0.2, 0.9, 0.8, -0.9, -0.8, 0.3])  # in [-1, 1]^6: a gait that crawls


def test_com_offsets_by_hand():
  # Two masses 1 and 3 kg: the base sits 3/4 of the strain behind the centre of mass, the head 1/4 ahead.
  np.testing.assert_allclose(com_offsets([1.0, 3.0]), [[-0.75], [0.25]])
  # 1, 1, 2 kg: x_i - COM per unit strain of link j is [j < i] - (mass fraction beyond link j).
  C = com_offsets([1.0, 1.0, 2.0])
  np.testing.assert_allclose(C, [[-0.75, -0.5], [0.25, -0.5], [0.25, 0.5]])
  np.testing.assert_allclose(torch.tensor([0.25, 0.25, 0.5]) @ C, [0.0, 0.0], atol=1e-7)


@pytest.mark.parametrize('body', [None, 'crawler3'])
def test_physical_tof_reads_what_the_rangefinders_read(body):
  """The decoder fed the simulator's own centre of mass, strains and their step-mean rates reproduces the
  noise-free TOF readings: the step's newest exactly, each earlier one up to exactly how far the mass
  strayed from a straight line over the 0.1 s step (the decoder's one approximation)."""
  import crawler_env

  xml = crawler_env.variants()[body] if body else ''
  view = AgentView(WorldConfig(xml=xml), seed=0, sensor_noise=False)
  gait = GAIT if view.act_dim == 6 else np.r_[GAIT[:5], 0.0, GAIT[5]]
  obs = [view.reset()]
  for _ in range(15):
    obs.append(view.step(gait)[0])
  tr, K, n, dt = view.trace(), view.K, view.n_masses, view.dt
  com, strain, _ = latent.truth(tr, len(obs), K)
  rate = lambda y: np.vstack([np.zeros_like(y[:1]), np.diff(y, axis=0) / dt])
  s = np.concatenate([com[:, None] / POSITION_UNIT, rate(com[:, None]) / POSITION_UNIT], 1)
  s = np.concatenate([s, strain / STRAIN_UNIT, rate(strain) / STRAIN_UNIT], 1)
  dec = PhysicalTOF(view.masses, n * K, dt)
  with torch.no_grad():
    dec.offset.copy_(torch.as_tensor(obs[0]['tof'][:n]))
    pred = dec(torch.as_tensor(s, dtype=torch.float32)).numpy()
  err = np.abs(pred[1:] - np.stack([o['tof'] for o in obs[1:]]))
  assert com[-1] > 0.05  # it moved
  assert err[:, -n:].max() < 1e-5, err[:, -n:].max()
  x = tr.x
  for i in range(1, len(obs)):
    r = np.arange((i - 1) * K + 1, i * K + 1)
    lag = (i * K - r)[:, None] * (dt / K)
    chord = x[i * K] - lag * (x[i * K] - x[(i - 1) * K]) / dt
    np.testing.assert_allclose(err[i - 1].reshape(K, n), np.abs(x[r] - chord), atol=1e-5)
  assert 0 < err.mean() < 0.01  # millimetres, against the sensor's 0.2 m noise
  # And the centre of mass it implies is the simulator's: x = COM + C strain.
  x = com[:, None] + strain @ com_offsets(view.masses).numpy().T
  np.testing.assert_allclose(x, latent.truth(tr, len(obs), K)[2], atol=1e-9)


def test_step_mean_strain_by_hand():
  """K = 2 control steps an agent step: step i's mean is over control rows 2i - 1 and 2i, the reset's own at 0;
  a last step cut short by the episode's end averages the rows it has."""
  from crawler_env.agent_view import Trace

  strain = np.array([0.0, 1.0, 3.0, -2.0, 4.0, 5.0])  # rows 0-5: the reset, then five control steps
  x = np.stack([np.zeros(6), strain], 1)
  z = np.zeros(6)
  tr = Trace(t=z, x=x, s1=z, imu=x, tof=x, u=z[:, None])
  want = [[0.0], [2.0], [1.0], [5.0]]  # (1 + 3) / 2, (-2 + 4) / 2, row 5 alone
  np.testing.assert_allclose(latent.step_mean_strain(tr, 4, 2), want)
  # A latent that is the step mean fits it exactly, and the strain at the step less well.
  s2 = np.array(want) * 3.0 - 1.0
  assert latent._strain_fit(np.array(want), s2, 1) < 1e-12
  assert latent._strain_fit(strain[[0, 2, 4, 5], None], s2, 1) > 0.1


# The grounded block with none of its refinements: each test turns on the one it checks.
BARE = GroundConfig.bare().refinements()


def bare(**kw):
  """Overrides of the bare grounded block with kw's group fields (and any other field) set."""
  group = {f.name for f in dataclasses.fields(GroundConfig)}
  fields = {('ground.' + k if k in group else k): v for k, v in dict(BARE, **kw).items()}
  return ['ground.on=true'] + [f'{k}={v}' for k, v in fields.items()]


def _model(strain_scale=0.1, **kw):
  cfg = make_config('smoke', bare(**kw)).learner
  torch.manual_seed(0)
  return WorldModel(cfg, 20, 20, 6, 0.1, masses=[1.0, 2.0], strain_scale=strain_scale)


def test_grounded_model_is_translation_invariant():
  """Shifting s1 changes nothing but the TOF prediction, which moves by exactly the shift in metres."""
  wm = _model()
  wm.dec_tof.set_norm(np.full(20, 1.5), np.full(20, 0.2))
  g = torch.Generator().manual_seed(1)
  state = dict(h=torch.randn(4, wm.cfg.deter, generator=g), s=torch.randn(4, wm.latent, generator=g))
  shifted = dict(h=state['h'], s=state['s'] + torch.eye(wm.latent)[0] * 3.0)
  a = torch.rand(4, 6, generator=g) * 2 - 1
  with torch.no_grad():
    (s0, p0), (s1, p1) = wm.img_step(state, a, sample=False), wm.img_step(shifted, a, sample=False)
    torch.testing.assert_close(s0['h'], s1['h'])
    torch.testing.assert_close(p1[0] - p0[0], torch.eye(wm.latent)[0].expand(4, -1) * 3.0)
    f0, f1 = wm.feat(s0), wm.feat(s1)
    torch.testing.assert_close(wm.decode_imu(f0), wm.decode_imu(f1))
    torch.testing.assert_close(wm.dec_tof(f1) - wm.dec_tof(f0), torch.full((4, 20), -3.0 * POSITION_UNIT / 0.2))


def test_grounded_prior_moves_positions_by_the_new_velocities():
  wm = _model()
  s = torch.zeros(1, wm.latent)
  s[0, 1], s[0, 3] = 2.0, -1.0  # w1, w2
  with torch.no_grad():
    kin = wm.kinematics(s, torch.zeros(1, 6))
  # Semi-implicit: 0.1 s of the updated velocities, whatever F1 and F2 made of them.
  torch.testing.assert_close(kin[0, 0], 0.1 * kin[0, 1])
  torch.testing.assert_close(kin[0, 2], 0.1 * kin[0, 3])
  assert abs(float(kin[0, 1]) - 2.0) > 1e-4 and abs(float(kin[0, 3]) + 1.0) > 1e-4


def test_the_grounded_f1_reads_each_motors_step_mean_force():
  """Three masses, two motors, K = 3 forces each a step (time-major: u = (t0m0, t0m1, t1m0, ...)): w1's update
  sees each motor's mean force, not how the step spreads it; the plain F1 (and one told of no motors) reads
  the velocities alone."""
  cfg = make_config('smoke', bare(model_input='force')).learner
  torch.manual_seed(0)
  wm = WorldModel(cfg, 30, 30, 6, 0.1, links=2, masses=[1.0, 2.0, 1.0], motors=2)
  s = torch.zeros(1, wm.latent)
  u = lambda *f: torch.tensor([f], dtype=torch.float32)
  with torch.no_grad():
    w1 = lambda m, f: m.kinematics(s, f)[0, 1]
    spread, bunched, other = u(1, 0, 1, 0, 1, 0), u(3, 0, 0, 0, 0, 0), u(0, 1, 0, 1, 0, 1)
    torch.testing.assert_close(w1(wm, spread), w1(wm, bunched))  # each motor's mean: (1, 0)
    assert w1(wm, spread) != w1(wm, other) and w1(wm, spread) != w1(wm, 0 * spread)
    # The first layer's inputs: w1, the two w2, the two motors' means; nothing else.
    assert wm.f1[0].in_features == 1 + 2 + 2
    torch.manual_seed(0)
    blind = WorldModel(cfg, 30, 30, 6, 0.1, links=2, masses=[1.0, 2.0, 1.0])
    plain = WorldModel(make_config('smoke', ['ground.on=false']).learner, 30, 30, 6, 0.1, links=2, motors=2)
    for m in (blind, plain):
      torch.testing.assert_close(w1(m, spread), w1(m, other))


def _posterior_emits(wm, d):
  """The posterior network's output set to d in the physical slots and 0 elsewhere, whatever its inputs."""
  d = torch.tensor([d])
  with torch.no_grad():
    wm.post_head.linear.weight.zero_()
    wm.post_head.linear.bias.zero_()
    wm.post_head.linear.bias[: d.shape[1]] = d[0]
  return d


def _three_mass_model(**kw):
  cfg = make_config('smoke', bare(**kw)).learner
  torch.manual_seed(0)
  return WorldModel(cfg, 30, 30, 6, 0.1, links=2, masses=[1.0, 2.0, 1.0])


def test_the_grounded_prior_kinematics_by_hand_on_three_masses():
  """The prior's physical mean written out slot by slot on a body of two links, (s1, w1, s2a, s2b, w2a, w2b):
  velocities by F1's and F2's outputs, positions by the new velocities (semi-implicit)."""
  wm = _three_mass_model()
  dt = 0.1
  out = torch.tensor([0.5, -2.0, 3.0])  # F1's and F2's outputs: w1's and each link's w2's rate
  with torch.no_grad():
    for net, b in ((wm.f1, out[:1]), (wm.f2, out[1:])):
      net[-1].weight.zero_()
      net[-1].bias.copy_(b)
    s = torch.zeros(1, wm.latent)
    s[0, :6] = torch.tensor([1.0, 0.2, 0.3, -0.4, 0.05, -0.06])
    kin = wm.kinematics(s, torch.zeros(1, 6))[0]
  w1, w2a, w2b = 0.2 + dt * 0.5, 0.05 + dt * -2.0, -0.06 + dt * 3.0
  want = [1.0 + dt * w1, w1, 0.3 + dt * w2a, -0.4 + dt * w2b, w2a, w2b]
  torch.testing.assert_close(kin, torch.tensor(want))


def test_the_grounded_posterior_by_hand_on_three_masses():
  """The grounded posterior, slot by slot on (s1, w1, s2a, s2b, w2a, w2b): the kinematics it is given, the
  network's corrections of the strains' rates moving the strains by dt times as much, (s1, w1) moved by the
  Kalman gains times the innovation's centre of mass (the network's own correction of them unused); at a reset
  the network sets every slot; the block at rest where an episode starts."""
  wm = _three_mass_model()
  wm.dec_tof.set_norm(np.full(30, 1.5), np.full(30, 0.2))
  dt = 0.1
  prev = torch.tensor([[1.0, 0.2, 0.3, -0.4, 0.05, -0.06]])
  want_kin = torch.tensor([[1.0 + dt * 0.2, 0.2, 0.3 + dt * 0.05, -0.4 - dt * 0.06, 0.05, -0.06]])
  torch.testing.assert_close(prev @ wm.drift, want_kin)
  d = _posterior_emits(wm, [9.0, 1.0, 8.0, 7.0, 2.0, -3.0])
  with torch.no_grad():
    h, emb = torch.zeros(3, wm.cfg.deter), torch.zeros(3, wm.cfg.embed)
    kin = want_kin.expand(3, -1)
    # Every reading 0.05 m short of the prediction: every mass 5 cm further on, the centre of mass too.
    innov = torch.full((3, 30), -0.05 / 0.2)
    reset, start = torch.tensor([[0.0], [1.0], [0.0]]), torch.tensor([[0.0], [0.0], [1.0]])
    gains = torch.tensor([[0.25, 0.5]]).expand(3, -1)
    mean, _ = wm.posterior(h, emb, emb, kin, reset, innov, start, gains)
  com = 0.05 / POSITION_UNIT  # the innovation's centre of mass, in POSITION_UNITs
  step = torch.tensor([0.25 * com, 0.5 * com, dt * 2.0, dt * -3.0, 2.0, -3.0])
  torch.testing.assert_close(mean[0, :6], kin[0] + step)
  torch.testing.assert_close(mean[1, :6], kin[0] + d[0])
  torch.testing.assert_close(mean[2, :6], torch.zeros(6))  # at rest where the episode starts
  torch.testing.assert_close(mean[2, 6:], mean[0, 6:])


@pytest.mark.parametrize('ground, masses', [(False, [1.0, 1.0]), (True, [1.0, 1.0]), (True, [1.0, 0.5, 2.0])])
def test_fused_grounded_step_gives_the_plain_steps_losses(ground, masses):
  # The fused loop folds the filter into one product a step (`_grounded_maps`); resets and starts mid-sequence.
  from agent.agent import Agent

  results = []
  for fused in (False, True):
    over = [f'ground.on={ground}', 'ground.imu_physics=0', 'model_input=action', 'ac_warmup=0']
    cfg = make_config('smoke', over).learner
    torch.manual_seed(0)
    D = 10 * len(masses)
    agent = Agent(cfg, D, D, 6, 0.1, links=len(masses) - 1, masses=masses)
    if not fused:  # the per-step loops, the reference maths
      agent.wm.observe_fused, agent.wm.imagine_fused = agent.wm.observe, agent.wm.imagine
    rng = np.random.default_rng(0)
    B, T = cfg.batch, cfg.seq_len
    batch = dict(
      imu=rng.normal(size=(B, T, D)).astype(np.float32),
      tof=rng.normal(1.5, 0.2, size=(B, T, D)).astype(np.float32),
      prev_action=rng.uniform(-1, 1, (B, T, 6)).astype(np.float32),
      reward=rng.normal(size=(B, T)).astype(np.float32),
      is_first=np.eye(B, T, 3, dtype=np.float32),
      is_terminal=np.zeros((B, T), np.float32),
    )
    batch['is_start'] = (
      batch['is_first'] * (np.arange(B) % 2 == 0)[:, None]
    )  # odd rows: a sequence, not an episode, starts
    for row in batch['tof'].reshape(-1, D)[:50]:
      agent.observe_stats(dict(imu=np.zeros(D), tof=row))
    torch.manual_seed(1)
    results.append([agent.train(batch) for _ in range(2)])
  for mp, mf in zip(*results):
    for k in mp:
      assert mf[k] == pytest.approx(mp[k], rel=1e-4, abs=1e-5), k


def test_affine_residual_and_rows_by_hand():
  x = np.arange(6.0)
  y = 2 * x + 1 + np.array([1, -1, 1, -1, 1, -1]) * 0.01
  res, coef = latent.affine_residual(y, x)
  # The alternating part is nearly orthogonal to (x, 1); its RMS is 0.01 less what the fit absorbs.
  assert 0.0095 < res <= 0.01 and coef[0] == pytest.approx(2, abs=0.01)
  # Two agent steps of K = 2: rows 0, 1, 2, 3, 4; row 1 lies one control step (0.05 s) before step 1's end.
  xs, vs = np.array([[0.0], [1.0], [3.0]]), np.array([[0.0], [10.0], [20.0]])
  np.testing.assert_allclose(latent.positions_per_row(xs, vs, 5, 2, 0.05)[:, 0], [0.0, 0.5, 1.0, 2.0, 3.0])


def test_a_start_past_the_episode_is_clamped_and_said():
  said = []
  assert latent.start_step(5.0, 0.1, 10, say=said.append) == 8
  assert '5 s is past the episode end (0.90 s): starting at 0.80 s' in said[0]
  assert latent.start_step(0.5, 0.1, 10, say=said.append) == 5 and len(said) == 1


@pytest.fixture(scope='module')
def grounded_run(tmp_path_factory):
  run = str(tmp_path_factory.mktemp('grounded') / 'run')
  cmd = [sys.executable, os.path.join(ROOT, 'train.py'), '--logdir', run, '--preset', 'smoke', *bare(), 'seed=2']
  out = subprocess.run(cmd + ['--no-eval'], capture_output=True, text=True, timeout=600, cwd=ROOT)
  assert out.returncode == 0, out.stderr[-2000:]
  return run


def test_forecast_video_figure_and_errors_against_the_simulator(grounded_run, tmp_path):
  from pipeline.episodes import load_weights, make_agent, make_view, run_batch
  from pipeline.evaluation import evaluate_run

  out = evaluate_run(grounded_run, episodes=3, out_dir=str(tmp_path), forecast_video=True, forecast_start=0.3)
  for f in ('forecast.mp4', 'forecast.png', 'eval.json'):
    assert os.path.getsize(tmp_path / f) > 1000, f
  lat = json.loads((tmp_path / 'eval.json').read_text())['latent']
  assert lat['grounded'] and lat['episodes'] == 3 and lat['forecast_start_s'] == pytest.approx(0.3)
  assert lat['video']['frames'] > 50
  errs = lat['forecast_com_error_m']
  assert set(errs) == {'0.5', '1', '2'} and all(np.isfinite(v) for v in errs.values())
  assert np.isfinite(lat['com_residual_m']) and np.isfinite(lat['strain_residual_of_range'])
  assert 0 < lat['step_mean_strain_residual_of_range'] < 1
  assert out['latent'] == {k: v for k, v in lat.items()}
  # The 1 s error of one seed by hand: the model's s1 in metres against the simulator's own trajectory.
  from pipeline.config import load_config

  cfg = load_config(grounded_run)
  view = make_view(latent.forecast_config(cfg), 123)
  agent = make_agent(cfg, view)
  load_weights(agent, grounded_run, 'best')
  (ep,) = run_batch(agent, [view], [123], max_agent_steps=3 + 20 + 1)
  lat_f, x, v, _ = open_loop(agent, [ep.steps], 3 + 1)
  com_true = ep.trace.s1[13 * view.K] - ep.trace.s1[0]
  by_hand = abs(POSITION_UNIT * lat_f[0, 13, 0] - com_true)
  one = latent.measure(agent, cfg, [123], start_s=0.3, horizons_s=(1.0,))
  assert one['forecast_com_error_m']['1'] == pytest.approx(by_hand, rel=1e-6)
  com_start = ep.trace.s1[3 * view.K] - ep.trace.s1[0]
  drift = abs(POSITION_UNIT * (lat_f[0, 13, 0] - lat_f[0, 3, 0]) - (com_true - com_start))
  assert one['forecast_com_drift_m']['1'] == pytest.approx(drift, rel=1e-6)
  # s1's own error, no fit: the filtered episode's RMS of POSITION_UNIT s1 less the true centre of mass.
  n = len(run_batch(agent, [view], [123], max_agent_steps=3 + 10 + 1)[0].steps)  # measure's: to the 1 s horizon
  lat, *_ = open_loop(agent, [ep.steps[:n]], n)
  com, _, _ = latent.truth(ep.trace, n, view.K)
  s1_err = np.sqrt(np.mean((POSITION_UNIT * lat[0, :, 0] - com) ** 2))
  assert one['com_filter_error_m'] == pytest.approx(s1_err, rel=1e-5) and s1_err >= one['com_residual_m']


def test_the_latent_measures_leave_out_a_step_the_episode_ended_within():
  """A step cut short by the episode's end holds padded readings: 4 control steps of 10 into step 4, the
  complete steps are the reset and steps 1-3; an episode of whole steps keeps them all."""
  import types

  cut = types.SimpleNamespace(steps=[None] * 5, trace=[None] * (1 + 3 * 10 + 4))
  whole = types.SimpleNamespace(steps=[None] * 5, trace=[None] * (1 + 4 * 10))
  assert latent.complete_steps(cut, 10) == 4 and latent.complete_steps(whole, 10) == 5
  view = AgentView(WorldConfig(goal=0.02), seed=0)  # 2 cm: reached within a step by a full push
  view.reset()
  done, n = False, 0
  while not done:
    done = view.step(np.ones(view.act_dim))[2]
    n += 1
  ep = types.SimpleNamespace(steps=[None] * (n + 1), trace=view.trace())
  assert (len(view.trace()) - 1) % view.K != 0 and latent.complete_steps(ep, view.K) == n


def test_an_ungrounded_run_has_no_forecast_crawler(tmp_path):
  """One clear error before any episode runs, from the function and from the command."""
  from pipeline.evaluation import evaluate_run

  run = str(tmp_path / 'plain')
  cmd = [sys.executable, os.path.join(ROOT, 'train.py'), '--logdir', run, '--preset', 'smoke', '--no-eval']
  out = subprocess.run(cmd + ['ground.on=false', 'iterations=1'], capture_output=True, text=True, cwd=ROOT)
  assert out.returncode == 0, out.stderr[-2000:]
  with pytest.raises(ValueError, match=r'no grounded physical block \(ground.on=false\).*ground.on=true'):
    evaluate_run(run, episodes=2, out_dir=str(tmp_path / 'e'), forecast_video=True)
  assert not os.path.exists(tmp_path / 'e' / 'eval.json')
  cmd = [sys.executable, os.path.join(ROOT, 'evaluate.py'), run, '--episodes', '2', '--forecast']
  out = subprocess.run(
    cmd + ['--out', str(tmp_path / 'f')],
    capture_output=True,
    text=True,
    cwd=ROOT,
  )
  assert out.returncode != 0 and out.stderr.strip().count('\n') == 0 and 'ground.on=true' in out.stderr


def test_an_episode_start_pins_the_block_at_rest_and_sets_the_offsets():
  """Where an episode starts the crawler is at rest at the origin: its physical block is 0 there, and the
  offsets are the readings of the starts only (a replayed chunk's first step also resets the carry, but the
  crawler is anywhere)."""
  wm = _model()
  wm.dec_tof.set_norm(np.full(20, 1.5), np.full(20, 0.2))
  B, T = 2, 3
  tof = torch.zeros(B, T, 20)
  tof[0, 0], tof[1, 0] = 2.0, -1.0  # normalised: raw 1.9 m at the start, 1.3 m at a chunk's first step
  is_first = torch.zeros(B, T)
  is_first[:, 0] = 1
  is_start = torch.zeros(B, T)
  is_start[0, 0] = 1
  wm.dec_tof.start(tof, is_start)
  torch.testing.assert_close(wm.dec_tof.offset.data, torch.tensor([1.9, 1.9]))
  state = wm.initial(B)
  with torch.no_grad():
    _, _, (mean, _) = wm.obs_step(
      state, torch.zeros(B, 6), torch.zeros(B, 20), tof[:, 0], is_first[:, 0], False, None, is_start[:, 0]
    )
  assert (mean[0, : wm.phys] == 0).all() and (mean[1, : wm.phys] != 0).all()


def test_the_posterior_moves_positions_only_through_velocities_except_at_a_reset():
  """Away from a reset, s2 - kin = dt (w2 - kin), kin the previous state's kinematics with the accelerometers'
  change of w1 (the last step's owed share and this step's, dt times it on s1): a strain moves with its rate's
  correction; (s1, w1) with the Kalman gains."""
  wm = _model()
  wm.dec_tof.set_norm(np.full(20, 1.5), np.full(20, 0.2))
  wm.com_acc.set_norm(np.full(20, 0.3), np.full(20, 2.0))
  with torch.no_grad():
    wm.com_acc.bias.fill_(0.07)
  g = torch.Generator().manual_seed(3)
  state = dict(h=torch.randn(2, wm.cfg.deter, generator=g), s=torch.randn(2, wm.latent, generator=g))
  state['owed'] = torch.randn(2, 1, generator=g)
  state['cov'] = torch.tensor([[0.3, 0.1, 0.2]]).expand(2, -1)
  a, imu, tof = torch.zeros(2, 6), torch.randn(2, 20, generator=g), torch.randn(2, 20, generator=g)
  with torch.no_grad():
    # Row 1 resets its carry where a replayed chunk starts, not an episode (the crawler is anywhere).
    reset, start = torch.tensor([0.0, 1.0]), torch.zeros(2)
    out, _, (mean, _) = wm.obs_step(state, a, imu, tof, reset, sample=False, is_start=start)
  # By hand: 10 readings per mass, masses 1 and 2; reading k drives control step k + 1, so its share of this
  # step's mean velocity is (9 - k) / 10 of a control step's change (0.01 s x reading), the rest the next's.
  raw = (imu * 2.0 + 0.3).reshape(2, 10, 2) @ torch.tensor([1 / 3, 2 / 3]) - 0.07  # the centre of mass's, unbiased
  k = torch.arange(10.0)
  now = (0.01 * raw * (9 - k) / 10).sum(-1) / POSITION_UNIT
  torch.testing.assert_close(out['owed'][:, 0], (0.01 * raw * (k + 1) / 10).sum(-1) / POSITION_UNIT)
  kin = state['s'][:, : wm.phys] @ wm.drift
  kin[:, 1] += state['owed'][:, 0] + now
  kin[:, 0] += 0.1 * (state['owed'][:, 0] + now)
  kin = kin * torch.tensor([[1.0], [0.0]])  # the reset row's carry is 0
  d = mean[:, : wm.phys] - kin
  # (s1, w1) move by the Kalman gains times the innovation's centre of mass; the strain by dt x its rate's move.
  cov, gains = wm.kalman(state['cov'])
  innov = wm.dec_tof.com_innovation(tof - wm.dec_tof(kin))
  torch.testing.assert_close(d[0, :2], gains[0] * innov[0])
  torch.testing.assert_close(d[0, 2], 0.1 * d[0, 3])
  assert not torch.allclose(d[1, 2], 0.1 * d[1, 3])  # a reset: the positions are set from the TOF
  torch.testing.assert_close(out['cov'][0], cov[0])
  torch.testing.assert_close(out['cov'][1], wm.kalman.p0)  # after a reset the network's guess, not rest


def test_the_accelerometers_give_the_change_of_the_centre_of_mass_mean_velocity_the_simulator_makes():
  """ComAcceleration against the simulator's own centre of mass (noise-free readings, a random gait on two
  bodies): the steps' changes of mean velocity within 30% RMS, where taking each step's mean reading for its own
  step's change (no split between steps) is off by more than their size."""
  from agent.ground import ComAcceleration

  rng = np.random.default_rng(0)
  for xml in ('', 'assets/variants/crawler3.xml'):
    view = AgentView(WorldConfig(xml=xml), seed=0, sensor_noise=False)
    view.reset()
    base = rng.uniform(-1, 1, view.act_dim)
    for _ in range(30):
      if view.step(np.clip(base + 0.3 * rng.normal(size=view.act_dim), -1, 1))[2]:
        break
    tr, K, dt = view.trace(), view.K, view.dt
    T = (len(tr) - 1) // K
    v = np.diff(tr.s1[: T * K + 1 : K]) / dt  # each agent step's mean velocity, m/s
    imu = torch.as_tensor(tr.imu[1 : T * K + 1].reshape(T, -1), dtype=torch.float32)  # each step's readings
    with torch.no_grad():
      now, later = (
        x[:, 0].double().numpy() * POSITION_UNIT for x in ComAcceleration(view.masses, imu.shape[1], dt)(imu)
      )
    err = now[1:] + later[:-1] - np.diff(v)
    lumped = dt * (tr.imu[1 : T * K + 1].reshape(T, K, -1) @ (np.array(view.masses) / sum(view.masses))).mean(1)
    rms = lambda x: float(np.sqrt(np.mean(x**2)))
    assert rms(err) < 0.3 * rms(np.diff(v)), (xml, rms(err), rms(np.diff(v)))
    assert rms(lumped[1:] - np.diff(v)) > rms(np.diff(v)), xml


def test_the_kalman_gains_are_the_riccati_recursions_in_matrix_form():
  """ComKalman against the textbook filter in matrices: x = (s1, w1) advanced by F = [[1, dt], [0, 1]] with
  process noise q (dt^2, dt; dt, 1), read as s1 - mean lag x w1 with the TOF innovation's variance; from rest
  (covariance 0) and from a reset (the network's guess: one step's TOF, RESET_SPEED_STD of speed)."""
  from agent.ground import RESET_SPEED_STD, ComKalman

  masses, k, dt, tof_noise, v_noise = [1.0, 3.0], 10, 0.1, 0.2, 0.004
  kal = ComKalman(masses, 2 * k, dt, tof_noise, v_noise)
  w = np.array(masses) / sum(masses)
  r = tof_noise**2 * np.sum(w**2) / k / POSITION_UNIT**2
  q = (v_noise / POSITION_UNIT) ** 2
  F_, Q = np.array([[1, dt], [0, 1]]), q * np.array([[dt * dt, dt], [dt, 1]])
  H = np.array([[1.0, -(k - 1) / 2 * dt / k]])
  rest = np.zeros((2, 2))
  reset = np.diag([r, (RESET_SPEED_STD / POSITION_UNIT) ** 2])
  cov = kal.restart(torch.zeros(2, 3), torch.ones(2, 1), torch.tensor([[1.0], [0.0]]))
  for P in (rest, reset):
    torch.testing.assert_close(
      cov[0 if P is rest else 1].double(), torch.tensor([P[0, 0], P[0, 1], P[1, 1]]), atol=1e-6, rtol=1e-6
    )
  P = [rest, reset]
  for _ in range(30):
    cov, gains = kal(cov)
    for i in range(2):
      Pp = F_ @ P[i] @ F_.T + Q
      K = Pp @ H.T / (H @ Pp @ H.T + r)
      P[i] = (np.eye(2) - K @ H) @ Pp
      torch.testing.assert_close(gains[i].double(), torch.tensor(K[:, 0]), atol=1e-6, rtol=1e-4)
      torch.testing.assert_close(
        cov[i].double(), torch.tensor([P[i][0, 0], P[i][0, 1], P[i][1, 1]]), atol=1e-6, rtol=1e-4
      )
  # From rest the gains grow from 0 as the accelerometers' error builds up; from a reset they start high.
  assert float(kal(kal.restart(torch.zeros(1, 3), torch.ones(1, 1), torch.ones(1, 1)))[1][0, 0]) < 0.01


def test_the_tof_innovation_centre_of_mass_and_the_kalman_move_on_s1_and_w1_only():
  """A reading made by a state whose centre of mass is 0.3 units ahead of the prediction is an innovation of
  +0.3 units (strains alone move no centre of mass: 0); the posterior's (s1, w1) then move by the gains times
  it beyond what the network moves them, and nothing else does; after a reset the network sets them."""
  dec = PhysicalTOF([1.0, 3.0], 20, 0.1)
  dec.set_norm(np.full(20, 1.5), np.full(20, 0.2))
  pred = torch.tensor([[1.0, 2.0, 0.5, -1.0]])
  ahead, strained = pred.clone(), pred.clone()
  ahead[0, 0] += 0.3
  strained[0, 2] += 0.7
  torch.testing.assert_close(dec.com_innovation(dec(ahead) - dec(pred)), torch.tensor([[0.3]]))
  torch.testing.assert_close(dec.com_innovation(dec(strained) - dec(pred)), torch.tensor([[0.0]]), atol=1e-6, rtol=0)

  wm = _model()
  g = torch.Generator().manual_seed(3)
  h, a_emb, z_emb = (
    torch.randn(2, wm.cfg.deter, generator=g),
    torch.randn(2, 4, generator=g),
    torch.randn(2, 4, generator=g),
  )
  kin, innov = torch.randn(2, wm.phys, generator=g), torch.randn(2, 20, generator=g)
  reset, gains = torch.tensor([[0.0], [1.0]]), torch.tensor([[0.2, 0.7], [0.2, 0.7]])
  with torch.no_grad():
    m_on, _ = wm.posterior(h, a_emb, z_emb, kin, reset, innov, gains=gains)
    m_off, _ = wm.posterior(h, a_emb, z_emb, kin, reset, innov, gains=torch.zeros(2, 2))
  shift = gains[0] * wm.dec_tof.com_innovation(innov)[0]
  torch.testing.assert_close(m_on[0, :2], m_off[0, :2] + shift)
  torch.testing.assert_close(m_on[0, 2:], m_off[0, 2:])
  torch.testing.assert_close(m_on[1], m_off[1])  # after a reset


def test_a_grounded_checkpoint_from_before_the_mass_shares_still_loads():
  wm = _model()
  old = {k: v for k, v in wm.state_dict().items() if k != 'dec_tof.weight'}
  fresh = _model()
  fresh.load_state_dict(old)  # strict: a missing key would be an error
  torch.testing.assert_close(fresh.dec_tof.weight, torch.tensor([1 / 3, 2 / 3]))


def test_start_offsets_are_the_mean_reading_at_episode_starts_and_not_learned(tmp_path):
  from pipeline.trainer import Trainer

  wm = _model(start_offsets=True)
  assert not any(p is wm.dec_tof.offset for p in wm.parameters())
  rng = np.random.default_rng(0)
  starts = [rng.normal(1.9, 0.2, 20) for _ in range(3)]  # reading-major: k * 2 + mass
  for tof in starts:
    wm.dec_tof.observe_start(tof)
  want = np.mean([t.reshape(10, 2).mean(0) for t in starts], 0)
  np.testing.assert_allclose(wm.dec_tof.offset.numpy(), want, rtol=1e-6)
  assert float(wm.dec_tof.starts) == 3

  # The trainer hands the agent each episode's first reading as a start, and only that.
  t = Trainer(make_config('smoke', bare(start_offsets=True)), str(tmp_path / 'r'))
  dec = t.agent.wm.dec_tof
  first = t.obs['tof'].reshape(-1, 2).mean(0)
  np.testing.assert_allclose(dec.offset.numpy(), first, rtol=1e-6)
  t.collect(3)
  assert float(dec.starts) == 1


def test_start_steps_add_the_first_steps_readings_to_the_offsets_weighted_by_distinct_readings(tmp_path):
  from pipeline.trainer import Trainer

  wm = _model(start_offsets=True)
  wm.dec_tof.observe_start(np.full(20, 2.0))  # a reset: one reading per mass, repeated
  step = np.tile([1.0, 1.5], 10) + np.repeat(np.linspace(-0.1, 0.1, 10), 2)  # ten distinct readings per mass
  wm.dec_tof.observe_start(step, 10)
  np.testing.assert_allclose(wm.dec_tof.offset.numpy(), [(2.0 + 10 * 1.0) / 11, (2.0 + 10 * 1.5) / 11], rtol=1e-6)
  assert float(wm.dec_tof.starts) == 11

  t = Trainer(make_config('smoke', bare(start_offsets=True, start_steps=1)), str(tmp_path / 'r'))
  dec, k = t.agent.wm.dec_tof, t.agent.wm.dec_tof.k
  seen = [t.obs['tof']]
  add = t._add
  t._add = lambda obs, *a: seen.append(obs['tof']) or add(obs, *a)
  t.collect(3)
  reset, first_step = (np.asarray(x).reshape(k, 2).mean(0) for x in seen[:2])
  np.testing.assert_allclose(dec.offset.numpy(), (reset + k * first_step) / (1 + k), rtol=1e-5)
  assert float(dec.starts) == 1 + k  # the second step and later are not at rest


def _imu_decoder(masses, imu_dim, force_dim, form='free'):
  from agent.ground import PhysicalIMU

  dec = PhysicalIMU(masses, imu_dim, force_dim, 0.1, 8, form=form)
  dec.friction = torch.nn.Identity()  # friction(v) = v: shows the velocities it is handed
  return dec


class _OwnFriction(torch.nn.Module):
  """The Newton form's friction given (v_i, one-hot i, the step's forces): v_i times (2 for the base, 1 for
  the head), plus `per_newton` times the forces' sum."""

  def __init__(self, masses=2, per_newton=0.0):
    super().__init__()
    self.masses, self.per_newton = masses, per_newton

  def forward(self, own):
    forces = own[..., 1 + self.masses :]
    return own[..., 0:1] * (1.0 + own[..., 1:2]) + self.per_newton * forces.sum(-1, keepdim=True)


def test_physical_imu_newton_form_by_hand():
  from agent.ground import ACC_UNIT, FRICTION_UNIT

  dec = _imu_decoder([1.0, 3.0], 4, 2, form='newton')
  dec.friction = _OwnFriction()
  with torch.no_grad():
    dec.spring.fill_(0.002)  # 20 N/m
    dec.damper.fill_(0.01)  # 1 N s/m
    dec.gain.fill_(0.5)
    dec.bias.copy_(torch.tensor([0.001, 0.002]))
  s = torch.tensor([[5.0, 1.0, 3.0, 2.0]])  # s1, w1, s2, w2
  u = torch.tensor([[1.0, 3.0]])
  # Step-mean strain 3 - 0.1 / 2 * 2 = 2.9 units = 0.029 m, rate 0.02 m/s, mean force 2 N: the link pulls
  # 20 * 0.029 + 1 * 0.02 + 0.5 * 2 = 1.6 N, the base (1 kg) forward, the head (3 kg) back. Velocities
  # 0.085 and 0.105 m/s (as in the free form's case), friction 2 * 0.085 and 1 * 0.105.
  base = 1.6 / 1 + ACC_UNIT * 0.001 + FRICTION_UNIT * 0.17
  head = -1.6 / 3 + ACC_UNIT * 0.002 + FRICTION_UNIT * 0.105
  want = torch.tensor([[base, head]])
  torch.testing.assert_close(dec(s, u), want)
  # Friction also sees the step's forces (u = 1 and 3 N): a body that rings inside the step rubs by more than
  # its mean velocity says, and how much depends on the forcing.
  dec.friction = _OwnFriction(per_newton=0.01)
  torch.testing.assert_close(dec(s, u), want + FRICTION_UNIT * 0.04)
  dec.friction = _OwnFriction()
  # A spring or a damper enters by its magnitude: a negative coefficient pulls as its positive one does.
  with torch.no_grad():
    dec.spring.neg_()
    dec.damper.neg_()
  torch.testing.assert_close(dec(s, u), want)
  # Internal pulls cancel: sum_i m_i (a_i - bias_i - friction_i) = 0 for any latent, force and coefficients.
  with torch.no_grad():
    dec.spring.fill_(0.037)
    dec.damper.fill_(-0.2)
    dec.gain.fill_(1.3)
    dec.bias.zero_()
  dec.friction = torch.nn.Module()
  dec.friction.forward = lambda own: torch.zeros_like(own[..., :1])
  g = torch.Generator().manual_seed(0)
  a = dec(torch.randn(64, 4, generator=g), torch.randn(64, 2, generator=g))
  torch.testing.assert_close(a @ torch.tensor([1.0, 3.0]), torch.zeros(64), atol=1e-5, rtol=0)
  assert a.abs().min() > 0


def test_physical_imu_newton_form_starts_its_spring_where_told():
  from agent.ground import SPRING_UNIT, PhysicalIMU

  dec = PhysicalIMU([0.2, 0.2], 4, 2, 0.1, 8, form='newton', spring=100.0)
  assert SPRING_UNIT * float(dec.spring.detach().abs()) == pytest.approx(100.0)
  assert float(dec.damper.detach()) * 100.0 == pytest.approx(0.1) and float(dec.gain.detach()) == 1.0
  cfg = make_config('smoke', bare(model_input='force', imu_physics=1, imu_form='newton', imu_spring=40))
  wm = WorldModel(cfg.learner, 20, 20, 10, 0.1, masses=[0.2, 0.2])  # fed the K = 10 forces of a step
  assert SPRING_UNIT * float(wm.imu_physics.spring.detach().abs()) == pytest.approx(40.0)


def test_physical_imu_newton_form_refuses_a_body_without_a_motor_per_link():
  from agent.ground import PhysicalIMU

  with pytest.raises(ValueError, match='a motor per link: 2 motors, 1 links'):
    PhysicalIMU([1.0, 1.0], 4, 4, 0.1, 8, form='newton')
  with pytest.raises(ValueError, match=r"imu_form must be one of \('free', 'newton'\), got 'hooke'"):
    PhysicalIMU([1.0, 1.0], 4, 2, 0.1, 8, form='hooke')
  with pytest.raises(RunError, match="ground.imu_form must be one of .'free', 'newton'., got 'neuton'"):
    validate(make_config('smoke', bare(imu_form='neuton')))  # also with the term off


def test_physical_imu_by_hand():
  from agent.ground import ACC_UNIT, FRICTION_UNIT

  # Masses 1 and 3 kg, K = 2 readings a step, one actuator.
  dec = _imu_decoder([1.0, 3.0], 4, 2)
  with torch.no_grad():
    dec.strain.copy_(torch.tensor([[2.0], [-1.0]]))
    dec.rate.copy_(torch.tensor([[0.5], [0.0]]))
    dec.force.copy_(torch.tensor([[1.0], [-1.0]]))
    dec.bias.copy_(torch.tensor([0.1, 0.2]))
  s = torch.tensor([[5.0, 1.0, 3.0, 2.0]])  # s1, w1, s2, w2
  u = torch.tensor([[1.0, 3.0]])
  # Step-mean strain 3 - 0.1 / 2 * 2 = 2.9, mean force 2; velocities 0.1 w1 + 0.01 C w2 = 0.085, 0.105 m/s.
  want = ACC_UNIT * torch.tensor([[2 * 2.9 + 0.5 * 2 + 2 + 0.1, -2.9 - 2 + 0.2]])
  want = want + FRICTION_UNIT * torch.tensor([[0.085, 0.105]])
  torch.testing.assert_close(dec(s, u), want)
  torch.testing.assert_close(dec(s + torch.tensor([[7.0, 0, 0, 0]]), u), want)  # s1 plays no part
  # The loss: readings (reading-major) base 800, 1000 and head -400, -600 m/s^2, stds 100 and 200 per mass.
  dec.set_norm(torch.zeros(4), torch.tensor([100.0, 200.0, 100.0, 200.0]))
  imu = torch.tensor([[8.0, -2.0, 10.0, -3.0]])
  err = ((want[0] - torch.tensor([900.0, -500.0])) / torch.tensor([100.0, 200.0])).pow(2).sum()
  torch.testing.assert_close(dec.loss(s, u, imu), 0.5 * 2 * err)


@pytest.mark.parametrize('form', ['free', 'newton'])
def test_physical_imu_with_the_bodys_physics_reads_what_the_accelerometers_read(form):
  """Given the MJCF's own coefficients (k / m, b / m, B_u / m per mass, the IMU bias), the decoder fed the
  simulator's step-mean strain and rates reproduces each mass's mean clean reading over a step, once the
  step's mean friction (computed here from the simulator's velocities) is taken out: the map's signs, units
  and the readings' timing are the physics'. Its one approximation, the step-mean strain as the mean of the
  step's end points, is measured beside it."""
  from agent.ground import ACC_UNIT, DAMPER_UNIT, SPRING_UNIT
  from crawler_env import friction

  view = AgentView(WorldConfig(), seed=0, sensor_noise=False)
  obs = [view.reset()]
  for _ in range(30):
    obs.append(view.step(GAIT)[0])
  tr, K, n, dt = view.trace(), view.K, view.n_masses, view.dt
  body = view.env.physics.body
  m = np.array(view.masses)
  k, b = 50.0, 0.1  # assets/crawler.xml's tendon
  dec = _imu_decoder(list(m), n * K, K, form)
  dec.friction = torch.nn.Module()
  dec.friction.forward = lambda v: torch.zeros_like(v[..., : 1 if form == 'newton' else None])
  sign = np.array([1.0, -1.0])  # a stretched link pulls the base forward and the head back; u likewise
  with torch.no_grad():
    dec.bias.fill_(body.imu_bias / ACC_UNIT)
    if form == 'newton':  # the MJCF's k and b; the force enters at gain 1, as the model starts it
      dec.spring.fill_(k / SPRING_UNIT)
      dec.damper.fill_(b / DAMPER_UNIT)
    else:
      dec.strain.copy_(torch.as_tensor(sign * k / m * STRAIN_UNIT / ACC_UNIT)[:, None])
      dec.rate.copy_(torch.as_tensor(sign * b / m * STRAIN_UNIT / ACC_UNIT)[:, None])
      dec.force.copy_(torch.as_tensor(sign / m / ACC_UNIT)[:, None])
  rows = [np.arange((i - 1) * K + 1, i * K + 1) for i in range(1, len(obs))]
  strain = tr.x[:, 1] - tr.x[:, 0]
  w2 = np.array([strain[r[-1]] - strain[r[0] - 1] for r in rows]) / dt
  u = np.stack([tr.u[r].ravel() for r in rows])
  v = np.diff(tr.x, axis=0) / (dt / K)  # each control step's mean velocity
  fric = friction.sigma(v, body.anisotropy, body.smoothing) * body.friction_amplitude / m
  got = np.stack([tr.imu[r].mean(0) - fric[r - 1].mean(0) for r in rows])
  scale = np.sqrt(np.mean(got**2))
  assert scale > 1.0  # the readings carry metres per second squared

  def rms(mean_strain):
    s = np.zeros((len(rows), 4), np.float32)
    s[:, 2] = (mean_strain + 0.5 * dt * w2) / STRAIN_UNIT  # so that s2 - dt w2 / 2 is that mean
    s[:, 3] = w2 / STRAIN_UNIT
    with torch.no_grad():
      pred = dec(torch.as_tensor(s), torch.as_tensor(u, dtype=torch.float32)).numpy()
    return np.sqrt(np.mean((pred - got) ** 2))

  exact = rms(np.array([strain[r].mean() for r in rows]))
  assert exact < 0.12 * scale, (exact, scale)  # left: the friction's finite-difference velocities
  ends = rms(np.array([0.5 * (strain[r[-1]] + strain[r[0] - 1]) for r in rows]))
  assert exact < ends < 0.35 * scale, (exact, ends, scale)  # the decoder's approximation: about 0.3
  (dec.gain if form == 'newton' else dec.strain).data.neg_()  # Newton's spring cannot flip: its magnitude
  assert rms(np.array([strain[r].mean() for r in rows])) > 2 * ends  # a wrong sign would show


def test_strain_unit_sets_the_strains_metres():
  s = torch.tensor([[2.0, 1.0, 3.0, -4.0]])  # s1, w1, s2, w2 on masses 1 and 3 kg: C = (-0.75, 0.25)
  for unit in (0.01, 0.1):
    x, v = PhysicalTOF([1.0, 3.0], 4, 0.1, strain_unit=unit).kinematics(s)
    torch.testing.assert_close(x, torch.tensor([[0.2 - 0.75 * 3 * unit, 0.2 + 0.25 * 3 * unit]]))
    torch.testing.assert_close(v, torch.tensor([[0.1 + 0.75 * 4 * unit, 0.1 - 0.25 * 4 * unit]]))
  assert _model(strain_unit=0.1).dec_tof.strain_unit == 0.1


@pytest.mark.parametrize(
  'body, scale',
  # u_max = 5 N on every shipped body; k = 50 N/m (the paper's), 400 (stiff), 6.25 (soft: 0.8 m, more than
  # its 0.1 m rest length), 50 per link (crawler4).
  [('default', 0.1), ('stiff_body', 5 / 400), ('soft_body', 0.1), ('crawler4', 0.1), ('heavy_body', 0.1)],
)
def test_the_grounded_strain_unit_is_the_bodys_strain_scale_unless_set(body, scale):
  from bench.common import shipped_bodies
  from pipeline.episodes import make_agent, make_view

  cfg = make_config('cpu', ['ground.on=true', f'xml={shipped_bodies()[body]}'])
  view = make_view(cfg, seed=0)
  assert view.strain_scale == pytest.approx(scale)
  wm = make_agent(cfg, view).wm
  assert wm.dec_tof.strain_unit == pytest.approx(scale) and wm.imu_physics.strain_unit == pytest.approx(scale)
  assert _model(strain_scale=0.02).dec_tof.strain_unit == 0.01  # the bare block names its own 1 cm
  assert _model(strain_scale=0.02, strain_unit=0).dec_tof.strain_unit == 0.02


def test_the_tof_decoders_affine_map_is_the_decoder_and_the_position_update():
  """PhysicalTOF.affine (what the posterior's loop uses) against forward and com_innovation, on a 3-mass body with
  its own offsets and readings' norm."""
  g = torch.Generator().manual_seed(0)
  dec = PhysicalTOF([0.2, 0.3, 0.5], 12, 0.1, learned=True, strain_unit=0.0125)
  with torch.no_grad():
    dec.offset.copy_(torch.tensor([0.4, 0.5, 0.6]))
  dec.set_norm(torch.rand(12, generator=g), 0.1 + torch.rand(12, generator=g))
  s = torch.randn(64, 6 + 5, generator=g)  # (s1, w1, two strains, two rates) and free dims
  innov = torch.randn(64, 12, generator=g)
  A, c, gvec = dec.affine()
  torch.testing.assert_close(s[:, :6] @ A.T + c, dec(s))
  torch.testing.assert_close(innov @ gvec[:, None], dec.com_innovation(innov))
