"""The Dreamer-style crawler agent: world model + actor-critic, acting from IMU and TOF only."""

import numpy as np
import torch

from agent.behavior import ActorCritic, actor_critic_loss, imagined_returns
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


class Agent:
  """initial / policy for acting; train for one gradient step; state_dict for checkpoints."""

  def __init__(self, cfg, imu_dim, tof_dim, act_dim, dt, device='cpu'):
    self.cfg = cfg
    self.device = torch.device(device)
    self.act_dim = act_dim
    self.wm = WorldModel(cfg, imu_dim, tof_dim, act_dim, dt).to(self.device)
    feat = self.wm.latent + cfg.deter
    self.ac = ActorCritic(cfg, feat, act_dim).to(self.device)
    self.model_opt = torch.optim.Adam(self.wm.parameters(), lr=cfg.model_lr, eps=1e-6)
    self.actor_opt = torch.optim.Adam(self.ac.actor.parameters(), lr=cfg.actor_lr, eps=1e-6)
    self.critic_opt = torch.optim.Adam(self.ac.critic.parameters(), lr=cfg.critic_lr, eps=1e-6)
    self.norm = dict(imu=RunningNorm(imu_dim), tof=RunningNorm(tof_dim))
    self.updates = 0

  # Acting.
  def initial(self):
    return dict(state=self.wm.initial(1), action=torch.zeros(1, self.act_dim, device=self.device))

  def observe_stats(self, obs):
    for k in self.norm:
      self.norm[k].update(obs[k])

  def _tensor(self, x):
    return torch.as_tensor(np.asarray(x, np.float32), device=self.device)

  @torch.no_grad()
  def policy(self, obs, carry, is_first, mode='sample'):
    """Action in [-1, 1]^d for one observation; carry holds the filtered latent and last action."""
    imu = self._tensor(self.norm['imu'](obs['imu']))[None]
    tof = self._tensor(self.norm['tof'](obs['tof']))[None]
    assert imu.shape == (1, self.norm['imu'].mean.size) and tof.shape == (1, self.norm['tof'].mean.size), \
        (imu.shape, tof.shape)
    first = torch.tensor([float(is_first)], device=self.device)
    state, _, _ = self.wm.obs_step(carry['state'], carry['action'], imu, tof, first)
    feat = self.wm.feat(state)
    if mode == 'random':
      action = torch.rand(1, self.act_dim, device=self.device) * 2 - 1
    elif mode == 'mode':
      action = self.ac.actor.mode(feat)
    else:
      action = self.ac.actor.sample(feat)[0]
    return action[0].cpu().numpy(), dict(state=state, action=action)

  # Training.
  def to_batch(self, seq):
    return {k: self._tensor(self.norm[k](v) if k in self.norm else v) for k, v in seq.items()}

  def train(self, seq):
    """One world-model step then one actor-critic step on a replayed (B, T) batch."""
    cfg = self.cfg
    batch = self.to_batch(seq)
    model_loss, states, metrics, _ = self.wm.loss(batch)
    self.model_opt.zero_grad(set_to_none=True)
    model_loss.backward()
    metrics['model_grad_norm'] = float(torch.nn.utils.clip_grad_norm_(self.wm.parameters(), cfg.grad_clip))
    self.model_opt.step()
    self.updates += 1
    if self.updates <= cfg.ac_warmup:   # let the model learn before the actor can exploit its errors
      metrics.update({k: float('nan') for k in ActorCritic.METRICS})
      return metrics

    start = {k: v.detach().reshape(-1, v.shape[-1]) for k, v in states.items()}
    n = start['h'].shape[0]
    if n > cfg.imag_starts:
      idx = torch.randperm(n, device=self.device)[:cfg.imag_starts]
      start = {k: v[idx] for k, v in start.items()}
    self.wm.requires_grad_(False)
    imagine = self.wm.imagine_fused if cfg.fused else self.wm.imagine
    traj = imagine(self.ac.actor.sample, start, cfg.horizon)
    ret, weight = imagined_returns(self.ac.target, traj, cfg.gamma, cfg.lam)
    scale = self.ac.norm.update(ret)
    losses, ac_metrics = actor_critic_loss(self.ac, traj, ret, weight, self.ac.norm.divisor(), cfg.entropy)
    ac_metrics['ret_scale'] = scale
    self.wm.requires_grad_(True)
    self.actor_opt.zero_grad(set_to_none=True)
    self.critic_opt.zero_grad(set_to_none=True)
    (losses['actor'] + losses['critic']).backward()
    torch.nn.utils.clip_grad_norm_(self.ac.actor.parameters(), cfg.grad_clip)
    torch.nn.utils.clip_grad_norm_(self.ac.critic.parameters(), cfg.grad_clip)
    self.actor_opt.step()
    self.critic_opt.step()
    self.ac.update_target()
    metrics.update(ac_metrics)
    return metrics

  def state_dict(self):
    return dict(wm=self.wm.state_dict(), ac=self.ac.state_dict(), ret_norm=self.ac.norm.state_dict(),
                model_opt=self.model_opt.state_dict(), actor_opt=self.actor_opt.state_dict(),
                critic_opt=self.critic_opt.state_dict(),
                obs_norm={k: v.state_dict() for k, v in self.norm.items()}, updates=self.updates)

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
