"""Crawler domain: the soft inchworm of Gzenda & Chhabra as a dm_control task."""

import collections
import math
import os

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from crawler_env import friction, gait

_HERE = os.path.dirname(os.path.abspath(__file__))
# Installed wheel: crawler_env/assets; source checkout: ../assets beside the package.
_ASSETS = next(p for p in (os.path.join(_HERE, 'assets'), os.path.join(_HERE, '..', 'assets'))
               if os.path.isfile(os.path.join(p, 'crawler.xml')))
DEFAULT_XML = os.path.normpath(os.path.join(_ASSETS, 'crawler.xml'))
VARIANTS_DIR = os.path.normpath(os.path.join(_ASSETS, 'variants'))

CONTROL_TIMESTEP = 0.01   # s, the paper's control and sensor step
DEFAULT_TIME_LIMIT = 200.0
GOAL_DISTANCE = 0.5       # m of centre-of-mass travel
IMU_NOISE_STD = 0.2
TOF_NOISE_STD = 0.2
# Training default for the SDE's G dW, as a force noise intensity in N s^0.5 (docs/model.md).
TRAINING_PROCESS_NOISE = 0.02

# Reward weights (paper, "Simulation Case Studies").
K1, K2, K3, K4, K5, K6 = 0.25, 0.5, 0.01, 0.01, 0.01, 0.01
SELF_INTERSECTION_EPS = 0.01
GOAL_BONUS, FAILURE_PENALTY = 2.0, -1.0

ACTION_MODES = ('gait', 'force')
_SENSOR_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
_INTEGRATION = mujoco.mjtState.mjSTATE_INTEGRATION


class CrawlerModelError(ValueError):
  """The MJCF does not describe a crawler this package can simulate."""


def get_model_and_assets(xml_file=None):
  """Returns the XML path of the crawler body (the shipped one by default)."""
  path = os.path.abspath(os.path.expanduser(xml_file or DEFAULT_XML))
  if not os.path.isfile(path):
    raise CrawlerModelError(f'crawler XML not found: {path}')
  return path


def load(xml_file=None, *, action_mode='gait', sensor_noise=True, process_noise=None,
         time_limit=DEFAULT_TIME_LIMIT, seed=None, n_harmonics=gait.DEFAULT_HARMONICS,
         numerics=None, **task_kwargs):
  """The crawler as a `control.Environment` with a 0.01 s control step.

  numerics: `<custom><numeric>` values to replace, e.g. dict(friction_anisotropy=2.0).
  """
  physics = Physics.from_crawler_xml(get_model_and_assets(xml_file), numerics)
  task = Crawler(action_mode=action_mode, sensor_noise=sensor_noise,
                 process_noise=process_noise or 0.0, time_limit=time_limit,
                 n_harmonics=n_harmonics, random=seed, **task_kwargs)
  return Environment(physics, task, time_limit=time_limit, control_timestep=CONTROL_TIMESTEP)


class Environment(control.Environment):
  """dm_control's Environment with the state of the episode in progress as plain numbers, so a
  checkpoint can continue an episode exactly where it stopped (the task's RNG is saved by the caller)."""

  def episode_state(self):
    return dict(physics=self.physics.integration_state(), step_count=self._step_count,
                reset_next_step=self._reset_next_step, task=self.task.episode_state())

  def load_episode_state(self, state):
    self.physics.set_integration_state(state['physics'], forward=True)
    self._step_count, self._reset_next_step = int(state['step_count']), bool(state['reset_next_step'])
    self.task.load_episode_state(state['task'], self.physics)


def check_goal(goal):
  """The goal distance as a float; ValueError unless it is a positive finite number of metres."""
  try:
    g = float(goal)
  except (TypeError, ValueError):
    raise ValueError(f'goal must be a positive number of metres, got {goal!r}') from None
  if not (math.isfinite(g) and g > 0):
    raise ValueError(f'goal must be a positive finite number of metres, got {goal!r}')
  return g


def _require(condition, path, what):
  if not condition:
    raise CrawlerModelError(f'{path}: {what}')


def _named_id(model, obj, name, path, what):
  i = mujoco.mj_name2id(model, obj, name)
  _require(i >= 0, path, f'missing {what} named "{name}"')
  return i


def _numeric(model, name, size, path):
  i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
  _require(i >= 0, path, f'missing <custom><numeric name="{name}"> ({size} value(s))')
  adr, n = model.numeric_adr[i], model.numeric_size[i]
  _require(n == size, path, f'numeric "{name}" has {n} value(s), needs {size}')
  return np.array(model.numeric_data[adr:adr + n], dtype=float)


class CrawlerBody:
  """What the simulator needs from an MJCF, read and checked once per model."""

  def __init__(self, model, path):
    obj = mujoco.mjtObj
    self.path = path
    self.body_ids = [_named_id(model, obj.mjOBJ_BODY, n, path, 'body') for n in ('base', 'head')]
    joints = [_named_id(model, obj.mjOBJ_JOINT, n, path, 'slide joint') for n in ('base_x', 'head_x')]
    for j, b, n in zip(joints, self.body_ids, ('base_x', 'head_x')):
      _require(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE, path, f'joint "{n}" must be type="slide"')
      _require(model.jnt_bodyid[j] == b, path, f'joint "{n}" must belong to its body')
      _require(np.allclose(model.jnt_axis[j], [1, 0, 0]), path, f'joint "{n}" must slide along x (axis="1 0 0")')
      _require(model.body_parentid[b] == 0, path, f'body "{model.body(b).name}" must be a child of worldbody')
    _require(model.nv == 2, path, f'needs exactly the 2 slide joints, has {model.nv} degrees of freedom')
    self.qpos_adr = [int(model.jnt_qposadr[j]) for j in joints]
    self.dof_adr = [int(model.jnt_dofadr[j]) for j in joints]

    t = _named_id(model, obj.mjOBJ_TENDON, 'body_spring', path, 'fixed tendon')
    _require(model.tendon_num[t] == 2, path, 'tendon "body_spring" must couple base_x and head_x')
    adr = model.tendon_adr[t]
    coef = {int(model.wrap_objid[adr + i]): float(model.wrap_prm[adr + i]) for i in range(2)}
    _require(coef.get(joints[0]) == -1.0 and coef.get(joints[1]) == 1.0, path,
             'tendon "body_spring" must have coef -1 on base_x and +1 on head_x (length = strain s2)')
    self.stiffness = float(model.tendon_stiffness[t])
    self.damping = float(model.tendon_damping[t])
    _require(self.stiffness > 0, path, 'tendon "body_spring" needs stiffness > 0')

    a = _named_id(model, obj.mjOBJ_ACTUATOR, 'drive', path, 'actuator')
    _require(model.nu == 1, path, f'needs exactly one actuator ("drive"), has {model.nu}')
    _require(model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_TENDON and model.actuator_trnid[a, 0] == t,
             path, 'actuator "drive" must act on tendon "body_spring"')
    self.ctrl_range = (tuple(model.actuator_ctrlrange[a]) if model.actuator_ctrllimited[a]
                       else (-np.inf, np.inf))
    self.masses = np.array([model.body_mass[b] for b in self.body_ids])
    # Distance of the head's origin ahead of the base's at rest (positions() are displacements from it).
    self.rest_length = float(model.body_pos[self.body_ids[1], 0] - model.body_pos[self.body_ids[0], 0])
    self.mass_list = self.masses.tolist()
    _require(np.all(self.masses > 0), path, 'bodies "base" and "head" need mass > 0')

    self.imu_adr, self.tof_adr = [], []
    for kind, names, store in ((mujoco.mjtSensor.mjSENS_ACCELEROMETER, ('base_imu', 'head_imu'), self.imu_adr),
                               (mujoco.mjtSensor.mjSENS_RANGEFINDER, ('base_tof', 'head_tof'), self.tof_adr)):
      for n, b in zip(names, self.body_ids):
        s = _named_id(model, obj.mjOBJ_SENSOR, n, path, f'{kind.name[7:].lower()} sensor')
        _require(model.sensor_type[s] == kind, path, f'sensor "{n}" must be a {kind.name[7:].lower()}')
        _require(model.site_bodyid[model.sensor_objid[s]] == b, path,
                 f'sensor "{n}" must sit on a site of body "{model.body(b).name}"')
        store.append(int(model.sensor_adr[s]))

    self.friction_amplitude = _numeric(model, 'friction_amplitude', 2, path)
    self.anisotropy = float(_numeric(model, 'friction_anisotropy', 1, path)[0])
    self.smoothing = float(_numeric(model, 'friction_smoothing', 1, path)[0])
    self.imu_bias = float(_numeric(model, 'imu_bias', 1, path)[0])
    # Optional: the gait box (amplitude bound in N, omega_max in rad/s); gait.py's defaults otherwise.
    if mujoco.mj_name2id(model, obj.mjOBJ_NUMERIC, 'gait_bounds') >= 0:
      amp, omega_max = _numeric(model, 'gait_bounds', 2, path).tolist()
      _require(amp > 0 and omega_max > 0, path, 'numeric "gait_bounds" (amplitude, omega_max) must be > 0')
      self.gait_amplitude, self.gait_omega_max = amp, omega_max
    else:
      self.gait_amplitude, self.gait_omega_max = gait.AMPLITUDE_BOUND, gait.OMEGA_MAX
    try:
      self.sigma_v = friction.scalar_sigma(self.anisotropy, self.smoothing)
    except ValueError as e:
      raise CrawlerModelError(f'{path}: {e}') from None

    n_sub = CONTROL_TIMESTEP / model.opt.timestep
    _require(abs(n_sub - round(n_sub)) < 1e-6, path,
             f'timestep {model.opt.timestep} must divide the {CONTROL_TIMESTEP} s control step')


  def gait_bounds(self, n_harmonics=gait.DEFAULT_HARMONICS):
    """(low, high) of the gait parameters on this body."""
    return gait.bounds(n_harmonics, self.gait_amplitude, self.gait_omega_max)


class Physics(dm_mujoco.Physics):
  """Crawler physics: ground friction before every substep, named physical quantities."""

  _process_noise = 0.0
  _noise_random = None

  @classmethod
  def from_crawler_xml(cls, path, numerics=None):
    """Loads and checks a crawler MJCF; every problem is one CrawlerModelError.

    numerics replace (or add) `<custom><numeric>` values by name, so a sweep can vary a body in memory.
    """
    try:
      if not numerics:
        model = mujoco.MjModel.from_xml_path(path)
      else:
        spec = mujoco.MjSpec.from_file(path)
        for name, value in numerics.items():
          data = np.atleast_1d(np.asarray(value, dtype=float)).tolist()
          n = spec.numeric(name)
          if n is None:
            spec.add_numeric(name=name, data=data, size=len(data))
          else:
            n.data, n.size = data, len(data)
        model = spec.compile()
    except ValueError as e:
      raise CrawlerModelError(f'{path}: MuJoCo could not load it: {e}') from None
    return cls.from_crawler_model(model, path)

  @classmethod
  def from_crawler_model(cls, model, path):
    """Checks a compiled crawler MjModel (path names it in errors)."""
    body = CrawlerBody(model, path)
    physics = cls.from_model(dm_mujoco.wrapper.MjModel(model))
    physics.body = body
    physics._bind()
    physics.forward()
    bad = [n for n, r in zip(('base_tof', 'head_tof'), physics.tof_range()) if r < 0]
    _require(not bad, path, f'rangefinder(s) {bad} hit nothing: put a wall geom ahead along +x')
    return physics

  def _bind(self):
    self._m, self._d = self.model.ptr, self.data.ptr

  def _reload_from_data(self, data):
    super()._reload_from_data(data)
    if hasattr(self, 'body'):   # copy() and unpickling rebuild the data arrays
      self._bind()

  def set_process_noise(self, intensity, random):
    """Force noise G dW with intensity in N s^0.5 (0 disables it)."""
    if not (np.isfinite(intensity) and intensity >= 0):
      raise ValueError(f'process_noise must be a finite number >= 0, got {intensity}')
    self._process_noise = float(intensity)
    self._noise_random = random

  def step(self, nstep=1):
    """Substeps with ground friction refreshed before each, then sensors synced to the final state."""
    m, d, b = self._m, self._d, self.body
    f, v = d.xfrc_applied, d.qvel
    (i1, i2), (j1, j2) = b.body_ids, b.dof_adr
    a1, a2 = float(b.friction_amplitude[0]), float(b.friction_amplitude[1])
    sig, step = b.sigma_v, mujoco.mj_step
    if self._process_noise > 0:
      # Euler-Maruyama: a force held for dt with std q / sqrt(dt) gives velocity noise (q / m) dW.
      noise = self._noise_random.normal(0.0, self._process_noise / math.sqrt(m.opt.timestep),
                                        size=(nstep, 2)).tolist()
    else:
      noise = ((0.0, 0.0),) * nstep
    opt = m.opt
    with self.check_invalid_state():
      # Sensors are read once per control step: skip them (ray casts) inside the substeps.
      opt.disableflags |= _SENSOR_OFF
      try:
        for n1, n2 in noise:
          f[i1, 0] = a1 * sig(v.item(j1)) + n1
          f[i2, 0] = a2 * sig(v.item(j2)) + n2
          step(m, d)
      finally:
        opt.disableflags &= ~_SENSOR_OFF
      # mj_step leaves sensordata one substep stale; mj_forward brings it to the new state.
      self._apply_ground_forces()
      mujoco.mj_forward(m, d)

  def integration_state(self):
    """Everything that determines the future of the simulation (mjSTATE_INTEGRATION) as one vector."""
    state = np.empty(mujoco.mj_stateSize(self._m, _INTEGRATION))
    mujoco.mj_getState(self._m, self._d, state, _INTEGRATION)
    return state

  def set_integration_state(self, state, forward=False):
    """Restores `integration_state()`; forward also recomputes sensors and derived quantities."""
    mujoco.mj_setState(self._m, self._d, np.asarray(state, dtype=np.float64), _INTEGRATION)
    if forward:
      mujoco.mj_forward(self._m, self._d)

  def _apply_ground_forces(self):
    b, f, v = self.body, self._d.xfrc_applied, self._d.qvel
    for i, j, a in zip(b.body_ids, b.dof_adr, b.friction_amplitude.tolist()):
      f[i, 0] = a * b.sigma_v(v.item(j))

  def after_reset(self):
    if hasattr(self, 'body'):
      self._apply_ground_forces()
    super().after_reset()

  # Physical quantities (true state; the agent never sees these).
  def positions(self):
    """(x1, x2): base and head displacement from the rest pose, m."""
    q, (i, j) = self._d.qpos, self.body.qpos_adr
    return np.array([q.item(i), q.item(j)])

  def velocities(self):
    """(v1, v2), m/s."""
    v, (i, j) = self._d.qvel, self.body.dof_adr
    return np.array([v.item(i), v.item(j)])

  def center_of_mass(self):
    """(s1, w1): centre-of-mass position and velocity."""
    (m1, m2), (x1, x2), (v1, v2) = self.body.mass_list, self.positions(), self.velocities()
    return np.array([(m1 * x1 + m2 * x2) / (m1 + m2), (m1 * v1 + m2 * v2) / (m1 + m2)])

  def strain(self):
    """(s2, w2) = (x2 - x1, v2 - v1)."""
    x, v = self.positions(), self.velocities()
    return np.array([x[1] - x[0], v[1] - v[0]])

  def body_x(self):
    """World x of the base and head, m (for rendering and the TOF geometry)."""
    return self.data.xpos[self.body.body_ids, 0].copy()

  def acceleration(self):
    """True accelerometer readings along the crawl axis (base, head), m/s^2."""
    s, (i, j) = self._d.sensordata, self.body.imu_adr
    return np.array([s.item(i), s.item(j)])

  def tof_range(self):
    """True rangefinder distances to the wall (base, head), m."""
    s, (i, j) = self._d.sensordata, self.body.tof_adr
    return np.array([s.item(i), s.item(j)])

  def ground_force(self):
    """Friction forces F_sigma_i sigma(v_i) on (base, head), N."""
    b = self.body
    return b.friction_amplitude * friction.sigma(self.velocities(), b.anisotropy, b.smoothing)


class Crawler(base.Task):
  """Crawl 0.5 m forward; rewards r1 + r2 + r4 + r5 of the paper."""

  def __init__(self, action_mode='gait', sensor_noise=True, process_noise=0.0,
               time_limit=DEFAULT_TIME_LIMIT, n_harmonics=gait.DEFAULT_HARMONICS,
               goal_distance=GOAL_DISTANCE, gait_phase='continuous', random=None):
    if action_mode not in ACTION_MODES:
      raise ValueError(f'action_mode must be one of {ACTION_MODES}, got {action_mode!r}')
    if gait_phase not in gait.PHASES:
      raise ValueError(f'gait_phase must be one of {gait.PHASES}, got {gait_phase!r}')
    self.gait_phase = gait_phase
    if not (isinstance(n_harmonics, int) and n_harmonics >= 1):
      raise ValueError(f'n_harmonics must be an int >= 1, got {n_harmonics!r}')
    self.action_mode = action_mode
    self.sensor_noise = bool(sensor_noise)
    self.process_noise = float(process_noise)
    self.time_limit = float(time_limit)
    self.n_harmonics = n_harmonics
    self.goal_distance = check_goal(goal_distance)
    self._max_steps = (math.inf if math.isinf(self.time_limit)
                       else int(round(self.time_limit / CONTROL_TIMESTEP)))
    self._spec = None
    super().__init__(random=random)

  def action_spec(self, physics):
    if self._spec is None:
      self._spec = self._make_action_spec(physics)
      self._lo_list, self._hi_list = self._spec.minimum.tolist(), self._spec.maximum.tolist()
    return self._spec

  def _make_action_spec(self, physics):
    if self.action_mode == 'force':
      lo, hi = physics.body.ctrl_range
      return specs.BoundedArray((1,), np.float64, [lo], [hi], name='force')
    low, high = physics.body.gait_bounds(self.n_harmonics)
    return specs.BoundedArray(low.shape, np.float64, low, high, name='gait')

  def initialize_episode(self, physics):
    physics.set_process_noise(self.process_noise, self.random)
    self.oscillator = gait.Gait(CONTROL_TIMESTEP, mode=self.gait_phase)
    self._s1_start = physics.center_of_mass()[0]
    self._s1_prev = self._s1_start
    self._u_hist = [0.0, 0.0]          # u(t - dt), u(t - 2 dt)
    self._steps = 0
    self.u = 0.0
    self.success = False
    self.reward_terms = dict(r1=0.0, r2=0.0, r4=0.0, r5=0.0)
    super().initialize_episode(physics)

  def reseed(self, seed):
    """A fresh sensor- and process-noise generator (it takes effect from the next reset)."""
    self._random = np.random.RandomState(seed)

  _EPISODE_FIELDS = ('_s1_start', '_s1_prev', '_u_hist', '_steps', 'u', 'success', 'reward_terms')

  def episode_state(self):
    """The task's part of the episode in progress (plain numbers)."""
    out = {k.lstrip('_'): getattr(self, k) for k in self._EPISODE_FIELDS}
    out['oscillator'] = self.oscillator.state_dict()
    if hasattr(self, 'gait_params'):
      out['gait_params'] = [float(x) for x in self.gait_params]
    return out

  def load_episode_state(self, state, physics):
    for k in self._EPISODE_FIELDS:
      setattr(self, k, state[k.lstrip('_')])
    self._u_hist = [float(x) for x in self._u_hist]
    self.reward_terms = {k: float(v) for k, v in self.reward_terms.items()}
    self.oscillator = gait.Gait(CONTROL_TIMESTEP, mode=self.gait_phase)
    self.oscillator.load_state_dict(state['oscillator'])
    if 'gait_params' in state:
      self.gait_params = np.array(state['gait_params'], dtype=float)
    physics.set_process_noise(self.process_noise, self.random)

  def _checked_action(self, action, physics):
    """The action as a list of floats clipped to the spec; shape and NaN errors are raised."""
    spec = self.action_spec(physics)
    a = np.asarray(action, dtype=np.float64)
    if a.shape != spec.shape and a.size == spec.shape[0]:
      a = a.reshape(spec.shape)   # accept (1, n) from batched callers
    if a.shape != spec.shape:
      raise ValueError(f'{self.action_mode} action must have shape {spec.shape}, got {np.shape(action)}')
    a = a.tolist()
    if not all(map(math.isfinite, a)):
      raise ValueError(f'action contains NaN or inf: {a}')
    return [lo if x < lo else (hi if x > hi else x) for x, lo, hi in zip(a, self._lo_list, self._hi_list)]

  def before_step(self, action, physics):
    a = self._checked_action(action, physics)
    if self.action_mode == 'gait':
      self.gait_params = np.array(a)
      u = self.oscillator.step(a)
    else:
      u = a[0]
    lo, hi = physics.body.ctrl_range
    self.u = min(max(u, lo), hi)
    physics.set_control([self.u])

  def after_step(self, physics):
    self._steps += 1
    s1, w1 = physics.center_of_mass().tolist()
    s2 = physics.strain().item(0)
    u, (u1, u2) = self.u, self._u_hist
    self.success = s1 - self._s1_start >= self.goal_distance
    failed = not self.success and self._steps >= self._max_steps
    self.reward_terms = dict(
        r1=locomotion_reward(s1, self._s1_prev, w1),
        r2=effort_reward(u, u1, u2),
        r4=self_intersection_reward(s2),
        r5=GOAL_BONUS if self.success else (FAILURE_PENALTY if failed else 0.0))
    self._s1_prev = s1
    self._u_hist = [u, u1]

  def get_observation(self, physics):
    """IMU and TOF on (base, head) only; noisy unless sensor_noise=False."""
    imu, tof = physics.acceleration(), physics.tof_range()
    if self.sensor_noise:
      noise = self.random.normal(0.0, 1.0, 4)
      imu += physics.body.imu_bias + IMU_NOISE_STD * noise[:2]
      tof += TOF_NOISE_STD * noise[2:]
    return collections.OrderedDict(imu=imu, tof=tof)

  def get_reward(self, physics):
    return sum(self.reward_terms.values())

  def get_termination(self, physics):
    if self.success:
      return 0.0
    return None


def locomotion_reward(s1, s1_prev, w1):
  """r1 = k1 (s1(t) - s1(t - dt)) + k2 max(0, w1(t))."""
  return K1 * (s1 - s1_prev) + K2 * max(0.0, w1)


def effort_reward(u, u_prev, u_prev2):
  """r2 = -k3 u^2 - k4 (u - u(t - dt))^2 - k5 (u - u(t - 2 dt))^2."""
  return -K3 * u * u - K4 * (u - u_prev) ** 2 - K5 * (u - u_prev2) ** 2


def self_intersection_reward(s2):
  """r4 = -k6 |s2| if s2 < eps."""
  return -K6 * abs(s2) if s2 < SELF_INTERSECTION_EPS else 0.0
