"""The run config: three parts (world, learner, run) behind one `field=value` namespace, and presets."""

import dataclasses
import os

import rundir
from agent.config import LearnerConfig
from crawler_env.agent_view import WorldConfig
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
  # Fraction of the training episodes after the prefill played with the prefill's random gaits, so that the
  # model keeps seeing gaits the actor does not play (a family draws a new body each episode; 0: none).
  explore_episodes: float = 0.0
  # Fraction of a family's training episodes after the prefill that revisit one of the last bodies the actor
  # crawled slowly on instead of a new draw (pipeline/curriculum.py; 0: every body new).
  body_replay: float = 0.0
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


def field_owner(parts):
  """{field name: part} over several config dataclasses; names must be unique across them."""
  owner = {}
  for part in parts:
    for f in dataclasses.fields(part):
      if f.name in owner:
        raise ValueError(f'config field {f.name!r} is defined twice')
      owner[f.name] = part
  return owner


def apply_overrides(parts, overrides):
  """Sets `field=value` items (values parsed by the field's type) on whichever part owns the field."""
  owner = field_owner(parts)
  for item in overrides or []:
    if '=' not in item:
      raise ValueError(f'override {item!r} must look like field=value')
    key, raw = item.split('=', 1)
    key = key.lstrip('-').replace('-', '_')
    if key not in owner:
      raise ValueError(f'unknown config field {key!r}')
    part = owner[key]
    typ = type(getattr(part, key))
    if typ is bool:
      value = raw.lower() in ('1', 'true', 'yes', 'on')
    else:
      try:
        value = typ(raw)
      except ValueError:
        raise ValueError(f'override {item!r}: {key} needs a {typ.__name__}') from None
    setattr(part, key, value)
  return parts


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

  def set(self, **fields):
    """Sets fields by name on whichever part owns them; None values are left alone."""
    owner = field_owner(self.parts())
    for name, value in fields.items():
      if value is not None:
        setattr(owner[name], name, value)
    return self

  @classmethod
  def from_dict(cls, d, source='config'):
    """From config.json's nested layout; unknown or missing parts and fields are a RunError."""
    parts = dict(world=WorldConfig, learner=LearnerConfig, run=RunConfig)
    if not isinstance(d, dict) or set(d) != set(parts):
      raise RunError(f'{source}: expected the parts {sorted(parts)}, got {sorted(d) if isinstance(d, dict) else d!r}')
    try:
      return cls(**{k: parts[k](**v) for k, v in d.items()})
    except TypeError as e:
      raise RunError(f'{source}: {e}') from None


_CPU = dict(
  deter=256,
  batch=16,
  seq_len=32,
  imag_starts=128,
  iterations=60,
  grad_steps_per_iter=25,
  env_steps_per_iter=40,
  prefill=200,
  model_lr=3e-4,
  actor_lr=1e-4,
  critic_lr=2e-4,
  ac_warmup=300,
  eval_every=5,
  checkpoint_every=5,
)

_CPU80 = dict(_CPU, model_input='force', iterations=80, train_goal=1.5, eval_time_limit=20.0, select_episodes=20)

PRESETS = {
  'paper': {},
  # One recipe for every body, sized for a 2-core CPU (docs/agent.md, "One recipe for every body"): the first
  # draft (cpu80, below) with training episodes that end after 20 s (the 20/3 s limit scales with the 1.5 m
  # training goal), so a body that barely moves still gets many starts; an entropy scale of 3e-3, which
  # keeps the actor trying large forces while the effort penalty outweighs the progress it has seen; and a
  # prefill of bang-bang gaits (force amplitudes at the box's bounds), which slide a body that small random
  # forces do not.
  'cpu': dict(_CPU80, train_time_limit=20.0 / 3, entropy=3e-3, prefill_gaits='corners'),
  # The one recipe's first draft: cpu60's networks, the GRU fed the forces it applied (u, as the paper does),
  # 80 iterations; training episodes that go on to 1.5 m (60 s), so that the gait keeps its speed past the
  # 0.5 m goal; evaluations during training stop at 20 s (a slower gait is no best checkpoint); an
  # evaluation near the best runs on to 20 seeds, and the best checkpoint is chosen on those. Its five
  # default-body seeds are in docs/results.md.
  'cpu80': _CPU80,
  # The cpu preset before the one recipe: the GRU fed the gait parameters, 480 iterations. The comparison's
  # agent trials were made with it and are pinned to it until they are rerun.
  'cpu480': dict(_CPU, iterations=480, train_goal=1.5, eval_time_limit=20.0, select_episodes=20),
  # The cpu preset of commit d369e6c (60 iterations, training episodes end at the goal): the
  # baseline of `benchmarks/learning.py --wall`.
  'cpu60': _CPU,
  # The paper as written (docs/agent.md, "The literal preset"): one reading per 0.01 s step, H = 15 such
  # steps, sin(k omega t) in episode time, the GRU fed u, the latent exactly (s1, w1, s2, w2), the
  # paper's KL direction; the paper's sizes and schedule.
  'literal': dict(action_repeat=1, gait_phase='absolute', model_input='force', free_latent=0, kl='paper'),
  # Tiny end-to-end run for tests: well under a minute on one core. No video and 5 final episodes: the tests
  # that check those ask for them (`tests/conftest.py`'s smoke_run).
  'smoke': dict(
    deter=32,
    hidden=32,
    recurrent_in=32,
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


def make_config(preset='paper', overrides=None):
  """Config for a preset with `field=value` overrides."""
  if preset not in PRESETS:
    raise ValueError(f'unknown preset {preset!r}; choose from {sorted(PRESETS)}')
  cfg = Config()
  apply_overrides(cfg.parts(), [f'{k}={v}' for k, v in PRESETS[preset].items()])
  apply_overrides(cfg.parts(), overrides)
  return cfg


def load_config(logdir, overrides=None):
  """The config.json of a run, with `field=value` overrides (e.g. more iterations on --resume)."""
  cfg = Config.from_dict(rundir.read_config(logdir), os.path.join(logdir, rundir.CONFIG))
  apply_overrides(cfg.parts(), overrides)
  return cfg
