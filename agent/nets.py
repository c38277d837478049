"""Small building blocks: MLPs and diagonal Gaussians."""

import torch
from torch import nn
from torch.distributions import Independent, Normal


def sg(x):
  """Stop-gradient, named as in the paper."""
  return x.detach()


def mlp(inp, hidden, layers, out=None, act=nn.ELU):
  mods, d = [], inp
  for _ in range(layers):
    mods += [nn.Linear(d, hidden), nn.LayerNorm(hidden), act()]
    d = hidden
  if out is not None:
    mods.append(nn.Linear(d, out))
  return nn.Sequential(*mods)


def gaussian(mean, std):
  return Independent(Normal(mean, std), 1)


class GaussianHead(nn.Module):
  """Linear map to (mean, std) with std in [min_std, min_std + 1]."""

  def __init__(self, inp, out, min_std):
    super().__init__()
    self.linear = nn.Linear(inp, 2 * out)
    self.min_std = min_std

  def forward(self, x):
    mean, raw = self.linear(x).chunk(2, -1)
    return mean, torch.sigmoid(raw + 1.0) + self.min_std
