"""The crawler as every learner sees it: a gait held for K control steps, K stacked sensor readings.

The agent, SAC, PPO and the evaluation all go through `AgentView` (or its gymnasium face
`AgentViewEnv`), so their numbers compare learners, not interfaces. Actions are in [-1, 1]^d and
mapped to the body's gait box by `gait.from_unit`.
"""

import dataclasses

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crawler_env import crawler, family, gait

ACTION_REPEAT = 10  # the gait may change every 10 control steps (0.1 s)
TRAIN_TIME_LIMIT = 20.0  # s: training episodes; a gait that needs longer is already bad
EVAL_TIME_LIMIT = crawler.DEFAULT_TIME_LIMIT
NEAR_ORACLE = 1.25  # an evaluation this close to the speed oracle's time counts as learned
NEAR_LIMIT = 1.25  # the learner's target against the schedule limit


@dataclasses.dataclass
class WorldConfig:
  """What the learner's world is: body, noise, time limits, action repeat."""

  xml: str = ''
  process_noise: float = crawler.TRAINING_PROCESS_NOISE
  time_limit: float = EVAL_TIME_LIMIT
  train_time_limit: float = TRAIN_TIME_LIMIT
  action_repeat: int = ACTION_REPEAT
  gait_phase: str = 'continuous'  # or 'absolute': sin(k omega t) in episode time, as the paper writes it
  goal: float = crawler.GOAL_DISTANCE  # m of centre-of-mass travel; time limits scale with it
  train_goal: float = 0.0  # training episodes' goal (0: the same as goal)
  bodies: str = ''  # a body family's JSON file (crawler_env/family.py): a body drawn per episode, xml unused


@dataclasses.dataclass
class Trace:
  """One rollout, a row per control step (the reset state first); masses from the tail (base) to the head."""

  t: np.ndarray  # s
  x: np.ndarray  # (T, masses) displacements, m
  s1: np.ndarray  # centre of mass, m
  imu: np.ndarray  # (T, masses) readings as observed
  tof: np.ndarray  # (T, masses)
  u: np.ndarray  # (T, actuators) forces, N

  def __len__(self):
    return len(self.t)

  @property
  def x1(self):
    """Base displacement, m."""
    return self.x[:, 0]

  @property
  def x2(self):
    """Head displacement, m."""
    return self.x[:, -1]


class AgentView:
  """Wraps `crawler_env.load`: step(action in [-1, 1]^d) -> (obs, summed reward, done, success).

  own: also observe what the agent knows of its own actuator (`own_dims`: the K forces of the last
  step, the gait clock and phase), for learners fed forces; off, those arrays are not built.
  robust: the evaluation world with a randomised start (`crawler.START_STRAIN`, `START_SPEED`) and the
  training process noise, for the protocol's robustness figure.
  """

  def __init__(self, world, seed, train=False, sensor_noise=True, record=True, own=False, robust=False, **task_kwargs):
    self.world = world
    goal = crawler.check_goal(world.train_goal if train and world.train_goal else world.goal)
    scale = goal / crawler.GOAL_DISTANCE
    if robust:  # the robustness evaluation: a randomised start and the training process noise
      task_kwargs = dict(task_kwargs, random_start=True)
    self._load = dict(
      sensor_noise=sensor_noise,
      process_noise=world.process_noise if train or robust else None,
      time_limit=(world.train_time_limit if train else world.time_limit) * scale,
      gait_phase=world.gait_phase,
      goal_distance=goal,
      **task_kwargs,
    )
    # A family draws a body per episode: training from its own stream, an evaluation from its seed alone.
    self.family = family.Family.load(world.bodies) if world.bodies else None
    self.train, self.body_params, self._body_seed = bool(train), None, seed
    if self.family:
      self._body_rng = family.rng(family.TRAIN_STREAM, seed)
      self.body_params, self._drawn = self._next_body(), True
      self.env = crawler.load(physics=self.family.physics(self.body_params), seed=seed, **self._load)
    else:
      self.env = crawler.load(world.xml or None, seed=seed, **self._load)
    spec = self.env.action_spec()
    self.low, self.high = spec.minimum, spec.maximum
    self.K = int(world.action_repeat)
    self.dt = self.K * self.env.control_timestep()
    self.act_dim = spec.shape[0]
    body = self.env.physics.body
    self.n_masses, self.n_act, self.segment_names = body.n_masses, body.n_act, list(body.names)
    self.obs_dims = dict(imu=self.n_masses * self.K, tof=self.n_masses * self.K)
    # What the agent knows of its own actuators: the K forces of the last step, the gait clock and phase.
    self.own_dims = dict(u=self.n_act * self.K, clock=1, phase=1)
    self.own = bool(own)
    self.phase_dims = gait.phase_dims(self.act_dim, self.n_act)
    self.gait_spec = dict(
      phase_dims=self.phase_dims,
      low=self.low.tolist(),
      high=self.high.tolist(),
      phase=world.gait_phase,
      control_dt=self.env.control_timestep(),
      repeat=self.K,
      actuators=self.n_act,
    )
    self.rest_length = self.env.physics.body.rest_length
    self.masses = list(body.mass_list)  # kg, tail to head: a body constant, not a state
    self.strain_scale = body.strain_scale  # m, the body's scale of strain (a constant, as the masses)
    self.record, self.render_every = record, 0
    self.frames, self._rows = [], []

  @property
  def physics(self):
    return self.env.physics

  def gait(self, action):
    """[-1, 1]^d -> the body's gait parameters."""
    return gait.from_unit(action, self.low, self.high)

  def _record(self, ts):
    if not self.record:
      return
    ph = self.env.physics
    self._rows.append(
      (
        ph.data.time,
        *ph.positions().tolist(),
        ph.center_of_mass().item(0),
        *ts.observation['imu'],
        *ts.observation['tof'],
        *self.env.task.u,
      )
    )
    if self.render_every and len(self._rows) % self.render_every == 1 and len(self.frames) < 500:
      self.frames.append(ph.render(360, 480, camera_id='track'))

  def trace(self):
    """The recorded rollout as named fields."""
    n, m = self.n_masses, self.n_act
    r = np.array(self._rows, dtype=float).reshape(-1, 2 + 3 * n + m)
    return Trace(
      t=r[:, 0],
      x=r[:, 1 : 1 + n],
      s1=r[:, 1 + n],
      imu=r[:, 2 + n : 2 + 2 * n],
      tof=r[:, 2 + 2 * n : 2 + 3 * n],
      u=r[:, 2 + 3 * n :],
    )

  def _stack(self, readings, forces):
    readings = readings + [readings[-1]] * (self.K - len(readings))
    obs = dict(
      imu=np.concatenate([r.observation['imu'] for r in readings]),
      tof=np.concatenate([r.observation['tof'] for r in readings]),
    )
    if self.own:
      forces = forces + [forces[-1]] * (self.K - len(forces))
      g = self.env.task.oscillator
      obs.update(u=np.array(forces).reshape(-1), clock=np.array([g.t]), phase=np.array([g.phase]))
    return obs

  def reseed(self, seed):
    """A fresh sensor- and process-noise generator from seed (and a family's body stream); it takes effect
    from the next reset."""
    self.env.task.reseed(seed)
    self._body_seed = seed
    if self.family:
      self._body_rng, self._drawn = family.rng(family.TRAIN_STREAM, seed), False

  def _next_body(self):
    """A family's next body: the training stream's next draw, or the one an evaluation seed names."""
    if self.train:
      return self.family.draw(self._body_rng)
    return self.family.draw(family.rng(family.EVAL_STREAM, self._body_seed))

  @property
  def body_code(self):
    """The current body's varying parameters on [-1, 1] (`Family.code`); empty for one body."""
    return self.family.code(self.body_params) if self.family else np.zeros(0, np.float32)

  def set_body(self, params):
    """Puts the family's body `params` in place of the current one (the noise generator carries over)."""
    state = self.env.task.random.get_state()
    self.env = crawler.load(physics=self.family.physics(params), **self._load)
    self.env.task.random.set_state(state)
    self.body_params = params
    b = self.env.physics.body
    self.rest_length, self.masses = b.rest_length, list(b.mass_list)

  def noise_state(self):
    """The noise generator's state (numpy's legacy RandomState tuple), for a checkpoint."""
    return self.env.task.random.get_state()

  def set_noise_state(self, state):
    self.env.task.random.set_state(state)

  def episode_state(self):
    """The episode in progress (physics, task, oscillator; a family's body and body stream) as plain
    numbers; see `load_episode_state`."""
    out = self.env.episode_state()
    if self.family:
      out['family'] = dict(body=self.body_params, stream=self._body_rng.bit_generator.state)
    return out

  def load_episode_state(self, state):
    if self.family and 'family' in state:
      self.set_body(state['family']['body'])
      self._body_rng.bit_generator.state = state['family']['stream']
      self._drawn = False
    self.env.load_episode_state(state)

  def reset(self, body=None):
    """body: a family's body to play instead of the next draw (the body stream is not advanced)."""
    self.frames, self._rows = [], []
    if body is not None and not self.family:
      raise ValueError('reset(body=...) needs a family: one body has no other to play')
    if self.family:
      params = body if body is not None else self.body_params if self._drawn else self._next_body()
      if params != self.body_params:
        self.set_body(params)
      self._drawn = False
    ts = self.env.reset()
    self._record(ts)
    return self._stack([ts] * self.K, [[0.0] * self.n_act] * self.K)

  def step(self, action):
    a = np.asarray(action, dtype=float)
    if a.shape != (self.act_dim,):
      raise ValueError(f'action must have shape ({self.act_dim},), got {a.shape}')
    if not np.all(np.isfinite(a)):
      raise ValueError(f'action contains NaN or inf: {a.tolist()}')
    params = self.gait(a)
    readings, forces, reward, task = [], [], 0.0, self.env.task
    for _ in range(self.K):
      ts = self.env.step(params)
      self._record(ts)
      reward += ts.reward
      readings.append(ts)
      forces.append(task.u)
      if ts.last():
        break
    return self._stack(readings, forces), reward, ts.last(), self.env.task.success


@dataclasses.dataclass
class Episode:
  """One deterministic episode through the view: the eval.json summary and what it rests on."""

  summary: dict
  trace: Trace
  steps: list  # per agent step from the reset: dict(obs, prev_action)
  gaits: list  # the gait parameters applied at each agent step
  episode_return: float
  success: bool


def run_episode(view, act, max_agent_steps=None, oracle_s=None, limit_s=None):
  """The episode every method's evaluation runs: from a reset, act(obs, first) -> an action in [-1, 1]^d
  at each agent step until the episode ends (or after max_agent_steps); summed reward, the gaits, the
  summary against the references."""
  batch_act = lambda obs, first: [act(obs[0], first)]
  return run_episodes([view], batch_act, max_agent_steps, oracle_s, limit_s)[0]


def run_episodes(views, act, max_agent_steps=None, oracle_s=None, limit_s=None):
  """run_episode on several views in lockstep, one act call per agent step for them all:
  act(obs, first) gets a list with each view's observation (None for an episode that has ended) and
  returns an action per view (those of ended episodes are ignored). Each view's episode is what
  run_episode gives it when act treats the views' rows independently."""
  n = len(views)
  obs, first = [v.reset() for v in views], True
  ret, gaits, done, success = [0.0] * n, [[] for _ in views], [False] * n, [False] * n
  steps = [[dict(obs=o, prev_action=np.zeros(v.act_dim))] for o, v in zip(obs, views)]

  def running(i):
    return not done[i] and (max_agent_steps is None or len(gaits[i]) < max_agent_steps)

  live = [i for i in range(n) if running(i)]
  while live:
    actions = act([obs[i] if running(i) else None for i in range(n)], first)
    for i in live:
      action = actions[i]
      obs[i], r, done[i], success[i] = views[i].step(action)
      ret[i] += r
      gaits[i].append(views[i].gait(action))
      steps[i].append(dict(obs=obs[i], prev_action=action))
    first = False
    live = [i for i in live if running(i)]
  out = []
  for i, view in enumerate(views):
    trace = view.trace()
    # An episode cut before its first step has applied no gait: the box's lower corner stands for it.
    shown = gaits[i] or [view.gait(-np.ones(view.act_dim))]
    info = summary(trace, ret[i], success[i], shown, oracle_s, limit_s)
    out.append(Episode(info, trace, steps[i], gaits[i], ret[i], bool(success[i])))
  return out


def flat_obs(obs):
  """The stacked readings as one vector (imu then tof), for learners that take a flat Box."""
  return np.concatenate([obs['imu'], obs['tof']]).astype(np.float32)


class AgentViewEnv(gym.Env):
  """`AgentView` as a gymnasium env: Box(-1, 1) actions, flat (imu, tof) observations.

  Registered as `crawler_env/CrawlerGait-v0`: gym.make(id, xml=..., action_repeat=..., train=..., bodies=...);
  bodies: a family file, a body drawn per episode (its parameters in the info's 'body').
  train: training noise and 20 s episodes; otherwise the evaluation world (200 s, no process noise).
  """

  metadata = {'render_modes': ['rgb_array']}

  def __init__(self, world=None, seed=0, train=True, xml=None, action_repeat=None, render_mode=None, bodies=None):
    if render_mode not in (None, 'rgb_array'):
      raise ValueError(f'render_mode must be None or "rgb_array", got {render_mode!r}')
    world = world or WorldConfig()
    if xml is not None or action_repeat is not None or bodies is not None:
      world = dataclasses.replace(
        world,
        xml=world.xml if xml is None else str(xml),
        action_repeat=world.action_repeat if action_repeat is None else int(action_repeat),
        bodies=world.bodies if bodies is None else str(bodies),
      )
    self.render_mode = render_mode
    self.view = AgentView(world, seed=seed, train=train, record=False)
    n = sum(self.view.obs_dims.values())
    self.observation_space = spaces.Box(-np.inf, np.inf, (n,), np.float32)
    self.action_space = spaces.Box(-1.0, 1.0, (self.view.act_dim,), np.float32)
    self.metadata = dict(self.metadata, render_fps=int(round(1 / self.view.dt)))
    self.control_steps = 0

  def reset(self, seed=None, options=None):
    super().reset(seed=seed)
    if seed is not None:
      self.view.reseed(seed)
    obs = flat_obs(self.view.reset())
    return obs, self._body_info({})

  def _body_info(self, info):
    """info with a family's drawn body (its generator parameters) under 'body'."""
    if self.view.family:  # a copy: a caller may keep or change an info
      info['body'] = {k: list(v) if isinstance(v, list) else v for k, v in self.view.body_params.items()}
    return info

  def step(self, action):
    before = self.view.env.physics.data.time
    obs, reward, done, success = self.view.step(np.asarray(action, dtype=float))
    ph = self.view.env.physics
    self.control_steps += int(round((ph.data.time - before) / self.view.env.control_timestep()))
    info = dict(time=float(ph.data.time), com_position=float(ph.center_of_mass()[0]), is_success=bool(success))
    return flat_obs(obs), float(reward), bool(done and success), bool(done and not success), self._body_info(info)

  def render(self):
    if self.render_mode == 'rgb_array':
      return self.view.physics.render(360, 480, camera_id='track')
    return None


def summary(trace, episode_return, success, gaits, oracle_s=None, limit_s=None):
  """The eval.json fields every method reports for one deterministic episode."""
  t_end = float(trace.t[-1])
  g = np.asarray(gaits, dtype=float).reshape(-1, np.shape(gaits)[-1])
  ttg = round(t_end, 6) if success else None
  return dict(
    reached_goal=bool(success),
    time_to_goal_s=ttg,
    mean_speed_mps=float((trace.s1[-1] - trace.s1[0]) / t_end),
    distance_m=float(trace.s1[-1] - trace.s1[0]),
    episode_return=float(episode_return),
    episode_time_s=t_end,
    gait_params_first=g[0].tolist(),
    gait_params_mean=g.mean(0).tolist(),
    oracle_time_to_goal_s=oracle_s,
    oracle_ratio=time_ratio(ttg, oracle_s),
    limit_time_to_goal_s=limit_s,
    limit_ratio=time_ratio(ttg, limit_s),
  )


def time_ratio(time_s, reference_s):
  """Time to goal over a reference's, the speed oracle's or the schedule limit's (None where either
  did not reach the goal): every table's "/ oracle" and "/ limit"."""
  return time_s / reference_s if time_s is not None and reference_s else None


# Milestones against the schedule limit: name -> the ratio an evaluation must be within.
LIMIT_MILESTONES = {'first_within_1.5x_limit': 1.5, 'first_near_limit': NEAR_LIMIT}
MILESTONES = ('first_goal', 'first_near_oracle', *LIMIT_MILESTONES)


def note_milestones(progress, at):
  """Records `at` (an evaluation's counters with its time_to_goal_s, oracle_ratio and, if known,
  limit_ratio) as progress's first_goal, first_near_oracle (within NEAR_ORACLE x the speed oracle) and
  first within 1.5x and NEAR_LIMIT x the schedule limit, where they are still unset."""

  def first(key, hit):
    if hit and progress.get(key) is None:
      progress[key] = at

  first('first_goal', at['time_to_goal_s'] is not None)
  first('first_near_oracle', at['oracle_ratio'] is not None and at['oracle_ratio'] <= NEAR_ORACLE)
  r = at.get('limit_ratio')
  for key, x in LIMIT_MILESTONES.items():
    first(key, r is not None and r <= x)
  return progress
