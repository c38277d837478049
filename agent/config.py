"""Learner and run configuration: the paper's values as defaults; `field=value` overrides.

The world's part (body, noise, time limits, action repeat) is `crawler_env.agent_view.WorldConfig`;
`train.py` puts the three together and holds the presets.
"""

import dataclasses


@dataclasses.dataclass
class LearnerConfig:
  """The paper's table, and what it leaves open."""
  # World model.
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
  act_latent: str = 'sample'    # deterministic acting filters with a posterior 'sample' or its 'mean'
  act: str = 'actor'            # deterministic acting: the actor's mode, or 'plan' (latent CEM, agent/planner.py)
  plan_horizon: int = 5         # agent steps the planner looks ahead
  plan_candidates: int = 64
  plan_rounds: int = 3
  plan_elites: int = 8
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
  actor_ema: float = 0.0        # > 0: deterministic acting uses a Polyak average of the actor (rate per step)
  imag_starts: int = 512        # posterior states the imagination starts from (subsampled)
  grad_clip: float = 100.0
  ac_warmup: int = 0            # gradient steps of world model alone before the actor-critic starts
  model_input: str = 'action'   # what the GRU and F2 get: 'action' (gait parameters) or 'force' (u, the paper)
  kl: str = 'dreamer'           # KL direction: 'dreamer' (DreamerV3) or 'paper' (KL[prior || post])
  fused: bool = True            # batched encoders, priors and decoders (same maths as the per-step loop)
  compile: bool = False         # torch.compile the fused loops' step cells (needs a C++ compiler)
  # Replay (paper: batch 32 x 64).
  batch: int = 32
  seq_len: int = 64
  replay_capacity: int = 200_000


@dataclasses.dataclass
class RunConfig:
  """Seed, device, schedule and logging (paper: 1000 iterations x 100 gradient steps)."""
  seed: int = 0
  device: str = 'cpu'
  iterations: int = 1000
  grad_steps_per_iter: int = 100
  env_steps_per_iter: int = 100  # agent steps (each holds the gait for action_repeat control steps)
  prefill: int = 500            # agent steps of random gaits before training starts
  eval_every: int = 10           # iterations
  eval_episodes: int = 5         # sensor-noise seeds per evaluation during training (the median counts)
  eval_time_limit: float = 0.0   # s (at the 0.5 m goal); > 0 ends evaluations during training there, as fails
  select_episodes: int = 0       # > 0: an evaluation near the best runs on to this many seeds, and the best
                                 # checkpoint is chosen on those (0: on the eval_episodes alone)
  final_episodes: int = 20       # seeds of the final evaluation
  final: str = 'best'            # checkpoint the final evaluation uses: 'best' (evaluation) or 'last'
  checkpoint_every: int = 10     # iterations
  threads: int = 0               # torch threads; 0 = torch's default
  video: bool = True
  oracle_evals: int = 600        # speed-oracle search budget for eval_oracle_ratio (cached); 0 = off
  limit_candidates: int = 96     # schedule-limit search (baselines/limit.py, cached); 0 = off
  limit_rounds: int = 4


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
