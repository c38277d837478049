"""Actor-critic trained in imagination (Dreamer), with the paper's REINFORCE actor."""

import copy
import math

import torch
from torch import nn
from torch.distributions import Normal

from agent.nets import mlp, sg


def lambda_return(reward, value, cont, gamma, lam):
  """R_t = r_{t+1} + gamma c_{t+1} ((1 - lam) v_{t+1} + lam R_{t+1}), R_H = v_H.

  reward, cont: (H, N) for the transitions into states 1..H; value: (H + 1, N) for states 0..H.
  Returns (H, N): the returns of states 0..H-1.
  """
  out, last = [], value[-1]
  for t in reversed(range(reward.shape[0])):
    last = reward[t] + gamma * cont[t] * ((1 - lam) * value[t + 1] + lam * last)
    out.append(last)
  return torch.stack(out[::-1])


class ReturnNormalizer:
  """S = EMA(P95(R) - P5(R)) with decay delta; advantages are divided by max(1, S)."""

  def __init__(self, decay=0.99):
    self.decay, self.scale = decay, None

  def update(self, returns):
    flat = returns.detach().flatten().float()
    spread = float(torch.quantile(flat, 0.95) - torch.quantile(flat, 0.05))
    self.scale = spread if self.scale is None else self.decay * self.scale + (1 - self.decay) * spread
    return self.scale

  def divisor(self):
    return max(1.0, self.scale if self.scale is not None else 1.0)

  def state_dict(self):
    return dict(scale=self.scale)

  def load_state_dict(self, d):
    self.scale = d['scale']


class Actor(nn.Module):
  """pi(a | S, h): tanh-squashed Gaussian on [-1, 1]^d (the trainer maps it to the env's bounds)."""

  def __init__(self, feat, act_dim, hidden, min_std=0.05, max_std=1.0):
    super().__init__()
    self.net = mlp(feat, hidden, 2, 2 * act_dim)
    self.min_std, self.max_std = min_std, max_std

  def dist(self, feat):
    mean, raw = self.net(feat).chunk(2, -1)
    std = (self.max_std - self.min_std) * torch.sigmoid(raw + 2.0) + self.min_std
    return Normal(mean, std)

  @staticmethod
  def squash(pre):
    return torch.tanh(pre)

  @staticmethod
  def log_prob(dist, pre):
    """log pi of the squashed sample, with the tanh change of variables."""
    return (dist.log_prob(pre) - 2 * (math.log(2) - pre - nn.functional.softplus(-2 * pre))).sum(-1)

  def sample(self, feat, noise=None):
    """A squashed draw and its pre-squash value; noise: (N, d) standard normals to use instead of a fresh
    draw (mean + std * noise is what dist.sample() computes from the numbers it takes)."""
    dist = self.dist(feat)
    if noise is None:
      pre = dist.sample()
    else:
      with torch.no_grad():
        pre = dist.loc + dist.scale * noise
    return self.squash(pre), pre

  def mode(self, feat):
    return self.squash(self.dist(feat).mean)


class Critic(nn.Module):
  """v(R | S, h): unit-variance Gaussian over the lambda-return."""

  def __init__(self, feat, hidden):
    super().__init__()
    self.net = mlp(feat, hidden, 2, 1)

  def forward(self, feat):
    return self.net(feat)[..., 0]


class ActorCritic(nn.Module):
  """Actor, critic, slow target critic and the return normaliser
  (updated by the caller)."""

  METRICS = (
    'actor_loss',
    'critic_loss',
    'ret_005',
    'ret_050',
    'ret_095',
    'ret_scale',
    'adv_std',
    'adv_mean',
    'ent',
    'action_std',
    'imag_reward',
    'imag_cont',
    'value',
  )

  def __init__(self, cfg, feat, act_dim):
    super().__init__()
    self.cfg = cfg
    self.actor = Actor(feat, act_dim, cfg.ac_hidden)
    self.critic = Critic(feat, cfg.ac_hidden)
    self.target = copy.deepcopy(self.critic).requires_grad_(False)
    self.norm = ReturnNormalizer()  # DreamerV3's decay, 0.99

  def update_target(self):
    with torch.no_grad():
      for p, t in zip(self.critic.parameters(), self.target.parameters()):
        t.lerp_(p, self.cfg.critic_ema)


def imagined_returns(target, traj, gamma, lam):
  """lambda-returns (H, N) of imagined states 0..H-1 under the target critic, and each state's weight:
  the probability that the episode is still running there."""
  with torch.no_grad():
    value_t = target(traj['feat'])
    ret = lambda_return(traj['reward'], value_t, traj['cont'], gamma, lam)
    cont = traj['cont']
    weight = torch.cumprod(torch.cat([torch.ones_like(cont[:1]), cont[:-1]]), 0)
  return ret, weight


def actor_critic_loss(ac, traj, ret, weight, divisor, entropy):
  """REINFORCE actor with entropy bonus and a regression critic; returns (losses, metrics)."""
  feats, pres = traj['feat'], traj['pre']
  H, N = ret.shape
  assert feats.shape[:2] == (H + 1, N) and pres.shape[:2] == (H, N) and weight.shape == (H, N), (
    feats.shape,
    pres.shape,
    weight.shape,
  )
  value = ac.critic(feats[:-1])
  adv = sg((ret - value) / divisor)
  dist = ac.actor.dist(feats[:-1])
  logp = Actor.log_prob(dist, pres)
  ent = dist.entropy().sum(-1)
  actor_loss = -(weight * (adv * logp + entropy * ent)).mean()
  critic_loss = (weight * 0.5 * (value - ret).pow(2)).mean()
  q = torch.quantile(ret.flatten(), torch.tensor([0.05, 0.5, 0.95], device=ret.device))
  metrics = dict(
    actor_loss=actor_loss,
    critic_loss=critic_loss,
    ret_005=q[0],
    ret_050=q[1],
    ret_095=q[2],
    adv_std=adv.std(),
    adv_mean=adv.mean(),
    ent=ent.mean(),
    action_std=dist.stddev.mean(),
    imag_reward=traj['reward'].mean(),
    imag_cont=traj['cont'].mean(),
    value=value.mean(),
  )
  return (
    dict(actor=actor_loss, critic=critic_loss),
    {k: float(torch.as_tensor(v).detach()) for k, v in metrics.items()},
  )
