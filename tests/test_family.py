"""Body families: draws within the stated ranges and reproducible, one error naming a bad field, a body per
training episode (resumable), the gym face, episodes.csv, the grip-change ground and the adaptation measure."""

import json
import math
import os

import gymnasium as gym
import numpy as np
import pytest

import crawler_env
import rundir
from baselines import cache
from crawler_env import family, friction, rollout
from crawler_env.agent_view import AgentView, WorldConfig
from pipeline import adaptation
from pipeline.config import make_config

FAMILY = os.path.join(os.path.dirname(crawler_env.DEFAULT_XML), 'families', 'crawler2.json')
RESONANCE = os.path.join(os.path.dirname(FAMILY), 'crawler2_resonance.json')


def _family(tmp_path, **spec):
  path = tmp_path / 'family.json'
  path.write_text(json.dumps(dict(dict(segments=2, mass=[0.15, 0.7], stiffness={'log': [5, 500]}), **spec)))
  return str(path)


def test_draws_lie_in_their_ranges_and_repeat_with_the_seed():
  f = family.Family.load(FAMILY)
  draws = [f.draw(family.rng(family.TRAIN_STREAM, 0)) for _ in range(2)]
  assert draws[0] == draws[1]  # the same stream and seed: the same body
  many = [f.draw(g) for g in [family.rng(family.TRAIN_STREAM, 1)] for _ in range(300)]
  masses = np.array([d['mass'] for d in many])
  k = np.array([d['stiffness'][0] for d in many])
  assert masses.min() >= 0.15 and masses.max() <= 0.7 and masses.shape == (300, 2)
  assert abs(np.corrcoef(masses.T)[0, 1]) < 0.2  # each mass drawn on its own
  # log-uniform on [5, 500]: the median sits near the geometric mean 50, not the arithmetic 252.5
  assert 5 <= k.min() and k.max() <= 500 and 35 < np.median(k) < 70
  assert all(d['rest_length'] == [0.1] and d['friction_anisotropy'] == 2.0 for d in many)
  assert f.fields() == [
    'mass_1',
    'mass_2',
    'friction_amplitude_1',
    'friction_amplitude_2',
    'stiffness_1',
    'damping_1',
    'rest_length_1',
    'friction_anisotropy',
  ]
  assert len(f.flat(many[0])) == len(f.fields())


def test_a_drawn_body_is_the_generator_body_with_those_parameters(tmp_path):
  f = family.Family.load(FAMILY)
  params = family.held_out(f, 1)[0]
  ph = f.physics(params)
  path = f.write(params, str(tmp_path / 'drawn.xml'))
  assert cache.model_hash(rollout.physics_for(path)) == cache.model_hash(ph)
  assert ph.body.mass_list == params['mass'] and ph.body.stiffness == params['stiffness'][0]
  assert ph.body.friction_amplitude.tolist() == params['friction_amplitude']


@pytest.mark.parametrize(
  'spec, match',
  [
    (dict(mass=[0.7, 0.15]), r'mass: the range \[0.7, 0.15\] is empty'),
    (dict(damping=[-0.1, 0.2]), 'damping: must be >= 0'),
    (dict(friction_amplitude=[0, 1]), 'friction_amplitude: must be > 0'),
    (dict(rest_length=[0.03, 0.1]), 'rest_length = 0.03 gives no crawler'),
    (dict(segments=[2, 3]), 'action sizes would differ'),
    (dict(gait_bounds={'log': [0.3, 0.6]}), 'gait_bounds is one'),
    (dict(stiffness={'exp': [1, 2]}), 'stiffness: a dict range must be'),
    (dict(grip=1.0), r"unknown field\(s\) \['grip'\]"),
    (dict(resonance={'log': [4, 80]}), 'resonance and stiffness both set'),
  ],
)
def test_a_bad_family_is_one_error_naming_the_field(tmp_path, spec, match):
  with pytest.raises(family.FamilyError, match=match):
    family.Family.load(_family(tmp_path, **spec))


def test_a_resonance_family_draws_the_natural_frequency_and_turns_it_into_stiffness(tmp_path):
  f = family.Family.load(RESONANCE)
  draws = [f.draw(g) for g in [family.rng(family.TRAIN_STREAM, 1)] for _ in range(2000)]
  m = np.array([d['mass'] for d in draws])
  k = np.array([d['stiffness'][0] for d in draws])
  w = np.sqrt(k * (m[:, 0] + m[:, 1]) / (m[:, 0] * m[:, 1]))  # two masses on a spring: sqrt(k / mu)
  assert 4 - 1e-3 <= w.min() and w.max() <= 80 + 1e-3
  # log-uniform on [4, 80]: the median near the geometric mean sqrt(320) = 17.9, log(80/60) / log(20) = 9.6%
  # of the draws above 60 rad/s (stiff_body's 63); k log-uniform on [5, 500] puts 0.7% there
  assert 16 < np.median(w) < 20 and 0.08 < (w > 60).mean() < 0.12
  assert family.stiffness_for([0.2, 0.6], [40.0]) == pytest.approx([0.15 * 1600])  # mu = 0.12 / 0.8 kg
  assert family.resonance_of([0.2, 0.6], [240.0]) == pytest.approx([40.0])
  # drawn in stiffness's place in the stream: every other field is the stiffness family's draw
  a, b = family.Family.load(FAMILY).draw(family.rng(1, 5)), f.draw(family.rng(1, 5))
  assert a['stiffness'] != b['stiffness'] and dict(a, stiffness=0) == dict(b, stiffness=0)
  ph = f.physics(draws[0])
  assert ph.body.stiffness == draws[0]['stiffness'][0] and ph.body.mass_list == draws[0]['mass']
  # the body code reads the resonance, of any body: stiff_body's sqrt(400 / 0.1) = 63.2 rad/s of log [4, 80]
  assert f.coded_fields()[-1] == 'resonance_1' and 'stiffness_1' not in f.coded_fields()
  stiff = crawler_env.load(os.path.join(os.path.dirname(crawler_env.DEFAULT_XML), 'variants', 'stiff_body.xml'))
  want = 2 * math.log(math.sqrt(400 / 0.1) / 4) / math.log(20) - 1
  assert f.code(f.params_of(stiff.physics.body))[-1] == pytest.approx(want, abs=1e-5)
  for spec, match in [
    ([0.0, 80.0], 'resonance: must be > 0'),
    ([80.0, 4.0], 'resonance: the range .* is empty'),
    ([4.0, 5000.0], 'resonance = 5000 gives no crawler: .* resonates at 5000 rad/s'),  # 5 rad a 1 ms step
  ]:
    (tmp_path / 'r.json').write_text(json.dumps(dict(segments=2, resonance=spec)))
    with pytest.raises(family.FamilyError, match=match):
      family.Family.load(str(tmp_path / 'r.json'))


def test_a_family_file_that_is_not_json_says_so(tmp_path):
  (tmp_path / 'f.json').write_text('{"mass": [0.1,')
  with pytest.raises(family.FamilyError, match='not JSON'):
    family.Family.load(str(tmp_path / 'f.json'))
  with pytest.raises(family.FamilyError, match='cannot read'):
    family.Family.load(str(tmp_path / 'missing.json'))


def _masses_over_episodes(view, n):
  out = []
  for _ in range(n):
    view.reset()
    out.append(view.physics.body.mass_list)
    assert view.masses == out[-1] == view.body_params['mass']
  return out


def test_training_draws_a_body_per_episode_and_evaluation_a_body_per_seed():
  world = WorldConfig(bodies=FAMILY, train_time_limit=0.2)
  train = _masses_over_episodes(AgentView(world, seed=4, train=True, record=False), 3)
  assert len({tuple(m) for m in train}) == 3
  assert _masses_over_episodes(AgentView(world, seed=4, train=True, record=False), 3) == train
  ev = AgentView(world, seed=0, record=False)
  by_seed = {}
  for s in (7, 8, 7):
    ev.reseed(s)
    by_seed.setdefault(s, []).append(_masses_over_episodes(ev, 1)[0])
  assert by_seed[7][0] == by_seed[7][1] != by_seed[8][0]


def test_an_episode_state_carries_the_body_and_the_body_stream():
  world = WorldConfig(bodies=FAMILY, train_time_limit=0.3)
  a = AgentView(world, seed=2, train=True, record=False)
  a.reset()
  for _ in range(2):
    a.step(np.zeros(a.act_dim))
  state, noise = a.episode_state(), a.noise_state()
  b = AgentView(world, seed=99, train=True, record=False)
  b.load_episode_state(state)
  b.set_noise_state(noise)
  assert b.body_params == a.body_params
  oa, ob = a.step(np.ones(a.act_dim)), b.step(np.ones(b.act_dim))
  np.testing.assert_array_equal(oa[0]['imu'], ob[0]['imu'])
  a.reset(), b.reset()
  assert a.body_params == b.body_params  # the next draw of the same stream


def test_the_gym_env_gives_the_drawn_body_in_its_info():
  env = gym.make('crawler_env/CrawlerGait-v0', bodies=FAMILY)
  _, info = env.reset(seed=5)
  view = env.unwrapped.view
  assert info['body'] == view.body_params and info['body']['mass'] == view.physics.body.mass_list
  _, _, _, _, info2 = env.step(env.action_space.sample())
  assert info2['body'] == info['body']
  _, info3 = env.reset()
  assert info3['body'] != info['body']
  from gymnasium.utils.env_checker import check_env

  check_env(env.unwrapped, skip_render_check=True)


def test_episodes_csv_has_each_episodes_body(tmp_path):
  from pipeline.trainer import Trainer

  cfg = make_config('smoke', [f'bodies={FAMILY}', 'ground.on=false', 'train_time_limit=0.3'])
  tr = Trainer(cfg, str(tmp_path))
  drawn = [tr.view.body_params]
  while len(drawn) < 3:
    tr.collect(1)
    if tr.first:
      drawn.append(tr.view.body_params)
  rows = rundir.read_csv(os.path.join(str(tmp_path), rundir.EPISODES))
  assert len(rows) == 2
  for row, params in zip(rows, drawn):
    assert [float(row[k]) for k in tr.view.family.fields()] == tr.view.family.flat(params)
  assert [r['played'] for r in rows] == ['prefill', 'prefill']  # both inside the smoke prefill's 20 steps


def test_training_refuses_a_grounded_family_and_a_broken_one_before_any_work(tmp_path):
  from pipeline.trainer import train

  with pytest.raises(rundir.RunError, match='a family.s masses vary'):
    train(logdir=str(tmp_path / 'a'), preset='smoke', overrides=[f'bodies={FAMILY}', 'ground.on=true'])
  with pytest.raises(family.FamilyError, match='mass: the range'):
    train(
      logdir=str(tmp_path / 'b'),
      preset='smoke',
      overrides=[f'bodies={_family(tmp_path, mass=[1, 0.5])}', 'ground.on=false'],
    )
  assert not os.path.exists(tmp_path / 'a') and not os.path.exists(tmp_path / 'b')


def test_the_grip_halves_past_the_line_and_nowhere_before_it():
  xml = crawler_env.variants()['grip_change']
  plain, changed = rollout.physics_for(None), rollout.physics_for(xml)
  assert changed.body.grip_change == (0.3, 0.5)
  gait = [0.16, 0.6, 0.56, -0.6, -0.58, 19.5]  # near the default body's best fixed gait
  dt = crawler_env.crawler.CONTROL_TIMESTEP
  runs = []
  for ph in (plain, changed):
    with ph.reset_context():
      pass
    osc, xs = crawler_env.gait.Gait(dt), []
    for _ in range(300):
      ph.data.ctrl[0] = osc.step(gait)[0]
      ph.step(10)
      xs.append(ph.body_x().copy())
    runs.append(np.array(xs))
  # The same trajectory while every mass is short of x = 0.3, another once the head has crossed it.
  before = np.all(runs[0] < 0.3, axis=1)
  k = int(np.argmin(before))
  assert 0 < k < 300
  np.testing.assert_array_equal(runs[0][:k], runs[1][:k])
  assert np.abs(runs[0][k + 5 :] - runs[1][k + 5 :]).max() > 1e-4
  # Past the line the head's ground force is half the law's; the base's, behind it, the whole.
  v = changed.velocities()
  b = changed.body
  law = friction.sigma(v, b.anisotropy, b.smoothing)
  head_past = changed.body_x()[1] >= 0.3
  base_past = changed.body_x()[0] >= 0.3
  want = law * np.array([0.5 if base_past else 1.0, 0.5 if head_past else 1.0])
  np.testing.assert_allclose(changed.ground_force(), want)


def test_adaptation_counts_the_steps_until_the_speed_stays_near_the_limits():
  t = np.round(np.arange(0, 4.001, 0.01), 6)
  s1 = np.where(t < 1.0, 0.0, 0.2 * (t - 1.0))  # still for 1 s, then 0.2 m/s
  # Over the 0.5 s window the speed is 0.4 (t - 1) until t = 1.5: >= 0.8 x 0.24 from t = 1.48 (step 15 at 0.1 s).
  assert adaptation.adapted_at(t, s1, 0.24, 0.1) == 15
  assert adaptation.adapted_at(t, s1, 0.3, 0.1) is None  # 0.2 < 0.8 x 0.3: never
  slows = np.where(t < 3.0, 0.2 * t, 0.6)  # fast, then stops: not adapted at the end
  assert adaptation.adapted_at(t, slows, 0.2, 0.1) is None
  grid, med = adaptation.speed_curve([(t, s1), (t, 2 * s1), (t[:150], 3 * s1[:150])])
  i = grid.index(2.0)
  assert math.isclose(med[i], 0.3)  # the median of 0.2 and 0.4: the third episode ended at 1.49 s
  i = grid.index(1.2)
  assert math.isclose(med[i], np.median([0.08, 0.16, 0.24]))


def test_the_body_code_maps_each_varying_range_onto_minus_one_to_one(tmp_path):
  fam = family.Family.load(_family(tmp_path, mass=[0.2, 0.6], stiffness={'log': [10, 1000]}, damping=0.1))
  assert fam.coded_fields() == ['mass_1', 'mass_2', 'stiffness_1']  # damping fixed: nothing to tell
  params = dict(fam.draw(np.random.default_rng(0)), mass=[0.4, 0.2], stiffness=[100.0])
  np.testing.assert_allclose(fam.code(params), [0.0, -1.0, 0.0], atol=1e-6)  # log: 100 is mid-way
  np.testing.assert_allclose(fam.code(dict(params, stiffness=[1000.0], mass=[0.6, 0.5])), [1, 0.5, 1], atol=1e-6)


def test_a_body_id_run_stores_each_steps_body_code_and_keeps_its_head_on_one_body(tmp_path):
  from pipeline.evaluation import load_run
  from pipeline.trainer import Trainer, train

  cfg = make_config('smoke', [f'bodies={FAMILY}', 'ground.on=false', 'train_time_limit=0.3', 'body_id=1'])
  tr = Trainer(cfg, str(tmp_path / 'run'))
  codes = [tr.view.body_code]
  while len(codes) < 3:
    tr.collect(1)
    if tr.first:
      codes.append(tr.view.body_code)
  stored = tr.replay.data['body'][: len(tr.replay)]
  starts = np.flatnonzero(tr.replay.data['is_first'][: len(tr.replay)])
  assert len(starts) == 3 and len(codes[0]) == 6
  for i, code in enumerate(codes):  # every step of episode i carries body i's code
    end = starts[i + 1] if i + 1 < len(starts) else len(tr.replay)
    np.testing.assert_array_equal(stored[starts[i] : end], np.broadcast_to(code, (end - starts[i], 6)))
  assert not np.allclose(codes[0], codes[1])
  tr.save()
  # A family agent evaluated on one body keeps its head (the checkpoint loads as it was saved).
  _, view, agent, *_ = load_run(str(tmp_path / 'run'), crawler_env.DEFAULT_XML, None, [], 'last', 0)
  assert view.family is None and agent.wm.dec_body is not None
  from pipeline import latent

  fam = family.Family.load(FAMILY)
  lat = latent.measure(agent, cfg, [0, 1], say=None, family=fam)
  assert lat['body_code_fields'] == fam.coded_fields() and set(lat['body_code_rms']) == {'0.5', '1', '2'}
  assert all(np.isfinite(v) for v in lat['body_code_rms'].values())
  with pytest.raises(ValueError, match='body_id needs a family'):
    train(logdir=str(tmp_path / 'one'), preset='smoke', overrides=['body_id=1'])
  with pytest.raises(ValueError, match='every field .* is fixed'):
    fixed = _family(tmp_path, mass=0.2, stiffness=50)
    train(logdir=str(tmp_path / 'fixed'), preset='smoke', overrides=[f'bodies={fixed}', 'ground.on=false', 'body_id=1'])


def test_any_compiled_body_is_coded_by_the_family_and_a_drawn_one_round_trips():
  fam = family.Family.load(FAMILY)
  stiff = crawler_env.load(os.path.join(os.path.dirname(crawler_env.DEFAULT_XML), 'variants', 'stiff_body.xml'))
  # mass 0.2 of [0.15, 0.7], grip 1 of [0.7, 2.5], k 400 of log [5, 500], b 0.1 of [0.05, 0.2]
  k = 2 * math.log(400 / 5) / math.log(100) - 1
  want = [2 * 0.05 / 0.55 - 1] * 2 + [2 * 0.3 / 1.8 - 1] * 2 + [k, 2 * 0.05 / 0.15 - 1]
  np.testing.assert_allclose(fam.code(fam.params_of(stiff.physics.body)), want, atol=1e-5)
  params = fam.draw(np.random.default_rng(3))
  np.testing.assert_allclose(fam.code(fam.params_of(fam.physics(params).body)), fam.code(params), atol=1e-5)
  crawler3 = crawler_env.load(os.path.join(os.path.dirname(crawler_env.DEFAULT_XML), 'variants', 'crawler3.xml'))
  with pytest.raises(family.FamilyError, match='3 masses is not of this 2-mass family'):
    fam.params_of(crawler3.physics.body)


def test_the_body_code_errors_by_hand():
  from pipeline.latent import body_code_errors

  pred = np.array([[0.0, 0.0], [0.5, -0.5], [1.0, 0.2]])
  rms, last = body_code_errors(pred, np.array([1.0, 0.0]), [1, 2, 5])
  assert rms == pytest.approx({1: math.sqrt((0.25 + 0.25) / 2), 2: math.sqrt(0.04 / 2)})  # step 5: past the end
  np.testing.assert_allclose(last, [0.0, 0.2])
