"""The N-segment body generator: the shipped bodies are its output, and bad sizes are one clear error."""

import mujoco
import numpy as np
import pytest

import crawler_env
from crawler_env import CrawlerModelError, agent_view, bodies, crawler
from tests.test_models import broken_copy


def _compiled_fields(model):
  """Every array and number of a compiled MjModel, by name."""
  out = {}
  for name in dir(model):
    if name.startswith('_'):
      continue
    try:
      v = getattr(model, name)
    except Exception:  # noqa: BLE001 - some attributes only exist for some models
      continue
    if isinstance(v, np.ndarray) or isinstance(v, (int, float)):
      out[name] = np.array(v)
  return out


def test_generator_two_masses_is_the_shipped_body(tmp_path):
  path = bodies.write(str(tmp_path / 'crawler2.xml'), 2)
  assert bodies.generate(2) == open(crawler_env.DEFAULT_XML).read()  # the file itself is the generator's
  a = _compiled_fields(mujoco.MjModel.from_xml_path(path))
  b = _compiled_fields(mujoco.MjModel.from_xml_path(crawler_env.DEFAULT_XML))
  assert set(a) == set(b) and len(a) > 100
  different = [k for k in a if a[k].shape != b[k].shape or not np.array_equal(a[k], b[k])]
  assert different == []


@pytest.mark.parametrize('n', [3, 4])
def test_shipped_segmented_bodies_are_generated(n):
  path = crawler_env.variants()[f'crawler{n}']
  assert open(path).read() == bodies.generate(n, scene='../scene.xml')
  body = crawler_env.load(path).physics.body
  assert (body.n_masses, body.n_links, body.n_act) == (n, n - 1, n - 1)
  assert body.names == ['base'] + [f'seg{j}' for j in range(1, n - 1)] + ['head']
  np.testing.assert_allclose(body.masses, 0.2)
  np.testing.assert_allclose(body.rest_lengths, 0.1)
  assert body.stiffnesses == [50.0] * (n - 1) and body.dampings == [0.1] * (n - 1)


@pytest.mark.parametrize('n', [2, 3, 4])
def test_every_ray_reaches_the_wall_and_the_centre_of_mass_starts_at_the_scene_mark(n, tmp_path):
  physics = crawler_env.load(bodies.write(str(tmp_path / 'c.xml'), n, mass=[0.1 * (i + 1) for i in range(n)])).physics
  wall = 2.0 - 0.01
  np.testing.assert_allclose(physics.tof_range(), wall - (physics.body_x() + bodies.HALF_LENGTH), atol=1e-9)
  x0 = physics.body_x()
  assert float(physics.body.masses @ x0 / physics.body.masses.sum()) == pytest.approx(bodies.COM_START)


def test_per_link_values_land_on_their_links(tmp_path):
  path = bodies.write(
    str(tmp_path / 'c.xml'),
    3,
    mass=[0.1, 0.2, 0.3],
    stiffness=[40, 60],
    damping=[0.1, 0.2],
    rest_length=[0.08, 0.12],
    friction_amplitude=[1, 2, 3],
  )
  b = crawler_env.load(path).physics.body
  np.testing.assert_allclose(b.masses, [0.1, 0.2, 0.3])
  assert b.stiffnesses == [40.0, 60.0] and b.dampings == [0.1, 0.2]
  np.testing.assert_allclose(b.rest_lengths, [0.08, 0.12])
  np.testing.assert_allclose(b.friction_amplitude, [1, 2, 3])


@pytest.mark.parametrize(
  'kw,message',
  [
    (dict(segments=1), 'segments must be an integer >= 2'),
    (dict(segments=3, mass=[0.2, -0.1, 0.2]), 'mass must be finite and > 0, got -0.1'),
    (dict(segments=3, stiffness=0), 'stiffness must be finite and > 0, got 0.0'),
    (dict(segments=3, rest_length=[0.1, -0.1]), 'rest_length must be finite and > 0, got -0.1'),
    (dict(segments=3, rest_length=[0.1, 0.03]), 'rest_length of link 2 is 0.03 m: the segments'),
    (dict(segments=3, mass=[0.2, 0.2]), 'mass needs 1 or 3 values, got 2'),
  ],
)
def test_bad_sizes_are_one_clear_error(kw, message):
  with pytest.raises(ValueError, match=message):
    bodies.generate(**kw)


def test_cli_writes_a_body_and_rejects_bad_input(tmp_path, capsys):
  out = tmp_path / 'sub' / 'c3.xml'
  bodies.main(['--segments', '3', '--out', str(out), '--stiffness', '40', '60'])
  assert crawler_env.load(str(out)).physics.body.stiffnesses == [40.0, 60.0]
  with pytest.raises(SystemExit):
    bodies.main(['--segments', '1', '--out', str(tmp_path / 'x.xml')])
  assert 'segments must be an integer >= 2' in capsys.readouterr().err
  assert not (tmp_path / 'x.xml').exists()


@pytest.mark.parametrize(
  'old,new,message',
  [
    (
      '<motor name="drive2" tendon="body_spring2" gear="-1" ctrlrange="-5 5"/>',
      '',
      'needs exactly 2 actuator(s) (drive1, drive2), has 1',
    ),
    ('<rangefinder name="seg1_tof" site="seg1_tof"/>', '', 'missing rangefinder sensor named "seg1_tof"'),
    ('<accelerometer name="seg1_imu" site="seg1_imu"/>', '', 'missing accelerometer sensor named "seg1_imu"'),
    ('"body_spring2"', '"spring2"', 'missing fixed tendon named "body_spring2"'),
    (
      '<numeric name="friction_amplitude" data="1 1 1"/>',
      '<numeric name="friction_amplitude" data="1 1"/>',
      'numeric "friction_amplitude" has 2 value(s), needs 3',
    ),
    ('<joint joint="seg1_x" coef="-1"/>', '<joint joint="base_x" coef="-1"/>', 'coef -1 on seg1_x'),
  ],
)
def test_three_mass_body_missing_a_piece_names_it(tmp_path, old, new, message):
  with pytest.raises(CrawlerModelError, match='broken3.xml') as e:
    crawler_env.load(broken_copy(tmp_path, old, new, 'broken3.xml', crawler_env.variants()['crawler3']))
  assert message in str(e.value)


@pytest.mark.parametrize('n', [3, 4])
def test_view_and_gym_env_take_their_sizes_from_the_body(n):
  import gymnasium as gym

  xml = crawler_env.variants()[f'crawler{n}']
  view = agent_view.AgentView(agent_view.WorldConfig(xml=xml), seed=0, own=True)
  assert view.obs_dims == dict(imu=n * 10, tof=n * 10) and view.act_dim == 7
  assert view.own_dims['u'] == (n - 1) * 10
  obs = view.reset()
  obs, *_ = view.step(np.zeros(7))
  tr = view.trace()
  assert tr.x.shape == (11, n) and tr.imu.shape == (11, n) and tr.u.shape == (11, n - 1)
  np.testing.assert_allclose(obs['u'].reshape(10, n - 1), tr.u[1:])
  env = gym.make('crawler_env/Crawler-v0', xml_file=xml)
  assert env.observation_space.shape == (2 * n,) and env.action_space.shape == (7,)
  _, info = env.reset(seed=0)
  assert len(info['strain']) == n - 1
  gait_env = gym.make('crawler_env/CrawlerGait-v0', xml=xml)
  assert gait_env.observation_space.shape == (20 * n,)
  assert crawler.segment_names(n)[-1] == 'head'


def test_an_agent_of_another_body_is_one_clear_error(tmp_path):
  import rundir
  from pipeline.config import make_config
  from pipeline.episodes import load_weights, make_agent, make_view
  from rundir import RunError

  cfg = make_config('smoke')
  two = make_agent(cfg, make_view(cfg, 0))
  rundir.save_checkpoint(str(tmp_path), dict(agent=two.state_dict(), counters=dict(iteration=0)))
  cfg.world.xml = crawler_env.variants()['crawler3']
  three = make_agent(cfg, make_view(cfg, 0))
  assert three.wm.latent == 2 * 3 + cfg.learner.free_latent  # (s1, w1) and a strain pair per link
  with pytest.raises(RunError, match=r'wm.enc_imu.0.weight is \(32, 20\) in the checkpoint and \(32, 30\) here'):
    load_weights(three, str(tmp_path))
  assert load_weights(two, str(tmp_path)) == dict(iteration=0)
  # A checkpoint of an older grounded model (before the accelerometers drove its filter) names what it lacks.
  cfg = make_config('smoke', ['ground.on=true', 'model_input=force'])
  two = make_agent(cfg, make_view(cfg, 0))
  old = two.state_dict()
  old['wm'] = {k: v for k, v in old['wm'].items() if not k.startswith('com_acc.')}
  rundir.save_checkpoint(str(tmp_path), dict(agent=old, counters=dict(iteration=0)))
  with pytest.raises(RunError, match=r'it has no wm.com_acc.bias: an older version of the model made it'):
    load_weights(two, str(tmp_path))


@pytest.mark.parametrize(
  'kw, message',
  [
    # two 0.2 kg masses: mu = 0.1 kg, so k = 120,000 N/m resonates at sqrt(1.2e6) = 1095 rad/s, 1.1 rad a step
    (
      dict(stiffness=120_000.0),
      'tendon "body_spring": stiffness 120000 N/m on masses 0.2 and 0.2 kg resonates at 1095',
    ),
    # F_sigma (1 + N_f) / (8 eps_f m) = 1 x 3 / (8 x 0.001 x 0.2) = 1875 1/s, 1.9 a step
    (dict(friction_smoothing=0.001), 'body "base": friction 1 N on 0.2 kg switches at 1875 1/s'),
  ],
)
def test_a_body_the_timestep_does_not_resolve_is_refused(tmp_path, kw, message):
  with pytest.raises(CrawlerModelError, match='timestep') as e:
    crawler_env.load(bodies.write(str(tmp_path / 'coarse.xml'), 2, **kw))
  assert message in str(e.value)
  # just inside both bounds: k = 80,000 N/m (894 rad/s, 0.89 a step), eps_f = 0.002 (937.5 1/s, 0.94 a step)
  body = crawler_env.load(bodies.write(str(tmp_path / 'fine.xml'), 2, stiffness=80_000.0, friction_smoothing=0.002))
  assert body.physics.body.stiffness == 80_000.0
