"""Learner configuration: the paper's values as defaults, plus named presets."""

import dataclasses
import json


@dataclasses.dataclass
class Config:
  # World model (paper's table).
  deter: int = 512              # GRU output (recurrent state h)
  hidden: int = 100             # state transition, encoder, decoder layers
  recurrent_in: int = 100       # input projection of the GRU (1 layer)
  reward_hidden: int = 200
  embed: int = 16               # size of each of A_t (IMU) and Z_t (TOF)
  free_latent: int = 12         # latent dims beside (s1, w1, s2, w2): gait phase and what physics misses
  free_bits: float = 2.0        # I, nats
  beta_dyn: float = 0.5         # beta1 on the dynamics term (trains the prior)
  beta_rep: float = 0.5         # beta1 on the representation term too, as in the paper
  beta_pred: float = 1.0        # beta2 on reconstruction + reward + continuation NLL
  model_lr: float = 1e-4
  min_std: float = 0.05
  # Actor-critic (paper: 200 x 2 layers, lr 5e-5 / 8e-5, H = 15, eta = 1e-4).
  ac_hidden: int = 200
  actor_lr: float = 5e-5
  critic_lr: float = 8e-5
  horizon: int = 15
  gamma: float = 0.95           # per agent step (0.1 s): ~2 s of look-ahead, the paper's goal time scale
  lam: float = 0.95
  entropy: float = 1e-4
  return_norm_decay: float = 0.99
  critic_ema: float = 0.02      # slow target critic for the lambda-return bootstrap
  imag_starts: int = 512        # posterior states the imagination starts from (subsampled)
  grad_clip: float = 100.0
  ac_warmup: int = 0            # gradient steps of world model alone before the actor-critic starts
  # Data and schedule (paper: 1000 iterations x 100 gradient steps, batch 32 x 64).
  batch: int = 32
  seq_len: int = 64
  iterations: int = 1000
  grad_steps_per_iter: int = 100
  env_steps_per_iter: int = 100  # agent steps (each holds the gait for action_repeat control steps)
  prefill: int = 500            # agent steps of random gaits before training starts
  replay_capacity: int = 200_000
  action_repeat: int = 10       # the gait may change every 10 control steps (0.1 s)
  # Environment.
  xml: str = ''
  sensor_noise: bool = True
  process_noise: float = 0.02
  time_limit: float = 200.0
  train_time_limit: float = 20.0  # shorter training episodes: a gait that needs > 20 s is already bad
  # Run.
  seed: int = 0
  device: str = 'cpu'
  eval_every: int = 10           # iterations
  eval_episodes: int = 1
  checkpoint_every: int = 10     # iterations
  log_every: int = 1             # iterations
  threads: int = 0               # torch threads; 0 = torch's default
  video: bool = True

  def to_json(self):
    return json.dumps(dataclasses.asdict(self), indent=2)


PRESETS = {
    'paper': {},
    # Sized for a 2-core CPU: reaches the goal in minutes (docs/results.md).
    'cpu': dict(deter=256, batch=16, seq_len=32, imag_starts=128, iterations=60,
                grad_steps_per_iter=25, env_steps_per_iter=40, prefill=200, model_lr=3e-4,
                actor_lr=1e-4, critic_lr=2e-4, ac_warmup=300, eval_every=5, checkpoint_every=5),
    # Tiny end-to-end run for tests: well under 3 minutes on 2 cores.
    'smoke': dict(deter=32, hidden=32, recurrent_in=32, reward_hidden=32, ac_hidden=32, embed=4,
                  free_latent=4, batch=4, seq_len=8, imag_starts=16, horizon=5, iterations=4,
                  grad_steps_per_iter=2, env_steps_per_iter=10, prefill=20, eval_every=2,
                  checkpoint_every=1, train_time_limit=2.0, time_limit=3.0),
}


def make_config(preset='paper', overrides=None):
  """Config for a preset with `field=value` overrides (values parsed as JSON where possible)."""
  if preset not in PRESETS:
    raise ValueError(f'unknown preset {preset!r}; choose from {sorted(PRESETS)}')
  return apply_overrides(Config(**PRESETS[preset]), overrides)


def apply_overrides(cfg, overrides):
  """Sets `field=value` items on cfg in place and returns it."""
  fields = {f.name: f for f in dataclasses.fields(Config)}
  for item in overrides or []:
    if '=' not in item:
      raise ValueError(f'override {item!r} must look like field=value')
    key, raw = item.split('=', 1)
    key = key.lstrip('-').replace('-', '_')
    if key not in fields:
      raise ValueError(f'unknown config field {key!r}')
    typ = type(getattr(cfg, key))
    if typ is bool:
      value = raw.lower() in ('1', 'true', 'yes', 'on')
    else:
      value = typ(raw)
    setattr(cfg, key, value)
  return cfg
