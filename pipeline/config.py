"""The run config: three parts (world, learner, run) behind one `field=value` namespace, and presets."""

import copy
import dataclasses
import math
import os

import rundir
from agent.config import IMU_FORMS, KL_MODES, MODEL_INPUTS, LearnerConfig
from crawler_env import gait, protocol
from crawler_env.agent_view import WorldConfig
from crawler_env.crawler import ASSETS_DIR
from rundir import RunError


@dataclasses.dataclass
class RunConfig:
  """Seed, device, schedule, evaluation, references and logging (paper: 1000 iterations x 100 gradient
  steps): the wiring's part, neither the world's nor the learner's."""

  seed: int = 0
  device: str = 'cpu'
  iterations: int = 1000
  grad_steps_per_iter: int = 100
  env_steps_per_iter: int = 100  # agent steps (each holds the gait for action_repeat control steps)
  prefill: int = 500  # agent steps of random gaits before training starts
  prefill_gaits: str = 'uniform'  # 'uniform' in the gait box, or 'corners': every parameter at a bound
  # Fraction of the training episodes after the prefill that play a schedule searched on the true simulator
  # for the episode's body (pipeline/teacher.py), so that the model sees a fast gait there (0: none).
  teacher_episodes: float = 0.0
  eval_every: int = 10  # iterations
  eval_episodes: int = 5  # sensor-noise seeds per evaluation during training (the median counts)
  eval_time_limit: float = 0.0  # s (at the 0.5 m goal); > 0 ends evaluations during training there, as fails
  select_episodes: int = 0  # > 0: an evaluation near the best runs on to this many seeds, and the best
  # checkpoint is chosen on those (0: on the eval_episodes alone)
  final_episodes: int = 20  # seeds of the final evaluation
  final: str = 'best'  # checkpoint the final evaluation uses: 'best' (evaluation) or 'last'
  checkpoint_every: int = 10  # iterations
  threads: int = 0  # cores the learner uses (0: torch's default)
  # On 2+ cores, each gradient step's actor-critic update beside the next model update, half the cores each
  # (same numbers; faster at the cpu preset's sizes, slower at the paper's on 2 cores: docs/agent.md).
  overlap: bool = True
  video: bool = True
  oracle_evals: int = 600  # speed-oracle search budget for eval_oracle_ratio (cached); 0 = off
  limit_candidates: int = 96  # schedule-limit search (baselines/limit.py, cached); 0 = off
  limit_rounds: int = 4
  limit_restarts: int = 3  # the strong limit's receding searches (seeds)
  limit_polish: int = 3000  # its whole-schedule CMA-ES evaluations


def _fields(obj, prefix=''):
  """(dotted name, owner, attribute) of every field of a config dataclass, a nested group's as group.field."""
  for f in dataclasses.fields(obj):
    value = getattr(obj, f.name)
    if dataclasses.is_dataclass(value):
      yield from _fields(value, f'{prefix}{f.name}.')
    else:
      yield prefix + f.name, obj, f.name


def field_owner(parts):
  """{field name: (owner, attribute)} over several config dataclasses; names must be unique across them."""
  owner = {}
  for part in parts:
    for name, obj, attr in _fields(part):
      if name in owner:
        raise ValueError(f'config field {name!r} is defined twice')
      owner[name] = (obj, attr)
  return owner


def parse_value(name, raw, current):
  """A `field=value` string as the type of the field's current value."""
  typ = type(current)
  if typ is bool:
    if raw.lower() not in ('1', 'true', 'yes', 'on', '0', 'false', 'no', 'off'):
      raise RunError(f'{name} is true or false, got {raw!r}')
    return raw.lower() in ('1', 'true', 'yes', 'on')
  try:
    return typ(raw)
  except ValueError:
    raise RunError(f'{name} needs a {typ.__name__}, got {raw!r}') from None


def apply_overrides(parts, overrides):
  """Sets `field=value` items (values parsed by the field's type) on whichever part owns the field; a
  group's field is named group.field (ground.on=true)."""
  owner = field_owner(parts)
  for item in overrides or []:
    if '=' not in item:
      raise RunError(f'override {item!r} must look like field=value')
    key, raw = item.split('=', 1)
    key = key.lstrip('-').replace('-', '_')
    if key not in owner:
      raise RunError(f'unknown config field {key!r}')
    obj, attr = owner[key]
    setattr(obj, attr, parse_value(key, raw, getattr(obj, attr)))
  return parts


def _build(cls, d, source, where):
  """A config dataclass from its dict, nested groups included; an unknown or missing field is a RunError."""
  if not isinstance(d, dict):
    raise RunError(f'{source}: {where} must be a dict, got {d!r}')
  names = {f.name: f for f in dataclasses.fields(cls)}
  unknown = sorted(set(d) - set(names))
  if unknown:
    raise RunError(f'{source}: unknown fields {unknown} in {where}')
  defaults = cls()
  kwargs = {}
  for k, v in d.items():
    group = getattr(defaults, k)
    kwargs[k] = _build(type(group), v, source, f'{where}.{k}') if dataclasses.is_dataclass(group) else v
  return cls(**kwargs)


@dataclasses.dataclass
class Config:
  """world (crawler_env), learner (agent) and run (here): one `field=value` namespace across the three."""

  world: WorldConfig = dataclasses.field(default_factory=WorldConfig)
  learner: LearnerConfig = dataclasses.field(default_factory=LearnerConfig)
  run: RunConfig = dataclasses.field(default_factory=RunConfig)

  def parts(self):
    return (self.world, self.learner, self.run)

  def to_dict(self):
    return dataclasses.asdict(self)

  def flat(self):
    """{field: value} over the three parts, a group's fields as group.field: what a run computes with."""
    return {name: getattr(obj, attr) for name, (obj, attr) in field_owner(self.parts()).items()}

  def set(self, **fields):
    """Sets fields by name on whichever part owns them; None values are left alone."""
    owner = field_owner(self.parts())
    for name, value in fields.items():
      if value is not None:
        setattr(*owner[name], value)
    return self

  @classmethod
  def from_dict(cls, d, source='config'):
    """From config.json's nested layout; unknown or missing parts and fields are a RunError, and so is a field
    this version removed (`RETIRED`) at a value other than the one it now computes with."""
    parts = dict(world=WorldConfig, learner=LearnerConfig, run=RunConfig)
    if not isinstance(d, dict) or set(d) != set(parts):
      raise RunError(f'{source}: expected the parts {sorted(parts)}, got {sorted(d) if isinstance(d, dict) else d!r}')
    return cls(**{k: _build(parts[k], v, source, k) for k, v in _retire(d, source).items()})


# Fields a run's config.json may hold that this version removed, with the value it ran with by default (None:
# any, the field being unused): the grounded block's filter form, its F2 scale, and the learned position gain
# the Kalman filter replaced (docs/history.md). A run made before a removal has no checkpoint this version loads.
RETIRED = {
  ('learner', 'ground', 'form'): 'light',
  ('learner', 'ground', 'f2_scale'): None,
  ('learner', 'ground', 'position_gain'): 0.1,
}


def _retire(d, source):
  """config.json's dict without RETIRED's fields; one at another value names what this version lacks."""
  d = copy.deepcopy(d)
  for path, now in RETIRED.items():
    *groups, name = path
    node = d
    for g in groups:
      node = node.get(g) if isinstance(node, dict) else None
    if not isinstance(node, dict) or name not in node:
      continue
    value = node.pop(name)
    if now is not None and value != now:
      raise RunError(
        f'{source}: {".".join(path)}={value!r} is a model this version no longer has (only {now!r}; '
        'docs/history.md): train the run again'
      )
  return d


# One recipe for every body, sized for a 2-core CPU (docs/agent.md, "One recipe for every body"): smaller
# networks and batches than the paper's, 80 iterations of 25 gradient steps; the GRU fed the forces it applied
# (u, as the paper does); training episodes that go on to 1.5 m, ending after 20 s (the 20/3 s limit scales with
# the 1.5 m goal), so that the gait keeps its speed past the 0.5 m goal and a body that barely moves still gets
# many starts; evaluations during training stop at 20 s (a slower gait is no best checkpoint), and one near
# the best runs on to 20 seeds, on which the best checkpoint is chosen; an entropy scale of 3e-3, which keeps
# the actor trying large forces while the effort penalty outweighs the progress it has seen; a prefill of
# bang-bang gaits (force amplitudes at the box's bounds), which slide a body that small random forces do not;
# the grounded physical block (s1 the centre of mass, s2 the strains: `agent/ground.py`), whose IMU term reads
# the forces. `ground.on=false` is the plain model.
_CPU = dict(
  **{'ground.on': True},
  deter=256,
  batch=16,
  seq_len=32,
  imag_starts=128,
  iterations=80,
  grad_steps_per_iter=25,
  env_steps_per_iter=40,
  prefill=200,
  prefill_gaits='corners',
  model_lr=3e-4,
  actor_lr=1e-4,
  critic_lr=2e-4,
  ac_warmup=300,
  entropy=3e-3,
  model_input='force',
  train_goal=1.5,
  train_time_limit=20.0 / 3,
  eval_time_limit=20.0,
  select_episodes=20,
  eval_every=5,
  checkpoint_every=5,
)

PRESETS = {
  'cpu': _CPU,
  # The paper's sizes and schedule (1000 iterations x 100 gradient steps: many CPU hours), the grounded block
  # and the GRU fed the forces, as in `cpu`.
  'paper': {'ground.on': True, 'model_input': 'force'},
  # One agent for a body family (docs/results-adaptive.md): a body drawn per training episode from
  # crawler2.json, 160 iterations to a 0.5 m training goal, a body-identification head, and a quarter of
  # the episodes played by a schedule searched for the episode's body (pipeline/teacher.py). The plain model:
  # the grounded block reads one body's masses, and a family's vary.
  'family': dict(
    _CPU,
    **{'ground.on': False},
    bodies=os.path.join(ASSETS_DIR, 'families', 'crawler2.json'),
    train_goal=0.5,
    iterations=160,
    body_id=1.0,
    teacher_episodes=0.25,
  ),
  # The paper as written (docs/agent.md, "The literal preset"): one reading per 0.01 s step, H = 15 such
  # steps, sin(k omega t) in episode time, the GRU fed u, the latent exactly (s1, w1, s2, w2), the
  # paper's KL direction; the paper's sizes and schedule; the plain model (the paper names s1 a position
  # but ties it to none).
  'literal': dict(action_repeat=1, gait_phase='absolute', model_input='force', free_latent=0, kl='paper'),
  # Tiny end-to-end run for tests: well under a minute on one core. No video and 5 final episodes: the tests
  # that check those ask for them (`tests/conftest.py`'s smoke_run). The plain model, the learner's default:
  # the tests of the grounded block name it.
  'smoke': dict(
    deter=32,
    hidden=32,
    reward_hidden=32,
    ac_hidden=32,
    embed=4,
    free_latent=4,
    batch=4,
    seq_len=8,
    imag_starts=16,
    horizon=5,
    iterations=4,
    grad_steps_per_iter=2,
    env_steps_per_iter=10,
    prefill=20,
    eval_every=2,
    checkpoint_every=1,
    train_time_limit=2.0,
    time_limit=3.0,
    oracle_evals=24,
    limit_candidates=16,
    limit_rounds=2,
    limit_restarts=1,
    limit_polish=40,
    video=False,
    final_episodes=5,
  ),
}
DEFAULT_PRESET = 'cpu'


def make_config(preset=DEFAULT_PRESET, overrides=None):
  """Config for a preset with `field=value` overrides."""
  if preset not in PRESETS:
    raise RunError(f'unknown preset {preset!r}; choose from {sorted(PRESETS)}')
  cfg = Config()
  apply_overrides(cfg.parts(), [f'{k}={v}' for k, v in PRESETS[preset].items()])
  apply_overrides(cfg.parts(), overrides)
  return cfg


def load_config(logdir, overrides=None):
  """The config.json of a run, with `field=value` overrides (e.g. more iterations on --resume)."""
  cfg = Config.from_dict(rundir.read_config(logdir), os.path.join(logdir, rundir.CONFIG))
  apply_overrides(cfg.parts(), overrides)
  return cfg


# prefill_gaits -> the agent's acting mode while the replay fills.
PREFILL_MODES = dict(uniform='random', corners='corners')
# Fields with a closed set of values, named where the code that reads them keeps them.
CHOICES = {
  'gait_phase': gait.PHASES,
  'model_input': MODEL_INPUTS,
  'kl': KL_MODES,
  'ground.imu_form': IMU_FORMS,
  'prefill_gaits': tuple(PREFILL_MODES),
  'final': ('best', 'last'),
}
POSITIVE = (
  'deter',
  'hidden',
  'reward_hidden',
  'embed',
  'ac_hidden',
  'horizon',
  'imag_starts',
  'batch',
  'seq_len',
  'replay_capacity',
  'action_repeat',
  'iterations',
  'grad_steps_per_iter',
  'env_steps_per_iter',
  'eval_every',
  'eval_episodes',
  'final_episodes',
  'checkpoint_every',
  'goal',
  'time_limit',
  'train_time_limit',
  'model_lr',
  'actor_lr',
  'critic_lr',
  'min_std',
  'grad_clip',
  'ground.velocity_noise',
)
NON_NEGATIVE = (
  'free_latent',
  'free_bits',
  'beta_dyn',
  'beta_rep',
  'beta_pred',
  'entropy',
  'ac_warmup',
  'prefill',
  'threads',
  'process_noise',
  'train_goal',
  'eval_time_limit',
  'select_episodes',
  'body_id',
  'oracle_evals',
  'limit_candidates',
  'limit_rounds',
  'limit_restarts',
  'limit_polish',
  'ground.tof_noise',
  'ground.start_steps',
  'ground.imu_physics',
  'ground.imu_spring',
  'ground.strain_unit',  # 0: the body's strain scale
)
FRACTIONS = ('gamma', 'lam', 'critic_ema', 'teacher_episodes')  # in [0, 1]


def validate(cfg, training=True):
  """The one check of a run's config, before any work starts: a RunError naming the first field that
  cannot work and what it may be. training=False: a run's config as an evaluation reads it (a family agent on
  one body keeps its body-identification head)."""
  f = cfg.flat()
  for name, allowed in CHOICES.items():
    if f[name] not in allowed:
      raise RunError(f'{name} must be one of {list(allowed)}, got {f[name]!r}')
  for names, ok, what in (
    (POSITIVE, lambda v: v > 0, '> 0'),
    (NON_NEGATIVE, lambda v: v >= 0, '>= 0'),
    (FRACTIONS, lambda v: 0 <= v <= 1, 'in [0, 1]'),
  ):
    for name in names:
      v = f[name]
      if not (math.isfinite(v) and ok(v)):
        raise RunError(f'{name} must be a finite number {what}, got {v!r}')
  if not (f['device'] == 'cpu' or f['device'].startswith('cuda')):
    raise RunError(f"device must be 'cpu' or 'cuda[:N]', got {f['device']!r}")
  for check in (
    lambda: protocol.check_selection(f['eval_episodes'], f['select_episodes']),
    lambda: protocol.check_held_out(protocol.HELD_OUT_SEED, f['final_episodes'], f['select_episodes']),
  ):
    try:
      check()
    except ValueError as e:
      raise RunError(str(e)) from None
  if f['bodies']:
    if f['ground.on']:
      raise RunError("ground.on reads one body's masses; a family's masses vary (train it with ground.on=false)")
  elif f['body_id'] and training:
    raise RunError('body_id needs a family (bodies=FILE): one body has nothing to identify')
  if f['ground.on'] and f['ground.imu_physics'] and f['model_input'] != 'force':
    raise RunError("ground.imu_physics reads the forces: it needs model_input='force' (or ground.imu_physics=0)")
  return cfg
