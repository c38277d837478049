"""The Dreamer-style crawler agent: world model + actor-critic, acting from IMU and TOF only."""

import math
import time

import numpy as np
import torch

from agent.ac_worker import ACWorker
from agent.behavior import ActorCritic, actor_critic_loss, imagined_returns
from agent.config import MODEL_INPUTS
from agent.world_model import WorldModel


class RunningNorm:
  """Per-dimension running mean/std of an observation stream (Welford)."""

  def __init__(self, dim):
    self.n, self.mean, self.m2 = 0, np.zeros(dim), np.zeros(dim)

  def update(self, x):
    self.n += 1
    d = x - self.mean
    self.mean = self.mean + d / self.n
    self.m2 = self.m2 + d * (x - self.mean)

  @property
  def std(self):
    s = np.sqrt(self.m2 / (self.n - 1)) if self.n > 1 else np.ones_like(self.mean)
    return np.maximum(s, 1e-3)

  def __call__(self, x):
    return ((x - self.mean) / self.std).astype(np.float32)

  def denormalize(self, z):
    return z * self.std + self.mean

  def state_dict(self):
    return dict(n=self.n, mean=self.mean, m2=self.m2)

  def load_state_dict(self, d):
    self.n, self.mean, self.m2 = int(d['n']), np.asarray(d['mean']), np.asarray(d['m2'])


RANDOM_MODES = ('random', 'corners')


def random_actions(mode, n, act_dim, phase_dims=(), generator=None, device='cpu'):
  """(n, act_dim) random actions in [-1, 1]: 'random' uniform; 'corners' bang-bang, each force amplitude -1
  or 1, with the phase parameters (phase_dims: the frequency, the wave's offset) drawn uniformly after them."""
  if mode == 'random':
    return torch.rand(n, act_dim, generator=generator, device=device) * 2 - 1
  assert mode == 'corners', mode
  out = torch.randint(0, 2, (n, act_dim), generator=generator, device=device).float() * 2 - 1
  if phase_dims:
    out[:, list(phase_dims)] = torch.rand(n, len(phase_dims), generator=generator, device=device) * 2 - 1
  return out


def unit_params(action, low, high):
  """Unit actions (N, d) in [-1, 1] -> the gait's parameters in their bounds."""
  return low + (action.clamp(-1, 1) + 1) / 2 * (high - low)


class GaitForces:
  """The gait u = A0 + sum_k A_k sin(k phi) + B_k cos(k phi) in torch, so that imagination can turn the
  actor's actions into the forces a force-fed world model expects (model_input = 'force').

  spec: the interface's gait: low/high bounds of the parameters, phase ('continuous' or 'absolute'),
  control_dt, repeat (control steps per action) and actuators (a travelling wave: actuator j lags by
  j dphi, the parameter before omega; 1 if absent).
  """

  def __init__(self, spec, device):
    self.low = torch.as_tensor(spec['low'], dtype=torch.float32, device=device)
    self.high = torch.as_tensor(spec['high'], dtype=torch.float32, device=device)
    self.absolute = spec['phase'] == 'absolute'
    self.dt, self.repeat = float(spec['control_dt']), int(spec['repeat'])
    self.k = torch.arange(self.repeat, dtype=torch.float32, device=device) * self.dt
    self.n = (len(spec['low']) - 2) // 2
    self.actuators = int(spec.get('actuators', 1))
    self.lag = torch.arange(self.actuators, dtype=torch.float32, device=device)
    self.size = self.repeat * self.actuators  # forces per action, time-major as AgentView observes them

  def __call__(self, action, clock, phase):
    """Forces (N, repeat * actuators) of actions (N, d) in [-1, 1] from gait clocks and phases (N, 1);
    the next clocks and phases."""
    p = unit_params(action, self.low, self.high)
    omega = p[:, -1:]
    phi = omega * (clock + self.k) if self.absolute else phase + omega * self.k
    if self.actuators > 1:
      phi = (phi[:, :, None] - p[:, -2, None, None] * self.lag).reshape(len(p), -1)
    u = p[:, :1].expand_as(phi)
    for j in range(1, self.n + 1):
      u = u + p[:, j : j + 1] * torch.sin(j * phi) + p[:, self.n + j : self.n + j + 1] * torch.cos(j * phi)
    return u, clock + self.repeat * self.dt, torch.remainder(phase + omega * self.repeat * self.dt, 2 * math.pi)

  def stepper(self, clock, phase):
    """forces(action): the forces of one action after another from gait clocks and phases (N, 1) on."""
    gait = dict(clock=clock, phase=phase)

    def forces(action):
      u, gait['clock'], gait['phase'] = self(action, gait['clock'], gait['phase'])
      return u

    return forces


class Agent:
  """initial / policy for acting; train for one gradient step; state_dict for checkpoints.

  gait_spec (the interface's gait, see GaitForces) is needed only when cfg.model_input == 'force';
  masses (the body's, tail to head) and strain_scale (m, the body's scale of strain: the grounded s2's unit
  where ground.strain_unit is 0) only when cfg.ground.on (equal masses and 0.1 m if not given); body_dim (the size of
  a family's body code) only when cfg.body_id > 0, whose batches then carry 'body'.
  """

  def __init__(
    self,
    cfg,
    imu_dim,
    tof_dim,
    act_dim,
    dt,
    device='cpu',
    gait_spec=None,
    links=1,
    masses=None,
    body_dim=0,
    strain_scale=0.1,
  ):
    self.cfg = cfg
    args = (cfg, imu_dim, tof_dim, act_dim, dt, str(device), gait_spec, links, masses, body_dim, strain_scale)
    self._init_args = args
    self.device = torch.device(device)
    self.act_dim = act_dim
    if cfg.model_input not in MODEL_INPUTS:
      raise ValueError(f'model_input must be one of {MODEL_INPUTS}, got {cfg.model_input!r}')
    self.force_input = cfg.model_input == 'force'
    if self.force_input:
      if gait_spec is None:
        raise ValueError("model_input='force' needs the interface's gait_spec")
      self.gait = GaitForces(gait_spec, self.device)
    self.phase_dims = list((gait_spec or {}).get('phase_dims', []))  # omega, dphi: not force amplitudes
    model_in = self.gait.size if self.force_input else act_dim
    motors = self.gait.actuators if self.force_input else 0
    self.wm = WorldModel(cfg, imu_dim, tof_dim, model_in, dt, links, masses, body_dim, strain_scale, motors)
    self.wm.to(self.device)
    self._worker = None  # train_many(overlap=True)'s actor-critic process
    feat = self.wm.latent + cfg.deter
    self.ac = ActorCritic(cfg, feat, act_dim).to(self.device)
    self.model_opt = torch.optim.Adam(self.wm.parameters(), lr=cfg.model_lr, eps=1e-6)
    self.actor_opt = torch.optim.Adam(self.ac.actor.parameters(), lr=cfg.actor_lr, eps=1e-6)
    self.critic_opt = torch.optim.Adam(self.ac.critic.parameters(), lr=cfg.critic_lr, eps=1e-6)
    self.norm = dict(imu=RunningNorm(imu_dim), tof=RunningNorm(tof_dim))
    self._since_start = cfg.ground.start_steps  # agent steps since an episode start (none seen yet: past the window)
    self.updates = 0
    self.timing = dict(world_model_s=0.0, actor_critic_s=0.0)  # seconds spent in train(), by part

  # Acting.
  def initial(self, n=1):
    """The carry of n episodes at their start."""
    return dict(state=self.wm.initial(n), action=torch.zeros(n, self.wm.act_dim, device=self.device))

  def observe_stats(self, obs, start=False):
    """A collected observation into the running norms; start: the first of an episode (the crawler at rest)."""
    for k in self.norm:
      self.norm[k].update(obs[k])
    self._since_start = 0 if start else self._since_start + 1
    if self.wm.grounded:  # the physical TOF decoder predicts in the observations' normalised units
      self.wm.dec_tof.set_norm(self.norm['tof'].mean, self.norm['tof'].std)
      self.wm.com_acc.set_norm(self.norm['imu'].mean, self.norm['imu'].std)
      if self.wm.imu_physics is not None:
        self.wm.imu_physics.set_norm(self.norm['imu'].mean, self.norm['imu'].std)
      if self.cfg.ground.start_offsets and self._since_start <= self.cfg.ground.start_steps:
        # The reset repeats one reading per mass; a step after it holds K distinct ones.
        self.wm.dec_tof.observe_start(obs['tof'], 1 if start else self.wm.dec_tof.k)

  def _tensor(self, x):
    return torch.as_tensor(np.asarray(x, np.float32), device=self.device)

  def policy(self, obs, carry, is_first, mode='sample'):
    """Action in [-1, 1]^d for one observation; carry holds the filtered latent and last action.

    mode: 'sample' (exploring), 'mode' (deterministic: the actor's mode; the latent still filters with a
    posterior sample), 'random' (uniform in the box) or 'corners'
    (each dimension -1 or 1 at random: bang-bang forces, which slide a body that small forces do not).
    """
    batch = {k: np.asarray(v)[None] for k, v in obs.items()}
    action, carry = self.policy_batch(batch, carry, [is_first], mode)
    return action[0], carry

  @torch.no_grad()
  def policy_batch(self, obs, carry, is_first, mode='sample', noise=None):
    """policy() for n episodes at once: obs arrays (n, ...), is_first (n,), actions (n, d).

    noise: (n, wm.noise_size) standard normals for the latent's draws, so that each episode can take
    its numbers from a generator of its own (default: torch's generator). Each row of a batch is
    computed on its own, so with noise given a row's action depends on its inputs and the batch's size
    only (tests/test_agent.py), not on the other rows.
    """
    n = len(is_first)
    imu = self._tensor(self.norm['imu'](obs['imu']))
    tof = self._tensor(self.norm['tof'](obs['tof']))
    assert imu.shape == (n, self.norm['imu'].mean.size) and tof.shape == (n, self.norm['tof'].mean.size), (
      imu.shape,
      tof.shape,
    )
    first = self._tensor(np.asarray(is_first, np.float32))
    # The model's input for the step that led here: the forces it applied (in the observation) or the action.
    model_in = self._tensor(obs['u']) if self.force_input else carry['action']
    if noise is not None:
      noise = self._tensor(noise)
      assert noise.shape == (n, self.wm.noise_size), noise.shape
    state, _, _ = self.wm.obs_step(carry['state'], model_in, imu, tof, first, noise=noise)
    feat = self.wm.feat(state)
    out = dict(state=state)
    if mode in RANDOM_MODES:
      action = random_actions(mode, n, self.act_dim, self.phase_dims, device=self.device)
    elif mode == 'mode':
      action = self.ac.actor.mode(feat)
    else:
      action = self.ac.actor.sample(feat)[0]
    out['action'] = action
    return action.cpu().numpy(), out

  # Training.
  def to_batch(self, seq):
    return {k: self._tensor(self.norm[k](v) if k in self.norm else v) for k, v in seq.items()}

  def train(self, seq):
    """One world-model step then one actor-critic step on a replayed (B, T) batch."""
    return self.train_many([seq])[0]

  def train_many(self, seqs, overlap=False, threads=1):
    """train() on each batch in turn; a metrics dict per batch.

    overlap: step t's actor-critic update runs in a second process beside step t + 1's world-model update,
    imagining with the model as update t left it (`agent/ac_worker.py`). Its random numbers are drawn here
    where train() draws them, so the numbers are train()'s whenever each stream's ops run as train()'s did
    (threads: the worker's intra-op threads; the caller sets this process's).
    """
    out, worker, sent = [], None, False
    if overlap:
      worker = self._ac_worker(threads)
    for seq in seqs:
      metrics, inputs = self._model_step(seq)
      if worker is not None and worker.busy:
        out[-1].update(self._ac_result(worker))
      out.append(metrics)
      if inputs is None:
        metrics.update({k: float('nan') for k in ActorCritic.METRICS})
      elif worker is not None:
        if not sent:  # the worker continues from this agent's actor-critic, whatever happened to it since
          worker.load(self.ac_state())
          sent = True
        worker.step(self.wm, inputs)
      else:
        metrics.update(self.ac_step(self.wm, inputs))
    if worker is not None and worker.busy:
      out[-1].update(self._ac_result(worker))
    if sent:
      self.load_ac_state(worker.state())
    return out

  def _ac_worker(self, threads):
    if self._worker is None or self._worker.threads != threads:
      self.close()
      self._worker = ACWorker(type(self), self._init_args, self.wm, threads)
    return self._worker

  def _ac_result(self, worker):
    metrics, seconds = worker.result()
    self.timing['actor_critic_s'] += seconds
    return metrics

  def close(self):
    """Stops the actor-critic process, if train_many(overlap=True) started one."""
    if self._worker is not None:
      self._worker.close()
      self._worker = None

  def _model_step(self, seq):
    """The world model's update on one batch; (its metrics, the actor-critic's inputs or None in warm-up)."""
    cfg = self.cfg
    t0 = time.perf_counter()
    batch = self.to_batch(seq)
    model_loss, states, metrics, _ = self.wm.loss(batch)
    self.model_opt.zero_grad(set_to_none=True)
    model_loss.backward()
    metrics['model_grad_norm'] = float(torch.nn.utils.clip_grad_norm_(self.wm.parameters(), cfg.grad_clip))
    self.model_opt.step()
    self.updates += 1
    inputs = None
    if self.updates > cfg.ac_warmup:  # let the model learn before the actor can exploit its errors
      inputs = self._ac_inputs(batch, states)
    self.timing['world_model_s'] += time.perf_counter() - t0
    return metrics, inputs

  def _ac_inputs(self, batch, states):
    """The imagination's start states and its random numbers (the starts' subsample, then per step the
    action's and the prior's normals), drawn from torch's generator in the order imagination used them."""
    cfg = self.cfg
    start = {k: v.detach().reshape(-1, v.shape[-1]) for k, v in states.items()}
    n, idx = start['h'].shape[0], None
    if n > cfg.imag_starts:
      idx = torch.randperm(n, device=self.device)[: cfg.imag_starts]
      start = {k: v[idx] for k, v in start.items()}
    m, dev = start['h'].shape[0], self.device
    noise = [
      (torch.randn(m, self.act_dim, device=dev), torch.randn(m, self.wm.latent, device=dev)) for _ in range(cfg.horizon)
    ]
    return batch, idx, start, noise

  def ac_step(self, wm, inputs):
    """The actor-critic's update in imagination under world model wm; its metrics."""
    cfg = self.cfg
    batch, idx, start, noise = inputs
    t1 = time.perf_counter()
    live = wm is self.wm
    if live:
      wm.requires_grad_(False)
    policy = self._imagination_policy(batch, idx, iter([a for a, _ in noise]))
    traj = wm.imagine_fused(policy, start, cfg.horizon, noise=[z for _, z in noise])
    ret, weight = imagined_returns(self.ac.target, traj, cfg.gamma, cfg.lam)
    scale = self.ac.norm.update(ret)
    divisor = self.ac.norm.divisor()
    losses, ac_metrics = actor_critic_loss(self.ac, traj, ret, weight, divisor, cfg.entropy)
    ac_metrics['ret_scale'] = scale
    if live:
      wm.requires_grad_(True)
    self.actor_opt.zero_grad(set_to_none=True)
    self.critic_opt.zero_grad(set_to_none=True)
    (losses['actor'] + losses['critic']).backward()
    torch.nn.utils.clip_grad_norm_(self.ac.actor.parameters(), cfg.grad_clip)
    torch.nn.utils.clip_grad_norm_(self.ac.critic.parameters(), cfg.grad_clip)
    self.actor_opt.step()
    self.critic_opt.step()
    self.ac.update_target()
    self.timing['actor_critic_s'] += time.perf_counter() - t1
    return ac_metrics

  def _imagination_policy(self, batch, idx, noise):
    """policy(feat) -> (model input, pre-squash sample): the actor's action (drawn with the next standard
    normals of the noise iterator), or the forces its gait applies from each start state's gait clock and phase."""
    draw = lambda feat: self.ac.actor.sample(feat, next(noise))
    if not self.force_input:
      return draw
    pick = lambda x: x.reshape(-1, 1) if idx is None else x.reshape(-1, 1)[idx]
    forces = self.gait.stepper(pick(batch['clock']), pick(batch['phase']))

    def policy(feat):
      action, pre = draw(feat)
      return forces(action), pre

    return policy

  def ac_state(self):
    """The actor-critic's part of state_dict: what its update changes."""
    return dict(
      ac=self.ac.state_dict(),
      ret_norm=self.ac.norm.state_dict(),
      actor_opt=self.actor_opt.state_dict(),
      critic_opt=self.critic_opt.state_dict(),
    )

  def load_ac_state(self, d):
    self.ac.load_state_dict(d['ac'])
    self.ac.norm.load_state_dict(d['ret_norm'])
    self.actor_opt.load_state_dict(d['actor_opt'])
    self.critic_opt.load_state_dict(d['critic_opt'])

  def state_dict(self):
    return dict(
      wm=self.wm.state_dict(),
      **self.ac_state(),
      model_opt=self.model_opt.state_dict(),
      obs_norm={k: v.state_dict() for k, v in self.norm.items()},
      updates=self.updates,
    )

  def load_state_dict(self, d, optimizers=True):
    self.wm.load_state_dict(d['wm'])
    self.ac.load_state_dict(d['ac'])
    self.ac.norm.load_state_dict(d['ret_norm'])
    self.updates = d['updates']
    for k, v in d['obs_norm'].items():
      self.norm[k].load_state_dict(v)
    if optimizers:
      self.model_opt.load_state_dict(d['model_opt'])
      self.actor_opt.load_state_dict(d['actor_opt'])
      self.critic_opt.load_state_dict(d['critic_opt'])
