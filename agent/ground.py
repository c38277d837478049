"""The grounded physical block (`LearnerConfig.ground`): s1 the centre of mass, s2 each link's strain.

The TOF decoder is the physics' own map (`PhysicalTOF`: distance = offset - each mass's displacement), and
an optional IMU term (`PhysicalIMU`) reads each mass's acceleration from the strains, their rates, the
forces and friction. `agent/world_model.py` uses both when the group is on.
"""

import torch
from torch import nn

from agent.config import IMU_FORMS
from agent.nets import mlp

POSITION_UNIT = 0.1  # m per unit of a grounded s1 (m/s per unit of w1): a 0.5 m crawl spans 5 units
STRAIN_UNIT = 0.01  # m per unit of a grounded s2 (m/s per unit of w2): strains are centimetres


def com_offsets(masses):
  """C (N, N - 1): each mass's displacement minus the centre of mass's, per unit strain of each link
  (link j joins masses j and j + 1; x_i = x_0 + sum_{j < i} strain_j)."""
  m = torch.as_tensor(masses, dtype=torch.float64)
  m = m / m.sum()
  n = len(m)
  i, j = torch.arange(n)[:, None], torch.arange(n - 1)[None, :]
  behind = torch.flip(torch.cumsum(torch.flip(m, [0]), 0), [0])[1:]  # sum_{k > j} m_k
  return ((j < i).double() - behind[None, :]).float()


def per_mass(masses, dim, name):
  """(readings per mass, each mass's share of the total mass (N,)) of a sensor's dim readings, reading-major;
  ValueError where dim is not a whole number of readings per mass."""
  n = len(masses)
  if dim % n:
    raise ValueError(f'{name} {dim} is not a multiple of the {n} masses')
  m = torch.as_tensor(masses, dtype=torch.float32)
  return dim // n, m / m.sum()


def mass_kinematics(s, links, C, strain_unit=STRAIN_UNIT):
  """Each mass's displacement (m) and step-mean velocity (m/s), (..., N) each, from a grounded latent s."""
  s1, w1 = s[..., 0:1], s[..., 1:2]
  s2, w2 = s[..., 2 : 2 + links], s[..., 2 + links : 2 + 2 * links]
  return POSITION_UNIT * s1 + strain_unit * s2 @ C.T, POSITION_UNIT * w1 + strain_unit * w2 @ C.T


class PhysicalTOF(nn.Module):
  """The TOF readings as the physics makes them, normalised like the observations.

  Reading k of mass i in an agent step (K of them, k = K - 1 the newest) is offset_i - x_i(t - lag_k), with
  x_i = POSITION_UNIT s1 + STRAIN_UNIT (C s2)_i and, over the step, x_i(t - lag) = x_i - lag v_i, v_i the
  same map of (w1, w2). Only the offsets are learned (set from the first readings of the first batch), or
  with learned=False they are the running mean of the readings at episode starts (`observe_start`).
  """

  def __init__(self, masses, tof_dim, dt, learned=True, strain_unit=STRAIN_UNIT):
    super().__init__()
    n = len(masses)
    self.strain_unit = float(strain_unit)
    k, share = per_mass(masses, tof_dim, 'tof_dim')
    self.n, self.k, self.links = n, k, n - 1
    self.register_buffer('C', com_offsets(masses))
    self.register_buffer('weight', share)  # each mass's share of the centre of mass
    lag = (k - 1 - torch.arange(k, dtype=torch.float32)) * (dt / k)
    self.register_buffer('lag', lag.repeat_interleave(n))  # readings are reading-major: k * n + i
    self.register_buffer('mass', torch.arange(tof_dim) % n)
    if learned:
      self.offset = nn.Parameter(torch.zeros(n))
    else:
      self.register_buffer('offset', torch.zeros(n))
    self.register_buffer('starts', torch.tensor(0.0))  # episode starts averaged into the offsets
    self.register_buffer('mean', torch.zeros(tof_dim))
    self.register_buffer('std', torch.ones(tof_dim))
    self.register_buffer('ready', torch.tensor(False))

  def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
    # Checkpoints made before `weight` and `starts` lack them: the first comes from the body's masses, as C
    # does; the second counts nothing there.
    state_dict.setdefault(prefix + 'weight', self.weight.clone())
    state_dict.setdefault(prefix + 'starts', torch.tensor(0.0))
    super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

  def set_norm(self, mean, std):
    self.mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
    self.std.copy_(torch.as_tensor(std, dtype=torch.float32))

  def kinematics(self, s):
    """Each mass's displacement (m) and mean velocity over the step (m/s), (..., N) each."""
    return mass_kinematics(s, self.links, self.C, self.strain_unit)

  def raw(self, s):
    x, v = self.kinematics(s)
    return self.offset[self.mass] - x[..., self.mass] + self.lag * v[..., self.mass]

  def forward(self, s):
    return (self.raw(s) - self.mean) / self.std

  def affine(self):
    """(A (D, P), c (D,), g (D,)): forward(s) = s[..., :P] @ A.T + c and com_innovation(innov) = innov @ g, the
    decoder and the filter's position update as the linear maps they are (one product each a step in the
    filter's loop; P = 2 + 2 links)."""
    Cm, lag = self.C[self.mass], self.lag[:, None]
    pu, su = POSITION_UNIT, self.strain_unit
    A = torch.cat([torch.full_like(lag, -pu), lag * pu, -su * Cm, lag * su * Cm], -1)
    return A / self.std[:, None], (self.offset[self.mass] - self.mean) / self.std, self.com_weights()

  def com_weights(self):
    """g (D,): com_innovation(innov) = innov @ g."""
    return -self.std * self.weight[self.mass] / (self.k * POSITION_UNIT)

  def com_innovation(self, innov):
    """The centre of mass's displacement (POSITION_UNITs, (..., 1)) that a normalised TOF innovation (reading
    minus prediction, (..., D)) says the prediction missed: each mass's mean over its readings, mass-weighted."""
    dx = -(innov * self.std).reshape(*innov.shape[:-1], self.k, self.n).mean(-2)
    return (dx @ self.weight)[..., None] / POSITION_UNIT

  @torch.no_grad()
  def observe_start(self, tof, distinct=1):
    """Raw readings (D,) of the crawler at (or within millimetres of) rest, x = 0, into the offsets' running
    mean, weighted by how many distinct readings per mass they hold: a reset repeats one reading K times
    (distinct=1), a step's K readings are K."""
    self.starts += distinct  # readings per mass averaged so far
    mean = torch.as_tensor(tof, dtype=torch.float32).reshape(self.k, self.n).mean(0)
    self.offset += (mean - self.offset) * (distinct / self.starts)
    self.ready.fill_(True)

  @torch.no_grad()
  def start(self, tof, is_start):
    """Offsets from the readings at the batch's episode starts (the crawler at rest, x = 0), once, at the
    first batch that has one; tof normalised (B, T, D)."""
    if bool(self.ready) or not bool(is_start.any()):
      return
    raw = tof * self.std + self.mean
    self.offset.copy_(raw[is_start.bool()].reshape(-1, self.k, self.n).mean((0, 1)))
    self.ready.fill_(True)


class ComAcceleration(nn.Module):
  """What the accelerometers say the centre of mass's mean velocity gained from one agent step to the next, in
  w1's units: the mass-weighted readings (the internal forces cancel) integrated over the control steps.

  A reading stands for the end of its control step, so of reading k (from 0) of K, (k + 1) / K of its control
  step's change of velocity falls in the next agent step's mean and the rest in its own step's (`forward`'s
  `later` and `now`). The readings' constant bias on the centre of mass (0.05 m/s^2 on every shipped body) is
  learned (`bias`, m/s^2, from 0): the TOF's positions tell it, a step's readings do not.
  """

  def __init__(self, masses, imu_dim, dt):
    super().__init__()
    k, share = per_mass(masses, imu_dim, 'imu_dim')
    share = (dt / k) * share.repeat(k) / POSITION_UNIT  # readings are reading-major: k * n + i
    rise = ((torch.arange(k, dtype=torch.float32) + 1) / k).repeat_interleave(len(masses))
    self.register_buffer('now', share * (1 - rise), persistent=False)
    self.register_buffer('later', share * rise, persistent=False)
    self.register_buffer('mean', torch.zeros(imu_dim))
    self.register_buffer('std', torch.ones(imu_dim))
    self.bias = nn.Parameter(torch.zeros(()))

  def set_norm(self, mean, std):
    self.mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
    self.std.copy_(torch.as_tensor(std, dtype=torch.float32))

  def forward(self, imu):
    """(now, later), (..., 1) each, from normalised readings (..., D): the step's change of its own mean velocity
    over the previous step's, and what it adds to the next step's, the bias taken out."""
    raw = imu * self.std + self.mean
    return (raw @ self.now - self.bias * self.now.sum())[..., None], (raw @ self.later - self.bias * self.later.sum())[
      ..., None
    ]


RESET_SPEED_STD = 0.5  # m/s: what a replayed chunk's first step (the crawler anywhere) is taken to know of its speed


class ComKalman(nn.Module):
  """The Kalman gains of the centre of mass's (s1, w1): the accelerometers drive it (`ComAcceleration`, their
  error `velocity_noise` m/s a step), the TOF innovation's centre of mass corrects it (`PhysicalTOF.
  com_innovation`, which reads s1 - mean lag x w1 of the step's readings, `tof_noise` m a reading).

  The gains depend on the steps since the carry started, not on the readings: where an episode starts the
  block is at rest and known (covariance 0); after a reset elsewhere the network's guess is good to one step's
  TOF in position and RESET_SPEED_STD in speed. Covariances (..., 3) are (pp, pv, vv) in s1's and w1's units.
  """

  def __init__(self, masses, tof_dim, dt, tof_noise, velocity_noise):
    super().__init__()
    k, w = per_mass(masses, tof_dim, 'tof_dim')
    self.dt, self.h = float(dt), -(k - 1) / 2 * float(dt) / k
    self.r = float(tof_noise**2 * (w**2).sum() / k) / POSITION_UNIT**2  # the innovation's variance
    self.q = (float(velocity_noise) / POSITION_UNIT) ** 2
    p0 = torch.tensor([self.r, 0.0, (RESET_SPEED_STD / POSITION_UNIT) ** 2])
    self.register_buffer('p0', p0, persistent=False)

  def restart(self, cov, first, start):
    """cov where the carry went on, the reset's or the start's covariance where it started (first: (..., 1)
    of 0/1; start: where that was an episode's start)."""
    return cov * (1.0 - first) + first * (1.0 - start) * self.p0

  def forward(self, cov):
    """(the covariance after a step, the gains (..., 2) on s1 and w1) from the covariance before it."""
    pp, pv, vv = cov.unbind(-1)
    dt, h = self.dt, self.h
    vq = vv + self.q  # the velocity's error grows by the accelerometers', the position's by dt times it
    pp, pv, vv = pp + 2 * dt * pv + dt * dt * vq, pv + dt * vq, vq
    a, b = pp + h * pv, pv + h * vv  # P H' for the innovation's H = (1, h)
    s = a + h * b + self.r
    return torch.stack([pp - a * a / s, pv - a * b / s, vv - b * b / s], -1), torch.stack([a / s, b / s], -1)


ACC_UNIT = 100.0  # m/s^2 per unit of a physical IMU coefficient: Adam's steps (~lr each) reach B_u / m in a few hundred
FRICTION_UNIT = 10.0  # m/s^2 per unit of the friction network's output (F_sigma / m is 5 on the default body)
# The Newton form's link coefficients: Adam's steps of ~lr = 1e-4 move a spring by ~1 N/m (50 on the paper's
# body, 400 on the stiffest shipped one) and a damper by ~0.01 N s/m.
SPRING_UNIT = 1e4  # N/m per unit
DAMPER_UNIT = 100.0  # N s/m per unit


def incidence(n):
  """D (N, N - 1): link j (and motor j) pushes its rear mass j by +1 and its front mass j + 1 by -1 per unit
  of its pull (a stretched spring's, or the motor's +B_u u)."""
  D = torch.zeros(n, n - 1)
  j = torch.arange(n - 1)
  D[j, j], D[j + 1, j] = 1.0, -1.0
  return D


class PhysicalIMU(nn.Module):
  """Each mass's mean accelerometer reading over an agent step as the physics makes it (m_i a_i = the links'
  spring and damper forces + the actuators' + friction), from the step-mean strains (s2 - dt w2 / 2 under the
  grounded model's semi-implicit step), their rates and the step's mean forces, plus a bias and friction.

  form='free': a learned linear map of those (a coefficient per mass and input) and a friction network of
  all the masses' velocities. form='newton': Newton's third law and the body's masses: each link pulls
  its two masses equally and oppositely (K_j strain_j + B_j rate_j, incidence D), each motor likewise
  (gain x its force, started at 1: the model is fed the force), divided by each mass; friction a network of
  each mass's own velocity, which mass it is and the step's forces (a body that rings inside the step, as the
  stiff ones do, rubs by more than its mean velocity says). Only K >= 0, B >= 0 (a spring and a damper pull back),
  the gains and the biases are learned, and no network sees the strain, so s2 must carry the strain, with
  its sign, that the spring's share of the readings shows.
  """

  def __init__(self, masses, imu_dim, force_dim, dt, hidden, strain_unit=STRAIN_UNIT, form='free', spring=10.0):
    super().__init__()
    n = len(masses)
    self.strain_unit = float(strain_unit)
    if form not in IMU_FORMS:
      raise ValueError(f'imu_form must be one of {IMU_FORMS}, got {form!r}')
    self.n, self.k, self.links, self.dt, self.form = n, per_mass(masses, imu_dim, 'imu_dim')[0], n - 1, dt, form
    if force_dim % self.k:
      raise ValueError(f'force_dim {force_dim} is not a multiple of the {self.k} readings per step')
    self.actuators = force_dim // self.k
    self.register_buffer('C', com_offsets(masses))
    self.bias = nn.Parameter(torch.zeros(n))
    if form == 'newton':
      if self.actuators != self.links:
        raise ValueError(f'the Newton form needs a motor per link: {self.actuators} motors, {self.links} links')
      self.register_buffer('D', incidence(n))
      self.register_buffer('inv_mass', 1.0 / torch.as_tensor(masses, dtype=torch.float32))
      self.register_buffer('which', torch.eye(n))
      # A spring and a damper pull back, so each enters by its magnitude; the spring starts at `spring` N/m,
      # the damper at 0.1 N s/m.
      self.spring = nn.Parameter(torch.full((self.links,), float(spring) / SPRING_UNIT))
      self.damper = nn.Parameter(torch.full((self.links,), 1e-3))
      self.gain = nn.Parameter(torch.ones(self.links))
      self.friction = mlp(1 + n + force_dim, hidden, 2, 1)
    else:
      self.strain = nn.Parameter(torch.zeros(n, self.links))
      self.rate = nn.Parameter(torch.zeros(n, self.links))
      self.force = nn.Parameter(torch.zeros(n, self.actuators))
      self.friction = mlp(n, hidden, 2, n)
    self.register_buffer('mean', torch.zeros(imu_dim))
    self.register_buffer('std', torch.ones(imu_dim))

  def set_norm(self, mean, std):
    self.mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
    self.std.copy_(torch.as_tensor(std, dtype=torch.float32))

  def forward(self, s, u):
    """Mean reading (m/s^2) of each mass over the step, (..., N); s the latent, u the step's forces (N),
    time-major (reading k, actuator j at k * actuators + j)."""
    L = self.links
    s2, w2 = s[..., 2 : 2 + L], s[..., 2 + L : 2 + 2 * L]
    strain = s2 - 0.5 * self.dt * w2  # in s2's units: the step's mean, positions advanced by the new rates
    _, v = mass_kinematics(s, L, self.C, self.strain_unit)
    ubar = u.reshape(*u.shape[:-1], self.k, self.actuators).mean(-2)
    if self.form == 'newton':
      su = self.strain_unit  # the links' pulls (N) from metres and m/s
      pull = SPRING_UNIT * self.spring.abs() * su * strain + DAMPER_UNIT * self.damper.abs() * su * w2
      pull = pull + self.gain * ubar
      # Each mass's velocity, its id and the step's forces: a step's mean friction is not friction at the mean
      # velocity where the body rings inside the step (the stiff bodies), and the forces set how it rings.
      own = torch.cat(
        [v[..., None], self.which.expand(*v.shape, self.n), u[..., None, :].expand(*v.shape, u.shape[-1])], -1
      )
      fric = self.friction(own)[..., 0]
      return (pull @ self.D.T) * self.inv_mass + ACC_UNIT * self.bias + FRICTION_UNIT * fric
    lin = strain @ self.strain.T + w2 @ self.rate.T + ubar @ self.force.T + self.bias
    return ACC_UNIT * lin + FRICTION_UNIT * self.friction(v)

  def loss(self, s, u, imu):
    """0.5 sum over masses of the squared error of the step's mean reading, in the readings' normalised
    units and weighted K-fold (the mean holds K readings); imu normalised (..., D)."""
    raw = (imu * self.std + self.mean).reshape(*imu.shape[:-1], self.k, self.n).mean(-2)
    scale = self.std.reshape(self.k, self.n).mean(0)
    return 0.5 * self.k * ((self(s, u) - raw) / scale).pow(2).sum(-1).mean()
