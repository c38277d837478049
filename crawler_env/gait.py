"""Periodic gait u = A0 + sum_k A_k sin(k phi) + B_k cos(k phi), with a phase that never jumps.

A body with several actuators gets a travelling wave: actuator j (from the tail) follows the same
gait at phase phi - j dphi, and the gait gains the offset dphi in [0, 2 pi) before omega:
a = (A0, A1..A_N, B1..B_N, dphi, omega). With one actuator there is no dphi.
"""

import math

import numpy as np

# Fallback gait box for a body without <numeric name="gait_bounds">; the shipped bodies set it
# (calibrated by benchmarks/landscape.py --sweep, docs/model.md).
AMPLITUDE_BOUND = 0.6  # |A0|, |A_k|, |B_k| <= 0.6 N
OMEGA_MIN = 0.0  # rad/s; a negative omega is a sign flip of the B_k, so it adds nothing.
OMEGA_MAX = 40.0  # rad/s; ~1.8x the 22.4 rad/s body resonance, 2nd harmonic far below Nyquist.
DEFAULT_HARMONICS = 2


def action_size(n_harmonics, n_act=1):
  return 2 * n_harmonics + 2 + (n_act > 1)


def phase_dims(size, n_act=1):
  """Indices of the gait vector's phase parameters ([dphi,] omega): the force is linear in the others
  (A0, A_k, B_k), so a bang-bang gait sets those at their bounds and these anywhere in their range."""
  return [size - 2, size - 1] if n_act > 1 else [size - 1]


def n_harmonics_of(size):
  """Harmonics of a gait vector of this size (odd sizes carry dphi)."""
  return (size - 2) // 2


def bounds(n_harmonics=DEFAULT_HARMONICS, amplitude=None, omega_max=None, n_act=1):
  """(low, high) of a = (A0, A1..A_N, B1..B_N, [dphi,] omega); amplitude and omega_max override the
  defaults; dphi (n_act > 1) in [0, 2 pi]."""
  n = action_size(n_harmonics, n_act)
  amp = AMPLITUDE_BOUND if amplitude is None else float(amplitude)
  low = np.full(n, -amp)
  high = np.full(n, amp)
  # A1 >= 0: flipping the first harmonic's sign is (for the dominant harmonic) a half-period phase
  # shift, so it adds no gaits; left in, it makes every gait's mirror equally good and pins a
  # symmetric policy's mean (its deterministic gait) at zero amplitude.
  low[1] = 0.0
  low[-1], high[-1] = OMEGA_MIN, OMEGA_MAX if omega_max is None else float(omega_max)
  if n_act > 1:
    low[-2], high[-2] = 0.0, 2.0 * math.pi
  return low, high


def from_unit(x, low, high):
  """[-1, 1]^d -> [low, high], the one affine map every learner's actions go through."""
  return low + (np.clip(x, -1, 1) + 1) / 2 * (high - low)


def to_unit(params, low, high):
  """Inverse of from_unit."""
  return 2 * (np.asarray(params, dtype=float) - low) / (high - low) - 1


def names(n_harmonics=DEFAULT_HARMONICS, n_act=1):
  return (
    ['A0']
    + [f'A{k}' for k in range(1, n_harmonics + 1)]
    + [f'B{k}' for k in range(1, n_harmonics + 1)]
    + (['dphi'] if n_act > 1 else [])
    + ['omega']
  )


def force(params, phase):
  """u(phi) for gait parameters a = (A0, A1..A_N, B1..B_N, [dphi,] omega)."""
  n = (len(params) - 2) // 2
  u = params[0]
  for k in range(1, n + 1):
    u += params[k] * math.sin(k * phase) + params[n + k] * math.cos(k * phase)
  return float(u)


def forces(params, phase, n_act=1):
  """[u_0 .. u_{n_act-1}]: actuator j at phase phi - j dphi."""
  if n_act == 1:
    return [force(params, phase)]
  dphi = params[-2]
  return [force(params, phase - j * dphi) for j in range(n_act)]


PHASES = ('continuous', 'absolute')


class Gait:
  """The gait's oscillator. `continuous` (default): phi advances by omega * dt per control step, so
  changing omega is smooth. `absolute`: phi = omega * t in episode time, the paper's sin(k omega t)
  as written, which jumps when omega changes. With a constant omega both give the same forces.
  """

  def __init__(self, dt, phase=0.0, mode='continuous', n_act=1):
    if mode not in PHASES:
      raise ValueError(f'gait phase must be one of {PHASES}, got {mode!r}')
    self.dt, self.phase, self.mode, self.n_act = dt, phase, mode, int(n_act)
    self._steps = 0

  @property
  def t(self):
    """Episode time of the next control step, s."""
    return self._steps * self.dt

  def state_dict(self):
    return dict(phase=self.phase, steps=self._steps)

  def load_state_dict(self, d):
    self.phase, self._steps = float(d['phase']), int(d['steps'])

  def step(self, params):
    """The actuators' forces (a list) for this control step, then advance the phase and the clock."""
    phi = self.phase if self.mode == 'continuous' else params[-1] * self._steps * self.dt
    u = forces(params, phi, self.n_act)
    self.phase = math.fmod(self.phase + params[-1] * self.dt, 2.0 * math.pi)
    self._steps += 1
    return u
