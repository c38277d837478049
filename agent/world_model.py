"""Physics-informed recurrent latent world model (paper, Section III).

Latent S = (s1, w1, s2, w2, z): a rigid block (s1, w1), an internal block (s2, w2) and free dims z.
The prior's mean integrates positions by velocities, s <- s + w dt; learned networks give the velocity
updates: F1(w1, w2) for the rigid motion (translation invariant), F2(s2, w1, w2, a, z) for the
internal motion. A body of N masses has N - 1 links and an internal block per link: S = (s1, w1,
s_2..s_N, w_2..w_N, z), F1 and F2 taking and giving every link's (its `links` argument).

Grounded (cfg.ground): s1 is the centre of mass's displacement in POSITION_UNIT, s2 each link's strain in
STRAIN_UNIT, because the TOF decoder is the physics' own map (`PhysicalTOF`: distance = offset - each
mass's displacement) and the posterior corrects the prior's kinematics by the TOF innovation (the reading
minus what the prior expects), as a Kalman filter would. The rest of the model is translation invariant:
the GRU and the IMU decoder never see s1.
"""

import torch
import torch.nn.functional as F
from torch import nn
from torch.distributions import kl_divergence

from agent.nets import GaussianHead, gaussian, mlp, sg

PHYS = 4  # (s1, w1, s2, w2) on the two-mass body
POSITION_UNIT = 0.1  # m per unit of a grounded s1 (m/s per unit of w1): a 0.5 m crawl spans 5 units
STRAIN_UNIT = 0.01  # m per unit of a grounded s2 (m/s per unit of w2): strains are centimetres


def phys_size(links):
  """Physical latent dims: the centre of mass and one (strain, rate) pair per link."""
  return 2 + 2 * links


def com_offsets(masses):
  """C (N, N - 1): each mass's displacement minus the centre of mass's, per unit strain of each link
  (link j joins masses j and j + 1; x_i = x_0 + sum_{j < i} strain_j)."""
  m = torch.as_tensor(masses, dtype=torch.float64)
  m = m / m.sum()
  n = len(m)
  i, j = torch.arange(n)[:, None], torch.arange(n - 1)[None, :]
  behind = torch.flip(torch.cumsum(torch.flip(m, [0]), 0), [0])[1:]  # sum_{k > j} m_k
  return ((j < i).double() - behind[None, :]).float()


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
    if tof_dim % n:
      raise ValueError(f'tof_dim {tof_dim} is not a multiple of the {n} masses')
    k = tof_dim // n
    self.n, self.k, self.links = n, k, n - 1
    self.register_buffer('C', com_offsets(masses))
    m = torch.as_tensor(masses, dtype=torch.float32)
    self.register_buffer('weight', m / m.sum())  # each mass's share of the centre of mass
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


IMU_FORMS = ('free', 'newton')


class PhysicalIMU(nn.Module):
  """Each mass's mean accelerometer reading over an agent step as the physics makes it (m_i a_i = the links'
  spring and damper forces + the actuators' + friction), from the step-mean strains (s2 - dt w2 / 2 under the
  grounded model's semi-implicit step), their rates and the step's mean forces, plus a bias and friction.

  form='free': a learned linear map of those (a coefficient per mass and input) and a friction network of
  all the masses' velocities. form='newton': Newton's third law and the body's masses: each link pulls
  its two masses equally and oppositely (K_j strain_j + B_j rate_j, incidence D), each motor likewise
  (gain x its force, started at 1: the model is fed the force), divided by each mass; friction a network of
  each mass's own velocity (and which mass it is). Only K >= 0, B >= 0 (a spring and a damper pull back),
  the gains and the biases are learned, and no network sees the strain, so s2 must carry the strain, with
  its sign, that the spring's share of the readings shows.
  """

  def __init__(self, masses, imu_dim, force_dim, dt, hidden, strain_unit=STRAIN_UNIT, form='free', spring=10.0):
    super().__init__()
    n = len(masses)
    self.strain_unit = float(strain_unit)
    if form not in IMU_FORMS:
      raise ValueError(f'imu_form must be one of {IMU_FORMS}, got {form!r}')
    if imu_dim % n:
      raise ValueError(f'imu_dim {imu_dim} is not a multiple of the {n} masses')
    self.n, self.k, self.links, self.dt, self.form = n, imu_dim // n, n - 1, dt, form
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
      self.friction = mlp(1 + n, hidden, 2, 1)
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
      own = torch.cat([v[..., None], self.which.expand(*v.shape, self.n)], -1)  # each mass's velocity, its id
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


class WorldModel(nn.Module):
  def __init__(self, cfg, imu_dim, tof_dim, act_dim, dt, links=1, masses=None, body_dim=0):
    super().__init__()
    self.cfg, self.dt, self.act_dim, self.links = cfg, dt, act_dim, int(links)
    self.phys = phys_size(self.links)
    self.latent = self.phys + cfg.free_latent
    self.grounded = bool(cfg.ground)
    self._in = 1 if self.grounded else 0  # the GRU and the IMU decoder skip a grounded s1
    h, e = cfg.hidden, cfg.embed
    self.enc_imu = mlp(imu_dim, h, 2)
    self.enc_imu_head = GaussianHead(h, e, cfg.min_std)
    self.enc_tof = mlp(tof_dim, h, 2)
    self.enc_tof_head = GaussianHead(h, e, cfg.min_std)
    self.rnn_in = mlp(self.latent - self._in + act_dim, cfg.recurrent_in, 1)
    self.gru = nn.GRUCell(cfg.recurrent_in, cfg.deter)
    # Prior ("state transition (action)", 2 x 100): physics velocity updates plus h-driven parts.
    L = self.links
    # Grounded, F1 sees what F2 sees (but s1): a 0.1 s step's mean friction depends on the step's motion.
    self.f1 = mlp(1 + 2 * L + act_dim + cfg.free_latent if self.grounded else 1 + L, h, 2, 1)
    self.f2 = mlp(1 + 2 * L + act_dim + cfg.free_latent, h, 2, L)
    self.prior_net = mlp(cfg.deter, h, 2)
    self.prior_head = GaussianHead(h, self.latent, cfg.min_std)
    # Posterior ("state transition (obs)", 1 x 100).
    self.post_net = mlp(cfg.deter + 2 * e, h, 1)
    self.post_head = GaussianHead(h, self.latent, cfg.min_std)
    self.position_gain = None
    if self.grounded and cfg.position_gain > 0:
      if not cfg.position_gain < 1:
        raise ValueError(f'position_gain must be in [0, 1), got {cfg.position_gain}')
      g = torch.tensor(float(cfg.position_gain))
      self.position_gain = nn.Parameter(torch.log(g / (1 - g)))  # a logit: the gain stays in (0, 1)
    feat = self.latent + cfg.deter
    self.dec_imu = mlp(feat - self._in, h, 2, imu_dim)
    masses = masses or [1.0] * (self.links + 1)
    if self.grounded:
      self.dec_tof = PhysicalTOF(masses, tof_dim, dt, learned=not cfg.start_offsets, strain_unit=cfg.strain_unit)
    else:
      self.dec_tof = mlp(feat, h, 2, tof_dim)
    self.imu_physics = None
    if cfg.imu_form not in IMU_FORMS:  # refused even with the term off: a typo must not pass silently
      raise ValueError(f'imu_form must be one of {IMU_FORMS}, got {cfg.imu_form!r}')
    if cfg.imu_physics:
      if not (self.grounded and cfg.model_input == 'force'):
        raise ValueError("imu_physics needs ground=True and model_input='force' (the decoder reads the forces)")
      self.imu_physics = PhysicalIMU(masses, imu_dim, act_dim, dt, h, cfg.strain_unit, cfg.imu_form, cfg.imu_spring)
    self.dec_reward = mlp(feat, cfg.reward_hidden, 2, 1)
    self.dec_cont = mlp(feat, cfg.reward_hidden, 2, 1)
    self.dec_body = None
    if cfg.body_id < 0:
      raise ValueError(f'body_id is a loss weight, >= 0; got {cfg.body_id}')
    if cfg.body_id and body_dim:
      self.dec_body = mlp(feat, h, 2, body_dim)

    # Per-step cells of the fused loops, optionally compiled; noise is drawn outside so that a compiled
    # cell consumes the same random numbers as the plain loop.
    self._obs_cell, self._img_cell = self._obs_cell_impl, self._img_cell_impl
    self._obs_cell_ground = self._obs_cell_grounded
    if cfg.compile:
      self._obs_cell = torch.compile(self._obs_cell_impl, dynamic=False)
      self._obs_cell_ground = torch.compile(self._obs_cell_grounded, dynamic=False)
      self._img_cell = torch.compile(self._img_cell_impl, dynamic=False)

  def _obs_cell_impl(self, h, s, a, a_emb, z_emb, eps):
    h = self.gru(self._rnn(s, a), h)
    mean, std = self.posterior(h, a_emb, z_emb)
    return h, mean, std, mean + std * eps

  def _obs_cell_grounded(self, h, s, a, a_emb, tof, z_eps, eps, start, reset):
    h = self.gru(self._rnn(s, a), h)
    kin = self.kinematics(s, a)
    innov = tof - self.dec_tof(kin)
    z_mean, z_std = self.enc_tof_head(self.enc_tof(innov))
    mean, std = self.posterior(h, a_emb, z_mean + z_std * z_eps, kin, reset, innov)
    mean = self.pin(mean, start)
    return h, mean, std, mean + std * eps

  @staticmethod
  def pin(mean, start):
    """A grounded posterior's mean with s1 = 0 where an episode starts (start: (B, 1) of 0/1)."""
    return torch.cat([mean[..., :1] * (1.0 - start), mean[..., 1:]], -1)

  def _img_cell_impl(self, h, s, a, eps):
    h = self.gru(self._rnn(s, a), h)
    mean, std = self.prior(h, s, a)
    return h, mean + std * eps

  def _rnn(self, s, a):
    return self.rnn_in(torch.cat([s[..., self._in :], a], -1))

  def decode_imu(self, feat):
    return self.dec_imu(feat[..., self._in :])

  def initial(self, batch):
    z = torch.zeros(batch, self.latent, device=self.gru.weight_hh.device)
    return dict(h=torch.zeros(batch, self.cfg.deter, device=z.device), s=z)

  @staticmethod
  def feat(state):
    return torch.cat([state['s'], state['h']], -1)

  @property
  def noise_size(self):
    """Standard normals one sampled obs_step draws: A_t's, Z_t's, then the posterior's."""
    return 2 * self.cfg.embed + self.latent

  def encode(self, imu, tof, sample=True, noise=None):
    """Reparameterised Gaussian embeddings A_t (IMU) and Z_t (TOF) (their means if not sample); noise:
    (B, >= 2 embed) standard normals to use instead of fresh draws."""
    a_mean, a_std = self.enc_imu_head(self.enc_imu(imu))
    z_mean, z_std = self.enc_tof_head(self.enc_tof(tof))
    if not sample:
      return a_mean, z_mean
    if noise is None:
      return a_mean + a_std * torch.randn_like(a_std), z_mean + z_std * torch.randn_like(z_std)
    e = self.cfg.embed
    return a_mean + a_std * noise[:, :e], z_mean + z_std * noise[:, e : 2 * e]

  def kinematics(self, s_prev, action):
    """The prior's mean of the physical block: positions advance by the velocities (the previous ones;
    grounded, the new ones, so that w is the step's mean velocity the TOF decoder assumes)."""
    L, P = self.links, self.phys
    s1, w1 = s_prev[..., 0:1], s_prev[..., 1:2]
    s2, w2 = s_prev[..., 2 : 2 + L], s_prev[..., 2 + L : P]
    free = s_prev[..., P:]
    rest = torch.cat([s2, w1, w2, action, free], -1)
    w1n = w1 + self.f1(rest if self.grounded else torch.cat([w1, w2], -1)) * self.dt
    w2n = w2 + self.f2(rest) * (self.dt * self.cfg.f2_scale)
    v1, v2 = (w1n, w2n) if self.grounded else (w1, w2)
    return torch.cat([s1 + v1 * self.dt, w1n, s2 + v2 * self.dt, w2n], -1)

  def prior(self, h, s_prev, action):
    """q(S_t | h_t) with the kinematic mean."""
    mean, std = self.prior_head(self.prior_net(h))
    return torch.cat([self.kinematics(s_prev, action), mean[..., self.phys :]], -1), std

  def posterior(self, h, a_emb, z_emb, kin=None, reset=None, innov=None):
    """p(S_t | h_t, A_t, Z_t). Grounded, its physical mean is the prior's kinematics kin plus a correction of
    the velocities, which moves the positions by dt times as much (so w stays the step's mean velocity);
    only where the carry was reset (reset: (B, 1) of 0/1) are the positions corrected on their own. With a
    position gain, s1 also moves by gain x the TOF innovation's centre of mass (innov: the normalised
    innovation), a Kalman filter's position update: what the velocities alone cannot undo once it is off."""
    mean, std = self.post_head(self.post_net(torch.cat([h, a_emb, z_emb], -1)))
    if kin is None:
      return mean, std
    L, P = self.links, self.phys
    d = mean[..., :P]
    dw1, dw2 = d[..., 1:2], d[..., 2 + L : P]
    tied = lambda free, dw: dw * self.dt if reset is None else reset * free + (1.0 - reset) * dw * self.dt
    ds1 = tied(d[..., 0:1], dw1)
    if self.position_gain is not None and innov is not None:
      keep = 1.0 if reset is None else 1.0 - reset
      ds1 = ds1 + keep * torch.sigmoid(self.position_gain) * self.dec_tof.com_innovation(innov)
    corr = torch.cat([ds1, dw1, tied(d[..., 2 : 2 + L], dw2), dw2], -1)
    return torch.cat([kin + corr, mean[..., P:]], -1), std

  def img_step(self, state, action, sample=True, eps=None):
    """One prior step: h_t = f(h_{t-1}, S_{t-1}, u_{t-1}), S_t ~ q(S_t | h_t); eps: the draw's standard
    normals (default: fresh from torch's generator)."""
    h = self.gru(self._rnn(state['s'], action), state['h'])
    mean, std = self.prior(h, state['s'], action)
    s = mean + std * (torch.randn_like(std) if eps is None else eps) if sample else mean
    return dict(h=h, s=s), (mean, std)

  def obs_step(self, state, action, imu, tof, is_first, sample=True, noise=None, is_start=None):
    """Prior then posterior for one observed step; is_first resets the carry. sample=False takes the
    posterior's mean (and the embeddings' means) instead of a draw; noise: (B, noise_size) standard
    normals for the draws (default: fresh from torch's generator). is_start: where an episode starts
    (default: is_first), which pins a grounded s1 to 0."""
    keep = (1.0 - is_first.float())[:, None]
    state = {k: v * keep for k, v in state.items()}
    action = action * keep
    prior_state, prior = self.img_step(state, action, sample=False)
    kin = prior[0][..., : self.phys] if self.grounded else None
    innov = None if kin is None else tof - self.dec_tof(kin)
    a_emb, z_emb = self.encode(imu, tof if kin is None else innov, sample, noise)
    mean, std = self.posterior(prior_state['h'], a_emb, z_emb, kin, is_first.float()[:, None], innov)
    if kin is not None:
      mean = self.pin(mean, (is_first if is_start is None else is_start).float()[:, None])
    if not sample:
      s = mean
    else:
      s = mean + std * (torch.randn_like(std) if noise is None else noise[:, 2 * self.cfg.embed :])
    return dict(h=prior_state['h'], s=s), prior, (mean, std)

  def observe(self, state, actions, imu, tof, is_first, is_start=None):
    """Posterior states over a (B, T) sequence; returns stacked states, priors, posteriors."""
    B, T = actions.shape[:2]
    assert actions.shape == (B, T, self.act_dim), actions.shape
    assert imu.shape[:2] == (B, T) and tof.shape[:2] == (B, T) and is_first.shape == (B, T), (
      imu.shape,
      tof.shape,
      is_first.shape,
    )
    assert state['h'].shape == (B, self.cfg.deter) and state['s'].shape == (B, self.latent)
    states, priors, posts = [], [], []
    for t in range(actions.shape[1]):
      start = None if is_start is None else is_start[:, t]
      state, prior, post = self.obs_step(state, actions[:, t], imu[:, t], tof[:, t], is_first[:, t], is_start=start)
      states.append(state)
      priors.append(prior)
      posts.append(post)
    stack = lambda xs, i: torch.stack([x[i] for x in xs], 1)
    states = {k: torch.stack([s[k] for s in states], 1) for k in ('h', 's')}
    return states, (stack(priors, 0), stack(priors, 1)), (stack(posts, 0), stack(posts, 1)), state

  def imagine(self, policy, start, horizon, noise=None):
    """Rolls the prior `horizon` steps from (N, .) start states with policy(feat) -> (action, pre_squash).

    Returns feat (H + 1, N, F) of states 0..H, pre (H, N, A) the actions' pre-squash samples, and the
    decoded reward and continuation probability (H, N) of states 1..H. No gradients reach the model.
    noise: each step's (N, latent) standard normals for the prior's draw (default: fresh ones).
    """
    assert start['h'].ndim == 2 and start['s'].shape == (start['h'].shape[0], self.latent), (
      start['h'].shape,
      start['s'].shape,
    )
    feats, pres, rewards, conts = [self.feat(start)], [], [], []
    state = start
    with torch.no_grad():
      for i in range(horizon):
        action, pre = policy(feats[-1])
        assert action.shape == (start['h'].shape[0], self.act_dim), action.shape
        state, _ = self.img_step(state, action, eps=None if noise is None else noise[i])
        f = self.feat(state)
        feats.append(f)
        pres.append(pre)
        rewards.append(self.dec_reward(f)[..., 0])
        conts.append(torch.sigmoid(self.dec_cont(f)[..., 0]))
    return dict(feat=torch.stack(feats), pre=torch.stack(pres), reward=torch.stack(rewards), cont=torch.stack(conts))

  def observe_fused(self, state, actions, imu, tof, is_first, is_start=None):
    """`observe` with the same maths and random draws, fewer kernels: the encoders run on the whole
    sequence at once and the prior (needed only for the KL) after the loop; the loop keeps only the
    GRU and the posterior, which depend on the previous step."""
    B, T = actions.shape[:2]
    assert actions.shape == (B, T, self.act_dim) and is_first.shape == (B, T), (actions.shape, is_first.shape)
    e, L = self.cfg.embed, self.latent
    # Noise in observe's order (per step: A_t, Z_t, then the posterior sample).
    dev = actions.device
    noise = torch.stack(
      [
        torch.cat([torch.randn(B, e, device=dev), torch.randn(B, e, device=dev), torch.randn(B, L, device=dev)], -1)
        for _ in range(T)
      ]
    )
    a_mean, a_std = self.enc_imu_head(self.enc_imu(imu))
    a_emb = a_mean + a_std * noise[..., :e].transpose(0, 1)
    if not self.grounded:  # grounded, the TOF encoder sees the innovation, which needs the step's prior
      z_mean, z_std = self.enc_tof_head(self.enc_tof(tof))
      z_emb = z_mean + z_std * noise[..., e : 2 * e].transpose(0, 1)
    keep = 1.0 - is_first.float()
    start = (is_first if is_start is None else is_start).float()
    h, s = state['h'], state['s']
    hs, ss, s_prev, acts, post_m, post_s = [], [], [], [], [], []
    for t in range(T):
      k = keep[:, t, None]
      h, s, a = h * k, s * k, actions[:, t] * k
      s_prev.append(s)
      acts.append(a)
      if self.grounded:
        z_eps, eps = noise[t, :, e : 2 * e], noise[t, :, 2 * e :]
        h, mean, std, s = self._obs_cell_ground(h, s, a, a_emb[:, t], tof[:, t], z_eps, eps, start[:, t, None], 1 - k)
      else:
        h, mean, std, s = self._obs_cell(h, s, a, a_emb[:, t], z_emb[:, t], noise[t, :, 2 * e :])
      hs.append(h)
      ss.append(s)
      post_m.append(mean)
      post_s.append(std)
    stack = lambda xs: torch.stack(xs, 1)
    prior = self.prior(stack(hs), stack(s_prev), stack(acts))
    states = dict(h=stack(hs), s=stack(ss))
    return states, prior, (stack(post_m), stack(post_s)), dict(h=h, s=s)

  def imagine_fused(self, policy, start, horizon, noise=None):
    """`imagine` with the reward and continuation decoders run once on all imagined states."""
    feats, pres = [self.feat(start)], []
    h, s = start['h'], start['s']
    with torch.no_grad():
      for i in range(horizon):
        action, pre = policy(feats[-1])
        h, s = self._img_cell(h, s, action, torch.randn_like(s) if noise is None else noise[i])
        feats.append(torch.cat([s, h], -1))
        pres.append(pre)
      feat = torch.stack(feats)
      return dict(
        feat=feat,
        pre=torch.stack(pres),
        reward=self.dec_reward(feat[1:])[..., 0],
        cont=torch.sigmoid(self.dec_cont(feat[1:])[..., 0]),
      )

  def loss(self, batch, state=None):
    """beta1 max(I, KL_dyn) + beta1 max(I, KL_rep) + beta2 (recon + reward + cont NLL)."""
    cfg = self.cfg
    B = batch['reward'].shape[0]
    state = state or self.initial(B)
    observe = self.observe_fused if cfg.fused else self.observe
    inputs = batch['u'] if cfg.model_input == 'force' else batch['prev_action']
    is_start = batch.get('is_start', batch['is_first'])
    if self.grounded:
      self.dec_tof.start(batch['tof'], is_start)
    states, prior, post, last = observe(state, inputs, batch['imu'], batch['tof'], batch['is_first'], is_start)
    kl_dyn, kl_rep = kl_terms(prior, post, cfg.kl)
    loss_dyn = torch.clamp(kl_dyn, min=cfg.free_bits).mean()
    loss_rep = torch.clamp(kl_rep, min=cfg.free_bits).mean()
    feat = self.feat(states)
    rec_imu = 0.5 * (self.decode_imu(feat) - batch['imu']).pow(2).sum(-1).mean()
    rec_tof = 0.5 * (self.dec_tof(feat) - batch['tof']).pow(2).sum(-1).mean()
    rew = 0.5 * (self.dec_reward(feat)[..., 0] - batch['reward']).pow(2).mean()
    cont = F.binary_cross_entropy_with_logits(self.dec_cont(feat)[..., 0], 1.0 - batch['is_terminal'])
    pred = rec_imu + rec_tof + rew + cont
    body = None
    if self.dec_body is not None:
      body = 0.5 * (self.dec_body(feat) - batch['body']).pow(2).sum(-1).mean()
      pred = pred + cfg.body_id * body
    phys = None
    if self.imu_physics is not None:
      phys = self.imu_physics.loss(states['s'], inputs, batch['imu'])
      pred = pred + cfg.imu_physics * phys
    total = cfg.beta_dyn * loss_dyn + cfg.beta_rep * loss_rep + cfg.beta_pred * pred
    metrics = dict(
      kl_dyn=kl_dyn.mean(),
      kl_rep=kl_rep.mean(),
      loss_dyn=loss_dyn,
      loss_rep=loss_rep,
      recon_imu=rec_imu,
      recon_tof=rec_tof,
      reward_nll=rew,
      cont_nll=cont,
      prior_std=prior[1].mean(),
      post_std=post[1].mean(),
      model_loss=total,
    )
    if phys is not None:
      metrics['recon_imu_physics'] = phys
    if body is not None:
      metrics['body_nll'] = body
    return total, states, {k: float(v.detach()) for k, v in metrics.items()}, last


KL_MODES = ('dreamer', 'paper')


def kl_terms(prior, post, mode='dreamer'):
  """(KL_dyn, KL_rep): the first trains the prior, the second the posterior.

  dreamer (DreamerV3): KL_dyn = KL[sg(post) || prior], KL_rep = KL[post || sg(prior)].
  paper: its direction KL[prior || post]. L1 = KL[sg(prior) || post] trains the posterior, as printed;
  L2 as printed, KL[sg(prior) || sg(post)], carries no gradient, so its nearest reading that trains
  the prior is used: KL[prior || sg(post)].
  """
  p_mean, p_std = prior
  q_mean, q_std = post
  if mode == 'dreamer':
    kl_dyn = kl_divergence(gaussian(sg(q_mean), sg(q_std)), gaussian(p_mean, p_std))
    kl_rep = kl_divergence(gaussian(q_mean, q_std), gaussian(sg(p_mean), sg(p_std)))
  elif mode == 'paper':
    kl_dyn = kl_divergence(gaussian(p_mean, p_std), gaussian(sg(q_mean), sg(q_std)))
    kl_rep = kl_divergence(gaussian(sg(p_mean), sg(p_std)), gaussian(q_mean, q_std))
  else:
    raise ValueError(f'kl must be one of {KL_MODES}, got {mode!r}')
  return kl_dyn, kl_rep
