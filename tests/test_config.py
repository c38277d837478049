"""The run config: its presets and size, the one validate(), the ground group, train()'s keyword arguments."""

import csv
import dataclasses
import os
import subprocess
import sys

import pytest

from agent.config import GroundConfig
from pipeline.config import DEFAULT_PRESET, PRESETS, Config, make_config, validate
from pipeline.trainer import train
from rundir import RunError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_five_presets_cpu_the_default_and_at_most_70_fields():
  assert set(PRESETS) == {'cpu', 'paper', 'family', 'literal', 'smoke'} and DEFAULT_PRESET == 'cpu'
  assert len(make_config().flat()) <= 70
  assert make_config().to_dict() == make_config('cpu').to_dict()
  for name in PRESETS:
    validate(make_config(name))  # every preset passes the one check
  fam = make_config('family')
  assert os.path.isfile(fam.world.bodies) and (fam.run.iterations, fam.world.train_goal) == (160, 0.5)
  assert (fam.learner.body_id, fam.run.teacher_episodes) == (1.0, 0.25)
  # The grounded block in the users' presets; the plain model where a family's masses vary, in the paper as
  # written, and in the tests' tiny preset.
  on = {name: make_config(name).learner.ground.on for name in PRESETS}
  assert on == dict(cpu=True, paper=True, family=False, literal=False, smoke=False)
  assert make_config('paper').learner.model_input == 'force'


def test_the_train_command_says_its_default_preset():
  out = subprocess.run([sys.executable, 'train.py', '--help'], cwd=ROOT, capture_output=True, text=True, timeout=60)
  assert out.returncode == 0 and '(default cpu)' in ' '.join(out.stdout.split())


@pytest.mark.parametrize(
  'override,message',
  [
    ('model_input=forces', "model_input must be one of ['action', 'force'], got 'forces'"),
    ('ground.imu_form=hooke', "ground.imu_form must be one of ['free', 'newton'], got 'hooke'"),
    ('gamma=1.5', 'gamma must be a finite number in [0, 1], got 1.5'),
    ('batch=0', 'batch must be a finite number > 0, got 0'),
    ('free_bits=nan', 'free_bits must be a finite number >= 0, got nan'),
    ('ground.velocity_noise=0', 'ground.velocity_noise must be a finite number > 0, got 0.0'),
    ('ground.tof_noise=-0.1', 'ground.tof_noise must be a finite number >= 0, got -0.1'),
    ('device=tpu', "device must be 'cpu' or 'cuda[:N]', got 'tpu'"),
    ('select_episodes=3', 'select_episodes must be 0 or more than eval_episodes (5), got 3'),
    ('body_id=1', 'body_id needs a family (bodies=FILE)'),
  ],
)
def test_validate_names_the_field_and_what_it_may_be(override, message):
  with pytest.raises(RunError) as e:
    validate(make_config('smoke', [override]))
  assert str(e.value) == message or str(e.value).startswith(message)


def test_a_bad_override_is_one_run_error():
  with pytest.raises(RunError, match="unknown config field 'ground.gain'"):
    make_config('smoke', ['ground.gain=1'])
  with pytest.raises(RunError, match="ground.on is true or false, got 'maybe'"):
    make_config('smoke', ['ground.on=maybe'])
  with pytest.raises(RunError, match="batch needs a int, got 'x'"):
    make_config('smoke', ['batch=x'])
  with pytest.raises(RunError, match="unknown preset 'cpu80'"):
    make_config('cpu80')


def test_the_ground_group_is_one_nested_field_and_round_trips():
  cfg = make_config('smoke', ['ground.on=true', 'ground.velocity_noise=0.005'])
  g = cfg.learner.ground
  assert isinstance(g, GroundConfig) and g.on and g.velocity_noise == 0.005
  assert {f.name for f in dataclasses.fields(GroundConfig)} == {
    'on',
    'tof_noise',
    'velocity_noise',
    'start_offsets',
    'start_steps',
    'imu_physics',
    'imu_form',
    'imu_spring',
    'strain_unit',
  }
  back = Config.from_dict(cfg.to_dict())
  assert back == cfg and isinstance(back.learner.ground, GroundConfig)
  bad = cfg.to_dict()
  bad['learner']['ground']['gain'] = 1
  with pytest.raises(RunError, match=r"unknown fields \['gain'\] in learner.ground"):
    Config.from_dict(bad)


def test_a_run_config_with_the_removed_filter_fields_loads_where_it_ran_todays_model():
  cfg = make_config('cpu')
  old = cfg.to_dict()
  old['learner']['ground'].update(form='light', f2_scale=100.0)  # a run made beside the filter form
  assert Config.from_dict(old) == cfg
  old['learner']['ground']['form'] = 'filter'
  with pytest.raises(RunError, match=r"x.json: learner.ground.form='filter' is a model this version no longer has"):
    Config.from_dict(old, 'x.json')
  # The learned position gain the Kalman filter replaced: its default loads, another value ran another model.
  old['learner']['ground'].update(form='light', position_gain=0.1)
  assert Config.from_dict(old) == cfg
  old['learner']['ground']['position_gain'] = 0.0
  with pytest.raises(RunError, match=r'learner.ground.position_gain=0.0 is a model this version no longer has'):
    Config.from_dict(old, 'x.json')


def test_train_takes_keyword_arguments_only(tmp_path):
  with pytest.raises(TypeError):
    train(str(tmp_path / 'r'), None, 'smoke')


def _rows(path):
  with open(path) as f:
    return [{k: v for k, v in r.items() if k != 'wall_s'} for r in csv.DictReader(f)]


def test_a_grounded_seed_gives_the_numbers_it_gave(tmp_path):
  """A fixed seed of the grounded block writes the committed metrics.csv (tests/data), wall-clock aside: a
  change to its numbers comes with a new reference. Remade when the grounded F1 came to read each motor's
  step-mean force (the filter form's removal before it kept 743c16e's numbers exactly), when the prior's
  kinematics became semi-implicit, when the block came to rest at an episode's start, and when the centre of mass
  became a Kalman filter of the accelerometers and the TOF."""
  run = str(tmp_path / 'g')
  cmd = [sys.executable, 'train.py', '--logdir', run, '--preset', 'smoke', '--no-eval', 'seed=3']
  cmd += ['ground.on=true', 'model_input=force']
  out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
  assert out.returncode == 0, out.stderr[-2000:]
  got, want = (
    _rows(os.path.join(run, 'metrics.csv')),
    _rows(os.path.join(ROOT, 'tests', 'data', 'grounded_smoke_seed3_metrics.csv')),
  )
  assert len(got) == len(want) == 4 and got[0].keys() == want[0].keys()
  for g, w in zip(got, want):
    for k in w:
      if w[k] == '':
        assert g[k] == '', k
      else:
        assert float(g[k]) == pytest.approx(float(w[k]), rel=1e-3, abs=1e-6), k
