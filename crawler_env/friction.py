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


def sigma_scalar(v, anisotropy, smoothing, off):
  """Scalar sigma for the physics substep loop (math is ~20x faster than numpy here)."""
  z = (v + off) / smoothing
  z = _MAX_EXPONENT if z > _MAX_EXPONENT else (-_MAX_EXPONENT if z < -_MAX_EXPONENT else z)
  return 0.5 * ((1.0 + anisotropy) / (1.0 + math.exp(z)) + 1.0 - anisotropy)
