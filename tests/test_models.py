"""Shipped variant bodies and clear errors for broken crawler XML."""

import os
import shutil

import numpy as np
import pytest

import crawler_env
from crawler_env import CrawlerModelError


def test_default_xml_path_exists():
  assert os.path.isfile(crawler_env.DEFAULT_XML)


@pytest.mark.parametrize(
  'name,check',
  [
    ('easy_grip', lambda b: b.anisotropy == 1.5 and b.gait_amplitude == 1.0),
    ('stiff_body', lambda b: b.stiffness == 400.0),
    ('soft_body', lambda b: b.stiffness == 6.25),
    ('heavy_body', lambda b: np.allclose(b.masses, [0.6, 0.6])),
    ('sticky_ground', lambda b: np.allclose(b.friction_amplitude, [2.0, 2.0])),
  ],
)
def test_variant_loads_runs_and_differs(name, check):
  path = crawler_env.variants()[name]
  env = crawler_env.load(path, sensor_noise=False)
  assert check(env.physics.body)
  env.reset()
  for _ in range(100):
    ts = env.step([0, 0.6, 0, 0, 0, 20])
  assert np.isfinite(ts.observation['imu']).all() and np.isfinite(env.physics.center_of_mass()).all()


def test_default_body_is_the_calibrated_one():
  b = crawler_env.load().physics.body
  assert (b.anisotropy, b.smoothing, b.gait_amplitude, b.gait_omega_max) == (2.0, 0.01, 0.6, 40.0)
  low, high = b.gait_bounds()
  np.testing.assert_array_equal(low, [-0.6, 0, -0.6, -0.6, -0.6, 0])
  np.testing.assert_array_equal(high, [0.6, 0.6, 0.6, 0.6, 0.6, 40])


def test_five_variants_shipped():
  assert set(crawler_env.variants()) >= {'easy_grip', 'stiff_body', 'soft_body', 'heavy_body', 'sticky_ground'}


def broken_copy(tmp_path, old, new, name='broken.xml', source=None):
  """source (default: the shipped body) with old replaced by new, beside a copy of the scene; a body
  from assets/variants/ lands in tmp_path/variants/, where its ../scene.xml include still resolves."""
  source = source or crawler_env.DEFAULT_XML
  text = open(source).read()
  assert old in text, old
  shutil.copy(os.path.join(os.path.dirname(crawler_env.DEFAULT_XML), 'scene.xml'), tmp_path)
  folder = tmp_path / 'variants' if os.path.dirname(source) == crawler_env.VARIANTS_DIR else tmp_path
  folder.mkdir(exist_ok=True)
  path = folder / name
  path.write_text(text.replace(old, new))
  return str(path)


BROKEN = [
  ('<body name="head"', '<body name="nose"', 'body named "head"'),
  ('<joint name="base_x"/>', '<joint name="base_x" type="hinge" axis="0 0 1"/>', 'type="slide"'),
  ('"body_spring"', '"spring"', 'fixed tendon named "body_spring"'),
  ('tendon="body_spring" gear', 'tendon="body_visual" gear', 'must act on tendon "body_spring"'),
  ('<joint joint="base_x" coef="-1"/>', '<joint joint="base_x" coef="1"/>', 'coef -1 on base_x'),
  ('<motor name="drive"', '<motor name="engine"', 'actuator named "drive"'),
  ('<rangefinder name="head_tof" site="head_tof"/>', '', 'sensor named "head_tof"'),
  (
    '<accelerometer name="base_imu" site="base_imu"/>',
    '<rangefinder name="base_imu" site="base_imu"/>',
    'sensor "base_imu" must be a accelerometer',
  ),
  ('<numeric name="friction_smoothing" data="0.01"/>', '', 'numeric name="friction_smoothing"'),
  (
    '<numeric name="friction_amplitude" data="1 1"/>',
    '<numeric name="friction_amplitude" data="1"/>',
    'has 1 value(s), needs 2',
  ),
  (
    '<numeric name="friction_anisotropy" data="2"/>',
    '<numeric name="friction_anisotropy" data="0.5"/>',
    'N_f must be > 1',
  ),
  ('timestep="0.001"', 'timestep="0.003"', 'must divide'),
  ('<include file="scene.xml"/>', '', 'hit nothing'),
  ('<sensor>', '<sensor', 'could not load'),
]


@pytest.mark.parametrize('old,new,message', BROKEN, ids=[b[2][:24] for b in BROKEN])
def test_broken_xml_gives_one_clear_error(tmp_path, old, new, message):
  path = broken_copy(tmp_path, old, new)
  with pytest.raises(CrawlerModelError, match='broken.xml') as e:
    crawler_env.load(path)
  assert message in str(e.value)


def test_missing_file(tmp_path):
  with pytest.raises(CrawlerModelError, match='not found'):
    crawler_env.load(str(tmp_path / 'nope.xml'))


def test_gym_env_reports_the_same_error(tmp_path):
  import gymnasium as gym

  with pytest.raises(CrawlerModelError, match='body named "head"'):
    gym.make('crawler_env/Crawler-v0', xml_file=broken_copy(tmp_path, '<body name="head"', '<body name="x"'))
