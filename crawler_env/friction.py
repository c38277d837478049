"""Anisotropic sigmoid ground friction of the paper, sigma(v) with sigma(0) = 0."""

import math

import numpy as np

_MAX_EXPONENT = 60.0  # exp(60) ~ 1e26: far in the saturated tail, never overflows.


def v_offset(anisotropy, smoothing):
  """The offset that makes sigma(0) = 0: eps_f * ln(2 / (N_f - 1))."""
  if not anisotropy > 1.0:
    raise ValueError(f'friction_anisotropy N_f must be > 1, got {anisotropy}')
  if not smoothing > 0.0:
    raise ValueError(f'friction_smoothing eps_f must be > 0, got {smoothing}')
  return smoothing * math.log(2.0 / (anisotropy - 1.0))


def sigma(v, anisotropy, smoothing):
  """sigma(v) = 1/2 ((1 + N_f) / (1 + exp((v + v_off) / eps_f)) + 1 - N_f), vectorised."""
  off = v_offset(anisotropy, smoothing)
  z = np.clip((np.asarray(v, dtype=float) + off) / smoothing, -_MAX_EXPONENT, _MAX_EXPONENT)
  return 0.5 * ((1.0 + anisotropy) / (1.0 + np.exp(z)) + 1.0 - anisotropy)


def scalar_sigma(anisotropy, smoothing):
  """sigma as a scalar closure for the substep loop (math is ~20x faster than numpy here)."""
  off, inv_eps = v_offset(anisotropy, smoothing), 1.0 / smoothing
  c1, c0, lim, exp = 0.5 * (1.0 + anisotropy), 0.5 * (1.0 - anisotropy), _MAX_EXPONENT, math.exp

  def sigma_v(v):
    z = (v + off) * inv_eps
    return c1 / (1.0 + exp(lim if z > lim else (-lim if z < -lim else z))) + c0

  return sigma_v
