"""Physics-informed recurrent latent world model (paper, Section III).

Latent S = (s1, w1, s2, w2, z): a rigid block (s1, w1), an internal block (s2, w2) and free dims z.
The prior's mean integrates positions by the new velocities (semi-implicit Euler: w <- w + F dt, s <- s + w dt,
a velocity the mean over the step it ends); learned networks give the velocity updates: F1(w1, w2) for the
rigid motion (translation invariant; grounded and fed the forces, also each motor's mean force over the step:
a 0.1 s step's mean friction depends on how the forces move the masses within it), F2(s2, w1, w2, a, z) for the
internal motion. A body of N masses has N - 1 links and an internal block per link: S = (s1, w1, s_2..s_N,
w_2..w_N, z), F1 and F2 taking and giving every link's (its `links` argument).

Grounded (cfg.ground.on, `agent/ground.py`): s1 is the centre of mass's displacement in POSITION_UNIT, s2
each link's strain in ground.strain_unit (0: the body's strain scale), because the TOF decoder is the
physics' own map (`PhysicalTOF`: distance = offset - each mass's displacement) and the posterior's physical
block is the previous state's kinematics (a fixed matrix, cheap in the loop) with the centre of mass's change
of velocity that the accelerometers measure (`ComAcceleration`), corrected on the centre of mass by its Kalman
gains on the TOF innovation (the readings minus what those kinematics predict; `ComKalman`) and on the strains
by the network. The rest of the model is translation invariant: the GRU and the IMU decoder never see s1.
"""

import torch
import torch.nn.functional as F
from torch import nn
from torch.distributions import kl_divergence

from agent.config import KL_MODES
from agent.ground import ComAcceleration, ComKalman, PhysicalIMU, PhysicalTOF
from agent.nets import GaussianHead, gaussian, mlp, sg

PHYS = 4  # (s1, w1, s2, w2) on the two-mass body


def phys_size(links):
  """Physical latent dims: the centre of mass and one (strain, rate) pair per link."""
  return 2 + 2 * links


class WorldModel(nn.Module):
  def __init__(self, cfg, imu_dim, tof_dim, act_dim, dt, links=1, masses=None, body_dim=0, strain_scale=0.1, motors=0):
    """act_dim: the step's input, motors' forces time-major (K x motors) where motors > 0, else the gait's
    parameters."""
    super().__init__()
    self.cfg, self.dt, self.act_dim, self.links = cfg, dt, act_dim, int(links)
    self.phys = phys_size(self.links)
    self.latent = self.phys + cfg.free_latent
    self.grounded = bool(cfg.ground.on)
    self._in = 1 if self.grounded else 0  # the GRU and the IMU decoder skip a grounded s1
    h, e = cfg.hidden, cfg.embed
    self.enc_imu = mlp(imu_dim, h, 2)
    self.enc_imu_head = GaussianHead(h, e, cfg.min_std)
    self.enc_tof = mlp(tof_dim, h, 2)
    self.enc_tof_head = GaussianHead(h, e, cfg.min_std)
    self.rnn_in = mlp(self.latent - self._in + act_dim, h, 1)
    self.gru = nn.GRUCell(h, cfg.deter)
    # Prior ("state transition (action)", 2 x 100): physics velocity updates plus h-driven parts.
    L = self.links
    self.motors = int(motors) if self.grounded else 0  # F1 reads their step-mean forces
    self.f1 = mlp(1 + L + self.motors, h, 2, 1)
    self.f2 = mlp(1 + 2 * L + act_dim + cfg.free_latent, h, 2, L)
    self.prior_net = mlp(cfg.deter, h, 2)
    self.prior_head = GaussianHead(h, self.latent, cfg.min_std)
    # Posterior ("state transition (obs)", 1 x 100).
    self.post_net = mlp(cfg.deter + 2 * e, h, 1)
    self.post_head = GaussianHead(h, self.latent, cfg.min_std)
    gr = cfg.ground
    self.strain_unit = gr.strain_unit or float(strain_scale)  # m per unit of a grounded s2
    if self.grounded:
      P = self.phys
      x, w = [0] + list(range(2, 2 + L)), [1] + list(range(2 + L, P))  # positions' and velocities' slots
      drift = torch.eye(P)  # constant velocity: positions advance by dt x the velocities (row-vector form)
      drift[w, x] = self.dt
      self.register_buffer('drift', drift)
      tie = torch.eye(P)  # a posterior's velocity correction, and dt times it on its position
      tie[x, x] = 0.0
      tie[w, x] = self.dt
      # The network corrects the strains; the centre of mass is the Kalman filter's: left to the network, its
      # correction undid the accelerometers' (docs/history.md).
      tie[1] = 0.0
      self.register_buffer('tie', tie)
      # The accelerometers' change of w1, and dt times it on s1 (positions advance by the new velocities).
      self.register_buffer('w1_move', torch.eye(P)[1] + self.dt * torch.eye(P)[0])
    feat = self.latent + cfg.deter
    self.dec_imu = mlp(feat - self._in, h, 2, imu_dim)
    masses = masses or [1.0] * (self.links + 1)
    if self.grounded:
      self.dec_tof = PhysicalTOF(masses, tof_dim, dt, learned=not gr.start_offsets, strain_unit=self.strain_unit)
      self.com_acc = ComAcceleration(masses, imu_dim, dt)
      self.kalman = ComKalman(masses, tof_dim, dt, gr.tof_noise, gr.velocity_noise)
    else:
      self.dec_tof = mlp(feat, h, 2, tof_dim)
    self.imu_physics = None
    if self.grounded and gr.imu_physics:
      self.imu_physics = PhysicalIMU(masses, imu_dim, act_dim, dt, h, self.strain_unit, gr.imu_form, gr.imu_spring)
    self.dec_reward = mlp(feat, cfg.reward_hidden, 2, 1)
    self.dec_cont = mlp(feat, cfg.reward_hidden, 2, 1)
    self.dec_body = None
    if cfg.body_id and body_dim:
      self.dec_body = mlp(feat, h, 2, body_dim)

  def _obs_cell(self, h, s, a, a_emb, z_emb, eps):
    h = self.gru(self._rnn(s, a), h)
    mean, std = self.posterior(h, a_emb, z_emb)
    return h, mean, std, mean + std * eps

  def _grounded_posterior(self, h, a_emb, z_emb, innov, kin, keep, pin, gains):
    """`posterior`'s grounded mean: the measured kinematics kin, plus the network's correction of the strains'
    rates, which moves the strains by dt times as much, plus the Kalman gains (B, 2) times the innovation's centre
    of mass on (s1, w1); where the carry was reset (keep 0) the network sets the whole block; at rest where an
    episode starts (pin, `pin_mask`)."""
    P = self.phys
    mean, std = self.post_head(self.post_net(torch.cat([h, a_emb, z_emb], -1)))
    d = mean[..., :P]
    com = self.dec_tof.com_innovation(innov) * F.pad(gains, (0, P - 2))
    phys = (kin + keep * (d @ self.tie + com) + (1.0 - keep) * d) * pin
    return torch.cat([phys, mean[..., P:]], -1), std

  def pin_mask(self, start):
    """1 - start over the physical block: times it, the block is at rest (s1 = 0, no strain, no speed) where an
    episode starts, as the crawler is."""
    return (1.0 - start).expand(*start.shape[:-1], self.phys)

  def _img_cell(self, h, s, a, eps):
    h = self.gru(self._rnn(s, a), h)
    mean, std = self.prior(h, s, a)
    return h, mean + std * eps

  def _rnn(self, s, a):
    return self.rnn_in(torch.cat([s[..., self._in :], a], -1))

  def decode_imu(self, feat):
    return self.dec_imu(feat[..., self._in :])

  def initial(self, batch):
    z = torch.zeros(batch, self.latent, device=self.gru.weight_hh.device)
    out = dict(h=torch.zeros(batch, self.cfg.deter, device=z.device), s=z)
    if self.grounded:  # the filter's carry: the last step's readings' share of the next step's velocity, and the
      # centre of mass's covariance (at rest: known)
      out['owed'] = torch.zeros(batch, 1, device=z.device)
      out['cov'] = torch.zeros(batch, 3, device=z.device)
    return out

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
    """The prior's mean of the physical block: positions advance by the new velocities, the velocities
    by F1 (grounded: of the velocities and each motor's step-mean force) and F2."""
    L, P = self.links, self.phys
    s1, w1 = s_prev[..., 0:1], s_prev[..., 1:2]
    s2, w2 = s_prev[..., 2 : 2 + L], s_prev[..., 2 + L : P]
    free = s_prev[..., P:]
    f1_in = [w1, w2]
    if self.motors:
      f1_in.append(action.unflatten(-1, (-1, self.motors)).mean(-2))
    w1n = w1 + self.f1(torch.cat(f1_in, -1)) * self.dt
    w2n = w2 + self.f2(torch.cat([s2, w1, w2, action, free], -1)) * self.dt
    # Semi-implicit: a velocity is the mean over the step it ends (the TOF decoder's and the posterior's reading),
    # so the positions advance by the new ones.
    return torch.cat([s1 + w1n * self.dt, w1n, s2 + w2n * self.dt, w2n], -1)

  def prior(self, h, s_prev, action):
    """q(S_t | h_t) with the kinematic mean."""
    mean, std = self.prior_head(self.prior_net(h))
    return torch.cat([self.kinematics(s_prev, action), mean[..., self.phys :]], -1), std

  def posterior(self, h, a_emb, z_emb, kin=None, reset=None, innov=None, start=None, gains=None):
    """p(S_t | h_t, A_t, Z_t). Grounded (kin given: the previous state's kinematics with the accelerometers'
    change of w1), the physical mean is kin plus the network's correction of the strains' rates, which moves the
    strains by dt times as much, plus the Kalman gains (gains: (B, 2)) times the TOF innovation's centre of mass
    (innov: the normalised readings minus what kin predicts) on s1 and w1; where the carry was reset (reset:
    (B, 1) of 0/1) the network sets the block. Where an episode starts (start: (B, 1), default none) it is at
    rest."""
    if kin is None:
      return self.post_head(self.post_net(torch.cat([h, a_emb, z_emb], -1)))
    keep = 1.0 if reset is None else 1.0 - reset
    pin = 1.0 if start is None else self.pin_mask(start)
    return self._grounded_posterior(h, a_emb, z_emb, innov, kin, keep, pin, gains)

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
    (default: is_first), where a grounded physical block is at rest."""
    keep = (1.0 - is_first.float())[:, None]
    state = {k: v * keep for k, v in state.items()}
    action = action * keep
    prior_state, prior = self.img_step(state, action, sample=False)
    a_emb, z_emb = self.encode(imu, tof, sample, noise)
    if self.grounded:  # the posterior corrects the measured kinematics (cheap in the loop), not the prior's
      now, later = self.com_acc(imu)
      kin = state['s'][..., : self.phys] @ self.drift + keep * (state['owed'] + now) * self.w1_move
      innov = tof - self.dec_tof(kin)
      start = (is_first if is_start is None else is_start).float()[:, None]
      cov, gains = self.kalman(state['cov'])
      cov = self.kalman.restart(cov, 1.0 - keep, start)
      mean, std = self.posterior(prior_state['h'], a_emb, z_emb, kin, is_first.float()[:, None], innov, start, gains)
    else:
      mean, std = self.posterior(prior_state['h'], a_emb, z_emb)
    if not sample:
      s = mean
    else:
      s = mean + std * (torch.randn_like(std) if noise is None else noise[:, 2 * self.cfg.embed :])
    out = dict(h=prior_state['h'], s=s)
    if self.grounded:
      out['owed'], out['cov'] = later, cov
    return out, prior, (mean, std)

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

  def _grounded_maps(self, tof, start, dw1):
    """`_grounded_posterior` but the Kalman term as one product a step: with x = [post_net(.), s_prev], its head
    (the mean, then the std's logits) is x @ W[0] + bias[:, t], or x @ W[1] + bias[:, t] + untie where the carry
    was reset (the network's positions untied from its velocities), times pins[:, t] (the block at rest at a
    start). The kinematics are linear in the previous state and the accelerometers' change of w1 (dw1: (B, T,
    1)): s_P @ drift + dw1 w1_move."""
    P, L = self.phys, self.latent
    Wt, b = self.post_head.linear.weight.T, self.post_head.linear.bias  # (hidden, 2 L), (2 L,)
    pad = lambda v, value=0.0: F.pad(v, (0, 2 * L - P), value=value)  # a physical block over the head
    bias = torch.cat([b[:P] @ self.tie, b[P:]]).expand(*tof.shape[:2], -1) + pad(dw1 * self.w1_move)
    Ms = F.pad(self.drift, (0, 2 * L - P, 0, L - P))  # (L, 2 L)
    tied = torch.cat([Wt[:, :P] @ self.tie, Wt[:, P:]], -1)
    W = torch.stack([torch.cat([tied, Ms]), torch.cat([Wt, Ms])])
    return W, bias, pad(b[:P] - b[:P] @ self.tie), pad(self.pin_mask(start[..., None]), 1.0)

  def observe_fused(self, state, actions, imu, tof, is_first, is_start=None):
    """`observe` with the same maths and random draws, fewer kernels: the encoders run on the whole
    sequence at once and the prior (needed only for the KL) after the loop; the loop keeps only the
    GRU and the posterior, which depend on the previous step."""
    B, T = actions.shape[:2]
    assert actions.shape == (B, T, self.act_dim) and is_first.shape == (B, T), (actions.shape, is_first.shape)
    e, L = self.cfg.embed, self.latent
    # Noise in observe's order (per step: A_t, Z_t, then the posterior sample).
    dev = actions.device
    noise = torch.stack([torch.cat([torch.randn(B, n, device=dev) for n in (e, e, L)], -1) for _ in range(T)])
    a_mean, a_std = self.enc_imu_head(self.enc_imu(imu))
    a_emb = a_mean + a_std * noise[..., :e].transpose(0, 1)
    z_mean, z_std = self.enc_tof_head(self.enc_tof(tof))
    z_emb = z_mean + z_std * noise[..., e : 2 * e].transpose(0, 1)
    keep = 1.0 - is_first.float()
    start = (is_first if is_start is None else is_start).float()
    post_eps = noise[..., 2 * e :]
    if self.grounded:
      now, later = self.com_acc(imu)
      owed = torch.cat([state['owed'][:, None], later[:, :-1]], 1)  # each step's share of the last one's readings
      dw1 = keep[..., None] * (owed + now)
      W, bias, untie, pins = self._grounded_maps(tof, start, dw1)
      bias = bias.unbind(1)
      # The Kalman term: its gains follow the resets alone; the innovation's centre of mass is linear in s_prev,
      # (tof - c - kin @ A.T) @ g with kin = s_P @ drift + dw1 w1_move.
      A, c, g = self.dec_tof.affine()
      Ag = A.T @ g
      innov0 = ((tof - c) @ g - dw1[..., 0] * (self.w1_move @ Ag)).unbind(1)
      innov_s = self.drift @ Ag
      cov, gains = state['cov'], []
      for t in range(T):
        cov, gain = self.kalman(cov)
        cov = self.kalman.restart(cov, 1.0 - keep[:, t, None], start[:, t, None])
        gains.append(F.pad(gain, (0, 2 * L - 2)))
      special = ((keep < 1) | (start > 0)).any(0).tolist()  # steps with a reset or a start in some row
    h, s = state['h'], state['s']
    hs, ss, s_prev, acts, post_m, post_s = [], [], [], [], [], []
    for t in range(T):
      k = keep[:, t, None]
      h, s, a = h * k, s * k, actions[:, t] * k
      s_prev.append(s)
      acts.append(a)
      if self.grounded:
        h = self.gru(self._rnn(s, a), h)
        x = torch.cat([self.post_net(torch.cat([h, a_emb[:, t], z_emb[:, t]], -1)), s], -1)
        out = torch.addmm(bias[t], x, W[0])
        out = out + (innov0[t] - s[:, : self.phys] @ innov_s)[:, None] * gains[t]
        if special[t]:  # a reset row's network sets its positions (the untied head); a start's s1 is 0
          out = (k * out + (1.0 - k) * torch.addmm(bias[t] + untie, x, W[1])) * pins[:, t]
        mean, raw = out.chunk(2, -1)
        std = torch.sigmoid(raw + 1.0) + self.post_head.min_std
        s = mean + std * post_eps[t]
      else:
        h, mean, std, s = self._obs_cell(h, s, a, a_emb[:, t], z_emb[:, t], post_eps[t])
      hs.append(h)
      ss.append(s)
      post_m.append(mean)
      post_s.append(std)
    stack = lambda xs: torch.stack(xs, 1)
    prior = self.prior(stack(hs), stack(s_prev), stack(acts))
    states = dict(h=stack(hs), s=stack(ss))
    last = dict(h=h, s=s, **(dict(owed=later[:, -1], cov=cov) if self.grounded else {}))
    return states, prior, (stack(post_m), stack(post_s)), last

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
    inputs = batch['u'] if cfg.model_input == 'force' else batch['prev_action']
    is_start = batch.get('is_start', batch['is_first'])
    if self.grounded:
      self.dec_tof.start(batch['tof'], is_start)
    states, prior, post, last = self.observe_fused(
      state, inputs, batch['imu'], batch['tof'], batch['is_first'], is_start
    )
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
      pred = pred + cfg.ground.imu_physics * phys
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
