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
ASSETS_DIR = os.path.normpath(
  next(
    p
    for p in (os.path.join(_HERE, 'assets'), os.path.join(_HERE, '..', 'assets'))
    if os.path.isfile(os.path.join(p, 'crawler.xml'))
  )
)
DEFAULT_XML = os.path.join(ASSETS_DIR, 'crawler.xml')
VARIANTS_DIR = os.path.join(ASSETS_DIR, 'variants')

CONTROL_TIMESTEP = 0.01  # s, the paper's control and sensor step
DEFAULT_TIME_LIMIT = 200.0
GOAL_DISTANCE = 0.5  # m of centre-of-mass travel
IMU_NOISE_STD = 0.2
TOF_NOISE_STD = 0.2
# Training default for the SDE's G dW, as a force noise intensity in N s^0.5 (docs/model.md).
TRAINING_PROCESS_NOISE = 0.02
# A randomised start (the robustness evaluation): each link's strain uniform within +-this fraction of its rest
# length (the centre of mass kept at rest's), each mass's velocity uniform within +-START_SPEED m/s.
START_STRAIN = 0.1
START_SPEED = 0.05

# Reward weights (paper, "Simulation Case Studies").
K1, K2, K3, K4, K5, K6 = 0.25, 0.5, 0.01, 0.01, 0.01, 0.01
SELF_INTERSECTION_EPS = 0.01
GOAL_BONUS, FAILURE_PENALTY = 2.0, -1.0

ACTION_MODES = ('gait', 'force')
_SENSOR_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
_INTEGRATION = mujoco.mjtState.mjSTATE_INTEGRATION


def segment_names(n):
  """Bodies of an n-mass crawler from the tail: base, seg1 .. seg{n-2}, head (crawler_env/bodies.py)."""
  return ['base'] + [f'seg{j}' for j in range(1, n - 1)] + ['head']


def link_names(n):
  """Its tendons between neighbours, from the tail (the two-mass body's one link is `body_spring`)."""
  return ['body_spring'] if n == 2 else [f'body_spring{j}' for j in range(1, n)]


def motor_names(n):
  """Its actuators, one per link in link order (`drive` on the two-mass body)."""
  return ['drive'] if n == 2 else [f'drive{j}' for j in range(1, n)]


class CrawlerModelError(ValueError):
  """The MJCF does not describe a crawler this package can simulate."""


def get_model_and_assets(xml_file=None):
  """Returns the XML path of the crawler body (the shipped one by default)."""
  path = os.path.abspath(os.path.expanduser(xml_file or DEFAULT_XML))
  if not os.path.isfile(path):
    raise CrawlerModelError(f'crawler XML not found: {path}')
  return path


def load(
  xml_file=None,
  *,
  physics=None,
  action_mode='gait',
  sensor_noise=True,
  process_noise=None,
  time_limit=DEFAULT_TIME_LIMIT,
  seed=None,
  n_harmonics=gait.DEFAULT_HARMONICS,
  numerics=None,
  **task_kwargs,
):
  """The crawler as a `control.Environment` with a 0.01 s control step.

  numerics: `<custom><numeric>` values to replace, e.g. dict(friction_anisotropy=2.0).
  physics: a checked Physics to use instead of xml_file's (e.g. a family's drawn body).
  """
  physics = physics or physics_from_xml(get_model_and_assets(xml_file), numerics)
  task = Crawler(
    action_mode=action_mode,
    sensor_noise=sensor_noise,
    process_noise=process_noise or 0.0,
    time_limit=time_limit,
    n_harmonics=n_harmonics,
    random=seed,
    **task_kwargs,
  )
  return Environment(physics, task, time_limit=time_limit, control_timestep=CONTROL_TIMESTEP)


class Environment(control.Environment):
  """dm_control's Environment with the state of the episode in progress as plain numbers, so a
  checkpoint can continue an episode exactly where it stopped (the task's RNG is saved by the caller)."""

  def episode_state(self):
    return dict(
      physics=self.physics.integration_state(),
      step_count=self._step_count,
      reset_next_step=self._reset_next_step,
      task=self.task.episode_state(),
    )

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
  return np.array(model.numeric_data[adr : adr + n], dtype=float)


def reduced_masses(mass):
  """Per link, the reduced mass m_j m_j+1 / (m_j + m_j+1) of the two masses it joins (kg)."""
  return [a * b / (a + b) for a, b in zip(mass[:-1], mass[1:])]


# A link's resonance may turn by at most this many radians per timestep: semi-implicit Euler then runs the
# spring about 5% fast (cos(w' dt) = 1 - (w dt)^2 / 2) and diverges at 2.
SPRING_STEPS = 1.0


class CrawlerBody:
  """What the simulator needs from an MJCF, read and checked once per model: N >= 2 masses on slide
  joints (N = the model's degrees of freedom), N - 1 tendon links and motors, a sensor pair per mass."""

  def __init__(self, model, path):
    self.path = path
    n = int(model.nv)
    if n < 2:  # name what the two-mass body lacks
      for nm in segment_names(2):
        _named_id(model, mujoco.mjtObj.mjOBJ_BODY, nm, path, 'body')
    _require(n >= 2, path, f'needs at least 2 slide joints (base_x, head_x), has {n} degrees of freedom')
    self.n_masses, self.n_links = n, n - 1
    self.names = segment_names(n)
    joints = self._read_joints(model)
    tendons = self._read_links(model, joints)
    self._read_motors(model, tendons)
    self._read_masses(model)
    self._read_sensors(model)
    self._read_numerics(model)
    n_sub = CONTROL_TIMESTEP / model.opt.timestep
    _require(
      abs(n_sub - round(n_sub)) < 1e-6,
      path,
      f'timestep {model.opt.timestep} must divide the {CONTROL_TIMESTEP} s control step',
    )
    self._check_resolved(float(model.opt.timestep))

  def _check_resolved(self, dt):
    """The timestep resolves the body: each link's two-mass resonance sqrt(k / mu) within SPRING_STEPS of a
    step, and the friction's steepest rate F_sigma (1 + N_f) / (8 eps_f m) below 1 / dt (explicit friction
    stays non-oscillatory); a body past either runs without error and is silently wrong."""
    m, path = self.mass_list, self.path
    for tn, k, mu, a, b in zip(link_names(self.n_masses), self.stiffnesses, reduced_masses(m), m[:-1], m[1:]):
      w = math.sqrt(k / mu)
      _require(
        w * dt <= SPRING_STEPS,
        path,
        f'tendon "{tn}": stiffness {k:g} N/m on masses {a:g} and {b:g} kg resonates at {w:.0f} rad/s, which '
        f'the {dt:g} s timestep does not resolve (needs omega dt <= {SPRING_STEPS}: a smaller timestep or a '
        'softer link)',
      )
    grip = max(1.0, self.grip_change[1]) if self.grip_change else 1.0
    for nm, f_sigma, mass in zip(self.names, self.friction_amplitude, m):
      rate = grip * f_sigma * (1 + self.anisotropy) / (8 * self.smoothing * mass)
      _require(
        rate * dt < 1,
        path,
        f'body "{nm}": friction {grip * f_sigma:g} N on {mass:g} kg switches at {rate:.0f} 1/s across eps_f = '
        f'{self.smoothing:g} m/s, faster than the {dt:g} s timestep resolves (needs rate dt < 1: a smaller '
        'timestep, a larger friction_smoothing or more mass)',
      )

  def _read_joints(self, model):
    """The masses' bodies and slide joints; returns the joint ids, from the tail."""
    obj, path = mujoco.mjtObj, self.path
    self.body_ids = [_named_id(model, obj.mjOBJ_BODY, nm, path, 'body') for nm in self.names]
    joints = [_named_id(model, obj.mjOBJ_JOINT, f'{nm}_x', path, 'slide joint') for nm in self.names]
    for j, b, nm in zip(joints, self.body_ids, self.names):
      jn = f'{nm}_x'
      _require(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE, path, f'joint "{jn}" must be type="slide"')
      _require(model.jnt_bodyid[j] == b, path, f'joint "{jn}" must belong to its body')
      _require(np.allclose(model.jnt_axis[j], [1, 0, 0]), path, f'joint "{jn}" must slide along x (axis="1 0 0")')
      _require(model.body_parentid[b] == 0, path, f'body "{nm}" must be a child of worldbody')
    self.qpos_adr = [int(model.jnt_qposadr[j]) for j in joints]
    self.dof_adr = [int(model.jnt_dofadr[j]) for j in joints]
    return joints

  def _read_links(self, model, joints):
    """The spring-damper links as fixed tendons, one per neighbouring pair; returns the tendon ids."""
    obj, path = mujoco.mjtObj, self.path
    tendons, self.stiffnesses, self.dampings = [], [], []
    for i, tn in enumerate(link_names(self.n_masses)):
      t = _named_id(model, obj.mjOBJ_TENDON, tn, path, 'fixed tendon')
      rear, front = self.names[i], self.names[i + 1]
      _require(model.tendon_num[t] == 2, path, f'tendon "{tn}" must couple {rear}_x and {front}_x')
      adr = model.tendon_adr[t]
      coef = {int(model.wrap_objid[adr + k]): float(model.wrap_prm[adr + k]) for k in range(2)}
      _require(
        coef.get(joints[i]) == -1.0 and coef.get(joints[i + 1]) == 1.0,
        path,
        f'tendon "{tn}" must have coef -1 on {rear}_x and +1 on {front}_x (length = its strain)',
      )
      _require(model.tendon_stiffness[t] > 0, path, f'tendon "{tn}" needs stiffness > 0')
      tendons.append(t)
      self.stiffnesses.append(float(model.tendon_stiffness[t]))
      self.dampings.append(float(model.tendon_damping[t]))
    # The two-mass body's single link, by the names the paper gives it.
    self.stiffness, self.damping = self.stiffnesses[0], self.dampings[0]
    return tendons

  def _read_motors(self, model, tendons):
    """One motor per link, on its tendon, in link order, all with the same control range."""
    obj, path, n = mujoco.mjtObj, self.path, self.n_masses
    motors = motor_names(n)
    _require(model.nu == n - 1, path, f'needs exactly {n - 1} actuator(s) ({", ".join(motors)}), has {model.nu}')
    lo, hi, self.gears = [], [], []
    for mn, tn, t in zip(motors, link_names(n), tendons):
      a = _named_id(model, obj.mjOBJ_ACTUATOR, mn, path, 'actuator')
      self.gears.append(abs(float(model.actuator_gear[a, 0])))
      _require(
        model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_TENDON and model.actuator_trnid[a, 0] == t,
        path,
        f'actuator "{mn}" must act on tendon "{tn}"',
      )
      _require(a == len(lo), path, f'actuator "{mn}" must come in link order ({", ".join(motors)})')
      r = model.actuator_ctrlrange[a] if model.actuator_ctrllimited[a] else (-np.inf, np.inf)
      lo.append(float(r[0]))
      hi.append(float(r[1]))
    # One range for every motor keeps the clipping a pair of scalars.
    _require(len(set(lo)) == 1 and len(set(hi)) == 1, path, 'all actuators need the same ctrlrange')
    self.ctrl_range = (lo[0], hi[0])

  def _read_masses(self, model):
    """Masses and rest lengths: every mass > 0, the bodies from the tail to the head along +x."""
    path = self.path
    self.masses = np.array([model.body_mass[b] for b in self.body_ids])
    self.mass_list = self.masses.tolist()
    _require(np.all(self.masses > 0), path, f'bodies {self.names} need mass > 0')
    x0 = np.array([model.body_pos[b, 0] for b in self.body_ids])
    self.rest_x = x0.tolist()  # world x of each mass at rest (qpos 0)
    # Distances between neighbours' origins at rest (positions() are displacements from them).
    self.rest_lengths = np.diff(x0).tolist()
    self.rest_length = float(x0[-1] - x0[0])  # head ahead of base
    _require(all(r > 0 for r in self.rest_lengths), path, f'bodies {self.names} must stand in that order along +x')

  def _read_sensors(self, model):
    """An accelerometer and a rangefinder on each mass."""
    obj, path = mujoco.mjtObj, self.path
    self.imu_adr, self.tof_adr = [], []
    for kind, suffix, store in (
      (mujoco.mjtSensor.mjSENS_ACCELEROMETER, 'imu', self.imu_adr),
      (mujoco.mjtSensor.mjSENS_RANGEFINDER, 'tof', self.tof_adr),
    ):
      for nm, b in zip(self.names, self.body_ids):
        sn = f'{nm}_{suffix}'
        s = _named_id(model, obj.mjOBJ_SENSOR, sn, path, f'{kind.name[7:].lower()} sensor')
        _require(model.sensor_type[s] == kind, path, f'sensor "{sn}" must be a {kind.name[7:].lower()}')
        _require(
          model.site_bodyid[model.sensor_objid[s]] == b, path, f'sensor "{sn}" must sit on a site of body "{nm}"'
        )
        store.append(int(model.sensor_adr[s]))

  def _read_numerics(self, model):
    """The <custom> numbers: friction per mass, N_f, eps_f, the IMU bias and, optionally, the gait box."""
    obj, path, n = mujoco.mjtObj, self.path, self.n_masses
    self.friction_amplitude = _numeric(model, 'friction_amplitude', n, path)
    # (body id, dof address, F_sigma) per mass: what each substep's friction update reads.
    self.friction_pairs = list(zip(self.body_ids, self.dof_adr, self.friction_amplitude.tolist()))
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
    # Optional, from a scene: the ground's grip changes at world x (m) by a factor, for every mass past it.
    self.grip_change = None
    if mujoco.mj_name2id(model, obj.mjOBJ_NUMERIC, 'grip_change') >= 0:
      x, factor = _numeric(model, 'grip_change', 2, path).tolist()
      _require(factor > 0, path, 'numeric "grip_change" (x in m, factor) needs a factor > 0')
      self.grip_change = (x, factor)
    try:
      self.sigma_v = friction.scalar_sigma(self.anisotropy, self.smoothing)
    except ValueError as e:
      raise CrawlerModelError(f'{path}: {e}') from None

  @property
  def n_act(self):
    return self.n_links

  @property
  def strain_scale(self):
    """m: the strain at which a link's spring holds its motor's full force, at most the link's rest length (the
    strain a soft link could not reach); the smallest over the links. 0.1 m on the paper's body."""
    force = max(abs(x) for x in self.ctrl_range)
    return min(min(force * g / k, r) for g, k, r in zip(self.gears, self.stiffnesses, self.rest_lengths))

  def gait_bounds(self, n_harmonics=gait.DEFAULT_HARMONICS):
    """(low, high) of the gait parameters on this body (with dphi where it has several actuators)."""
    return gait.bounds(n_harmonics, self.gait_amplitude, self.gait_omega_max, self.n_act)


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
    bad = [f'{n}_tof' for n, r in zip(body.names, physics.tof_range()) if r < 0]
    _require(not bad, path, f'rangefinder(s) {bad} hit nothing: put a wall geom ahead along +x')
    return physics

  def _bind(self):
    self._m, self._d = self.model.ptr, self.data.ptr

  def _reload_from_data(self, data):
    super()._reload_from_data(data)
    if hasattr(self, 'body'):  # copy() and unpickling rebuild the data arrays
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
    pairs = b.friction_pairs
    sig, step = b.sigma_v, mujoco.mj_step
    if self._process_noise > 0:
      # Euler-Maruyama: a force held for dt with std q / sqrt(dt) gives velocity noise (q / m) dW.
      noise = self._noise_random.normal(
        0.0, self._process_noise / math.sqrt(m.opt.timestep), size=(nstep, len(pairs))
      ).tolist()
    else:
      noise = ((0.0,) * len(pairs),) * nstep
    opt = m.opt
    with self.check_invalid_state():
      # Sensors are read once per control step: skip them (ray casts) inside the substeps.
      opt.disableflags |= _SENSOR_OFF
      try:
        if len(pairs) == 2:  # the paper's body, unrolled: a third of the substep's Python time
          (i1, j1, a1), (i2, j2, a2) = pairs
          for n1, n2 in noise:
            f[i1, 0] = a1 * sig(v.item(j1)) + n1
            f[i2, 0] = a2 * sig(v.item(j2)) + n2
            step(m, d)
        else:
          for row in noise:
            for (i, j, a), e in zip(pairs, row):
              f[i, 0] = a * sig(v.item(j)) + e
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
    for i, j, a in b.friction_pairs:
      f[i, 0] = a * b.sigma_v(v.item(j))

  def after_reset(self):
    if hasattr(self, 'body'):
      self._apply_ground_forces()
    super().after_reset()

  # Physical quantities (true state; the agent never sees these), masses from the tail (base) to the head.
  def positions(self):
    """(x1 .. xN): each mass's displacement from the rest pose, m."""
    q = self._d.qpos
    return np.array([q.item(i) for i in self.body.qpos_adr])

  def velocities(self):
    """(v1 .. vN), m/s."""
    v = self._d.qvel
    return np.array([v.item(i) for i in self.body.dof_adr])

  def center_of_mass(self):
    """(s1, w1): centre-of-mass position and velocity."""
    m, q, v, b = self.body.mass_list, self._d.qpos, self._d.qvel, self.body
    total = sum(m)
    return np.array(
      [
        sum(mi * q.item(i) for mi, i in zip(m, b.qpos_adr)) / total,
        sum(mi * v.item(i) for mi, i in zip(m, b.dof_adr)) / total,
      ]
    )

  def strain(self):
    """The links' strains then their rates: (s, w) = (x_j+1 - x_j, v_j+1 - v_j) per link from the tail;
    (s2, w2) on the two-mass body."""
    return np.concatenate([np.diff(self.positions()), np.diff(self.velocities())])

  def body_x(self):
    """World x of each mass, m (for rendering and the TOF geometry)."""
    return self.data.xpos[self.body.body_ids, 0].copy()

  def acceleration(self):
    """True accelerometer readings along the crawl axis, one per mass, m/s^2."""
    s = self._d.sensordata
    return np.array([s.item(i) for i in self.body.imu_adr])

  def tof_range(self):
    """True rangefinder distances to the wall, one per mass, m."""
    s = self._d.sensordata
    return np.array([s.item(i) for i in self.body.tof_adr])

  def ground_force(self):
    """Friction forces F_sigma_i sigma(v_i) on each mass, N."""
    b = self.body
    return b.friction_amplitude * friction.sigma(self.velocities(), b.anisotropy, b.smoothing)


class GroundChangePhysics(Physics):
  """A ground whose grip changes along the way (a scene's `grip_change` numeric: world x in m, factor): each
  mass's F_sigma is set from where it stands at the start of every control step (it moves < 1 mm in one)."""

  def _set_grip(self):
    b, q = self.body, self._d.qpos
    x, factor = b.grip_change
    b.friction_pairs = [
      (i, j, a * factor if x0 + q.item(k) >= x else a)
      for (i, j, _), a, x0, k in zip(b.friction_pairs, b.friction_amplitude.tolist(), b.rest_x, b.qpos_adr)
    ]

  def step(self, nstep=1):
    self._set_grip()
    super().step(nstep)

  def after_reset(self):
    if hasattr(self, 'body'):
      self._set_grip()
    super().after_reset()

  def ground_force(self):
    b = self.body
    return np.array([a for _, _, a in b.friction_pairs]) * friction.sigma(self.velocities(), b.anisotropy, b.smoothing)


def physics_from_xml(path, numerics=None):
  """The checked Physics of a crawler MJCF (`Physics.from_crawler_xml`), of the changing-ground kind where its
  scene states a `grip_change`."""
  physics = Physics.from_crawler_xml(path, numerics)
  if physics.body.grip_change is not None:
    physics = GroundChangePhysics.from_crawler_model(physics.model.ptr, path)
  return physics


class Crawler(base.Task):
  """Crawl 0.5 m forward; rewards r1 + r2 + r4 + r5 of the paper (r2 and r4 summed over actuators and links)."""

  def __init__(
    self,
    action_mode='gait',
    sensor_noise=True,
    process_noise=0.0,
    time_limit=DEFAULT_TIME_LIMIT,
    n_harmonics=gait.DEFAULT_HARMONICS,
    goal_distance=GOAL_DISTANCE,
    gait_phase='continuous',
    random_start=False,
    random=None,
  ):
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
    self.random_start = bool(random_start)
    self.time_limit = float(time_limit)
    self.n_harmonics = n_harmonics
    self.goal_distance = check_goal(goal_distance)
    self._max_steps = math.inf if math.isinf(self.time_limit) else int(round(self.time_limit / CONTROL_TIMESTEP))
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
      n = physics.body.n_act
      return specs.BoundedArray((n,), np.float64, [lo] * n, [hi] * n, name='force')
    low, high = physics.body.gait_bounds(self.n_harmonics)
    return specs.BoundedArray(low.shape, np.float64, low, high, name='gait')

  def initialize_episode(self, physics):
    if self.random_start:
      self._randomise_start(physics)
    physics.set_process_noise(self.process_noise, self.random)
    n_act = physics.body.n_act
    self.oscillator = gait.Gait(CONTROL_TIMESTEP, mode=self.gait_phase, n_act=n_act)
    self._s1_start = physics.center_of_mass()[0]
    self._s1_prev = self._s1_start
    self._u_hist = [[0.0] * n_act, [0.0] * n_act]  # u(t - dt), u(t - 2 dt)
    self._steps = 0
    self.u = [0.0] * n_act  # the actuators' forces, from the tail
    self.success = False
    self.reward_terms = dict(r1=0.0, r2=0.0, r4=0.0, r5=0.0)
    super().initialize_episode(physics)

  def _randomise_start(self, physics):
    """Strains and velocities drawn from the task's generator (START_STRAIN, START_SPEED), the centre of
    mass where the rest pose has it."""
    b, d = physics.body, physics.data
    strains = [self.random.uniform(-START_STRAIN, START_STRAIN) * r for r in b.rest_lengths]
    x = np.concatenate([[0.0], np.cumsum(strains)])
    x -= np.dot(b.mass_list, x) / sum(b.mass_list)
    for i, adr in enumerate(b.qpos_adr):
      d.qpos[adr] = x[i]
    for adr in b.dof_adr:
      d.qvel[adr] = self.random.uniform(-START_SPEED, START_SPEED)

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
    # Lists of forces (a checkpoint of the two-mass body written before N-mass bodies holds floats).
    self.u = np.atleast_1d(np.asarray(self.u, dtype=float)).tolist()
    self._u_hist = [np.atleast_1d(np.asarray(x, dtype=float)).tolist() for x in self._u_hist]
    self.reward_terms = {k: float(v) for k, v in self.reward_terms.items()}
    self.oscillator = gait.Gait(CONTROL_TIMESTEP, mode=self.gait_phase, n_act=physics.body.n_act)
    self.oscillator.load_state_dict(state['oscillator'])
    if 'gait_params' in state:
      self.gait_params = np.array(state['gait_params'], dtype=float)
    physics.set_process_noise(self.process_noise, self.random)

  def _checked_action(self, action, physics):
    """The action as a list of floats clipped to the spec; shape and NaN errors are raised."""
    spec = self.action_spec(physics)
    a = np.asarray(action, dtype=np.float64)
    if a.shape != spec.shape and a.size == spec.shape[0]:
      a = a.reshape(spec.shape)  # accept (1, n) from batched callers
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
      u = a
    lo, hi = physics.body.ctrl_range
    self.u = [min(max(x, lo), hi) for x in u]
    physics.set_control(self.u)

  def after_step(self, physics):
    self._steps += 1
    s1, w1 = physics.center_of_mass().tolist()
    strains = physics.strain()[: physics.body.n_links].tolist()
    u, (u1, u2) = self.u, self._u_hist
    self.success = s1 - self._s1_start >= self.goal_distance
    failed = not self.success and self._steps >= self._max_steps
    # r2 summed over the actuators and r4 over the links (one term each on the two-mass body).
    self.reward_terms = dict(
      r1=locomotion_reward(s1, self._s1_prev, w1),
      r2=sum(effort_reward(*x) for x in zip(u, u1, u2)),
      r4=sum(self_intersection_reward(x) for x in strains),
      r5=GOAL_BONUS if self.success else (FAILURE_PENALTY if failed else 0.0),
    )
    self._s1_prev = s1
    self._u_hist = [u, u1]

  def get_observation(self, physics):
    """IMU and TOF on every mass (tail to head) only; noisy unless sensor_noise=False."""
    imu, tof = physics.acceleration(), physics.tof_range()
    if self.sensor_noise:
      n = len(imu)
      noise = self.random.normal(0.0, 1.0, 2 * n)
      imu += physics.body.imu_bias + IMU_NOISE_STD * noise[:n]
      tof += TOF_NOISE_STD * noise[n:]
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
